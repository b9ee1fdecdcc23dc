//! Outbound encoders: `NavSolution + config → MAVLink message` (pure).
//!
//! Facts from `docs/autopilots.md` that these rely on are pinned by the tests
//! below: GPS_INPUT ignore_flags bits and week/ms, degE7, yaw cdeg (36000 =
//! north, 0 = not given), VISION_POSITION_DELTA confidence through
//! VIS_VERR_MIN/MAX, covariance c0/c6/c11, ODOMETRY frames per flavour,
//! nothing velocity-like without bottom lock.

// SET_GPS_GLOBAL_ORIGIN is marked superseded (by MAV_CMD_DO_SET_GLOBAL_ORIGIN)
// in common.xml, but ArduSub and PX4 both still handle it (docs/autopilots.md).
#![allow(deprecated)]

use crate::geo::{wrap_360, wrap_pi, EllipsoidName};
use crate::link::config::{GpsInputConfig, OdometryFlavour, OutputsConfig, VisionDeltaConfig};
use crate::link::dialect::apm::{self, MavMessage};
use crate::link::dialect::{reckon, AnyMessage};
use crate::link::gps_time::gps_week_time_from_unix_us;
use crate::nav::{CalibrationState, NavSolution};

/// A geodetic origin (the autopilot's EKF origin).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Origin {
    pub lat_deg: f64,
    pub lon_deg: f64,
    pub alt_m: f64,
}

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
    use apm::GpsFixType::*;
    let s = sol.horizontal_sigma_m;
    let by_sigma = if !s.is_finite() || s > cfg.fix2_max_sigma_m {
        GPS_FIX_TYPE_NO_FIX
    } else if s > cfg.fix3_max_sigma_m {
        GPS_FIX_TYPE_2D_FIX
    } else {
        GPS_FIX_TYPE_3D_FIX
    };
    if !sol.velocity_valid && cfg.degrade_without_bottom_lock && by_sigma == GPS_FIX_TYPE_3D_FIX {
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
    use apm::GpsInputIgnoreFlags as F;
    let fix = gps_fix_type(sol, cfg);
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

/// VISION_POSITION_DELTA confidence (%) such that ArduPilot's
/// `VIS_VERR_MIN + (MAX − MIN)(1 − c/100)` equals our velocity σ.
pub fn confidence_percent(velocity_sigma_m_s: f64, cfg: &VisionDeltaConfig) -> f32 {
    if !velocity_sigma_m_s.is_finite() {
        return 0.0;
    }
    let c = 100.0
        * (1.0 - (velocity_sigma_m_s - cfg.verr_min_m_s) / (cfg.verr_max_m_s - cfg.verr_min_m_s));
    c.clamp(0.0, 100.0) as f32
}

/// VISION_POSITION_DELTA (body FRD). `None` without bottom lock: a zero delta
/// would tell the EKF the vehicle stopped.
pub fn vision_position_delta(sol: &NavSolution, cfg: &VisionDeltaConfig) -> Option<AnyMessage> {
    if !sol.velocity_valid
        || sol.delta_time_us == 0
        || !sol.delta_position_frd_m.iter().all(|v| v.is_finite())
    {
        return None;
    }
    let d = sol.delta_position_frd_m;
    Some(AnyMessage::Apm(MavMessage::VISION_POSITION_DELTA(
        apm::VISION_POSITION_DELTA_DATA {
            time_usec: sol.time_us,
            time_delta_usec: sol.delta_time_us,
            angle_delta: [0.0, 0.0, sol.delta_yaw_rad as f32],
            position_delta: [d[0] as f32, d[1] as f32, d[2] as f32],
            confidence: confidence_percent(sol.velocity_sigma_m_s, cfg),
        },
    )))
}

/// VISION_SPEED_ESTIMATE (NED). `None` without bottom lock.
pub fn vision_speed_estimate(sol: &NavSolution) -> Option<AnyMessage> {
    let v = sol.velocity_ned_m_s;
    if !sol.velocity_valid || !v.iter().all(|x| x.is_finite()) {
        return None;
    }
    let var = (sol.velocity_sigma_m_s * sol.velocity_sigma_m_s) as f32;
    Some(AnyMessage::Apm(MavMessage::VISION_SPEED_ESTIMATE(
        apm::VISION_SPEED_ESTIMATE_DATA {
            usec: sol.time_us,
            x: v[0] as f32,
            y: v[1] as f32,
            z: v[2] as f32,
            covariance: [var, 0.0, 0.0, 0.0, var, 0.0, 0.0, 0.0, var],
            reset_counter: sol.reset_counter,
        },
    )))
}

/// Position NED (m) of the solution from `origin` (the EKF origin); down from
/// depth and the origin altitude: down = depth + (origin altitude − water
/// surface altitude), the surface altitude (MSL) being that of the fix the DR
/// origin was set from (`sol.origin_alt_m`), or 0 (sea level) when unknown.
/// When the EKF origin is reckon's own surface fix the two cancel: down = depth.
pub fn ned_from_origin_m(sol: &NavSolution, origin: &Origin) -> Option<[f64; 3]> {
    let e = EllipsoidName::Wgs84.ellipsoid();
    let lat0 = origin.lat_deg.to_radians();
    let dlat = sol.lat_deg.to_radians() - lat0;
    let dlon = wrap_pi(sol.lon_deg.to_radians() - origin.lon_deg.to_radians());
    let (n, east) = e.dlatlon_to_ne(lat0, dlat, dlon).ok()?;
    let surface_alt_m = sol.origin_alt_m.unwrap_or(0.0);
    let down = origin.alt_m - surface_alt_m + sol.depth_m.unwrap_or(sol.position_ned_m[2]);
    [n, east, down]
        .iter()
        .all(|v| v.is_finite())
        .then_some([n, east, down])
}

/// Upper-triangle 6×6 pose covariance (x y z roll pitch yaw), row-major:
/// indices 0, 6, 11 are the x, y, z variances; 15, 18, 20 roll, pitch, yaw.
pub fn pose_covariance(h_sigma_m: f64, v_sigma_m: f64, att_sigma_rad: f64) -> [f32; 21] {
    let mut c = [0.0f32; 21];
    c[0] = (h_sigma_m * h_sigma_m) as f32;
    c[6] = c[0];
    c[11] = (v_sigma_m * v_sigma_m) as f32;
    let a = (att_sigma_rad * att_sigma_rad) as f32;
    c[15] = a;
    c[18] = a;
    c[20] = a;
    c
}

/// Attitude σ assumed for the pose covariance (rad).
const ATTITUDE_SIGMA_RAD: f64 = 0.0175;

fn rpy_rad(sol: &NavSolution) -> [f32; 3] {
    [
        sol.roll_deg.unwrap_or(0.0).to_radians() as f32,
        sol.pitch_deg.unwrap_or(0.0).to_radians() as f32,
        wrap_pi(sol.heading_deg.to_radians()) as f32,
    ]
}

/// VISION_POSITION_ESTIMATE / GLOBAL_VISION_POSITION_ESTIMATE data (ArduPilot
/// treats both as NED metres from the EKF origin).
fn vision_pose(
    sol: &NavSolution,
    origin: &Origin,
    reset_counter: u8,
    vert_sigma_m: f64,
) -> Option<apm::VISION_POSITION_ESTIMATE_DATA> {
    let [x, y, z] = ned_from_origin_m(sol, origin)?;
    let [roll, pitch, yaw] = rpy_rad(sol);
    Some(apm::VISION_POSITION_ESTIMATE_DATA {
        usec: sol.time_us,
        x: x as f32,
        y: y as f32,
        z: z as f32,
        roll,
        pitch,
        yaw,
        covariance: pose_covariance(sol.horizontal_sigma_m, vert_sigma_m, ATTITUDE_SIGMA_RAD),
        reset_counter,
    })
}

pub fn vision_position_estimate(
    sol: &NavSolution,
    origin: &Origin,
    reset_counter: u8,
    vert_sigma_m: f64,
) -> Option<AnyMessage> {
    vision_pose(sol, origin, reset_counter, vert_sigma_m)
        .map(|d| AnyMessage::Apm(MavMessage::VISION_POSITION_ESTIMATE(d)))
}

pub fn global_vision_position_estimate(
    sol: &NavSolution,
    origin: &Origin,
    reset_counter: u8,
    vert_sigma_m: f64,
) -> Option<AnyMessage> {
    vision_pose(sol, origin, reset_counter, vert_sigma_m).map(|d| {
        AnyMessage::Apm(MavMessage::GLOBAL_VISION_POSITION_ESTIMATE(
            apm::GLOBAL_VISION_POSITION_ESTIMATE_DATA {
                usec: d.usec,
                x: d.x,
                y: d.y,
                z: d.z,
                roll: d.roll,
                pitch: d.pitch,
                yaw: d.yaw,
                covariance: d.covariance,
                reset_counter: d.reset_counter,
            },
        ))
    })
}

/// Quaternion (w, x, y, z) of the body attitude from roll, pitch, yaw (rad), ZYX.
pub fn quaternion_wxyz(roll: f64, pitch: f64, yaw: f64) -> [f32; 4] {
    let (sr, cr) = (roll / 2.0).sin_cos();
    let (sp, cp) = (pitch / 2.0).sin_cos();
    let (sy, cy) = (yaw / 2.0).sin_cos();
    [
        (cr * cp * cy + sr * sp * sy) as f32,
        (sr * cp * cy - cr * sp * sy) as f32,
        (cr * sp * cy + sr * cp * sy) as f32,
        (cr * cp * sy - sr * sp * cy) as f32,
    ]
}

/// 1σ (m/s) of the velocity ODOMETRY says is unknown in the PX4 flavour
/// (without bottom lock): zero with this σ carries no information to EKF2
/// (its weight is ~1e-6 of a DVL velocity's) yet keeps EV position fused.
pub const UNKNOWN_VELOCITY_SIGMA_M_S: f64 = 100.0;

/// ODOMETRY: pose from `origin` when known, else from the DR origin; body FRD
/// velocity. Without bottom lock the velocity is unknown: NaN (the MAVLink
/// definition) in the ArduPilot flavour; in the PX4 flavour zero with a
/// covariance of [`UNKNOWN_VELOCITY_SIGMA_M_S`]², because PX4 stops fusing
/// the EV position when the velocity is NaN.
pub fn odometry(
    sol: &NavSolution,
    flavour: OdometryFlavour,
    origin: Option<&Origin>,
    reset_counter: u8,
    vert_sigma_m: f64,
) -> Option<AnyMessage> {
    let [x, y, z] = match origin {
        Some(o) => ned_from_origin_m(sol, o)?,
        None => sol.position_ned_m,
    };
    if ![x, y, z].iter().all(|v| v.is_finite()) {
        return None;
    }
    let [roll, pitch, yaw] = rpy_rad(sol);
    let v = sol.velocity_frd_m_s;
    let vel_ok = sol.velocity_valid && v.iter().all(|x| x.is_finite());
    let mut vel_cov = [0.0f32; 21];
    let vel: [f32; 3] = if vel_ok {
        let var = (sol.velocity_sigma_m_s * sol.velocity_sigma_m_s) as f32;
        vel_cov[0] = var;
        vel_cov[6] = var;
        vel_cov[11] = var;
        vel_cov[15] = f32::NAN;
        [v[0] as f32, v[1] as f32, v[2] as f32]
    } else if flavour == OdometryFlavour::Px4 {
        // PX4 sets the velocity frame only for a finite velocity, and EKF2's
        // ev_control.cpp returns before EV *position* fusion when it is
        // unset (docs/link.md): say "unknown" with a finite, very large
        // covariance instead of NaN, so the position stays fused.
        let var = (UNKNOWN_VELOCITY_SIGMA_M_S * UNKNOWN_VELOCITY_SIGMA_M_S) as f32;
        vel_cov[0] = var;
        vel_cov[6] = var;
        vel_cov[11] = var;
        vel_cov[15] = f32::NAN;
        [0.0; 3]
    } else {
        vel_cov[0] = f32::NAN;
        [f32::NAN; 3]
    };
    // Quality: 100 at σ ≤ 1 m falling to 1 at 50 m; −1 is reserved for "failed".
    let quality = (100.0 - (sol.horizontal_sigma_m - 1.0).max(0.0) * 2.0).clamp(1.0, 100.0) as i8;
    let frame_id = match flavour {
        OdometryFlavour::Ardupilot => apm::MavFrame::MAV_FRAME_LOCAL_FRD,
        OdometryFlavour::Px4 => apm::MavFrame::MAV_FRAME_LOCAL_NED,
    };
    Some(AnyMessage::Apm(MavMessage::ODOMETRY(apm::ODOMETRY_DATA {
        time_usec: sol.time_us,
        x: x as f32,
        y: y as f32,
        z: z as f32,
        q: quaternion_wxyz(roll as f64, pitch as f64, yaw as f64),
        vx: vel[0],
        vy: vel[1],
        vz: vel[2],
        rollspeed: f32::NAN,
        pitchspeed: f32::NAN,
        yawspeed: f32::NAN,
        pose_covariance: pose_covariance(sol.horizontal_sigma_m, vert_sigma_m, ATTITUDE_SIGMA_RAD),
        velocity_covariance: vel_cov,
        frame_id,
        child_frame_id: apm::MavFrame::MAV_FRAME_BODY_FRD,
        reset_counter,
        estimator_type: apm::MavEstimatorType::MAV_ESTIMATOR_TYPE_VIO,
        quality,
    })))
}

/// SET_GPS_GLOBAL_ORIGIN (altitude in mm).
pub fn set_gps_global_origin(
    target_system: u8,
    origin: &Origin,
    unix_time_us: Option<u64>,
) -> Option<AnyMessage> {
    let alt_mm = (origin.alt_m * 1000.0).round();
    if !alt_mm.is_finite() || alt_mm.abs() > 2.0e9 {
        return None;
    }
    Some(AnyMessage::Apm(MavMessage::SET_GPS_GLOBAL_ORIGIN(
        apm::SET_GPS_GLOBAL_ORIGIN_DATA {
            latitude: deg_e7(origin.lat_deg)?,
            longitude: deg_e7(origin.lon_deg)?,
            altitude: alt_mm as i32,
            target_system,
            time_usec: unix_time_us.unwrap_or(0),
        },
    )))
}

/// STATUSTEXT (text truncated to the 50 bytes of one chunk, on a char boundary).
pub fn statustext(severity: apm::MavSeverity, text: &str) -> AnyMessage {
    let mut end = text.len().min(50);
    while !text.is_char_boundary(end) {
        end -= 1;
    }
    AnyMessage::Apm(MavMessage::STATUSTEXT(apm::STATUSTEXT_DATA {
        severity,
        text: text[..end].into(),
        id: 0,
        chunk_seq: 0,
    }))
}

/// NAMED_VALUE_FLOAT (name at most 10 characters).
pub fn named_value_float(time_boot_ms: u32, name: &str, value: f64) -> AnyMessage {
    let mut end = name.len().min(10);
    while !name.is_char_boundary(end) {
        end -= 1;
    }
    let name = &name[..end];
    AnyMessage::Apm(MavMessage::NAMED_VALUE_FLOAT(apm::NAMED_VALUE_FLOAT_DATA {
        time_boot_ms,
        value: value as f32,
        name: name.into(),
    }))
}

/// `RECKON_NAV_STATUS` for a solution (the conversion lives with the dialect).
pub fn reckon_nav_status(sol: &NavSolution) -> AnyMessage {
    AnyMessage::Reckon(reckon::MavMessage::RECKON_NAV_STATUS(sol.into()))
}

/// `RECKON_DVL_RAW` for a DVL sample; NaN = not given.
pub fn reckon_dvl_raw(s: &crate::sample::DvlSample) -> AnyMessage {
    AnyMessage::Reckon(reckon::MavMessage::RECKON_DVL_RAW(s.into()))
}

/// `RECKON_HEADING_RAW` for a heading sample; NaN = not given.
pub fn reckon_heading_raw(s: &crate::sample::HeadingSample) -> AnyMessage {
    AnyMessage::Reckon(reckon::MavMessage::RECKON_HEADING_RAW(s.into()))
}

/// `RECKON_CALIBRATION` for a calibration estimate.
pub fn reckon_calibration(time_us: u64, c: &CalibrationState, adopted: bool) -> AnyMessage {
    AnyMessage::Reckon(reckon::MavMessage::RECKON_CALIBRATION(
        crate::link::dialect::calibration_data(time_us, c, adopted),
    ))
}

/// What the outputs need to know about the autopilot.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct AutopilotContext {
    pub vehicle_system_id: Option<u8>,
    /// UTC at the solution's time, if known.
    pub unix_time_us: Option<u64>,
}

