//! VISION_POSITION_DELTA, VISION_SPEED_ESTIMATE, (GLOBAL_)VISION_POSITION_ESTIMATE,
//! ODOMETRY and SET_GPS_GLOBAL_ORIGIN.

#![allow(deprecated)] // SET_GPS_GLOBAL_ORIGIN: superseded in common.xml, still handled by ArduSub and PX4

use super::{deg_e7, Origin};
use crate::geo::{wrap_pi, EllipsoidName};
use crate::link::config::{OdometryFlavour, VisionDeltaConfig};
use crate::link::dialect::apm::{self, MavMessage};
use crate::link::dialect::AnyMessage;
use crate::nav::level::{unlevel_to_frd, Attitude};
use crate::nav::NavSolution;

/// The attitude that levelled `sol`'s velocity (level when it was taken
/// as level).
fn level_attitude(sol: &NavSolution) -> Attitude {
    match sol.level_attitude_deg {
        Some([roll_deg, pitch_deg]) => Attitude::from_degrees(roll_deg, pitch_deg),
        None => Attitude::LEVEL,
    }
}

/// The solution's calibrated velocity in the *tilted* body frame (FRD,
/// m/s), the frame ArduPilot (VISION_POSITION_DELTA, ODOMETRY) and PX4
/// (ODOMETRY with `child_frame_id` BODY_FRD) read it in and rotate by
/// their own attitude: `v_body = R_x(φ)ᵀ · R_y(θ)ᵀ · v_heading` with the
/// roll φ and pitch θ that levelled it (`NavSolution::level_attitude_deg`,
/// conventions in `nav::level`). A velocity the navigator took as level
/// is already in the body frame it was measured in and is returned as it
/// is: no attitude is needed to undo a rotation that was never applied.
pub fn body_frd_m_s(sol: &NavSolution) -> [f64; 3] {
    match sol.level_attitude_deg {
        Some(_) => unlevel_to_frd(sol.velocity_frd_m_s, level_attitude(sol)),
        None => sol.velocity_frd_m_s,
    }
}

/// A heading change `delta_yaw_rad` (about the vertical) as a body-frame
/// angle delta (rad): `R_x(φ)ᵀ · R_y(θ)ᵀ · [0, 0, Δψ]` — the body rates
/// of a pure yaw rate, `[−sin θ, sin φ cos θ, cos φ cos θ] · Δψ`.
pub fn body_angle_delta_rad(sol: &NavSolution, delta_yaw_rad: f64) -> [f64; 3] {
    unlevel_to_frd([0.0, 0.0, delta_yaw_rad], level_attitude(sol))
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

/// VISION_POSITION_DELTA of `sol.delta_position_frd_m` as given, with the
/// angle delta `[0, 0, delta_yaw_rad]`. `None` without bottom lock: a zero
/// delta would tell the EKF the vehicle stopped. The outputs' clock sends
/// [`vision_position_delta_body`] with the tilted body-frame delta.
pub fn vision_position_delta(sol: &NavSolution, cfg: &VisionDeltaConfig) -> Option<AnyMessage> {
    vision_position_delta_body(sol, [0.0, 0.0, sol.delta_yaw_rad], cfg)
}

/// VISION_POSITION_DELTA (body FRD) of `sol.delta_position_frd_m` and the
/// body-frame `angle_delta_rad`. `None` without bottom lock.
pub fn vision_position_delta_body(
    sol: &NavSolution,
    angle_delta_rad: [f64; 3],
    cfg: &VisionDeltaConfig,
) -> Option<AnyMessage> {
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
            angle_delta: angle_delta_rad.map(|a| a as f32),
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
    pose_covariance_yaw(h_sigma_m, v_sigma_m, att_sigma_rad, att_sigma_rad)
}

/// [`pose_covariance`] with the yaw σ apart from roll and pitch (rad).
pub fn pose_covariance_yaw(
    h_sigma_m: f64,
    v_sigma_m: f64,
    att_sigma_rad: f64,
    yaw_sigma_rad: f64,
) -> [f32; 21] {
    let mut c = [0.0f32; 21];
    c[0] = (h_sigma_m * h_sigma_m) as f32;
    c[6] = c[0];
    c[11] = (v_sigma_m * v_sigma_m) as f32;
    let a = (att_sigma_rad * att_sigma_rad) as f32;
    c[15] = a;
    c[18] = a;
    c[20] = (yaw_sigma_rad * yaw_sigma_rad) as f32;
    c
}

/// Attitude σ assumed for the pose covariance (rad): roll, pitch and the
/// heading sensor's heading (1°).
pub const ATTITUDE_SIGMA_RAD: f64 = 0.0175;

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
    yaw_sigma_rad: f64,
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
        covariance: pose_covariance_yaw(
            sol.horizontal_sigma_m,
            vert_sigma_m,
            ATTITUDE_SIGMA_RAD,
            yaw_sigma_rad,
        ),
        reset_counter,
    })
}

