//! Nortek DVL1000 / Nucleus1000 `$PNORBT7` and `$PNORBT9`.
//!
//! `$PNORBT7,ping_time_unix_s,dt1_s,dt2_s,vx,vy,vz,fom,d1,d2,d3,d4`;
//! `$PNORBT9` adds battery V, sound speed, pressure, temperature, status.
//! Velocities are in the instrument XYZ frame, whose relation to FRD is
//! unconfirmed: they are passed on as is and [`super::Mounting`]'s
//! `axis_signs` must be configured. Invalid: velocity −32.768 or fom 10.0.

use super::line::LineDecoder;
use super::nmea::{Families, NmeaConfig, NmeaParser};
use super::{dvl, num, Decoded, Reject, MAX_LINE};

/// The Nortek decoder (`$PNORBT*` sentences only).
pub fn decoder() -> LineDecoder<NmeaParser> {
    LineDecoder::new(
        NmeaParser::new(
            NmeaConfig::default(),
            Families {
                heading_gps: false,
                nortek: true,
                cerulean: false,
            },
        ),
        MAX_LINE,
    )
}

const INVALID_VELOCITY: f64 = -32.768;
const INVALID_FOM: f64 = 10.0;

/// Parse the fields of a checksum-verified `$PNORBT7`/`$PNORBT9` (address first).
pub(crate) fn parse(f: &[&str], t: u64) -> Result<Decoded, Reject> {
    let min = match f.first().copied() {
        Some("PNORBT7") => 12,
        Some("PNORBT9") => 17,
        _ => return Err(Reject::UnknownSentence),
    };
    if f.len() < min {
        return Err(Reject::Malformed);
    }
    let n = |i: usize| f.get(i).map_or(Err(Reject::Malformed), |s| num(s));
    let ping_time_s = n(1)?;
    n(2)?;
    n(3)?;
    let v = [n(4)?, n(5)?, n(6)?];
    let fom = n(7)?;
    let distances = [n(8)?, n(9)?, n(10)?, n(11)?];
    if min == 17 {
        for i in 12..16 {
            n(i)?;
        }
    }
    let valid = v.iter().all(|x| (x - INVALID_VELOCITY).abs() > 1e-9)
        && (fom - INVALID_FOM).abs() > 1e-9
        && fom >= 0.0;
    let mut s = dvl(t, if valid { v } else { [0.0; 3] }, valid);
    s.fom_m_s = Some(fom);
    let good: Vec<f64> = distances.iter().copied().filter(|d| *d > 0.0).collect();
    if !good.is_empty() {
        s.altitude_m = Some(good.iter().sum::<f64>() / good.len() as f64);
    }
    if (0.0..1.8e13).contains(&ping_time_s) {
        s.device_time_of_validity_us = Some((ping_time_s * 1e6).round() as u64);
    }
    Ok(Decoded::Dvl(s))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sensors::nmea::nmea_sentence;
    use crate::sensors::Decoder;

    #[test]
    fn verified_pnorbt7() {
        let mut d = decoder();
        let out = d.push(b"$PNORBT7,1452244916.7508,1.234,-1.234,0.1234,0.1234,0.1234,12.34,23.45,23.45,23.45,23.45*39\r\n", 9);
        let [Decoded::Dvl(s)] = out.as_slice() else {
            panic!("{out:?} {:?}", d.rejects())
        };
        assert_eq!(s.velocity_frd_m_s, [0.1234, 0.1234, 0.1234]); // as is
        assert!(s.valid);
        assert_eq!(s.fom_m_s, Some(12.34));
        assert_eq!(s.altitude_m, Some(23.45));
        assert_eq!(s.device_time_of_validity_us, Some(1_452_244_916_750_800));
        assert_eq!(s.time_us, 9);
    }

    #[test]
    fn pnorbt9_and_invalid() {
        let mut d = decoder();
        let ok = nmea_sentence("PNORBT9,1452244916.75,0.1,0.2,-0.5,0.25,0.01,0.005,10.0,10.2,9.8,10.0,14.2,1500.1,12.3,8.5,0x0000");
        let bad = nmea_sentence("PNORBT9,1452244917.75,0.1,0.2,-32.768,-32.768,-32.768,10.0,-1,-1,-1,-1,14.2,1500.1,12.3,8.5,0x0001");
        let out = d.push(format!("{ok}{bad}").as_bytes(), 1);
        assert_eq!(out.len(), 2, "{:?}", d.rejects());
        let Decoded::Dvl(s) = &out[0] else { panic!() };
        assert_eq!((s.velocity_frd_m_s, s.valid), ([-0.5, 0.25, 0.01], true));
        let Decoded::Dvl(s) = &out[1] else { panic!() };
        assert!(!s.valid);
        assert_eq!(s.altitude_m, None);
        // heading sentences are not this decoder's
        d.push(b"$HEHDT,116.581,T*25\r\n", 1);
        assert_eq!(d.rejects().unknown_sentence, 1);
    }
}
