//! The encoders' tests: the autopilot facts of docs/autopilots.md, pinned.

use super::*;
use crate::link::config::{GpsInputConfig, OdometryFlavour, VisionDeltaConfig};
use crate::link::config::{SetOriginConfig, Toggle};
use crate::link::dialect::apm::{self, MavMessage};
use crate::link::dialect::reckon;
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
        level_attitude_deg: None,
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
        vision_position_estimate: Toggle::on(),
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
    // Each call one second later: every call is a tick at which the output is due.
    let mut t_us = solution().time_us;
    let mut next = |reset_counter: Option<u8>| {
        t_us += 1_000_000;
        NavSolution {
            time_us: t_us,
            reset_counter: reset_counter.unwrap_or(solution().reset_counter),
            ..solution()
        }
    };
    let rc = |m: &[AnyMessage]| match &m[0] {
        AnyMessage::Apm(MavMessage::VISION_POSITION_ESTIMATE(d)) => d.reset_counter,
        _ => panic!(),
    };
    assert_eq!(rc(&out.on_solution(&next(None), &ap)), 3);
    out.on_ekf_origin(o); // same origin again: no bump
    assert_eq!(rc(&out.on_solution(&next(None), &ap)), 3);
    out.on_ekf_origin(Origin {
        lat_deg: -33.80,
        ..o
    });
    assert_eq!(rc(&out.on_solution(&next(None), &ap)), 4);
    // Navigator origin reset bumps it too.
    assert_eq!(rc(&out.on_solution(&next(Some(4)), &ap)), 5);
    out.on_reboot();
    assert!(
        out.on_solution(&next(Some(4)), &ap).is_empty(),
        "origin forgotten after reboot"
    );
    out.on_ekf_origin(o);
    assert_eq!(rc(&out.on_solution(&next(Some(4)), &ap)), 6);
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
        statustext(apm::MavSeverity::MAV_SEVERITY_WARNING, &"é".repeat(60))
    else {
        panic!()
    };
    // Made ASCII, then cut to one chunk.
    assert_eq!(s.text.to_str().unwrap(), "?".repeat(50));
    assert_eq!((s.id, s.chunk_seq), (0, 0));
    let AnyMessage::Apm(MavMessage::NAMED_VALUE_FLOAT(n)) =
        named_value_float(5, "DR_SIG_TOO_LONG", 1.5)
    else {
        panic!()
    };
    assert_eq!(n.name.to_str().unwrap(), "DR_SIG_TOO");
    assert_eq!(n.value, 1.5);
}

fn yaw_cfg(yaw: crate::link::config::YawReference) -> OutputsConfig {
    let mut cfg = OutputsConfig {
        yaw_reference: yaw,
        ekf_origin: Some(crate::link::config::EkfOriginConfig {
            lat_deg: -33.8697,
            lon_deg: 151.20984,
            alt_m: 0.0,
        }),
        vision_position_estimate: Toggle::on(),
        ..OutputsConfig::default()
    };
    cfg.gps_input.enabled = true;
    cfg.odometry.enabled = true;
    cfg.odometry.flavour = OdometryFlavour::Ardupilot;
    cfg
}

