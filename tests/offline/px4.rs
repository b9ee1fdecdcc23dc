//! reckon's outputs against the simulated PX4's rules (`sim::px4_ev`: what
//! PX4's mavlink_receiver and EKF2's external-vision code do with an
//! ODOMETRY), on a synthetic mission over a lake at 488 m: the origin
//! altitude comes from the fix, every published jump carries a new
//! `reset_counter`, and the position stays fused without bottom lock.
//! In process and in simulated time (no sockets, no waiting).

// SET_GPS_GLOBAL_ORIGIN is deprecated in common.xml; PX4 and ArduPilot still take it.
#![allow(deprecated)]

use reckon::link::config::{OdometryConfig, OdometryFlavour, OutputsConfig, SetOriginConfig};
use reckon::link::dialect::{apm, AnyMessage};
use reckon::link::outbound::{AutopilotContext, Outputs};
use reckon::nav::{NavConfig, NavEvent, NavSolution, NavWarning, Navigator};
use reckon::sample::{DepthSample, DvlSample, GpsSample, HeadingSample, Input};
use reckon::sim::px4_ev::Px4Ev;

const SITE_ALT_M: f64 = 488.354;
const LAT0: f64 = 47.397742;
const LON0: f64 = 8.545594;

/// Surface 60 s, dive 300 s (bottom lock lost 100–130 s into it while the
/// vehicle speeds up from 1 to 2 m/s), surface 60 s; heading 0° (north).
fn mission() -> Vec<Input> {
    let mut inputs = Vec::new();
    let (mut north_m, mut speed) = (0.0f64, 1.0f64);
    let dt_us = 100_000u64; // 10 Hz heading, DVL every 2nd step, the rest at 1 Hz
    let end_us = 420_000_000u64;
    let mut t = 1_000_000u64;
    while t <= end_us {
        let ts = t as f64 * 1e-6;
        let dive_s = ts - 61.0;
        let submerged = (0.0..300.0).contains(&dive_s);
        if submerged && dive_s >= 110.0 {
            speed = 2.0;
        }
        north_m += speed * dt_us as f64 * 1e-6;
        inputs.push(Input::Heading(HeadingSample {
            time_us: t,
            heading_deg: 0.0,
            roll_deg: None,
            pitch_deg: None,
            valid: true,
        }));
        if t.is_multiple_of(200_000) {
            let lock = !(submerged && (100.0..130.0).contains(&dive_s));
            inputs.push(Input::Dvl(DvlSample {
                time_us: t,
                velocity_frd_m_s: if lock { [speed, 0.0, 0.0] } else { [0.0; 3] },
                valid: lock,
                fom_m_s: None,
                covariance_frd: None,
                altitude_m: None,
                device_time_of_validity_us: None,
            }));
        }
        if t.is_multiple_of(1_000_000) {
            let depth_m = if submerged { 10.0 } else { 0.0 };
            inputs.push(Input::Depth(DepthSample {
                time_us: t,
                depth_m,
            }));
            if !submerged {
                inputs.push(Input::Gps(GpsSample {
                    time_us: t,
                    lat_deg: LAT0 + north_m / 111_190.0,
                    lon_deg: LON0,
                    alt_m: SITE_ALT_M,
                    fix_type: 3,
                    h_acc_m: Some(0.8),
                    hdop: Some(0.9),
                    satellites: Some(12),
                }));
            }
        }
        t += dt_us;
    }
    inputs
}

struct Flight {
    solutions: Vec<NavSolution>,
    sent: Vec<AnyMessage>,
    warnings: Vec<NavWarning>,
}

fn fly(flavour: OdometryFlavour) -> Flight {
    fly_with(NavConfig::default(), flavour)
}

fn fly_with(cfg: NavConfig, flavour: OdometryFlavour) -> Flight {
    let mut nav = Navigator::new(cfg).unwrap();
    let mut out = Outputs::new(OutputsConfig {
        odometry: OdometryConfig {
            enabled: true,
            flavour,
            ..Default::default()
        },
        set_gps_global_origin: SetOriginConfig {
            enabled: true,
            ..Default::default()
        },
        ..Default::default()
    });
    let ap = AutopilotContext {
        vehicle_system_id: Some(1),
        unix_time_us: None,
    };
    let mut f = Flight {
        solutions: Vec::new(),
        sent: Vec::new(),
        warnings: Vec::new(),
    };
    for i in mission() {
        for e in nav.push(&i) {
            match e {
                NavEvent::Solution(s) => {
                    f.sent.extend(out.on_solution(&s, &ap));
                    f.solutions.push(s);
                }
                NavEvent::Warning { warning, .. } => f.warnings.push(warning),
                _ => {}
            }
        }
    }
    f
}

