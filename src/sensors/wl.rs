//! Water Linked DVL A50 / A125 serial protocol (V1 `wrx`/`wrt`, V2 `wrz`…).
//!
//! Line: `wr` + letter + `,fields` + `*xx`; CRC-8 (poly 0x07, init 0, no
//! reflection, no xor — the `crc` crate's CRC_8_SMBUS) over everything before
//! `*`, two hex digits. Axes: x forward, y right, z down: FRD as is.

use super::line::{LineDecoder, LineParser};
use super::{dvl, num, Decoded, Reject, ReplyKind, Report, MAX_LINE};
use crate::sample::DvlSample;
use crc::{Crc, Table, CRC_8_SMBUS};

/// Slice-by-16 (4 KiB, in a `static`: one table, not one per use): the
/// simulator's Monte Carlo checks and writes a CRC per `wr*` line, and the
/// crate's byte-wise table was 3–4 % of a run.
static CRC8: Crc<u8, Table<16>> = Crc::<u8, Table<16>>::new(&CRC_8_SMBUS);

/// The Water Linked CRC-8 of `bytes`.
pub fn crc8(bytes: &[u8]) -> u8 {
    CRC8.checksum(bytes)
}

/// A command line ready to write to the DVL: `cmd` + `*xx` + `\n`
/// (the checksum is added unless `cmd` already has one).
/// `wl_command("wcp,3") == "wcp,3*74\n"`.
pub fn wl_command(cmd: &str) -> String {
    let cmd = cmd.trim_end_matches(['\r', '\n']);
    if cmd.contains('*') {
        format!("{cmd}\n")
    } else {
        format!("{cmd}*{:02x}\n", crc8(cmd.as_bytes()))
    }
}

/// Water Linked serial line parser.
#[derive(Debug, Clone, Default)]
pub struct WlSerialParser;

/// The Water Linked serial decoder.
pub type WlSerialDecoder = LineDecoder<WlSerialParser>;

pub fn decoder() -> WlSerialDecoder {
    LineDecoder::new(WlSerialParser, MAX_LINE)
}

fn hex_val(b: u8) -> Option<u8> {
    match b {
        b'0'..=b'9' => Some(b - b'0'),
        b'a'..=b'f' => Some(b - b'a' + 10),
        b'A'..=b'F' => Some(b - b'A' + 10),
        _ => None,
    }
}

/// Two hex digits (either case) as a byte.
pub(crate) fn hex_byte(two: &[u8]) -> Option<u8> {
    match two {
        [h, l] => Some(hex_val(*h)? << 4 | hex_val(*l)?),
        _ => None,
    }
}

fn valid_flag(f: &str) -> Result<bool, Reject> {
    match f.trim() {
        "y" => Ok(true),
        "n" => Ok(false),
        _ => Err(Reject::Malformed),
    }
}

fn covariance(f: &str) -> Result<[f64; 9], Reject> {
    let mut c = [0.0; 9];
    let mut n = 0;
    for part in f.split(';') {
        *c.get_mut(n).ok_or(Reject::Malformed)? = num(part)?;
        n += 1;
    }
    if n == 9 {
        Ok(c)
    } else {
        Err(Reject::Malformed)
    }
}

/// Unix µs (device time); negative or absurd values are malformed.
fn unix_us(f: &str) -> Result<u64, Reject> {
    let v = num(f)?;
    if (0.0..1.8e19).contains(&v) {
        Ok(v as u64)
    } else {
        Err(Reject::Malformed)
    }
}

/// Fields of `wrz` (11) or `wrs` (10, no altitude).
fn velocity_report(f: &[&str], t: u64, with_altitude: bool) -> Result<DvlSample, Reject> {
    let off = usize::from(with_altitude);
    let get = |i: usize| f.get(i).copied().ok_or(Reject::Malformed);
    let v = [num(get(0)?)?, num(get(1)?)?, num(get(2)?)?];
    let mut s = dvl(t, v, valid_flag(get(3)?)?);
    if with_altitude {
        s.altitude_m = Some(num(get(4)?)?);
    }
    s.fom_m_s = Some(num(get(4 + off)?)?);
    s.covariance_frd = Some(covariance(get(5 + off)?)?);
    s.device_time_of_validity_us = Some(unix_us(get(6 + off)?)?);
    unix_us(get(7 + off)?)?; // time of transmission
    num(get(8 + off)?)?; // ms since previous report
    num(get(9 + off)?)?; // status
    Ok(s)
}

