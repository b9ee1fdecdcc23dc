//! Inbound: autopilot frames → samples (pure functions, no I/O).
//!
//! Only frames from the vehicle's autopilot are decoded; the caller filters
//! senders with [`crate::link::protocol::LinkProtocol::accept`]. Never take our
//! own injected fix back as truth: the real receiver is read from the instance
//! `mavlink.gps_instance` only (0 → GPS_RAW_INT, 1 → GPS2_RAW), which the
//! configuration refuses to be the instance reckon injects into.

use crate::link::config::{DepthSource, MavlinkConfig};
use crate::link::dialect::apm::{self, MavMessage};
use crate::link::dialect::AnyMessage;
use crate::sample::{DepthSample, GpsSample, HeadingSample, Input, UtcSample};

/// Standard gravity (m/s²), used to turn pressure into depth.
pub const G0_M_S2: f64 = 9.80665;
/// SYSTEM_TIME before this (2020-01-01) means the autopilot has no UTC yet.
const MIN_PLAUSIBLE_UNIX_US: u64 = 1_577_836_800_000_000;

/// What one autopilot frame tells us.
#[derive(Debug, Clone, PartialEq)]
pub enum AutopilotSample {
    /// A sample for the navigator.
    Input(Input),
    /// ATTITUDE turned into a heading: the run loop decides whether to use it
    /// (`mavlink.attitude_heading`).
    AttitudeHeading(HeadingSample),
    /// The autopilot's EKF origin (GPS_GLOBAL_ORIGIN).
    EkfOrigin {
        lat_deg: f64,
        lon_deg: f64,
        alt_m: f64,
    },
    CommandAck {
        command: apm::MavCmd,
        result: apm::MavResult,
    },
}

/// Depth (m, positive down) from an absolute pressure (hPa).
pub fn depth_from_pressure_m(press_abs_hpa: f64, surface_hpa: f64, density_kg_m3: f64) -> f64 {
    (press_abs_hpa - surface_hpa) * 100.0 / (density_kg_m3 * G0_M_S2)
}

#[allow(clippy::too_many_arguments)] // the fields GPS_RAW_INT and GPS2_RAW share
fn gps_sample(
    time_us: u64,
    fix: apm::GpsFixType,
    lat: i32,
    lon: i32,
    alt_mm: i32,
    eph: u16,
    sats: u8,
    h_acc_mm: u32,
) -> GpsSample {
    GpsSample {
        time_us,
        lat_deg: lat as f64 * 1e-7,
        lon_deg: lon as f64 * 1e-7,
        alt_m: alt_mm as f64 * 1e-3,
        fix_type: fix as u8,
        // h_acc 0 means "not reported" on ArduPilot before it is filled.
        h_acc_m: (h_acc_mm != 0).then_some(h_acc_mm as f64 * 1e-3),
        hdop: (eph != u16::MAX).then_some(eph as f64 / 100.0),
        satellites: (sats != u8::MAX).then_some(sats),
    }
}