/// The yaw reference at the outbound level: GPS_INPUT yaw, the ODOMETRY
/// and VISION_POSITION_ESTIMATE yaw and yaw variance, ODOMETRY's body
/// velocity, for both choices.
#[test]
fn yaw_reference_heading_sensor_or_dvl_sets_yaw_its_sigma_and_the_body_frame() {
    use crate::link::config::YawReference;
    let mut sol = solution();
    sol.beta_deg = 3.0;
    sol.heading_deg = 359.0;
    // A body velocity consistent with the NED one at the sensor heading.
    let (vf, vs) = crate::nav::dr::ne_to_frd(0.5, 0.2, 359.0f64.to_radians());
    sol.velocity_frd_m_s = [vf, vs, 0.01];
    let beta_sigma_deg = 0.4;
    let ap = AutopilotContext::default();
    let mut seen = Vec::new();
    for yaw in [YawReference::HeadingSensor, YawReference::Dvl] {
        let mut o = Outputs::new(yaw_cfg(yaw));
        o.set_beta_sigma_deg(beta_sigma_deg);
        let sols = TickSolutions {
            fresh: Some(sol),
            held_gps: None,
        };
        let msgs = o.on_tick(sol.time_us, &sols, &ap);
        assert_eq!(msgs.len(), 3, "{msgs:?}");
        let (mut g, mut odo, mut vpe) = (None, None, None);
        for m in &msgs {
            match m {
                AnyMessage::Apm(MavMessage::GPS_INPUT(d)) => g = Some(d.clone()),
                AnyMessage::Apm(MavMessage::ODOMETRY(d)) => odo = Some(d.clone()),
                AnyMessage::Apm(MavMessage::VISION_POSITION_ESTIMATE(d)) => vpe = Some(d.clone()),
                _ => {}
            }
        }
        let (g, odo, vpe) = (g.unwrap(), odo.unwrap(), vpe.unwrap());
        let (yaw_cdeg, yaw_deg, sigma_rad) = match yaw {
            // The sensor's heading as reported; its 1° σ.
            YawReference::HeadingSensor => (35900, 359.0, ATTITUDE_SIGMA_RAD),
            // Heading + β = 362° = 2°; σ grows by σ_β.
            YawReference::Dvl => (
                200,
                2.0,
                ATTITUDE_SIGMA_RAD.hypot(beta_sigma_deg.to_radians()),
            ),
        };
        assert_eq!(g.yaw, yaw_cdeg, "{yaw:?}");
        let want = crate::geo::wrap_pi(f64::to_radians(yaw_deg));
        assert!((vpe.yaw as f64 - want).abs() < 1e-5, "{yaw:?}: {}", vpe.yaw);
        let var = (sigma_rad * sigma_rad) as f32;
        assert!((vpe.covariance[20] - var).abs() < 1e-9, "{yaw:?}");
        assert!((odo.pose_covariance[20] - var).abs() < 1e-9, "{yaw:?}");
        // Roll and pitch keep the attitude σ.
        let att = (ATTITUDE_SIGMA_RAD * ATTITUDE_SIGMA_RAD) as f32;
        assert_eq!(odo.pose_covariance[15], att);
        // ODOMETRY's quaternion yaw and body-FRD velocity in the same frame:
        // rotated back by that yaw they give the NED velocity.
        let q = odo.q.map(f64::from);
        let qyaw =
            (2.0 * (q[0] * q[3] + q[1] * q[2])).atan2(1.0 - 2.0 * (q[2] * q[2] + q[3] * q[3]));
        assert!(
            (crate::geo::wrap_pi(qyaw - want)).abs() < 1e-3,
            "{yaw:?}: {qyaw}"
        );
        let (c, s) = (qyaw.cos(), qyaw.sin());
        let (vx, vy) = (odo.vx as f64, odo.vy as f64);
        let (vn, ve) = (c * vx - s * vy, s * vx + c * vy);
        assert!(
            (vn - 0.5).abs() < 1e-3 && (ve - 0.2).abs() < 1e-3,
            "{yaw:?}: {vn} {ve}"
        );
        seen.push(g.yaw);
    }
    assert_ne!(seen[0], seen[1]);
}

#[test]
fn the_tick_sends_each_output_at_its_own_rate_with_the_send_time() {
    let mut cfg = yaw_cfg(crate::link::config::YawReference::HeadingSensor);
    cfg.gps_input.rate_hz = 2.0;
    cfg.odometry.rate_hz = 10.0;
    cfg.vision_position_estimate.enabled = false;
    cfg.vision_position_delta.enabled = true;
    cfg.vision_position_delta.rate_hz = 4.0;
    let mut o = Outputs::new(cfg);
    let ap = AutopilotContext::default();
    let sol = solution();
    let mut counts = std::collections::BTreeMap::new();
    let mut deltas = Vec::new();
    for i in 0..1000u64 {
        let t = sol.time_us + i * 10_000;
        let mut s = sol;
        s.time_us = t; // as if propagated to t
        let fresh = TickSolutions {
            fresh: Some(s),
            held_gps: None,
        };
        for m in o.on_tick(t, &fresh, &ap) {
            *counts.entry(m.message_name()).or_insert(0u32) += 1;
            match &m {
                AnyMessage::Apm(MavMessage::ODOMETRY(d)) => assert_eq!(d.time_usec, t),
                AnyMessage::Apm(MavMessage::VISION_POSITION_DELTA(d)) => {
                    assert_eq!(d.time_usec, t);
                    deltas.push(d.clone());
                }
                _ => {}
            }
        }
    }
    // 10 s: 2, 10 and 4 Hz.
    assert_eq!(counts["GPS_INPUT"], 20);
    assert_eq!(counts["ODOMETRY"], 100);
    assert_eq!(counts["VISION_POSITION_DELTA"], 40);
    // Each delta spans the time since the previous one: velocity × 0.25 s.
    for d in &deltas {
        assert_eq!(d.time_delta_usec, 250_000);
        assert!((d.position_delta[0] as f64 - 0.53 * 0.25).abs() < 1e-6);
    }
    // Nothing fresh: nothing sent, deadlines move on.
    let none = TickSolutions::default();
    assert!(o.on_tick(sol.time_us + 20_000_000, &none, &ap).is_empty());
}

