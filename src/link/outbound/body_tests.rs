//! Body-frame outputs (docs/link.md "Body-frame outputs"): every quantity
//! labelled body-frame is in the tilted body frame, checked against an
//! independent construction (nalgebra's ZYX rotation, the convention of
//! ArduPilot's and PX4's attitude quaternions), and the PX4 ODOMETRY
//! surface handover.

use super::tests::solution;
use super::*;
use crate::link::config::{GpsHandover, OdometryConfig, OdometryFlavour, VisionDeltaConfig};
use crate::link::dialect::apm::{self, MavMessage};
use crate::nav::CalibrationState;
use nalgebra::{Rotation3, Vector3};

const ROLL_DEG: f64 = 3.0;
const PITCH_DEG: f64 = -9.0;
const HEADING_DEG: f64 = 30.0;

/// The body-to-NED rotation as the autopilots build it from their
/// attitude (roll about x, then pitch about y, then yaw about z).
fn c_nb(roll_deg: f64, pitch_deg: f64, yaw_deg: f64) -> Rotation3<f64> {
    Rotation3::from_euler_angles(
        roll_deg.to_radians(),
        pitch_deg.to_radians(),
        yaw_deg.to_radians(),
    )
}

/// A solution of a vehicle whose true body velocity is `v_body` at the
/// test attitude, as the navigator publishes it: the heading-frame
/// velocity `R_z(ψ)ᵀ · C_nb · v_body` with the levelling attitude.
fn tilted(v_body: [f64; 3]) -> NavSolution {
    let v_ned = c_nb(ROLL_DEG, PITCH_DEG, HEADING_DEG) * Vector3::from(v_body);
    let v_heading = c_nb(0.0, 0.0, HEADING_DEG).inverse() * v_ned;
    NavSolution {
        heading_deg: HEADING_DEG,
        roll_deg: Some(ROLL_DEG),
        pitch_deg: Some(PITCH_DEG),
        level_attitude_deg: Some([ROLL_DEG, PITCH_DEG]),
        velocity_ned_m_s: v_ned.into(),
        velocity_frd_m_s: v_heading.into(),
        ..solution()
    }
}

fn close(a: [f64; 3], b: [f64; 3], tol: f64) -> bool {
    a.iter().zip(b.iter()).all(|(x, y)| (x - y).abs() <= tol)
}

#[test]
fn a_known_pitch_gives_the_body_velocity_the_autopilot_rotates_back() {
    // Forward at 1.5 m/s, a little sideways and sinking, nose 9° down.
    let v_body = [1.5, 0.1, 0.05];
    let sol = tilted(v_body);
    let b = body_frd_m_s(&sol);
    assert!(close(b, v_body, 1e-12), "{b:?}");
    // The bug of issue 23: the heading-frame velocity differs in body z
    // by about speed · sin(pitch) — the 0.2 m/s the PX4 flight saw.
    let lev = sol.velocity_frd_m_s;
    assert!((lev[2] - v_body[2]).abs() > 0.2, "{lev:?}");
    // What PX4 (fuseBodyFrameVelocity: R_to_earthᵀ · v_state) and
    // ArduPilot (FuseBodyVel: prevTnb · v_state) predict from the true NED
    // velocity with their own attitude equals what is sent.
    let pred =
        c_nb(ROLL_DEG, PITCH_DEG, HEADING_DEG).inverse() * Vector3::from(sol.velocity_ned_m_s);
    assert!(close(pred.into(), b, 1e-12));
    // A pure heading change is the body rates of a yaw rate.
    let a = body_angle_delta_rad(&sol, 0.01);
    let (st, ct) = PITCH_DEG.to_radians().sin_cos();
    let (sr, cr) = ROLL_DEG.to_radians().sin_cos();
    assert!(close(
        a,
        [-st * 0.01, sr * ct * 0.01, cr * ct * 0.01],
        1e-15
    ));
}

#[test]
fn odometry_and_vision_position_delta_carry_the_tilted_body_frame() {
    let v_body = [1.2, -0.2, 0.1];
    let sol = tilted(v_body);
    for flavour in [OdometryFlavour::Px4, OdometryFlavour::Ardupilot] {
        let Some(AnyMessage::Apm(MavMessage::ODOMETRY(o))) = odometry(&sol, flavour, None, 0, 0.3)
        else {
            panic!("no ODOMETRY")
        };
        assert_eq!(o.child_frame_id, apm::MavFrame::MAV_FRAME_BODY_FRD);
        let sent = [o.vx as f64, o.vy as f64, o.vz as f64];
        assert!(close(sent, v_body, 1e-6), "{flavour:?}: {sent:?}");
        // ArduPilot's handle_odometry rotates by the message's own q.
        let q = nalgebra::UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(
            o.q[0] as f64,
            o.q[1] as f64,
            o.q[2] as f64,
            o.q[3] as f64,
        ));
        let ned = q * Vector3::from(sent);
        assert!(close(ned.into(), sol.velocity_ned_m_s, 1e-5), "{ned:?}");
    }
    // VISION_POSITION_DELTA from the outputs' clock: v_body × dt.
    let mut out = Outputs::new(OutputsConfig {
        vision_position_delta: VisionDeltaConfig {
            enabled: true,
            ..Default::default()
        },
        ..Default::default()
    });
    let ap = AutopilotContext::default();
    let m = out.on_solution(&sol, &ap);
    let Some(AnyMessage::Apm(MavMessage::VISION_POSITION_DELTA(d))) = m.first() else {
        panic!("no VPD: {m:?}")
    };
    let dt_s = d.time_delta_usec as f64 * 1e-6;
    let delta = d.position_delta.map(|x| x as f64 / dt_s);
    assert!(close(delta, v_body, 1e-5), "{delta:?}");
}

