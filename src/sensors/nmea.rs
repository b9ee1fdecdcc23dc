//! NMEA 0183 framing, heading sentences (`HDT THS HDG HDM PASHR PIXSE`) and
//! GNSS (`GGA RMC`).
//!
//! Framing: `$` + address + `,fields` + `*hh`; hh = XOR of the bytes between
//! `$` and `*` (either case accepted). The checksum is required.

use super::line::{LineDecoder, LineParser};
use super::wl::hex_byte;
use super::{num, opt_num, Decoded, Reject, Report, MAX_LINE};
use crate::geo::wrap_360;
use crate::sample::{GpsSample, HeadingSample};
use serde::{Deserialize, Serialize};

/// XOR checksum of an NMEA payload (between `$` and `*`).
pub fn nmea_checksum(payload: &[u8]) -> u8 {
    payload.iter().fold(0, |a, b| a ^ b)
}

/// `$payload*HH\r\n` with the checksum computed (upper case).
pub fn nmea_sentence(payload: &str) -> String {
    let payload = payload.trim_start_matches('$');
    format!("${payload}*{:02X}\r\n", nmea_checksum(payload.as_bytes()))
}

/// Check framing and checksum; return the fields (address first).
///
/// `$` and `*` are reserved characters in NMEA 0183: a payload containing
/// a `$` is malformed (a junk start candidate followed by a real sentence
/// is therefore never taken for one), and exactly two hex digits must
/// follow the first `*`.
pub(crate) fn split_sentence(line: &[u8]) -> Result<Vec<&str>, Reject> {
    let line = line.trim_ascii();
    let rest = match line.split_first() {
        Some((b'$', rest)) => rest,
        _ => return Err(Reject::UnknownSentence),
    };
    let star = memchr::memchr(b'*', rest).ok_or(Reject::BadChecksum)?;
    let (payload, cs) = rest.split_at(star);
    if memchr::memchr(b'$', payload).is_some() {
        return Err(Reject::Malformed);
    }
    let want = hex_byte(cs.get(1..).unwrap_or(&[])).ok_or(Reject::BadChecksum)?;
    if nmea_checksum(payload) != want {
        return Err(Reject::BadChecksum);
    }
    let payload = std::str::from_utf8(payload).map_err(|_| Reject::Malformed)?;
    if !payload.is_ascii() {
        return Err(Reject::Malformed);
    }
    Ok(payload.split(',').collect())
}

/// Heading options.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct NmeaConfig {
    /// Magnetic variation (degrees, east positive) used when a sentence
    /// gives a magnetic heading without variation (`HDM`, `HDG` with empty
    /// variation). `None`: such headings are reported as
    /// [`Report::MagneticHeading`], not as heading samples.
    pub magnetic_variation_deg: Option<f64>,
    /// A `$PIXSE,ATITUD` roll/pitch is merged into following `HDT`/`THS`
    /// samples while younger than this (µs of receive time).
    pub attitude_max_age_us: u64,
}

impl Default for NmeaConfig {
    fn default() -> Self {
        Self {
            magnetic_variation_deg: None,
            attitude_max_age_us: 1_000_000,
        }
    }
}

/// Which `$`-sentence families a [`NmeaParser`] accepts.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Families {
    pub heading_gps: bool,
    pub nortek: bool,
    pub cerulean: bool,
}

impl Families {
    pub const ALL: Families = Families {
        heading_gps: true,
        nortek: true,
        cerulean: true,
    };
}

/// Parser of `$` sentences: heading/GNSS, and (when enabled) Nortek and
/// Cerulean DVL sentences.
#[derive(Debug, Clone)]
pub struct NmeaParser {
    pub config: NmeaConfig,
    families: Families,
    /// Last `$PIXSE,ATITUD`: (receive time, roll, pitch).
    attitude: Option<(u64, f64, f64)>,
    /// A Cerulean `$DVPDL` has been seen (then `$DVEXT` gives no DVL samples).
    seen_dvpdl: bool,
}

pub type NmeaDecoder = LineDecoder<NmeaParser>;