fn chunk_fields(m: &AnyMessage) -> (String, u16, u8) {
    let AnyMessage::Apm(MavMessage::STATUSTEXT(s)) = m else {
        panic!("not a STATUSTEXT: {m:?}")
    };
    let text = String::from_utf8(s.text.as_slice().to_vec()).unwrap();
    (text.trim_end_matches('\0').to_string(), s.id, s.chunk_seq)
}

#[test]
fn gcs_text_is_ascii_with_the_symbols_written_out() {
    assert_eq!(
        gcs_ascii("position jumped 3.0 m (σ 1.2 m): β(H) ±3.4° 1σ 4.26° k, β – 2×"),
        "position jumped 3.0 m (sigma 1.2 m): beta(H) +/-3.4 deg 1 sigma 4.26 deg k, beta - 2x"
    );
    assert_eq!(gcs_ascii("tab\there 日本"), "tab here ??");
    assert!(gcs_ascii("µs ≤ ≥ → … ’").is_ascii());
}

#[test]
fn a_short_text_is_one_message_and_a_long_one_is_chunked_as_the_spec_says() {
    let sev = apm::MavSeverity::MAV_SEVERITY_INFO;
    // Within 50 bytes: one message, id 0 (emitted at once by a GCS).
    let one = statustext_chunks(sev, &"a".repeat(50), 7);
    assert_eq!(one.len(), 1);
    assert_eq!(chunk_fields(&one[0]), ("a".repeat(50), 0, 0));
    // 51..99 bytes: two chunks sharing a non-zero id, the last shorter than 50.
    let text: String = (0..120)
        .map(|i| char::from(b'a' + (i % 26) as u8))
        .collect();
    let c = statustext_chunks(sev, &text[..73], 7);
    let f: Vec<_> = c.iter().map(chunk_fields).collect();
    assert_eq!(f.len(), 2);
    assert_eq!((f[0].1, f[0].2, f[1].1, f[1].2), (7, 0, 7, 1));
    assert_eq!(f[0].0.len(), 50);
    assert_eq!(format!("{}{}", f[0].0, f[1].0), &text[..73]);
    // Exactly 100 bytes: a third, empty chunk carries the NUL.
    let c = statustext_chunks(sev, &text[..100], 9);
    let f: Vec<_> = c.iter().map(chunk_fields).collect();
    assert_eq!(f.iter().map(|x| x.2).collect::<Vec<_>>(), [0, 1, 2]);
    assert_eq!(f[2].0, "");
    assert!(f.iter().all(|x| x.1 == 9));
    // id 0 is reserved for single messages: a chunked text never uses it.
    assert!(statustext_chunks(sev, &text[..80], 0)
        .iter()
        .all(|m| chunk_fields(m).1 != 0));
    // Beyond the chunk limit: cut, ending "...", the last chunk still short.
    let long = "x".repeat(1000);
    let c = statustext_chunks(sev, &long, 3);
    assert_eq!(c.len(), STATUSTEXT_MAX_CHUNKS);
    let joined: String = c.iter().map(|m| chunk_fields(m).0).collect();
    assert!(joined.ends_with("...") && joined.len() < 50 * STATUSTEXT_MAX_CHUNKS);
}