fn odometry(sent: &[AnyMessage]) -> Vec<apm::ODOMETRY_DATA> {
    sent.iter()
        .filter_map(|m| match m {
            AnyMessage::Apm(apm::MavMessage::ODOMETRY(d)) => Some(d.clone()),
            _ => None,
        })
        .collect()
}

#[test]
fn origin_altitude_is_the_fix_altitude_and_local_z_is_depth() {
    let f = fly(OdometryFlavour::Px4);
    let origins: Vec<_> = f
        .sent
        .iter()
        .filter_map(|m| match m {
            AnyMessage::Apm(apm::MavMessage::SET_GPS_GLOBAL_ORIGIN(d)) => Some(d.clone()),
            _ => None,
        })
        .collect();
    assert_eq!(origins.len(), 1);
    assert_eq!(origins[0].altitude, 488_354, "mm MSL from GPS_RAW_INT alt");
    let odo = odometry(&f.sent);
    // Surfaced: local z ≈ 0 (not −488 m); dived at 10 m: z ≈ 10.
    assert!(
        odo.iter().take(50).all(|o| o.z.abs() < 1e-3),
        "{}",
        odo[0].z
    );
    assert!(odo.iter().any(|o| (o.z - 10.0).abs() < 1e-3));
    assert!(odo.iter().all(|o| o.z > -0.01 && o.z < 10.01));
    // A configured altitude wins.
    let mut out = Outputs::new(OutputsConfig {
        set_gps_global_origin: SetOriginConfig {
            enabled: true,
            alt_m: Some(500.0),
            ..Default::default()
        },
        ..Default::default()
    });
    let ap = AutopilotContext {
        vehicle_system_id: Some(1),
        unix_time_us: None,
    };
    let m = out.on_solution(&f.solutions[10], &ap);
    let AnyMessage::Apm(apm::MavMessage::SET_GPS_GLOBAL_ORIGIN(d)) = &m[0] else {
        panic!("{m:?}")
    };
    assert_eq!(d.altitude, 500_000);
    // An origin set by hand without an altitude: nothing rather than 0.
    let mut by_hand = f.solutions[10];
    by_hand.origin_alt_m = None;
    let mut out = Outputs::new(OutputsConfig {
        set_gps_global_origin: SetOriginConfig {
            enabled: true,
            ..Default::default()
        },
        ..Default::default()
    });
    assert!(out.on_solution(&by_hand, &ap).is_empty());
}

#[test]
fn position_stays_fused_without_bottom_lock_under_the_px4_rule() {
    let f = fly(OdometryFlavour::Px4);
    let lost = f.solutions.iter().filter(|s| !s.velocity_valid).count();
    assert_eq!(lost, 150, "solutions without bottom lock (30 s at 5 Hz)");
    let odo = odometry(&f.sent);
    let mut ev = Px4Ev::new();
    for o in &odo {
        ev.on_odometry(o);
    }
    let c = ev.counts;
    assert_eq!(c.odometry as usize, odo.len());
    assert_eq!(c.position_fused, c.odometry, "{c:?}");
    assert_eq!(c.velocity_overconfident, 0, "{c:?}");
    // The rule bites: the same messages with the NaN velocity reckon used
    // to send (the ArduPilot flavour's form) lose the position.
    let mut ev = Px4Ev::new();
    let mut refused = 0;
    for (o, s) in odo.iter().zip(f.solutions.iter()) {
        let mut o = o.clone();
        if !s.velocity_valid {
            o.vx = f32::NAN;
            o.vy = f32::NAN;
            o.vz = f32::NAN;
        }
        refused += (!ev.on_odometry(&o).position_fused) as usize;
    }
    assert_eq!(refused, lost);
}