/// Heading and GNSS sentences only.
pub fn decoder(config: NmeaConfig) -> NmeaDecoder {
    LineDecoder::new(
        NmeaParser::new(
            config,
            Families {
                heading_gps: true,
                nortek: false,
                cerulean: false,
            },
        ),
        MAX_LINE,
    )
}

fn get<'a>(f: &[&'a str], i: usize) -> Result<&'a str, Reject> {
    f.get(i).copied().ok_or(Reject::Malformed)
}

/// `E`/`W` signed value: E positive.
fn east_west(value: &str, dir: &str) -> Result<Option<f64>, Reject> {
    match (opt_num(value)?, dir.trim()) {
        (None, _) => Ok(None),
        (Some(v), "E") => Ok(Some(v)),
        (Some(v), "W") => Ok(Some(-v)),
        (Some(_), _) => Err(Reject::Malformed),
    }
}

fn heading_value(f: &str) -> Result<f64, Reject> {
    let h = num(f)?;
    if (-360.0..=720.0).contains(&h) {
        Ok(wrap_360(h))
    } else {
        Err(Reject::Malformed)
    }
}

/// `ddmm.mmmm` + hemisphere → signed degrees.
fn lat_lon(value: &str, hemi: &str, max_deg: f64) -> Result<f64, Reject> {
    let v = num(value)?;
    if v < 0.0 {
        return Err(Reject::Malformed);
    }
    let deg = (v / 100.0).trunc();
    let min = v - deg * 100.0;
    let d = deg + min / 60.0;
    if min >= 60.0 || d > max_deg {
        return Err(Reject::Malformed);
    }
    match hemi.trim() {
        "N" | "E" => Ok(d),
        "S" | "W" => Ok(-d),
        _ => Err(Reject::Malformed),
    }
}

impl NmeaParser {
    pub fn new(config: NmeaConfig, families: Families) -> Self {
        Self {
            config,
            families,
            attitude: None,
            seen_dvpdl: false,
        }
    }

    fn true_heading(&mut self, t: u64, heading_deg: f64, valid: bool) -> Decoded {
        let (roll_deg, pitch_deg) = match self.attitude {
            Some((ta, r, p))
                if t.saturating_sub(ta) <= self.config.attitude_max_age_us && ta <= t =>
            {
                (Some(r), Some(p))
            }
            _ => (None, None),
        };
        Decoded::Heading(HeadingSample {
            time_us: t,
            heading_deg,
            roll_deg,
            pitch_deg,
            valid,
        })
    }

    fn magnetic(&mut self, t: u64, magnetic_deg: f64, variation: Option<f64>) -> Decoded {
        match variation.or(self.config.magnetic_variation_deg) {
            Some(var) => self.true_heading(t, wrap_360(magnetic_deg + var), true),
            None => Decoded::Other(Report::MagneticHeading {
                time_us: t,
                heading_magnetic_deg: wrap_360(magnetic_deg),
            }),
        }
    }