#[test]
fn a_velocity_taken_as_level_is_sent_as_measured() {
    // attitude_source = "level" (or "auto" with no attitude): the
    // navigator never rotated the velocity, whatever roll/pitch the
    // heading sensor reported: the body frame it was measured in.
    let sol = NavSolution {
        level_attitude_deg: None,
        roll_deg: Some(ROLL_DEG),
        pitch_deg: Some(PITCH_DEG),
        velocity_frd_m_s: [1.5, 0.1, 0.05],
        ..solution()
    };
    assert_eq!(body_frd_m_s(&sol), [1.5, 0.1, 0.05]);
    assert_eq!(body_angle_delta_rad(&sol, 0.02), [0.0, 0.0, 0.02]);
}

#[test]
fn earth_frame_outputs_are_left_alone() {
    let sol = tilted([1.5, 0.1, 0.05]);
    let Some(AnyMessage::Apm(MavMessage::VISION_SPEED_ESTIMATE(v))) = vision_speed_estimate(&sol)
    else {
        panic!()
    };
    let sent = [v.x as f64, v.y as f64, v.z as f64];
    assert!(close(sent, sol.velocity_ned_m_s, 1e-6));
    let g = gps_input(&sol, &Default::default(), None);
    let AnyMessage::Apm(MavMessage::GPS_INPUT(g)) = g else {
        panic!()
    };
    let sent = [g.vn as f64, g.ve as f64, g.vd as f64];
    assert!(close(sent, sol.velocity_ned_m_s, 1e-6), "{sent:?}");
}

fn px4_outputs(handover: GpsHandover, flavour: OdometryFlavour) -> Outputs {
    Outputs::new(OutputsConfig {
        odometry: OdometryConfig {
            enabled: true,
            flavour,
            handover,
            rate_hz: 10.0,
        },
        ..Default::default()
    })
}

fn gps_report(time_us: u64, fix_type: u8) -> crate::sample::GpsSample {
    crate::sample::GpsSample {
        time_us,
        lat_deg: -33.8688,
        lon_deg: 151.2093,
        alt_m: 0.0,
        fix_type,
        h_acc_m: Some(0.5),
        hdop: Some(0.7),
        satellites: Some(12),
    }
}

/// The ODOMETRY sent at `t_us`: (velocity, its variance).
fn odometry_at(out: &mut Outputs, t_us: u64) -> ([f32; 3], f32) {
    let sol = NavSolution {
        time_us: t_us,
        ..tilted([1.5, 0.0, 0.0])
    };
    let msgs = out.on_solution(&sol, &AutopilotContext::default());
    let o = msgs
        .iter()
        .find_map(|m| match m {
            AnyMessage::Apm(MavMessage::ODOMETRY(o)) => Some(o.clone()),
            _ => None,
        })
        .expect("an ODOMETRY");
    ([o.vx, o.vy, o.vz], o.velocity_covariance[0])
}

#[test]
fn px4_odometry_steps_aside_while_the_gps_is_good_and_k_beta_unknown() {
    let unknown = UNKNOWN_VELOCITY_SIGMA_M_S.powi(2) as f32;
    let mut out = px4_outputs(GpsHandover::Yield, OdometryFlavour::Px4);
    // No vehicle GPS heard: the velocity.
    let (v, var) = odometry_at(&mut out, 1_000_000);
    assert!(v[0] > 1.0 && var < 1.0, "{v:?} {var}");
    // 3 s of a 3D fix at 5 Hz: past the 2 s settle time, stepping aside.
    let mut t = 1_000_000u64;
    while t <= 4_000_000 {
        out.on_vehicle_gps(&gps_report(t, 3));
        t += 200_000;
    }
    let (v, var) = odometry_at(&mut out, 4_000_000);
    assert_eq!((v, var), ([0.0; 3], unknown));
    assert!(out.odometry_yielding());
    // The first identification: the velocity again, GPS or not.
    let identified = CalibrationState {
        k: 1.04,
        beta_deg: 2.6,
        k_sigma: 0.004,
        beta_sigma_deg: 0.3,
        baselines: 1,
    };
    out.set_calibration(&identified);
    let (v, _) = odometry_at(&mut out, 4_400_000);
    assert!(v[0] > 1.0);
    assert!(!out.odometry_yielding());
    // Unknown again (e.g. a reset calibration), then the GPS is lost on
    // diving (no report for more than 1 s): the velocity at once.
    out.set_calibration(&CalibrationState {
        baselines: 0,
        ..identified
    });
    assert_eq!(odometry_at(&mut out, 4_800_000).1, unknown);
    let (v, _) = odometry_at(&mut out, 5_200_000);
    assert!(v[0] > 1.0, "stale GPS: {v:?}");
    // `handover = "off"` and the ArduPilot flavour never step aside.
    for (h, f) in [
        (GpsHandover::Off, OdometryFlavour::Px4),
        (GpsHandover::Yield, OdometryFlavour::Ardupilot),
    ] {
        let mut o = px4_outputs(h, f);
        for i in 0..20u64 {
            o.on_vehicle_gps(&gps_report(i * 200_000, 3));
        }
        let (v, _) = odometry_at(&mut o, 19 * 200_000);
        assert!(v[0] > 1.0, "{h:?} {f:?}");
        assert!(!o.odometry_yielding());
    }
}

#[test]
fn the_odometry_handover_key_parses() {
    let o: OdometryConfig = toml::from_str("handover = \"off\"").unwrap();
    assert_eq!(o.handover, GpsHandover::Off);
    assert_eq!(OdometryConfig::default().handover, GpsHandover::Yield);
    assert!(toml::from_str::<OdometryConfig>("handover = \"never\"").is_err());
}