#[test]
fn every_published_jump_has_a_new_reset_counter() {
    // The bridge published at once (`bridge_blend_s = 0`), so the lock
    // loss makes a jump; the default blends it in (next test).
    let cfg = NavConfig {
        bridge_blend_s: 0.0,
        ..NavConfig::default()
    };
    let f = fly_with(cfg, OdometryFlavour::Px4);
    let jumps: Vec<_> = f
        .warnings
        .iter()
        .filter_map(|w| match w {
            NavWarning::PositionJump {
                distance_m,
                sigma_m,
                ..
            } => Some((*distance_m, *sigma_m)),
            _ => None,
        })
        .collect();
    // Lock returns 30 s later at twice the speed: the bridge moves the
    // solution ~15 m past where it coasted (default `coast` policy).
    eprintln!("jumps (m, σ m): {jumps:?}");
    assert!(
        jumps.iter().any(|(d, s)| *d > 10.0 && d > s),
        "jumps {jumps:?}"
    );
    let odo = odometry(&f.sent);
    let mut ev = Px4Ev::new();
    for o in &odo {
        ev.on_odometry(o);
    }
    eprintln!("PX4 EV: {:?}", ev.counts);
    assert_eq!(ev.counts.unannounced_jumps, 0, "{:?}", ev.counts);
    assert!(ev.counts.resets >= 2, "{:?}", ev.counts); // the jump + the resurfacing
                                                       // Without the bump PX4 would see the jump unannounced.
    let mut ev = Px4Ev::new();
    let mut rc_held = None;
    for o in &odo {
        let mut o = o.clone();
        let rc = *rc_held.get_or_insert(o.reset_counter);
        o.reset_counter = rc;
        ev.on_odometry(&o);
    }
    assert!(ev.counts.unannounced_jumps >= 1, "{:?}", ev.counts);
    // Reset counters only ever move forward by one at a time.
    for w in odo.windows(2) {
        let d = w[1].reset_counter.wrapping_sub(w[0].reset_counter);
        assert!(d <= 1, "{} → {}", w[0].reset_counter, w[1].reset_counter);
    }
}

/// Issue 16.6: with the default `bridge_blend_s` the same lock loss reaches
/// PX4 without any jump: no announced jump, no extra reset counter (only
/// the resurfacing's), and no ODOMETRY position step larger than its σ.
#[test]
fn a_blended_bridge_reaches_px4_without_a_jump() {
    let f = fly(OdometryFlavour::Px4);
    assert!(NavConfig::default().bridge_blend_s > 0.0);
    let jumps = f
        .warnings
        .iter()
        .filter(|w| matches!(w, NavWarning::PositionJump { .. }))
        .count();
    assert_eq!(jumps, 0, "{:?}", f.warnings);
    let at_once = fly_with(
        NavConfig {
            bridge_blend_s: 0.0,
            ..NavConfig::default()
        },
        OdometryFlavour::Px4,
    );
    let odo = odometry(&f.sent);
    let mut ev = Px4Ev::new();
    for o in &odo {
        ev.on_odometry(o);
    }
    let mut ev_at_once = Px4Ev::new();
    for o in &odometry(&at_once.sent) {
        ev_at_once.on_odometry(o);
    }
    assert_eq!(ev.counts.unannounced_jumps, 0, "{:?}", ev.counts);
    assert_eq!(
        ev.counts.resets + 1,
        ev_at_once.counts.resets,
        "one reset fewer than publishing at once: {:?} vs {:?}",
        ev.counts,
        ev_at_once.counts
    );
    // Same end: after the blend both publish the bridged position.
    let (a, b) = (
        f.solutions.last().unwrap(),
        at_once.solutions.last().unwrap(),
    );
    assert!((a.lat_deg - b.lat_deg).abs() < 1e-9 && (a.lon_deg - b.lon_deg).abs() < 1e-9);
    for w in f.solutions.windows(2) {
        if w[0].reset_counter != w[1].reset_counter {
            continue; // the resurfacing's origin reset
        }
        let dn_m = (w[1].lat_deg - w[0].lat_deg) * 111_190.0;
        let de_m = (w[1].lon_deg - w[0].lon_deg) * 111_190.0 * LAT0.to_radians().cos();
        let step_m = dn_m.hypot(de_m);
        // At most σ beyond a 2 m/s vehicle's 0.2 s step.
        assert!(
            step_m <= w[1].horizontal_sigma_m + 0.4 + 1e-6,
            "{step_m} m > σ {} at {}",
            w[1].horizontal_sigma_m,
            w[1].time_us
        );
    }
}