    /// Long by design: one arm per sentence type (HDT, THS, HDG, HDM, PASHR, PIXSE, GGA, RMC), each a few lines, kept together as one table.
    fn heading_gps(&mut self, f: &[&str], t: u64) -> Result<Option<Decoded>, Reject> {
        let addr = f.first().copied().unwrap_or("");
        if addr == "PASHR" {
            // hhmmss.sss, heading, T, roll, pitch, heave, sd..., quality, status
            let heading = heading_value(get(f, 2)?)?;
            if get(f, 3)?.trim() != "T" {
                return Err(Reject::Malformed);
            }
            return Ok(Some(Decoded::Heading(HeadingSample {
                time_us: t,
                heading_deg: heading,
                roll_deg: opt_num(get(f, 4)?)?,
                pitch_deg: opt_num(get(f, 5)?)?,
                valid: true,
            })));
        }
        if addr == "PIXSE" {
            return match get(f, 1)? {
                "ATITUD" => {
                    let roll = num(get(f, 2)?)?;
                    let pitch = num(get(f, 3)?)?;
                    self.attitude = Some((t, roll, pitch));
                    Ok(Some(Decoded::Other(Report::Attitude {
                        time_us: t,
                        heading_deg: None,
                        roll_deg: Some(roll),
                        pitch_deg: Some(pitch),
                    })))
                }
                "POSITI" | "SPEED_" | "STDHRP" | "ALGSTS" | "STATUS" | "HT_STS" | "UTMWGS"
                | "HEAVE_" | "TIME__" | "STDPOS" | "STDSPD" => Ok(None),
                _ => Err(Reject::UnknownSentence),
            };
        }
        if addr.len() != 5 || !addr.is_char_boundary(2) {
            return Err(Reject::UnknownSentence);
        }
        let item = match &addr[2..] {
            "HDT" => {
                let h = heading_value(get(f, 1)?)?;
                if !matches!(f.get(2).map(|s| s.trim()), Some("T") | Some("")) {
                    return Err(Reject::Malformed);
                }
                self.true_heading(t, h, true)
            }
            "THS" => {
                let h = heading_value(get(f, 1)?)?;
                let valid = match get(f, 2)?.trim() {
                    "A" | "E" | "M" | "S" => true,
                    "V" => false,
                    _ => return Err(Reject::Malformed),
                };
                self.true_heading(t, h, valid)
            }
            "HDG" => {
                let sensor = heading_value(get(f, 1)?)?;
                let deviation = east_west(get(f, 2)?, get(f, 3)?)?.unwrap_or(0.0);
                let variation = east_west(get(f, 4)?, get(f, 5)?)?;
                self.magnetic(t, sensor + deviation, variation)
            }
            "HDM" => {
                let m = heading_value(get(f, 1)?)?;
                self.magnetic(t, m, None)
            }
            "GGA" => {
                // time, lat, N/S, lon, E/W, quality, sats, hdop, alt, M, ...
                let quality = get(f, 6)?.trim();
                let quality: u8 = quality.parse().map_err(|_| Reject::Malformed)?;
                let fix_type = match quality {
                    0 | 6 | 7 | 8 => 1, // none, dead reckoning, manual, simulator
                    1 | 3 => 3,
                    2 => 4,
                    4 => 6,
                    5 => 5,
                    _ => return Err(Reject::Malformed),
                };
                let (lat, lon) = if get(f, 2)?.trim().is_empty() {
                    if fix_type > 1 {
                        return Err(Reject::Malformed);
                    }
                    (0.0, 0.0)
                } else {
                    (
                        lat_lon(get(f, 2)?, get(f, 3)?, 90.0)?,
                        lat_lon(get(f, 4)?, get(f, 5)?, 180.0)?,
                    )
                };
                let satellites = match get(f, 7)?.trim() {
                    "" => None,
                    s => Some(s.parse::<u8>().map_err(|_| Reject::Malformed)?),
                };
                Decoded::Gps(GpsSample {
                    time_us: t,
                    lat_deg: lat,
                    lon_deg: lon,
                    alt_m: opt_num(get(f, 9)?)?.unwrap_or(f64::NAN),
                    fix_type,
                    h_acc_m: None,
                    hdop: opt_num(get(f, 8)?)?,
                    satellites,
                })
            }
            "RMC" => {
                // time, status, lat, N/S, lon, E/W, speed kn, track, date, ...
                let fix = match get(f, 2)?.trim() {
                    "A" => 2, // RMC has no altitude: a 2D fix as far as we know
                    "V" => 1,
                    _ => return Err(Reject::Malformed),
                };
                let (lat, lon) = if fix == 1 && get(f, 3)?.trim().is_empty() {
                    (0.0, 0.0)
                } else {
                    (
                        lat_lon(get(f, 3)?, get(f, 4)?, 90.0)?,
                        lat_lon(get(f, 5)?, get(f, 6)?, 180.0)?,
                    )
                };
                Decoded::Gps(GpsSample {
                    time_us: t,
                    lat_deg: lat,
                    lon_deg: lon,
                    alt_m: f64::NAN,
                    fix_type: fix,
                    h_acc_m: None,
                    hdop: None,
                    satellites: None,
                })
            }
            // Known, not used.
            "ROT" | "VTG" | "GSA" | "GSV" | "ZDA" | "GLL" | "VHW" => return Ok(None),
            _ => return Err(Reject::UnknownSentence),
        };
        Ok(Some(item))
    }
}

