//! The surface handover: which fix type GPS_INPUT reports while the
//! vehicle's own GPS receiver has a fix (`[outputs.gps_input] handover`).
//!
//! ArduPilot picks its primary GPS in `AP_GPS::update_primary`: with
//! `GPS_AUTO_SWITCH = 1` the higher fix type wins at once, and between
//! equal fix types the one with more satellites (by one after 20 s, by two
//! after 5 s since the last switch). reckon reporting a 3D fix with a fixed
//! `satellites_visible` would keep a real 3D receiver with fewer satellites
//! from ever taking over after resurfacing. With `handover = "yield"`
//! reckon reports fix_type 1 (GPS_FIX_TYPE_NO_FIX, satellites 0; position
//! and accuracy still filled) while the vehicle's GPS has held a 3D fix or
//! better for `handover_settle_s`, and its own fix again as soon as the
//! vehicle's GPS reports less than 3D or falls silent for
//! `handover_max_age_s`. docs/link.md says why this and not fewer
//! satellites or silence, mode by mode.

use crate::link::config::{GpsHandover, GpsInputConfig};
use crate::link::dialect::apm;
use crate::sample::GpsSample;

/// What the handover knows of the vehicle's own GPS (from the autopilot's
/// GPS_RAW_INT / GPS2_RAW, `mavlink.gps_instance`).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct VehicleGps {
    /// Host time (µs) of the latest report.
    pub last_report_us: Option<u64>,
    /// Fix type of the latest report (MAVLink GPS_FIX_TYPE numbering).
    pub fix_type: u8,
    /// Satellites of the latest report, when given.
    pub satellites: Option<u8>,
    /// Since when (host µs) the reports have said 3D fix or better without a break.
    pub good_since_us: Option<u64>,
}

/// ArduPilot uses a GPS only from a 3D fix (`GPS_OK_FIX_3D`).
pub const GOOD_FIX_TYPE: u8 = 3;

impl VehicleGps {
    /// One report of the vehicle's GPS, in time order. A gap longer than
    /// `handover_max_age_s` (or time going back) restarts the settle time.
    pub fn on_report(&mut self, s: &GpsSample, cfg: &GpsInputConfig) {
        let max_age_us = (cfg.handover_max_age_s * 1e6) as u64;
        let gap = self
            .last_report_us
            .is_some_and(|t| s.time_us < t || s.time_us - t > max_age_us);
        if s.fix_type >= GOOD_FIX_TYPE {
            if gap || self.fix_type < GOOD_FIX_TYPE || self.good_since_us.is_none() {
                self.good_since_us = Some(s.time_us);
            }
        } else {
            self.good_since_us = None;
        }
        self.last_report_us = Some(s.time_us);
        self.fix_type = s.fix_type;
        self.satellites = s.satellites;
    }
}

/// Whether reckon yields to the vehicle's GPS at host time `now_us`: the
/// latest report is at most `handover_max_age_s` from `now_us` (older, or
/// newer: a solution's time of validity may precede the latest report) and
/// the fix has been 3D or better for at least `handover_settle_s`. Pure.
pub fn yields(cfg: &GpsInputConfig, gps: &VehicleGps, now_us: u64) -> bool {
    cfg.handover == GpsHandover::Yield && gps_good(cfg, gps, now_us)
}

/// Whether the vehicle's GPS counts as good at host time `now_us` by the
/// handover's rules (`handover_settle_s`, `handover_max_age_s` of
/// `[outputs.gps_input]`), whatever `handover` says: the latest report is
/// at most the max age from `now_us` and the fix has been 3D or better for
/// the settle time. Also the PX4 ODOMETRY surface handover's test. Pure.
pub fn gps_good(cfg: &GpsInputConfig, gps: &VehicleGps, now_us: u64) -> bool {
    let (Some(last), Some(since)) = (gps.last_report_us, gps.good_since_us) else {
        return false;
    };
    let max_age_us = (cfg.handover_max_age_s * 1e6) as u64;
    let settle_us = (cfg.handover_settle_s * 1e6) as u64;
    // `now_us` is a solution's time (the DVL's time of validity), which may
    // be a little before the latest report: either way within the max age.
    let fresh = now_us.abs_diff(last) <= max_age_us;
    fresh && now_us.saturating_sub(since) >= settle_us
}

/// Apply the handover to a GPS_INPUT built for host time `now_us`: while
/// yielding, fix_type 1 (no fix) and no satellites; everything else (the
/// position, its accuracy, the time) as built, so GPS2_RAW still shows
/// where reckon puts the vehicle. Returns whether it yielded.
pub fn apply_handover(
    gi: &mut apm::GPS_INPUT_DATA,
    cfg: &GpsInputConfig,
    gps: &VehicleGps,
    now_us: u64,
) -> bool {
    if !yields(cfg, gps, now_us) {
        return false;
    }
    gi.fix_type = apm::GpsFixType::GPS_FIX_TYPE_NO_FIX;
    gi.satellites_visible = 0;
    true
}

#[cfg(test)]
mod tests {
    use super::*;

    fn report(time_us: u64, fix_type: u8) -> GpsSample {
        GpsSample {
            time_us,
            lat_deg: 43.0,
            lon_deg: 5.0,
            alt_m: 0.0,
            fix_type,
            h_acc_m: Some(0.8),
            hdop: Some(0.8),
            satellites: Some(if fix_type >= 3 { 8 } else { 0 }),
        }
    }