impl LineParser for WlSerialParser {
    /// Every line from the DVL starts `wr`.
    fn is_start(&self, at: &[u8]) -> bool {
        at.starts_with(b"wr")
    }

    fn start_byte(&self) -> Option<u8> {
        Some(b'w')
    }

    /// Long by design: one arm per Water Linked report (`wrz`, `wru`, `wrp`, `wrs`, `wrx`/`wrt`, replies), kept together as one table.
    fn parse_line(&mut self, line: &[u8], t: u64, out: &mut Vec<Decoded>) -> Result<(), Reject> {
        if line.len() < 3 || line[0] != b'w' {
            return Err(Reject::UnknownSentence);
        }
        let star = memchr::memrchr(b'*', line).ok_or(Reject::BadChecksum)?;
        let (body, cs) = line.split_at(star);
        let cs = cs.get(1..).unwrap_or(&[]);
        // Allow trailing spaces after the checksum.
        let cs = cs.trim_ascii_end();
        let want = hex_byte(cs).ok_or(Reject::BadChecksum)?;
        if crc8(body) != want {
            return Err(Reject::BadChecksum);
        }
        let body = std::str::from_utf8(body).map_err(|_| Reject::Malformed)?;
        if !body.is_ascii() || body.len() < 3 {
            return Err(Reject::Malformed);
        }
        let (id, rest) = body.split_at(3);
        let rest = match rest.strip_prefix(',') {
            Some(r) => r,
            None if rest.is_empty() => "",
            None => return Err(Reject::Malformed),
        };
        // The fields on the stack (a `wrz` has 11); a longer line spills.
        let mut held = [""; 16];
        let mut spilled = Vec::new();
        let mut n = 0;
        if !rest.is_empty() {
            for part in rest.split(',') {
                match held.get_mut(n) {
                    Some(slot) => *slot = part,
                    None => {
                        if spilled.is_empty() {
                            spilled.extend_from_slice(&held);
                        }
                        spilled.push(part);
                    }
                }
                n += 1;
            }
        }
        let fields: &[&str] = if n <= held.len() {
            &held[..n]
        } else {
            &spilled
        };
        let get = |i: usize| fields.get(i).copied().ok_or(Reject::Malformed);
        let reply = |kind| {
            Decoded::Other(Report::Reply {
                time_us: t,
                kind,
                fields: rest.to_string(),
            })
        };
        let item = match id {
            "wrz" => {
                if fields.len() < 11 {
                    return Err(Reject::Malformed);
                }
                Decoded::Dvl(velocity_report(fields, t, true)?)
            }
            "wrs" if fields.len() == 4 => reply(ReplyKind::TimeStatus),
            "wrs" => {
                if fields.len() < 10 {
                    return Err(Reject::Malformed);
                }
                Decoded::Other(Report::WaterTrack(velocity_report(fields, t, false)?))
            }
            "wrx" => {
                if fields.len() < 8 {
                    return Err(Reject::Malformed);
                }
                num(get(0)?)?; // ms since previous report
                let v = [num(get(1)?)?, num(get(2)?)?, num(get(3)?)?];
                let mut s = dvl(t, v, valid_flag(get(6)?)?);
                s.fom_m_s = Some(num(get(4)?)?);
                s.altitude_m = Some(num(get(5)?)?);
                num(get(7)?)?; // status
                Decoded::Dvl(s)
            }
            "wru" => {
                let beam = get(0)?
                    .trim()
                    .parse::<u8>()
                    .map_err(|_| Reject::Malformed)?;
                Decoded::Other(Report::Transducer {
                    time_us: t,
                    beam,
                    velocity_m_s: num(get(1)?)?,
                    distance_m: num(get(2)?)?,
                    rssi_dbm: num(get(3)?)?,
                    nsd_dbm: num(get(4)?)?,
                })
            }
            "wrt" => Decoded::Other(Report::BeamDistances {
                time_us: t,
                distances_m: [num(get(0)?)?, num(get(1)?)?, num(get(2)?)?, num(get(3)?)?],
            }),
            "wrp" => {
                let status = get(8)?
                    .trim()
                    .parse::<i64>()
                    .map_err(|_| Reject::Malformed)?;
                Decoded::Other(Report::DeadReckoning {
                    time_us: t,
                    device_time_stamp: num(get(0)?)?,
                    position_frd_m: [num(get(1)?)?, num(get(2)?)?, num(get(3)?)?],
                    position_std_m: num(get(4)?)?,
                    roll_deg: num(get(5)?)?,
                    pitch_deg: num(get(6)?)?,
                    yaw_deg: num(get(7)?)?,
                    status,
                })
            }
            "wra" => reply(ReplyKind::Ack),
            "wrn" => reply(ReplyKind::Nack),
            "wr?" => reply(ReplyKind::Malformed),
            "wr!" => reply(ReplyKind::BadChecksum),
            "wrv" => reply(ReplyKind::Version),
            "wrw" => reply(ReplyKind::Product),
            "wrc" => reply(ReplyKind::Config),
            _ => return Err(Reject::UnknownSentence),
        };
        out.push(item);
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sensors::Decoder;

    pub(crate) const WRZ: &str =
        "wrz,0.120,-0.400,2.000,y,1.30,1.855,1e-07;0;1.4;0;1.2;0;0.2;0;1e+09,7,14,123.00,1*50";

    #[test]
    fn crc_matches_the_spec() {
        assert_eq!(crc8(b"123456789"), 0xF4);
        assert_eq!(wl_command("wcv"), "wcv*fe\n");
        assert_eq!(wl_command("wcr"), "wcr*e2\n");
        assert_eq!(wl_command("wcc"), "wcc*95\n");
        assert_eq!(wl_command("wcp,3"), "wcp,3*74\n");
        assert_eq!(wl_command("wcp,3*74"), "wcp,3*74\n");
    }

    #[test]
    fn wrz_verified_vector() {
        let mut d = decoder();
        let out = d.push(format!("{WRZ}\r\n").as_bytes(), 42);
        let [Decoded::Dvl(s)] = out.as_slice() else {
            panic!("{out:?}")
        };
        assert_eq!(s.time_us, 42);
        assert_eq!(s.velocity_frd_m_s, [0.120, -0.400, 2.000]); // WL axes: as is
        assert!(s.valid);
        assert_eq!(s.altitude_m, Some(1.30));
        assert_eq!(s.fom_m_s, Some(1.855));
        assert_eq!(
            s.covariance_frd,
            Some([1e-7, 0.0, 1.4, 0.0, 1.2, 0.0, 0.2, 0.0, 1e9])
        );
        assert_eq!(s.device_time_of_validity_us, Some(7));
        assert_eq!(d.rejects().total(), 0);
    }

    #[test]
    fn other_verified_vectors() {
        let mut d = decoder();
        let input = "wru,0,0.070,1.10,-40,-95*9c\n\
                     wrp,49056.809,0.41,0.15,1.23,0.4,53.9,13.0,19.3,0*de\n\
                     wrx,112.83,0.007,0.017,0.006,0.000,0.93,y,0*d2\n\
                     wrt,14.90,15.10,14.80,-1.00*53\n\
                     wrx,1164.94,0.000,0.000,0.000,2.707,-1.00,n,1*39\n";
        let out = d.push(input.as_bytes(), 1);
        assert_eq!(d.rejects().total(), 0, "{:?}", d.rejects());
        assert_eq!(out.len(), 5);
        assert!(matches!(
            out[0],
            Decoded::Other(Report::Transducer { beam: 0, distance_m, .. }) if distance_m == 1.10
        ));
        assert!(matches!(
            out[1],
            Decoded::Other(Report::DeadReckoning { position_frd_m: [0.41, 0.15, 1.23], yaw_deg, status: 0, .. }) if yaw_deg == 19.3
        ));
        let Decoded::Dvl(s) = &out[2] else { panic!() };
        assert_eq!(s.velocity_frd_m_s, [0.007, 0.017, 0.006]);
        assert_eq!(
            (s.valid, s.fom_m_s, s.altitude_m),
            (true, Some(0.0), Some(0.93))
        );
        assert!(matches!(
            out[3],
            Decoded::Other(Report::BeamDistances {
                distances_m: [14.90, 15.10, 14.80, -1.00],
                ..
            })
        ));
        // Lost bottom lock: reported, flagged invalid.
        let Decoded::Dvl(s) = &out[4] else { panic!() };
        assert!(!s.valid);
        assert_eq!(s.altitude_m, Some(-1.0));
        assert_eq!(s.fom_m_s, Some(2.707));
    }

    #[test]
    fn wrs_water_track_and_time_status() {
        let body = "wrs,0.1,0.2,0.3,y,0.01,0;0;0;0;0;0;0;0;0,5,6,100.0,0";
        let line = format!("{body}*{:02x}\n", crc8(body.as_bytes()));
        // The manual's example checksum differs from ours; our CRC is the rule.
        let mut d = decoder();
        let out = d.push(line.as_bytes(), 3);
        let [Decoded::Other(Report::WaterTrack(s))] = out.as_slice() else {
            panic!("{out:?}")
        };
        assert_eq!(s.velocity_frd_m_s, [0.1, 0.2, 0.3]);
        assert_eq!(s.altitude_m, None);
        let out = d.push(wl_command("wrs,1,2,3,4").as_bytes(), 3);
        assert!(matches!(
            out.as_slice(),
            [Decoded::Other(Report::Reply {
                kind: ReplyKind::TimeStatus,
                ..
            })]
        ));
    }

    #[test]
    fn replies() {
        let mut d = decoder();
        let mut input = String::new();
        for c in [
            "wra",
            "wrn",
            "wr?",
            "wr!",
            "wrv,2.6.1",
            "wrw,dvl-a50",
            "wrc,0,y,n",
        ] {
            input.push_str(&wl_command(c));
        }
        let kinds: Vec<ReplyKind> = d
            .push(input.as_bytes(), 0)
            .into_iter()
            .map(|x| match x {
                Decoded::Other(Report::Reply { kind, .. }) => kind,
                other => panic!("{other:?}"),
            })
            .collect();
        use ReplyKind::*;
        assert_eq!(
            kinds,
            [Ack, Nack, Malformed, BadChecksum, Version, Product, Config]
        );
        let out = d.push(wl_command("wrv,2.6.1").as_bytes(), 0);
        assert!(
            matches!(&out[0], Decoded::Other(Report::Reply { fields, .. }) if fields == "2.6.1")
        );
    }

    #[test]
    fn bad_checksum_missing_checksum_and_garbage_are_counted() {
        let mut d = decoder();
        let bad = WRZ.replace("*50", "*51");
        let input = format!(
            "{bad}\nwrz,1,2,3\nhello\nwrq*00\n{}\n",
            wl_command("wrz,1,2")
        );
        let out = d.push(input.as_bytes(), 0);
        assert!(out.is_empty());
        let r = d.rejects();
        assert_eq!(r.bad_checksum, 3, "{r:?}"); // wrong, missing, wrq*00 is wrong too
        assert_eq!(r.unknown_sentence, 1);
        assert_eq!(r.malformed, 1);
    }

    #[test]
    fn split_and_merged_lines() {
        let all = format!("{WRZ}\n{WRZ}\r\n{WRZ}\r");
        let bytes = all.as_bytes();
        for cut in 0..bytes.len() {
            let mut d = decoder();
            let mut out = d.push(&bytes[..cut], 1);
            out.extend(d.push(&bytes[cut..], 2));
            assert_eq!(out.len(), 3, "cut at {cut}");
            assert_eq!(d.rejects().total(), 0);
        }
    }
}