/// Decode one frame from the vehicle received at host time `time_us`.
///
/// Long by design: one arm per autopilot message reckon reads, kept together as one table.
pub fn decode(cfg: &MavlinkConfig, msg: &AnyMessage, time_us: u64) -> Vec<AutopilotSample> {
    let AnyMessage::Apm(m) = msg else {
        return Vec::new();
    };
    let mut out = Vec::new();
    match m {
        MavMessage::GPS_RAW_INT(g) if cfg.gps_instance == 0 => {
            out.push(AutopilotSample::Input(Input::Gps(gps_sample(
                time_us,
                g.fix_type,
                g.lat,
                g.lon,
                g.alt,
                g.eph,
                g.satellites_visible,
                g.h_acc,
            ))));
        }
        MavMessage::GPS2_RAW(g) if cfg.gps_instance == 1 => {
            out.push(AutopilotSample::Input(Input::Gps(gps_sample(
                time_us,
                g.fix_type,
                g.lat,
                g.lon,
                g.alt,
                g.eph,
                g.satellites_visible,
                g.h_acc,
            ))));
        }
        MavMessage::GLOBAL_POSITION_INT(p) if cfg.depth_source == DepthSource::RelativeAlt => {
            out.push(AutopilotSample::Input(Input::Depth(DepthSample {
                time_us,
                depth_m: -(p.relative_alt as f64) * 1e-3,
            })));
        }
        MavMessage::SCALED_PRESSURE2(p) if cfg.depth_source == DepthSource::ScaledPressure2 => {
            let press = p.press_abs as f64;
            // 0 hPa means "no sensor"; anything non-finite is refused.
            if press.is_finite() && press > 0.0 {
                out.push(AutopilotSample::Input(Input::Depth(DepthSample {
                    time_us,
                    depth_m: depth_from_pressure_m(
                        press,
                        cfg.surface_pressure_hpa,
                        cfg.water_density_kg_m3,
                    ),
                })));
            }
        }
        MavMessage::ATTITUDE(a)
            if a.yaw.is_finite() && a.roll.is_finite() && a.pitch.is_finite() =>
        {
            out.push(AutopilotSample::AttitudeHeading(HeadingSample {
                time_us,
                heading_deg: crate::geo::wrap_360((a.yaw as f64).to_degrees()),
                roll_deg: Some((a.roll as f64).to_degrees()),
                pitch_deg: Some((a.pitch as f64).to_degrees()),
                valid: true,
            }));
        }
        MavMessage::SYSTEM_TIME(t) if t.time_unix_usec >= MIN_PLAUSIBLE_UNIX_US => {
            out.push(AutopilotSample::Input(Input::Utc(UtcSample {
                time_us,
                unix_time_us: t.time_unix_usec,
            })));
        }
        MavMessage::GPS_GLOBAL_ORIGIN(o) => {
            out.push(AutopilotSample::EkfOrigin {
                lat_deg: o.latitude as f64 * 1e-7,
                lon_deg: o.longitude as f64 * 1e-7,
                alt_m: o.altitude as f64 * 1e-3,
            });
        }
        MavMessage::COMMAND_ACK(a) => {
            out.push(AutopilotSample::CommandAck {
                command: a.command,
                result: a.result,
            });
        }
        _ => {}
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::link::config::MavlinkConfig;

    fn gps_raw(fix: apm::GpsFixType) -> AnyMessage {
        AnyMessage::Apm(MavMessage::GPS_RAW_INT(apm::GPS_RAW_INT_DATA {
            lat: 473_977_420,
            lon: 85_455_940,
            alt: 488_000,
            eph: 90,
            fix_type: fix,
            satellites_visible: 12,
            h_acc: 1500,
            ..Default::default()
        }))
    }

    #[test]
    fn gps_raw_int_is_the_real_receiver_in_dege7_and_mm() {
        let cfg = MavlinkConfig::default();
        let s = decode(&cfg, &gps_raw(apm::GpsFixType::GPS_FIX_TYPE_3D_FIX), 42);
        let [AutopilotSample::Input(Input::Gps(g))] = s.as_slice() else {
            panic!("{s:?}")
        };
        assert_eq!(g.time_us, 42);
        assert!((g.lat_deg - 47.397742).abs() < 1e-9);
        assert!((g.lon_deg - 8.545594).abs() < 1e-9);
        assert!((g.alt_m - 488.0).abs() < 1e-9);
        assert_eq!(g.fix_type, 3);
        assert_eq!(g.h_acc_m, Some(1.5));
        assert_eq!(g.hdop, Some(0.9));
        assert_eq!(g.satellites, Some(12));
    }

    #[test]
    fn gps2_raw_is_never_truth_when_we_inject_as_gps2() {
        // Default: real receiver = instance 0; we inject as gps_id 1, which comes back as GPS2_RAW.
        let cfg = MavlinkConfig::default();
        let echo = AnyMessage::Apm(MavMessage::GPS2_RAW(apm::GPS2_RAW_DATA {
            lat: 1,
            lon: 2,
            fix_type: apm::GpsFixType::GPS_FIX_TYPE_3D_FIX,
            ..Default::default()
        }));
        assert!(decode(&cfg, &echo, 1).is_empty());
        // Reading GPS2 as the real receiver ignores GPS_RAW_INT (then the injected instance 0).
        let cfg1 = MavlinkConfig {
            gps_instance: 1,
            ..MavlinkConfig::default()
        };
        assert!(decode(&cfg1, &gps_raw(apm::GpsFixType::GPS_FIX_TYPE_3D_FIX), 1).is_empty());
        assert_eq!(decode(&cfg1, &echo, 1).len(), 1);
    }

    #[test]
    fn unknown_hdop_and_sats_are_none() {
        let cfg = MavlinkConfig::default();
        let m = AnyMessage::Apm(MavMessage::GPS_RAW_INT(apm::GPS_RAW_INT_DATA {
            eph: u16::MAX,
            satellites_visible: u8::MAX,
            ..Default::default()
        }));
        let s = decode(&cfg, &m, 0);
        let [AutopilotSample::Input(Input::Gps(g))] = s.as_slice() else {
            panic!()
        };
        assert_eq!((g.hdop, g.satellites, g.h_acc_m), (None, None, None));
    }

    #[test]
    fn depth_from_scaled_pressure2_and_relative_alt() {
        let cfg = MavlinkConfig::default();
        // 10 m of sea water: ρ g h = 1025 · 9.80665 · 10 Pa = 1005.18 hPa over the surface.
        let p = 1013.25 + 1025.0 * G0_M_S2 * 10.0 / 100.0;
        let m = AnyMessage::Apm(MavMessage::SCALED_PRESSURE2(apm::SCALED_PRESSURE2_DATA {
            press_abs: p as f32,
            ..Default::default()
        }));
        let s = decode(&cfg, &m, 7);
        let [AutopilotSample::Input(Input::Depth(d))] = s.as_slice() else {
            panic!("{s:?}")
        };
        assert!((d.depth_m - 10.0).abs() < 2e-3, "{}", d.depth_m);
        // No sensor (0 hPa) gives nothing rather than −10 m.
        let zero = AnyMessage::Apm(MavMessage::SCALED_PRESSURE2(Default::default()));
        assert!(decode(&cfg, &zero, 7).is_empty());

        let cfg = MavlinkConfig {
            depth_source: DepthSource::RelativeAlt,
            ..MavlinkConfig::default()
        };
        let m = AnyMessage::Apm(MavMessage::GLOBAL_POSITION_INT(
            apm::GLOBAL_POSITION_INT_DATA {
                relative_alt: -12_345,
                ..Default::default()
            },
        ));
        let s = decode(&cfg, &m, 7);
        let [AutopilotSample::Input(Input::Depth(d))] = s.as_slice() else {
            panic!()
        };
        assert!((d.depth_m - 12.345).abs() < 1e-9);
        // With relative_alt chosen, SCALED_PRESSURE2 is not a second depth source.
        let p2 = AnyMessage::Apm(MavMessage::SCALED_PRESSURE2(apm::SCALED_PRESSURE2_DATA {
            press_abs: 1100.0,
            ..Default::default()
        }));
        assert!(decode(&cfg, &p2, 7).is_empty());
    }

    #[test]
    fn attitude_yaw_becomes_heading_in_degrees() {
        let cfg = MavlinkConfig::default();
        let m = AnyMessage::Apm(MavMessage::ATTITUDE(apm::ATTITUDE_DATA {
            yaw: -std::f32::consts::FRAC_PI_2,
            roll: 0.1,
            pitch: -0.05,
            ..Default::default()
        }));
        let s = decode(&cfg, &m, 3);
        let [AutopilotSample::AttitudeHeading(h)] = s.as_slice() else {
            panic!()
        };
        assert!((h.heading_deg - 270.0).abs() < 1e-4);
        assert!((h.roll_deg.unwrap() - 0.1f64.to_degrees()).abs() < 1e-4);
    }

    #[test]
    fn system_time_gives_utc_only_when_set() {
        let cfg = MavlinkConfig::default();
        let unset = AnyMessage::Apm(MavMessage::SYSTEM_TIME(apm::SYSTEM_TIME_DATA {
            time_unix_usec: 0,
            time_boot_ms: 1000,
        }));
        assert!(decode(&cfg, &unset, 1).is_empty());
        let set = AnyMessage::Apm(MavMessage::SYSTEM_TIME(apm::SYSTEM_TIME_DATA {
            time_unix_usec: 1_767_225_600_000_000,
            time_boot_ms: 1000,
        }));
        assert_eq!(
            decode(&cfg, &set, 9),
            vec![AutopilotSample::Input(Input::Utc(UtcSample {
                time_us: 9,
                unix_time_us: 1_767_225_600_000_000
            }))]
        );
    }

    #[test]
    fn gps_global_origin_in_dege7_and_mm() {
        let cfg = MavlinkConfig::default();
        let m = AnyMessage::Apm(MavMessage::GPS_GLOBAL_ORIGIN(apm::GPS_GLOBAL_ORIGIN_DATA {
            latitude: -338_688_000,
            longitude: 1_512_093_000,
            altitude: -1500,
            time_usec: 0,
        }));
        let s = decode(&cfg, &m, 0);
        let [AutopilotSample::EkfOrigin {
            lat_deg,
            lon_deg,
            alt_m,
        }] = s.as_slice()
        else {
            panic!()
        };
        assert!((lat_deg + 33.8688).abs() < 1e-12 && (lon_deg - 151.2093).abs() < 1e-12);
        assert_eq!(*alt_m, -1.5);
    }
}