    fn yielding() -> GpsInputConfig {
        GpsInputConfig {
            enabled: true,
            handover: GpsHandover::Yield,
            handover_settle_s: 2.0,
            handover_max_age_s: 1.0,
            ..Default::default()
        }
    }

    #[test]
    fn yields_after_the_settle_time_and_takes_over_at_once() {
        let cfg = yielding();
        let mut g = VehicleGps::default();
        assert!(!yields(&cfg, &g, 0), "nothing heard: reckon's fix");
        // 5 Hz reports: no fix, then 3D from t = 10 s.
        for i in 0..50u64 {
            g.on_report(&report(i * 200_000, 1), &cfg);
        }
        assert!(!yields(&cfg, &g, 9_900_000));
        let mut first_yield = None;
        for i in 50..150u64 {
            let t = i * 200_000;
            g.on_report(&report(t, 3), &cfg);
            if first_yield.is_none() && yields(&cfg, &g, t) {
                first_yield = Some(t);
            }
        }
        assert_eq!(first_yield, Some(12_000_000), "after 2 s of 3D fix");
        // The fix is lost at t = 30 s: reckon's fix at the very report.
        g.on_report(&report(30_000_000, 0), &cfg);
        assert!(!yields(&cfg, &g, 30_000_000));
        // Back: the settle time again, from the first 3D report.
        for i in 151..161u64 {
            g.on_report(&report(i * 200_000, 6), &cfg);
            assert!(!yields(&cfg, &g, i * 200_000), "settling at {i}");
        }
        g.on_report(&report(32_200_000, 6), &cfg);
        assert!(yields(&cfg, &g, 32_200_000), "RTK counts as 3D or better");
    }

    #[test]
    fn a_silent_receiver_counts_as_no_fix() {
        let cfg = yielding();
        let mut g = VehicleGps::default();
        for i in 0..20u64 {
            g.on_report(&report(i * 200_000, 3), &cfg);
        }
        let last = 19 * 200_000;
        assert!(yields(&cfg, &g, last + 1_000_000));
        assert!(!yields(&cfg, &g, last + 1_000_001), "older than 1 s");
        // A solution a little older than the latest report (the DVL's time
        // of validity): still yielding.
        assert!(yields(&cfg, &g, last - 150_000));
        assert!(!yields(&cfg, &g, last - 1_000_001), "beyond the max age");
        // Reports resume after a 1.5 s gap: the settle time counts again.
        let back = last + 1_500_000;
        g.on_report(&report(back, 3), &cfg);
        assert!(!yields(&cfg, &g, back));
        for i in 1..=10u64 {
            g.on_report(&report(back + i * 200_000, 3), &cfg);
        }
        assert!(yields(&cfg, &g, back + 2_000_000));
    }

    #[test]
    fn the_keys_parse_exactly_and_bad_values_name_the_key() {
        let g: GpsInputConfig = toml::from_str(
            "handover = \"yield\"\nhandover_settle_s = 3.0\nhandover_max_age_s = 0.5",
        )
        .unwrap();
        assert_eq!(
            (g.handover, g.handover_settle_s, g.handover_max_age_s),
            (GpsHandover::Yield, 3.0, 0.5)
        );
        for bad in ["handover = \"fewer_satellites\"", "handover = true"] {
            assert!(toml::from_str::<GpsInputConfig>(bad).is_err(), "{bad}");
        }
        let mavlink = crate::link::config::MavlinkConfig::default();
        for (key, cfg) in [
            (
                "outputs.gps_input.handover_settle_s",
                GpsInputConfig {
                    handover_settle_s: -1.0,
                    ..yielding()
                },
            ),
            (
                "outputs.gps_input.handover_max_age_s",
                GpsInputConfig {
                    handover_max_age_s: 0.0,
                    ..yielding()
                },
            ),
        ] {
            let o = crate::link::config::OutputsConfig {
                gps_input: cfg,
                ..Default::default()
            };
            assert_eq!(o.validate(&mavlink).unwrap_err().key, key);
        }
    }

    #[test]
    fn off_never_touches_the_message_and_yield_keeps_the_position() {
        let mut g = VehicleGps::default();
        for i in 0..20u64 {
            g.on_report(&report(i * 200_000, 3), &yielding());
        }
        let now = 19 * 200_000;
        let built = apm::GPS_INPUT_DATA {
            lat: 430_000_000,
            lon: 50_000_000,
            fix_type: apm::GpsFixType::GPS_FIX_TYPE_3D_FIX,
            satellites_visible: 10,
            horiz_accuracy: 0.7,
            ..Default::default()
        };
        let mut m = built.clone();
        assert_eq!(
            GpsInputConfig::default().handover,
            GpsHandover::Yield,
            "the default"
        );
        let off = GpsInputConfig {
            handover: GpsHandover::Off,
            ..GpsInputConfig::default()
        };
        assert!(!apply_handover(&mut m, &off, &g, now));
        assert_eq!(m, built);
        assert!(apply_handover(&mut m, &yielding(), &g, now));
        assert_eq!(m.fix_type, apm::GpsFixType::GPS_FIX_TYPE_NO_FIX);
        assert_eq!(m.satellites_visible, 0);
        assert_eq!(
            (m.lat, m.lon, m.horiz_accuracy),
            (built.lat, built.lon, 0.7)
        );
    }
}