/// The stateful part of the outputs: rate limits, the EKF origin, our own
/// reset_counter bumps and "origin only once per boot".
#[derive(Debug, Clone)]
pub struct Outputs {
    cfg: OutputsConfig,
    ekf_origin: Option<Origin>,
    /// Added to the navigator's reset_counter: bumped when the EKF origin changes.
    origin_resets: u8,
    origin_sent_this_boot: bool,
    last_gps_input_us: Option<u64>,
    vert_sigma_m: f64,
}

impl Outputs {
    pub fn new(cfg: OutputsConfig) -> Self {
        let ekf_origin = cfg.ekf_origin.as_ref().map(|o| Origin {
            lat_deg: o.lat_deg,
            lon_deg: o.lon_deg,
            alt_m: o.alt_m,
        });
        let vert_sigma_m = cfg.gps_input.vertical_accuracy_m;
        Outputs {
            cfg,
            ekf_origin,
            origin_resets: 0,
            origin_sent_this_boot: false,
            last_gps_input_us: None,
            vert_sigma_m,
        }
    }

    pub fn config(&self) -> &OutputsConfig {
        &self.cfg
    }

    pub fn ekf_origin(&self) -> Option<Origin> {
        self.ekf_origin
    }

    pub fn origin_sent_this_boot(&self) -> bool {
        self.origin_sent_this_boot
    }

