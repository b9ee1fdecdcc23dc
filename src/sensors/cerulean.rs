//! Cerulean Sonar DVL-75 `$DVPDL` and `$DVEXT`.
//!
//! * `$DVPDL,tu_us,dtu_us,d_roll,d_pitch,d_yaw,dx,dy,dz,confidence`: a
//!   displacement (m, "vehicle frame") over `dtu_us`; velocity = d / dt.
//!   The vendor's axes contradict themselves (+Y port, +Z up?): passed on as
//!   is, configure [`super::Mounting`]'s `axis_signs`. Confidence 0 = invalid.
//! * `$DVEXT,lock(T/F),gps,imu_cal,roll,pitch,heading,missed,v_up,altitude,
//!   v_north,v_east,...`: earth-frame velocity, rotated into the body frame
//!   with the device heading (level assumption: roll/pitch ignored),
//!   z = −v_up. Used for DVL samples only until a `$DVPDL` has been seen, so
//!   that a device sending both does not produce two DVL streams.

use super::line::LineDecoder;
use super::nmea::{Families, NmeaConfig, NmeaParser};
use super::{dvl, num, Decoded, Reject, Report, MAX_LINE};
use crate::geo::wrap_360;

/// The Cerulean decoder (`$DVPDL`/`$DVEXT` only).
pub fn decoder() -> LineDecoder<NmeaParser> {
    LineDecoder::new(
        NmeaParser::new(
            NmeaConfig::default(),
            Families {
                heading_gps: false,
                nortek: false,
                cerulean: true,
            },
        ),
        MAX_LINE,
    )
}

/// Parse a checksum-verified `$DVPDL`/`$DVEXT` (address first).
/// `seen_dvpdl` tracks whether the device sends `$DVPDL`.
pub(crate) fn parse(
    f: &[&str],
    t: u64,
    seen_dvpdl: &mut bool,
    out: &mut Vec<Decoded>,
) -> Result<(), Reject> {
    let n = |i: usize| f.get(i).map_or(Err(Reject::Malformed), |s| num(s));
    match f.first().copied() {
        Some("DVPDL") => {
            if f.len() < 10 {
                return Err(Reject::Malformed);
            }
            n(1)?;
            let dt_s = n(2)? * 1e-6;
            let confidence = n(9)?;
            if !(0.0..=100.0).contains(&confidence) {
                return Err(Reject::Malformed);
            }
            let valid = confidence > 0.0 && dt_s > 0.0;
            let v = if valid {
                let d = [n(6)?, n(7)?, n(8)?];
                [d[0] / dt_s, d[1] / dt_s, d[2] / dt_s]
            } else {
                [0.0; 3]
            };
            *seen_dvpdl = true;
            out.push(Decoded::Dvl(dvl(t, v, valid)));
            Ok(())
        }
        Some("DVEXT") => {
            if f.len() < 15 {
                return Err(Reject::Malformed);
            }
            let lock = match f.get(1).map(|s| s.trim()) {
                Some("T") => true,
                Some("F") => false,
                _ => return Err(Reject::Malformed),
            };
            let roll = n(4)?;
            let pitch = n(5)?;
            let heading = n(6)?;
            let v_up = n(8)?;
            let altitude = n(9)?;
            let (v_n, v_e) = (n(10)?, n(11)?);
            let (s, c) = heading.to_radians().sin_cos();
            let v = [v_n * c + v_e * s, -v_n * s + v_e * c, -v_up];
            out.push(Decoded::Other(Report::Attitude {
                time_us: t,
                heading_deg: Some(wrap_360(heading)),
                roll_deg: Some(roll),
                pitch_deg: Some(pitch),
            }));
            if !*seen_dvpdl {
                let mut smp = dvl(t, if lock { v } else { [0.0; 3] }, lock);
                smp.altitude_m = Some(if lock { altitude } else { -1.0 });
                out.push(Decoded::Dvl(smp));
            }
            Ok(())
        }
        _ => Err(Reject::UnknownSentence),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sensors::nmea::nmea_sentence;
    use crate::sensors::Decoder;

    const DVEXT: &str = "$DVEXT,F,X,3330,-1.8,2.4,259.5,-1175,0.000,0.00,-0.000,0.000,0.000000000,0.000000000,0.100,0.091711,0.019853,0.017436,-0.995435,25,25,25,25,F,F,F,F,0.0000,0.0000,0.0000,0.0000,-1.000,-1.000,-1.000,-1.000,*54";

    #[test]
    fn verified_dvpdl_unlocked() {
        let mut d = decoder();
        let out = d.push(
            b"$DVPDL,160401000,100000,0.000000,-0.000000,-0.000000,0.000,-0.000,-0.000,0*55\r\n",
            4,
        );
        let [Decoded::Dvl(s)] = out.as_slice() else {
            panic!("{out:?} {:?}", d.rejects())
        };
        assert!(!s.valid);
        assert_eq!(s.velocity_frd_m_s, [0.0; 3]);
    }

    #[test]
    fn dvpdl_velocity_is_displacement_over_dt() {
        let mut d = decoder();
        let line = nmea_sentence("DVPDL,160401000,200000,0.0,0.0,0.001,0.100,-0.020,0.004,87");
        let out = d.push(line.as_bytes(), 4);
        let [Decoded::Dvl(s)] = out.as_slice() else {
            panic!("{out:?}")
        };
        assert!(s.valid);
        let want = [0.5, -0.1, 0.02];
        for (a, b) in s.velocity_frd_m_s.iter().zip(want) {
            assert!((a - b).abs() < 1e-12);
        }
    }

    #[test]
    fn verified_dvext_unlocked_then_locked_rotation() {
        let mut d = decoder();
        let out = d.push(format!("{DVEXT}\r\n").as_bytes(), 1);
        assert_eq!(out.len(), 2, "{:?}", d.rejects());
        assert!(
            matches!(out[0], Decoded::Other(Report::Attitude { heading_deg: Some(h), .. }) if h == 259.5)
        );
        let Decoded::Dvl(s) = &out[1] else { panic!() };
        assert!(!s.valid);
        // Heading 90°: moving east at 1 m/s is moving forward; north is port.
        let line = nmea_sentence("DVEXT,T,X,3330,0,0,90.0,0,0.1,5.0,0.5,1.0,0,0,0.1");
        let out = d.push(line.as_bytes(), 2);
        let Decoded::Dvl(s) = &out[1] else {
            panic!("{out:?}")
        };
        assert!(s.valid);
        let want = [1.0, -0.5, -0.1];
        for (a, b) in s.velocity_frd_m_s.iter().zip(want) {
            assert!((a - b).abs() < 1e-12, "{:?}", s.velocity_frd_m_s);
        }
        assert_eq!(s.altitude_m, Some(5.0));
        // Once DVPDL is seen, DVEXT gives attitude only.
        d.push(
            b"$DVPDL,160401000,100000,0.000000,-0.000000,-0.000000,0.000,-0.000,-0.000,0*55\r\n",
            3,
        );
        let out = d.push(line.as_bytes(), 4);
        assert_eq!(out.len(), 1);
    }
}
