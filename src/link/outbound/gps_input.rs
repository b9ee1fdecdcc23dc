//! GPS_INPUT: reckon as a GPS receiver (ArduPilot `AP_GPS_MAV`).

use crate::geo::wrap_360;
use crate::link::config::GpsInputConfig;
use crate::link::dialect::apm::{self, MavMessage};
use crate::link::dialect::AnyMessage;
use crate::link::gps_time::gps_week_time_from_unix_us;
use crate::nav::NavSolution;

/// Degrees → degE7, refusing non-finite or out-of-range values.
pub fn deg_e7(deg: f64) -> Option<i32> {
    let v = (deg * 1e7).round();
    (v.is_finite() && v.abs() <= 1.8e9).then_some(v as i32)
}

/// Heading (deg) → GPS_INPUT/GPS_RAW yaw (cdeg): 1..=36000, 36000 = north; 0 means not given.
pub fn yaw_cdeg(heading_deg: f64) -> u16 {
    if !heading_deg.is_finite() {
        return 0;
    }
    let c = (wrap_360(heading_deg) * 100.0).round() as u32 % 36000;
    if c == 0 {
        36000
    } else {
        c as u16
    }
}

/// The fix_type GPS_INPUT reports for a solution.
pub fn gps_fix_type(sol: &NavSolution, cfg: &GpsInputConfig) -> apm::GpsFixType {
    gps_fix_type_in_gap(sol, cfg, false)
}

/// [`gps_fix_type`]; in a `short_gap` (the velocity unusable for less than
/// `[outputs.announce] short_gap_s`) by σ alone, without
/// `degrade_without_bottom_lock`.
pub fn gps_fix_type_in_gap(
    sol: &NavSolution,
    cfg: &GpsInputConfig,
    short_gap: bool,
) -> apm::GpsFixType {
    use apm::GpsFixType::*;
    let s = sol.horizontal_sigma_m;
    let by_sigma = if !s.is_finite() || s > cfg.fix2_max_sigma_m {
        GPS_FIX_TYPE_NO_FIX
    } else if s > cfg.fix3_max_sigma_m {
        GPS_FIX_TYPE_2D_FIX
    } else {
        GPS_FIX_TYPE_3D_FIX
    };
    if !sol.velocity_valid
        && !short_gap
        && cfg.degrade_without_bottom_lock
        && by_sigma == GPS_FIX_TYPE_3D_FIX
    {
        GPS_FIX_TYPE_2D_FIX
    } else {
        by_sigma
    }
}

/// HDOP synthesised from σ (a receiver with 1 m UERE), so EKF's HDOP gate sees the uncertainty.
fn hdop_from_sigma(sigma_m: f64) -> f32 {
    sigma_m.clamp(0.5, 99.0) as f32
}

/// GPS_INPUT. `unix_time_us`: UTC at the solution's time (None: week 0, and
/// ArduPilot's jitter correction stays off).
pub fn gps_input(sol: &NavSolution, cfg: &GpsInputConfig, unix_time_us: Option<u64>) -> AnyMessage {
    gps_input_in_gap(sol, cfg, unix_time_us, false)
}

/// [`gps_input`], the fix type as [`gps_fix_type_in_gap`] says.
pub fn gps_input_in_gap(
    sol: &NavSolution,
    cfg: &GpsInputConfig,
    unix_time_us: Option<u64>,
    short_gap: bool,
) -> AnyMessage {
    use apm::GpsInputIgnoreFlags as F;
    let fix = gps_fix_type_in_gap(sol, cfg, short_gap);
    let mut ignore = F::GPS_INPUT_IGNORE_FLAG_VDOP;
    let week = unix_time_us.and_then(gps_week_time_from_unix_us);
    let (lat, lon) = match (deg_e7(sol.lat_deg), deg_e7(sol.lon_deg)) {
        (Some(a), Some(b)) => (a, b),
        _ => (0, 0),
    };
    let fix = if lat == 0 && lon == 0 {
        apm::GpsFixType::GPS_FIX_TYPE_NO_FIX
    } else {
        fix
    };
    let alt = match sol.depth_m {
        Some(d) if d.is_finite() => -d as f32,
        _ => {
            ignore |= F::GPS_INPUT_IGNORE_FLAG_ALT | F::GPS_INPUT_IGNORE_FLAG_VERTICAL_ACCURACY;
            0.0
        }
    };
    let [vn, ve, vd] = sol.velocity_ned_m_s;
    let vel_ok = sol.velocity_valid
        && vn.is_finite()
        && ve.is_finite()
        && vd.is_finite()
        && sol.velocity_sigma_m_s.is_finite();
    if !vel_ok {
        ignore |= F::GPS_INPUT_IGNORE_FLAG_VEL_HORIZ
            | F::GPS_INPUT_IGNORE_FLAG_VEL_VERT
            | F::GPS_INPUT_IGNORE_FLAG_SPEED_ACCURACY;
    }
    let sigma = sol.horizontal_sigma_m;
    if !sigma.is_finite() {
        ignore |= F::GPS_INPUT_IGNORE_FLAG_HORIZONTAL_ACCURACY;
    }
    let has_fix = fix != apm::GpsFixType::GPS_FIX_TYPE_NO_FIX;
    AnyMessage::Apm(MavMessage::GPS_INPUT(apm::GPS_INPUT_DATA {
        time_usec: unix_time_us.unwrap_or(0),
        time_week_ms: week.map_or(0, |w| w.week_ms),
        time_week: week.map_or(0, |w| w.week),
        lat,
        lon,
        alt,
        hdop: if sigma.is_finite() {
            hdop_from_sigma(sigma)
        } else {
            99.0
        },
        vdop: 0.0,
        vn: if vel_ok { vn as f32 } else { 0.0 },
        ve: if vel_ok { ve as f32 } else { 0.0 },
        vd: if vel_ok { vd as f32 } else { 0.0 },
        speed_accuracy: if vel_ok {
            sol.velocity_sigma_m_s as f32
        } else {
            0.0
        },
        horiz_accuracy: if sigma.is_finite() { sigma as f32 } else { 0.0 },
        vert_accuracy: cfg.vertical_accuracy_m as f32,
        ignore_flags: ignore,
        gps_id: cfg.gps_id,
        fix_type: fix,
        satellites_visible: if has_fix { cfg.satellites_visible } else { 0 },
        yaw: if cfg.send_yaw {
            yaw_cdeg(sol.heading_deg)
        } else {
            0
        },
    }))
}