impl LineParser for NmeaParser {
    fn is_start(&self, at: &[u8]) -> bool {
        at.first() == Some(&b'$')
    }

    fn start_byte(&self) -> Option<u8> {
        Some(b'$')
    }

    fn parse_line(&mut self, line: &[u8], t: u64, out: &mut Vec<Decoded>) -> Result<(), Reject> {
        let f = split_sentence(line)?;
        let addr = f.first().copied().unwrap_or("");
        let item = if addr.starts_with("PNORBT") {
            if !self.families.nortek {
                return Err(Reject::UnknownSentence);
            }
            Some(super::nortek::parse(&f, t)?)
        } else if addr == "DVPDL" || addr == "DVEXT" {
            if !self.families.cerulean {
                return Err(Reject::UnknownSentence);
            }
            return super::cerulean::parse(&f, t, &mut self.seen_dvpdl, out);
        } else if self.families.heading_gps {
            self.heading_gps(&f, t)?
        } else {
            return Err(Reject::UnknownSentence);
        };
        out.extend(item);
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sensors::Decoder;

    fn one(d: &mut NmeaDecoder, s: &str, t: u64) -> Decoded {
        let out = d.push(format!("{s}\r\n").as_bytes(), t);
        assert_eq!(out.len(), 1, "{s}: {out:?} {:?}", d.rejects());
        out.into_iter().next().unwrap()
    }

    fn heading(d: &Decoded) -> HeadingSample {
        match d {
            Decoded::Heading(h) => *h,
            other => panic!("{other:?}"),
        }
    }

    #[test]
    fn verified_heading_vectors() {
        let mut d = decoder(NmeaConfig::default());
        assert_eq!(
            heading(&one(&mut d, "$HEHDT,116.581,T*25", 1)).heading_deg,
            116.581
        );
        assert_eq!(
            heading(&one(&mut d, "$GPHDT,274.07,T*03", 1)).heading_deg,
            274.07
        );
        let h = heading(&one(&mut d, "$HETHS,191.75,A*16", 1));
        assert_eq!((h.heading_deg, h.valid), (191.75, true));
        // magnetic 180 + 5 W = 175, true = 175 + 10 W = 165
        let h = heading(&one(&mut d, "$INHDG,180,5,W,10,W*6D", 1));
        assert!((h.heading_deg - 165.0).abs() < 1e-9);
        let h = heading(&one(&mut d, "$HCHDG,98.3,0.0,E,12.6,W*57", 1));
        assert!((h.heading_deg - 85.7).abs() < 1e-9);
        let h = heading(&one(
            &mut d,
            "$PASHR,085335.000,224.19,T,-01.26,+00.83,+00.00,0.101,0.113,0.267,1,0*06",
            1,
        ));
        assert_eq!(
            (h.heading_deg, h.roll_deg, h.pitch_deg),
            (224.19, Some(-1.26), Some(0.83))
        );
        assert!(d.push(b"$HEROT,0.0,A*2B\r\n", 1).is_empty());
        assert_eq!(d.rejects().total(), 0);
    }

    #[test]
    fn ths_invalid_mode() {
        let mut d = decoder(NmeaConfig::default());
        let h = heading(&one(&mut d, nmea_sentence("HETHS,10.0,V").trim(), 1));
        assert!(!h.valid);
    }

    #[test]
    fn pixse_attitude_merges_into_hdt_while_fresh() {
        let mut d = decoder(NmeaConfig::default());
        let a = one(&mut d, "$PIXSE,ATITUD,-1.641,-0.490*6D", 1_000);
        assert!(
            matches!(a, Decoded::Other(Report::Attitude { roll_deg: Some(r), .. }) if r == -1.641)
        );
        let h = heading(&one(&mut d, "$HEHDT,116.581,T*25", 1_500));
        assert_eq!((h.roll_deg, h.pitch_deg), (Some(-1.641), Some(-0.490)));
        let h = heading(&one(&mut d, "$HEHDT,116.581,T*25", 3_000_000));
        assert_eq!((h.roll_deg, h.pitch_deg), (None, None));
    }

    #[test]
    fn hdm_needs_variation() {
        let hdm = nmea_sentence("HCHDM,100.0,M");
        let mut d = decoder(NmeaConfig::default());
        let out = d.push(hdm.as_bytes(), 7);
        assert!(matches!(
            out.as_slice(),
            [Decoded::Other(Report::MagneticHeading { heading_magnetic_deg, time_us: 7 })] if *heading_magnetic_deg == 100.0
        ));
        let mut d = decoder(NmeaConfig {
            magnetic_variation_deg: Some(-12.0),
            ..NmeaConfig::default()
        });
        let h = heading(&one(&mut d, hdm.trim(), 7));
        assert!((h.heading_deg - 88.0).abs() < 1e-9);
        // HDG without variation uses the configured one too; wraps past north.
        let h = heading(&one(&mut d, nmea_sentence("HCHDG,5.0,,,,").trim(), 7));
        assert!((h.heading_deg - 353.0).abs() < 1e-9);
    }

    #[test]
    fn gps_vectors() {
        let mut d = decoder(NmeaConfig::default());
        let g = match one(
            &mut d,
            "$GNGGA,001043.00,4404.14036,N,12118.85961,W,1,12,0.98,1113.0,M,-21.3,M,,*47",
            5,
        ) {
            Decoded::Gps(g) => g,
            o => panic!("{o:?}"),
        };
        assert!((g.lat_deg - (44.0 + 4.14036 / 60.0)).abs() < 1e-12);
        assert!((g.lon_deg + (121.0 + 18.85961 / 60.0)).abs() < 1e-12);
        assert_eq!(
            (g.fix_type, g.satellites, g.hdop, g.alt_m),
            (3, Some(12), Some(0.98), 1113.0)
        );
        let g = match one(
            &mut d,
            "$GNRMC,001031.00,A,4404.13993,N,12118.86023,W,0.146,,100117,,,A*7B",
            5,
        ) {
            Decoded::Gps(g) => g,
            o => panic!("{o:?}"),
        };
        assert_eq!(g.fix_type, 2);
        assert!((g.lat_deg - (44.0 + 4.13993 / 60.0)).abs() < 1e-12);
    }

    #[test]
    fn rejects() {
        let mut d = decoder(NmeaConfig::default());
        let input = "$HEHDT,116.581,T*26\r\n$HEHDT,116.581,T\r\n$HEHDT,abc,T*7F\r\n$XXYYY,1*00\r\n$PNORBT7,1*00\r\ngarbage\r\n";
        assert!(d.push(input.as_bytes(), 0).is_empty());
        let r = d.rejects();
        assert_eq!((r.bad_checksum, r.unknown_sentence), (5, 1), "{r:?}");
        let input = format!(
            "{}{}{}",
            nmea_sentence("HEHDT,abc,T"),
            nmea_sentence("XXYYY,1"),
            nmea_sentence("PNORBT7,1")
        );
        let mut d = decoder(NmeaConfig::default());
        assert!(d.push(input.as_bytes(), 0).is_empty());
        let r = d.rejects();
        assert_eq!((r.malformed, r.unknown_sentence), (1, 2), "{r:?}");
        // `$` is reserved: a payload holding one is malformed even with a
        // right checksum, so junk `$…` never absorbs the real sentence
        assert_eq!(
            split_sentence(nmea_sentence("HEHDT,1$HEHDT,116.581,T").trim().as_bytes()),
            Err(Reject::Malformed)
        );
        let mut d = decoder(NmeaConfig::default());
        let out = d.push(b"$GPGGA,$x$HEHDT,116.581,T*25\r\n", 0);
        assert_eq!(heading(&out[0]).heading_deg, 116.581);
        assert_eq!(d.rejects().junk_bytes, 9);
    }
}