    /// The autopilot reported its EKF origin (GPS_GLOBAL_ORIGIN).
    pub fn on_ekf_origin(&mut self, o: Origin) {
        let moved = self.ekf_origin.is_some_and(|old| {
            (old.lat_deg - o.lat_deg).abs() > 1e-7 || (old.lon_deg - o.lon_deg).abs() > 1e-7
        });
        if moved {
            self.origin_resets = self.origin_resets.wrapping_add(1);
        }
        self.ekf_origin = Some(o);
    }

    /// The autopilot rebooted: its EKF origin is gone and may be set again.
    pub fn on_reboot(&mut self) {
        self.origin_sent_this_boot = false;
        if self.cfg.ekf_origin.is_none() {
            self.ekf_origin = None;
        }
        self.origin_resets = self.origin_resets.wrapping_add(1);
    }

    fn reset_counter(&self, sol: &NavSolution) -> u8 {
        sol.reset_counter.wrapping_add(self.origin_resets)
    }

    /// Every enabled output for one solution.
    pub fn on_solution(&mut self, sol: &NavSolution, ap: &AutopilotContext) -> Vec<AnyMessage> {
        let mut out = Vec::new();
        let so = &self.cfg.set_gps_global_origin;
        if so.enabled && !self.origin_sent_this_boot {
            if let Some(sysid) = ap.vehicle_system_id {
                // The altitude: configured, else that of the fix the DR
                // origin was set from (GPS_RAW_INT `alt`, MSL). Without
                // either, nothing is sent: altitude 0 would put the
                // autopilot's local z at minus the site altitude.
                let alt_m = so.alt_m.or(sol.origin_alt_m);
                let o = alt_m.map(|alt_m| Origin {
                    lat_deg: so.lat_deg.unwrap_or(sol.origin_lat_deg),
                    lon_deg: so.lon_deg.unwrap_or(sol.origin_lon_deg),
                    alt_m,
                });
                if let Some((o, m)) =
                    o.and_then(|o| Some((o, set_gps_global_origin(sysid, &o, ap.unix_time_us)?)))
                {
                    out.push(m);
                    self.origin_sent_this_boot = true;
                    self.on_ekf_origin(o);
                }
            }
        }
        let g = &self.cfg.gps_input;
        if g.enabled {
            let period_us = (1e6 / g.rate_hz) as u64;
            // 10% slack so a 5 Hz DVL is not decimated to 2.5 Hz by jitter.
            let due = self
                .last_gps_input_us
                .is_none_or(|t| sol.time_us >= t + period_us * 9 / 10 || sol.time_us < t);
            if due {
                out.push(gps_input(sol, g, ap.unix_time_us));
                self.last_gps_input_us = Some(sol.time_us);
            }
        }
        if self.cfg.vision_position_delta.enabled {
            out.extend(vision_position_delta(sol, &self.cfg.vision_position_delta));
        }
        if self.cfg.vision_speed_estimate.enabled {
            out.extend(vision_speed_estimate(sol));
        }
        let rc = self.reset_counter(sol);
        if let Some(o) = self.ekf_origin {
            if self.cfg.vision_position_estimate.enabled {
                out.extend(vision_position_estimate(sol, &o, rc, self.vert_sigma_m));
            }
            if self.cfg.global_vision_position_estimate.enabled {
                out.extend(global_vision_position_estimate(
                    sol,
                    &o,
                    rc,
                    self.vert_sigma_m,
                ));
            }
        }
        if self.cfg.odometry.enabled {
            out.extend(odometry(
                sol,
                self.cfg.odometry.flavour,
                self.ekf_origin.as_ref(),
                rc,
                self.vert_sigma_m,
            ));
        }
        out
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use crate::link::config::{SetOriginConfig, Toggle};
    use crate::nav::SurfaceState;
    use mavlink::Message;

    pub(crate) fn solution() -> NavSolution {
        NavSolution {
            time_us: 10_000_000,
            lat_deg: -33.8688,
            lon_deg: 151.2093,
            depth_m: Some(12.5),
            position_ned_m: [100.0, -50.0, 12.5],
            origin_lat_deg: -33.8697,
            origin_lon_deg: 151.20984,
            origin_alt_m: None,
            velocity_ned_m_s: [0.5, 0.2, 0.01],
            velocity_frd_m_s: [0.53, -0.05, 0.01],
            delta_position_frd_m: [0.106, -0.01, 0.002],
            delta_time_us: 200_000,
            delta_yaw_rad: 0.001,
            heading_deg: 20.0,
            roll_deg: Some(1.0),
            pitch_deg: Some(-2.0),
            horizontal_sigma_m: 1.2,
            velocity_sigma_m_s: 0.02,
            velocity_valid: true,
            reset_counter: 3,
            surface_state: SurfaceState::Submerged,
            distance_since_reset_m: 250.0,
            k: 1.01,
            beta_deg: 0.5,
        }
    }

    fn gi(m: &AnyMessage) -> &apm::GPS_INPUT_DATA {
        match m {
            AnyMessage::Apm(MavMessage::GPS_INPUT(d)) => d,
            other => panic!("not GPS_INPUT: {other:?}"),
        }
    }

    #[test]
    fn gps_input_ignore_flag_bits_match_the_xml() {
        use apm::GpsInputIgnoreFlags as F;
        // docs/autopilots.md: ALT 1, HDOP 2, VDOP 4, VEL_HORIZ 8, VEL_VERT 16,
        // SPEED_ACCURACY 32, HORIZONTAL_ACCURACY 64, VERTICAL_ACCURACY 128.
        let bits = [
            (F::GPS_INPUT_IGNORE_FLAG_ALT, 1),
            (F::GPS_INPUT_IGNORE_FLAG_HDOP, 2),
            (F::GPS_INPUT_IGNORE_FLAG_VDOP, 4),
            (F::GPS_INPUT_IGNORE_FLAG_VEL_HORIZ, 8),
            (F::GPS_INPUT_IGNORE_FLAG_VEL_VERT, 16),
            (F::GPS_INPUT_IGNORE_FLAG_SPEED_ACCURACY, 32),
            (F::GPS_INPUT_IGNORE_FLAG_HORIZONTAL_ACCURACY, 64),
            (F::GPS_INPUT_IGNORE_FLAG_VERTICAL_ACCURACY, 128),
        ];
        for (f, b) in bits {
            assert_eq!(f.bits(), b);
        }
    }

    #[test]
    fn gps_input_good_solution() {
        let cfg = GpsInputConfig {
            enabled: true,
            gps_id: 1,
            ..Default::default()
        };
        let unix = 1_767_225_600_000_000 + 250_000;
        let m = gps_input(&solution(), &cfg, Some(unix));
        let d = gi(&m);
        assert_eq!(d.gps_id, 1);
        assert_eq!(d.fix_type, apm::GpsFixType::GPS_FIX_TYPE_3D_FIX);
        // Only VDOP is not given while bottom-locked with a depth.
        assert_eq!(d.ignore_flags.bits(), 4);
        assert_eq!(
            (d.time_week, d.time_week_ms),
            (2399, (4 * 86_400 + 18) * 1000 + 250)
        );
        assert_eq!(d.lat, -338_688_000);
        assert_eq!(d.lon, 1_512_093_000);
        assert_eq!(d.alt, -12.5);
        assert!((d.horiz_accuracy - 1.2).abs() < 1e-6);
        assert!((d.vn - 0.5).abs() < 1e-6 && (d.ve - 0.2).abs() < 1e-6);
        assert_eq!(d.yaw, 2000);
        assert_eq!(d.satellites_visible, 10);
        assert_eq!(d.time_usec, unix);
    }

    #[test]
    fn gps_input_without_bottom_lock_sends_no_velocity_and_degrades() {
        let cfg = GpsInputConfig {
            enabled: true,
            ..Default::default()
        };
        let sol = NavSolution {
            velocity_valid: false,
            ..solution()
        };
        let m = gps_input(&sol, &cfg, Some(1_767_225_600_000_000));
        let d = gi(&m);
        assert_eq!(d.ignore_flags.bits(), 4 | 8 | 16 | 32);
        assert_eq!((d.vn, d.ve, d.vd, d.speed_accuracy), (0.0, 0.0, 0.0, 0.0));
        assert_eq!(d.fix_type, apm::GpsFixType::GPS_FIX_TYPE_2D_FIX);
    }

    #[test]
    fn gps_input_fix_type_degrades_with_sigma() {
        let cfg = GpsInputConfig {
            enabled: true,
            fix3_max_sigma_m: 5.0,
            fix2_max_sigma_m: 25.0,
            ..Default::default()
        };
        let f = |s: f64| {
            gps_fix_type(
                &NavSolution {
                    horizontal_sigma_m: s,
                    ..solution()
                },
                &cfg,
            )
        };
        use apm::GpsFixType::*;
        assert_eq!(f(5.0), GPS_FIX_TYPE_3D_FIX);
        assert_eq!(f(5.01), GPS_FIX_TYPE_2D_FIX);
        assert_eq!(f(25.0), GPS_FIX_TYPE_2D_FIX);
        assert_eq!(f(25.01), GPS_FIX_TYPE_NO_FIX);
        assert_eq!(f(f64::NAN), GPS_FIX_TYPE_NO_FIX);
        let m = gps_input(
            &NavSolution {
                horizontal_sigma_m: 30.0,
                ..solution()
            },
            &cfg,
            None,
        );
        assert_eq!(gi(&m).satellites_visible, 0);
        assert_eq!(gi(&m).time_week, 0);
    }

    #[test]
    fn gps_input_without_depth_ignores_altitude() {
        let cfg = GpsInputConfig {
            enabled: true,
            ..Default::default()
        };
        let m = gps_input(
            &NavSolution {
                depth_m: None,
                ..solution()
            },
            &cfg,
            None,
        );
        assert_eq!(gi(&m).ignore_flags.bits(), 4 | 1 | 128);
    }

    #[test]
    fn dege7_and_yaw_cdeg() {
        assert_eq!(deg_e7(47.3977419), Some(473_977_419));
        assert_eq!(deg_e7(-180.0), Some(-1_800_000_000));
        assert_eq!(deg_e7(f64::NAN), None);
        assert_eq!(deg_e7(500.0), None);
        assert_eq!(yaw_cdeg(0.0), 36000);
        assert_eq!(yaw_cdeg(360.0), 36000);
        assert_eq!(yaw_cdeg(359.996), 36000);
        assert_eq!(yaw_cdeg(0.01), 1);
        assert_eq!(yaw_cdeg(-90.0), 27000);
        assert_eq!(yaw_cdeg(f64::NAN), 0);
        let cfg = GpsInputConfig {
            send_yaw: false,
            ..Default::default()
        };
        assert_eq!(gi(&gps_input(&solution(), &cfg, None)).yaw, 0);
    }

    #[test]
    fn vision_position_delta_confidence_maps_through_vis_verr() {
        let cfg = VisionDeltaConfig::default();
        assert_eq!(confidence_percent(0.1, &cfg), 100.0);
        assert_eq!(confidence_percent(0.9, &cfg), 0.0);
        assert!((confidence_percent(0.5, &cfg) - 50.0).abs() < 1e-4);
        assert_eq!(confidence_percent(0.01, &cfg), 100.0);
        // Round trip through ArduPilot's formula.
        let c = confidence_percent(0.3, &cfg) as f64;
        assert!((0.1 + 0.8 * (1.0 - c / 100.0) - 0.3).abs() < 1e-6);
        let m = vision_position_delta(&solution(), &cfg).unwrap();
        let AnyMessage::Apm(MavMessage::VISION_POSITION_DELTA(d)) = m else {
            panic!()
        };
        assert_eq!(d.time_delta_usec, 200_000);
        assert_eq!(d.position_delta, [0.106, -0.01, 0.002]);
        assert_eq!(d.angle_delta[2], 0.001);
    }

    #[test]
    fn nothing_velocity_like_without_bottom_lock() {
        let sol = NavSolution {
            velocity_valid: false,
            ..solution()
        };
        assert!(vision_position_delta(&sol, &VisionDeltaConfig::default()).is_none());
        assert!(vision_speed_estimate(&sol).is_none());
        let m = odometry(&sol, OdometryFlavour::Ardupilot, None, 0, 0.3).unwrap();
        let AnyMessage::Apm(MavMessage::ODOMETRY(d)) = m else {
            panic!()
        };
        assert!(d.vx.is_nan() && d.vy.is_nan() && d.vz.is_nan());
        assert!(d.velocity_covariance[0].is_nan());
        assert!(vision_speed_estimate(&solution()).is_some());
        // PX4: finite "unknown" velocity (0 ± 100 m/s), never NaN, so EKF2
        // keeps fusing the position; never an overconfident velocity.
        let m = odometry(&sol, OdometryFlavour::Px4, None, 0, 0.3).unwrap();
        let AnyMessage::Apm(MavMessage::ODOMETRY(d)) = m else {
            panic!()
        };
        assert_eq!([d.vx, d.vy, d.vz], [0.0; 3]);
        for i in [0, 6, 11] {
            assert_eq!(d.velocity_covariance[i], 1.0e4);
        }
        assert!(d.x.is_finite() && d.pose_covariance[0] > 0.0);
    }

    #[test]
    fn odometry_frames_per_flavour() {
        let sol = solution();
        for (flavour, frame) in [
            (
                OdometryFlavour::Ardupilot,
                apm::MavFrame::MAV_FRAME_LOCAL_FRD,
            ),
            (OdometryFlavour::Px4, apm::MavFrame::MAV_FRAME_LOCAL_NED),
        ] {
            let AnyMessage::Apm(MavMessage::ODOMETRY(d)) =
                odometry(&sol, flavour, None, 7, 0.3).unwrap()
            else {
                panic!()
            };
            assert_eq!(d.frame_id, frame);
            assert_eq!(d.child_frame_id, apm::MavFrame::MAV_FRAME_BODY_FRD);
            assert_eq!(
                d.estimator_type,
                apm::MavEstimatorType::MAV_ESTIMATOR_TYPE_VIO
            );
            assert_eq!(d.reset_counter, 7);
            assert_eq!((d.x, d.y, d.z), (100.0, -50.0, 12.5));
            assert_eq!(d.vx, 0.53);
            assert!((d.pose_covariance[0] - 1.44).abs() < 1e-6);
            assert!(d.quality > 90);
            // Quaternion of heading 20°, roll 1°, pitch −2° has unit norm and the right yaw.
            let [w, x, y, z] = d.q.map(|v| v as f64);
            assert!(((w * w + x * x + y * y + z * z) - 1.0).abs() < 1e-6);
            let yaw = (2.0 * (w * z + x * y)).atan2(1.0 - 2.0 * (y * y + z * z));
            assert!((yaw.to_degrees() - 20.0).abs() < 1e-4);
        }
    }

    #[test]
    fn vision_position_estimate_is_ned_from_the_ekf_origin_with_covariance() {
        let sol = solution();
        // Origin exactly at the solution, 2 m above sea level: x = y = 0, z = depth + 2.
        let o = Origin {
            lat_deg: sol.lat_deg,
            lon_deg: sol.lon_deg,
            alt_m: 2.0,
        };
        let AnyMessage::Apm(MavMessage::VISION_POSITION_ESTIMATE(d)) =
            vision_position_estimate(&sol, &o, 4, 0.3).unwrap()
        else {
            panic!()
        };
        assert!(d.x.abs() < 1e-3 && d.y.abs() < 1e-3);
        assert!((d.z - 14.5).abs() < 1e-5);
        assert!((d.covariance[0] - 1.44).abs() < 1e-6 && (d.covariance[6] - 1.44).abs() < 1e-6);
        assert!((d.covariance[11] - 0.09).abs() < 1e-6);
        assert_eq!(d.reset_counter, 4);
        assert!((d.yaw - 20f32.to_radians()).abs() < 1e-6);
        // 0.001° north of the origin is 110.9 m at this latitude (meridian radius).
        let o2 = Origin {
            lat_deg: sol.lat_deg - 0.001,
            lon_deg: sol.lon_deg,
            alt_m: 0.0,
        };
        let AnyMessage::Apm(MavMessage::GLOBAL_VISION_POSITION_ESTIMATE(g)) =
            global_vision_position_estimate(&sol, &o2, 0, 0.3).unwrap()
        else {
            panic!()
        };
        assert!((g.x - 110.92).abs() < 0.05, "{}", g.x);
        assert!(g.y.abs() < 1e-3);
    }

    #[test]
    fn reset_counter_bumps_on_origin_changes_and_reboots() {
        let cfg = OutputsConfig {
            vision_position_estimate: Toggle { enabled: true },
            ..Default::default()
        };
        let mut out = Outputs::new(cfg);
        let ap = AutopilotContext {
            vehicle_system_id: Some(1),
            unix_time_us: None,
        };
        // No EKF origin known: nothing sent rather than a position from a made-up origin.
        assert!(out.on_solution(&solution(), &ap).is_empty());
        let o = Origin {
            lat_deg: -33.87,
            lon_deg: 151.21,
            alt_m: 0.0,
        };
        out.on_ekf_origin(o);
        let rc = |m: &[AnyMessage]| match &m[0] {
            AnyMessage::Apm(MavMessage::VISION_POSITION_ESTIMATE(d)) => d.reset_counter,
            _ => panic!(),
        };
        assert_eq!(rc(&out.on_solution(&solution(), &ap)), 3);
        out.on_ekf_origin(o); // same origin again: no bump
        assert_eq!(rc(&out.on_solution(&solution(), &ap)), 3);
        out.on_ekf_origin(Origin {
            lat_deg: -33.80,
            ..o
        });
        assert_eq!(rc(&out.on_solution(&solution(), &ap)), 4);
        // Navigator origin reset bumps it too.
        let sol = NavSolution {
            reset_counter: 4,
            ..solution()
        };
        assert_eq!(rc(&out.on_solution(&sol, &ap)), 5);
        out.on_reboot();
        assert!(
            out.on_solution(&sol, &ap).is_empty(),
            "origin forgotten after reboot"
        );
        out.on_ekf_origin(o);
        assert_eq!(rc(&out.on_solution(&sol, &ap)), 6);
    }

    #[test]
    fn set_gps_global_origin_only_once_per_boot() {
        let cfg = OutputsConfig {
            set_gps_global_origin: SetOriginConfig {
                enabled: true,
                lat_deg: None,
                lon_deg: None,
                alt_m: Some(1.5),
            },
            ..Default::default()
        };
        let mut out = Outputs::new(cfg);
        let origins = |m: &[AnyMessage]| m.iter().filter(|m| m.message_id() == 48).count();
        // Vehicle unknown: cannot address it yet.
        assert_eq!(
            origins(&out.on_solution(&solution(), &AutopilotContext::default())),
            0
        );
        let ap = AutopilotContext {
            vehicle_system_id: Some(3),
            unix_time_us: None,
        };
        let first = out.on_solution(&solution(), &ap);
        assert_eq!(origins(&first), 1);
        let AnyMessage::Apm(MavMessage::SET_GPS_GLOBAL_ORIGIN(d)) = &first[0] else {
            panic!()
        };
        assert_eq!(
            (d.latitude, d.longitude, d.altitude, d.target_system),
            (-338_697_000, 1_512_098_400, 1500, 3)
        );
        for _ in 0..5 {
            assert_eq!(origins(&out.on_solution(&solution(), &ap)), 0);
        }
        out.on_reboot();
        assert_eq!(origins(&out.on_solution(&solution(), &ap)), 1);
        assert_eq!(origins(&out.on_solution(&solution(), &ap)), 0);
    }

    #[test]
    fn gps_input_is_rate_limited() {
        let cfg = OutputsConfig {
            gps_input: GpsInputConfig {
                enabled: true,
                rate_hz: 5.0,
                ..Default::default()
            },
            ..Default::default()
        };
        let mut out = Outputs::new(cfg);
        let ap = AutopilotContext::default();
        let mut n = 0;
        for i in 0..100u64 {
            // 20 Hz DVL for 5 s.
            let sol = NavSolution {
                time_us: 1_000_000 + i * 50_000,
                ..solution()
            };
            n += out.on_solution(&sol, &ap).len();
        }
        assert_eq!(n, 25);
    }

    #[test]
    fn raw_sample_messages_keep_units_and_mark_missing_as_nan() {
        let d = crate::sample::DvlSample {
            time_us: 5,
            velocity_frd_m_s: [0.5, -0.25, 0.125],
            valid: true,
            fom_m_s: None,
            covariance_frd: None,
            altitude_m: Some(7.5),
            device_time_of_validity_us: None,
        };
        let AnyMessage::Reckon(reckon::MavMessage::RECKON_DVL_RAW(m)) = reckon_dvl_raw(&d) else {
            panic!()
        };
        assert_eq!(
            (m.time_usec, m.vx, m.vy, m.vz, m.altitude, m.valid),
            (5, 0.5, -0.25, 0.125, 7.5, 1)
        );
        assert!(m.fom.is_nan());
        let h = crate::sample::HeadingSample {
            time_us: 6,
            heading_deg: 359.5,
            roll_deg: Some(1.0),
            pitch_deg: None,
            valid: false,
        };
        let AnyMessage::Reckon(reckon::MavMessage::RECKON_HEADING_RAW(m)) = reckon_heading_raw(&h)
        else {
            panic!()
        };
        assert_eq!((m.heading, m.roll, m.valid), (359.5, 1.0, 0));
        assert!(m.pitch.is_nan());
    }

    #[test]
    fn statustext_and_named_value_float_truncate() {
        let AnyMessage::Apm(MavMessage::STATUSTEXT(s)) =
            statustext(apm::MavSeverity::MAV_SEVERITY_WARNING, &"é".repeat(40))
        else {
            panic!()
        };
        assert_eq!(s.text.to_str().unwrap().len(), 50);
        let AnyMessage::Apm(MavMessage::NAMED_VALUE_FLOAT(n)) =
            named_value_float(5, "DR_SIG_TOO_LONG", 1.5)
        else {
            panic!()
        };
        assert_eq!(n.name.to_str().unwrap(), "DR_SIG_TOO");
        assert_eq!(n.value, 1.5);
    }
}