pub fn vision_position_estimate(
    sol: &NavSolution,
    origin: &Origin,
    reset_counter: u8,
    vert_sigma_m: f64,
) -> Option<AnyMessage> {
    vision_position_estimate_yaw(sol, origin, reset_counter, vert_sigma_m, ATTITUDE_SIGMA_RAD)
}

/// [`vision_position_estimate`] with the yaw σ of the yaw reference (rad).
pub fn vision_position_estimate_yaw(
    sol: &NavSolution,
    origin: &Origin,
    reset_counter: u8,
    vert_sigma_m: f64,
    yaw_sigma_rad: f64,
) -> Option<AnyMessage> {
    vision_pose(sol, origin, reset_counter, vert_sigma_m, yaw_sigma_rad)
        .map(|d| AnyMessage::Apm(MavMessage::VISION_POSITION_ESTIMATE(d)))
}

pub fn global_vision_position_estimate(
    sol: &NavSolution,
    origin: &Origin,
    reset_counter: u8,
    vert_sigma_m: f64,
) -> Option<AnyMessage> {
    global_vision_position_estimate_yaw(
        sol,
        origin,
        reset_counter,
        vert_sigma_m,
        ATTITUDE_SIGMA_RAD,
    )
}

/// [`global_vision_position_estimate`] with the yaw σ of the yaw reference (rad).
pub fn global_vision_position_estimate_yaw(
    sol: &NavSolution,
    origin: &Origin,
    reset_counter: u8,
    vert_sigma_m: f64,
    yaw_sigma_rad: f64,
) -> Option<AnyMessage> {
    vision_pose(sol, origin, reset_counter, vert_sigma_m, yaw_sigma_rad).map(|d| {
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

/// ODOMETRY: pose from `origin` when known, else from the DR origin;
/// velocity in the tilted body frame ([`body_frd_m_s`], `child_frame_id`
/// BODY_FRD: PX4 and ArduPilot rotate it by an attitude). Without bottom lock the velocity is unknown: NaN (the MAVLink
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
    odometry_yaw(
        sol,
        flavour,
        origin,
        reset_counter,
        vert_sigma_m,
        ATTITUDE_SIGMA_RAD,
    )
}

/// [`odometry`] with the yaw σ of the yaw reference (rad).
pub fn odometry_yaw(
    sol: &NavSolution,
    flavour: OdometryFlavour,
    origin: Option<&Origin>,
    reset_counter: u8,
    vert_sigma_m: f64,
    yaw_sigma_rad: f64,
) -> Option<AnyMessage> {
    let [x, y, z] = match origin {
        Some(o) => ned_from_origin_m(sol, o)?,
        None => sol.position_ned_m,
    };
    if ![x, y, z].iter().all(|v| v.is_finite()) {
        return None;
    }
    let [roll, pitch, yaw] = rpy_rad(sol);
    let v = body_frd_m_s(sol);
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
        pose_covariance: pose_covariance_yaw(
            sol.horizontal_sigma_m,
            vert_sigma_m,
            ATTITUDE_SIGMA_RAD,
            yaw_sigma_rad,
        ),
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
