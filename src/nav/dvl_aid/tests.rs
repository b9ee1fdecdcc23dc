//! Tests of the DVL integration through the navigator: bottom-lock loss,
//! coasting and bridging, dropouts, rejection of absurd samples, blending,
//! levelling and the attitude source.

use crate::geo::{Ellipsoid, GeoPoint};
use crate::nav::test_world::*;
use crate::nav::{NavConfig, NavEvent, Navigator};
use crate::sample::{DvlSample, HeadingSample, Input};

/// One heading sample and one DVL sample at `t`: `v_frd` with bottom
/// lock, `None` without (zero velocity, invalid). The DVL's events.
fn push_heading_dvl(
    nav: &mut Navigator,
    t: u64,
    heading_deg: f64,
    v_frd: Option<[f64; 3]>,
) -> Vec<NavEvent> {
    nav.push(&Input::Heading(HeadingSample {
        time_us: t,
        heading_deg,
        roll_deg: None,
        pitch_deg: None,
        valid: true,
    }));
    nav.push(&Input::Dvl(DvlSample {
        time_us: t,
        velocity_frd_m_s: v_frd.unwrap_or([0.0; 3]),
        valid: v_frd.is_some(),
        fom_m_s: None,
        covariance_frd: None,
        altitude_m: None,
        device_time_of_validity_us: None,
    }))
}

/// Long by design: one scripted lock loss walked through in order
/// (lost, coasted, held, bridged), each step asserted where it happens.
#[test]
fn bottom_lock_loss_holds_position_and_grows_sigma() {
    // The `hold` policy (coast 10 s, then hold); `coast` is below. The
    // bridge is published at once here (blending is tested below).
    let mut nav = Navigator::new(NavConfig {
        lost_lock_policy: crate::nav::LostLockPolicy::Hold,
        bridge_blend_s: 0.0,
        ..NavConfig::default()
    })
    .unwrap();
    nav.set_origin(0, 10.0, 10.0, 1.0);
    let east = Some([1.0, 0.0, 0.0]);
    let mut last_good = None;
    for i in 0..20u64 {
        push_heading_dvl(&mut nav, i * 200_000, 90.0, east);
        last_good = nav.solution().copied();
    }
    let good = last_good.unwrap();
    assert!(good.velocity_valid && (good.velocity_ned_m_s[1] - 1.0).abs() < 1e-9);
    let mut warned = false;
    for i in 20..80u64 {
        for e in push_heading_dvl(&mut nav, i * 200_000, 90.0, None) {
            if let NavEvent::Warning { warning, .. } = e {
                warned |= warning.to_string().contains("bottom lock lost");
            }
        }
    }
    let lost = *nav.solution().unwrap();
    assert!(warned);
    assert!(!lost.velocity_valid);
    assert!(
        lost.velocity_ned_m_s.iter().all(|v| v.is_nan()),
        "no made-up velocity"
    );
    // Coasted 10 s east at the last velocity, then held.
    let ell = Ellipsoid::WGS84;
    let (dn, de) = ell
        .local_ne_m(
            GeoPoint::from_degrees(good.lat_deg, good.lon_deg),
            GeoPoint::from_degrees(lost.lat_deg, lost.lon_deg),
        )
        .unwrap();
    assert!(dn.abs() < 1e-6 && (de - 10.0).abs() < 1e-6, "{dn} {de}");
    assert!(lost.horizontal_sigma_m > good.horizontal_sigma_m + 10.0);
    // Lock returns after 12 s at the same velocity: the gap is bridged.
    for i in 80..90u64 {
        push_heading_dvl(&mut nav, i * 200_000, 90.0, east);
    }
    let back = *nav.solution().unwrap();
    let (_, de) = ell
        .local_ne_m(
            GeoPoint::from_degrees(good.lat_deg, good.lon_deg),
            GeoPoint::from_degrees(back.lat_deg, back.lon_deg),
        )
        .unwrap();
    assert!((de - 14.0).abs() < 1e-6, "bridged {de}");
    assert!(back.velocity_valid && back.horizontal_sigma_m < lost.horizontal_sigma_m);
}

#[test]
fn a_gap_across_a_u_turn_is_coasted_and_bridged_along_the_heading() {
    // Given: 1 m/s north, bottom lock lost for the 40 s of a steady 180°
    // turn to starboard (headings at 5 Hz throughout), then 1 m/s south.
    let run = |model: crate::nav::BridgeModel| {
        let mut nav = Navigator::new(NavConfig {
            bridge_model: model,
            bridge_blend_s: 0.0,
            ..NavConfig::default()
        })
        .unwrap();
        nav.set_origin(0, 10.0, 10.0, 1.0);
        let mut mid = None;
        for i in 0..=300u64 {
            let t = i * 200_000;
            let heading_deg = (4.5 * (i.clamp(50, 250) - 50) as f64 / 5.0).min(180.0);
            let valid = !(51..250).contains(&i);
            push_heading_dvl(&mut nav, t, heading_deg, valid.then_some([1.0, 0.0, 0.0]));
            if i == 150 {
                mid = nav.solution().copied();
            }
        }
        let ne = |s: &crate::nav::NavSolution| {
            Ellipsoid::WGS84
                .local_ne_m(
                    GeoPoint::from_degrees(10.0, 10.0),
                    GeoPoint::from_degrees(s.lat_deg, s.lon_deg),
                )
                .unwrap()
        };
        (ne(&mid.unwrap()), ne(nav.solution().unwrap()))
    };
    // When: coasted and bridged along the heading, and by the chord.
    let (mid_h, (n_h, e_h)) = run(crate::nav::BridgeModel::Heading);
    let (mid_t, (n_t, e_t)) = run(crate::nav::BridgeModel::Trapezoid);
    // Then, half way through the turn (90°, 20 s in): coasting along the
    // heading is on the arc (10 + r north, r east); straight on, north.
    let r = 40.0 / std::f64::consts::PI;
    assert!(
        (mid_h.0 - (10.0 + r)).abs() < 0.2 && (mid_h.1 - r).abs() < 0.2,
        "{mid_h:?}"
    );
    assert!(
        (mid_t.0 - 30.0).abs() < 0.2 && mid_t.1.abs() < 0.01,
        "{mid_t:?}"
    );
    // Then: 10 m north, a semicircle of 40 m (2r = 80/π m east, back to
    // 10 m north), 10 m south: (0, 25.46). The chord bridges the turn
    // as north + south at half speed: no east at all.
    let two_r = 80.0 / std::f64::consts::PI;
    assert!(
        n_h.abs() < 0.05 && (e_h - two_r).abs() < 0.05,
        "{n_h} {e_h}"
    );
    assert!(n_t.abs() < 0.05 && e_t.abs() < 0.05, "{n_t} {e_t}");
}

#[test]
fn coast_policy_keeps_the_last_velocity_up_to_bridge_max_s() {
    let mut nav = Navigator::new(NavConfig {
        bridge_max_s: 30.0,
        ..NavConfig::default()
    })
    .unwrap();
    assert_eq!(
        nav.config().lost_lock_policy,
        crate::nav::LostLockPolicy::Coast
    );
    nav.set_origin(0, 10.0, 10.0, 1.0);
    let push = |nav: &mut Navigator, t: u64, valid: bool| {
        push_heading_dvl(nav, t, 90.0, valid.then_some([1.0, 0.0, 0.0]))
    };
    for i in 0..20u64 {
        push(&mut nav, i * 200_000, true);
    }
    let good = *nav.solution().unwrap();
    let ell = Ellipsoid::WGS84;
    let east_of_good = |s: &crate::nav::NavSolution| {
        ell.local_ne_m(
            GeoPoint::from_degrees(good.lat_deg, good.lon_deg),
            GeoPoint::from_degrees(s.lat_deg, s.lon_deg),
        )
        .unwrap()
        .1
    };
    // 40 s without lock: coasts 30 s (bridge_max_s) at 1 m/s, then holds.
    let mut sigmas = Vec::new();
    for i in 20..220u64 {
        push(&mut nav, i * 200_000, false);
        sigmas.push(nav.solution().unwrap().horizontal_sigma_m);
    }
    let lost = *nav.solution().unwrap();
    assert!(!lost.velocity_valid && lost.velocity_ned_m_s[0].is_nan());
    assert!(
        (east_of_good(&lost) - 30.0).abs() < 1e-6,
        "{}",
        east_of_good(&lost)
    );
    assert!(sigmas.windows(2).all(|w| w[1] >= w[0]), "σ grows");
    assert!(
        lost.horizontal_sigma_m > 30.0,
        "σ {}",
        lost.horizontal_sigma_m
    );
    // Lock back after 40 s > bridge_max_s: not bridged, the coasted
    // position stays (no jump back to where it was held).
    let ev = push(&mut nav, 220 * 200_000, true);
    let back = *nav.solution().unwrap();
    assert!(
        (east_of_good(&back) - 30.0).abs() < 0.5,
        "{}",
        east_of_good(&back)
    );
    assert!(ev.iter().any(|e| matches!(
        e,
        NavEvent::Warning {
            warning: crate::nav::NavWarning::DvlGapNotBridged { .. },
            ..
        }
    )));
}

#[test]
fn single_ping_dropouts_do_not_bias_k() {
    let mut w = World::new();
    w.run(400.0, 1.5, 0.0, true);
    w.depth_m = 10.0;
    w.run(700.0, 1.5, 0.1, false);
    w.depth_m = 0.0;
    w.run(30.0, 0.5, 0.0, true);
    // Every 37th ping invalid (≈ 3 % of pings, 5 % of the time unintegrated
    // without bridging), and one 25 s burst during the dive.
    let mut n = 0;
    for i in w.inputs.iter_mut() {
        if let Input::Dvl(d) = i {
            n += 1;
            let burst = (3000..3125).contains(&n);
            if n % 37 == 0 || burst {
                d.valid = false;
                d.velocity_frd_m_s = [0.0; 3];
            }
        }
    }
    let mut nav = Navigator::new(NavConfig::default()).unwrap();
    let mut events = Vec::new();
    for i in &w.inputs {
        events.extend(nav.push(i));
    }
    let cal = nav.calibration();
    assert!(
        (cal.k - K_TRUE).abs() < 0.003,
        "k {} (events {:?})",
        cal.k,
        events.len()
    );
    assert!(
        (cal.beta_deg - BETA_TRUE_DEG).abs() < 0.2,
        "β {}",
        cal.beta_deg
    );
    let err = events
        .iter()
        .filter_map(|e| match e {
            NavEvent::OriginReset {
                dr_error_m: Some(x),
                ..
            } => Some(*x),
            _ => None,
        })
        .next()
        .unwrap();
    assert!(err < 5.0, "dive error with dropouts {err}");
}

#[test]
fn absurd_and_nan_dvl_are_rejected() {
    let mut nav = Navigator::new(NavConfig::default()).unwrap();
    nav.set_origin(0, 10.0, 10.0, 1.0);
    for (i, v) in [[f64::NAN, 0.0, 0.0], [300.0, 0.0, 0.0]].iter().enumerate() {
        push_heading_dvl(&mut nav, (i as u64 + 1) * 100_000, 0.0, Some(*v));
        let s = nav.solution().unwrap();
        assert!(!s.velocity_valid);
        assert!((s.lat_deg - 10.0).abs() < 1e-12);
    }
    assert_eq!(nav.rejected_dvl(), 2);
}

/// Issue 16.6: with lock back after a gap the vehicle turned in, the
/// bridged correction reaches the published position over
/// `bridge_blend_s` with no step larger than σ and no new reset counter,
/// and afterwards the position is exactly the bridged one.
#[test]
fn a_bridged_correction_is_blended_in_without_a_jump() {
    let run = |blend_s: f64| {
        // The chord bridge, coasting straight on: the coasted and the
        // bridged track part by tens of metres (the heading bridge
        // would coast along the turn and leave nothing to blend).
        let mut nav = Navigator::new(NavConfig {
            bridge_blend_s: blend_s,
            bridge_model: crate::nav::BridgeModel::Trapezoid,
            ..NavConfig::default()
        })
        .unwrap();
        nav.set_origin(0, 10.0, 10.0, 1.0);
        let mut sols = Vec::new();
        let mut jumps = 0;
        for i in 0..400u64 {
            let t = i * 200_000;
            // East, then (while lock is lost, 20–45 s) turning to north.
            let heading_deg = if i < 100 { 90.0 } else { 0.0 };
            let valid = !(100..225).contains(&i);
            let ev = push_heading_dvl(&mut nav, t, heading_deg, valid.then_some([1.5, 0.0, 0.0]));
            jumps += ev
                .iter()
                .filter(|e| {
                    matches!(e, NavEvent::Warning { warning, .. }
                    if matches!(warning, crate::nav::NavWarning::PositionJump { .. }))
                })
                .count();
            sols.push(*nav.solution().unwrap());
        }
        (sols, jumps)
    };
    let ell = Ellipsoid::WGS84;
    let p = |s: &crate::nav::NavSolution| GeoPoint::from_degrees(s.lat_deg, s.lon_deg);
    let (at_once, jumps_at_once) = run(0.0);
    let (blended, jumps_blended) = run(10.0);
    // Lock returns at sample 225: the coasted track went on east, the
    // bridge turns it north — a correction of tens of metres.
    let correction_m = ell.distance_m(p(&at_once[225]), p(&blended[225]));
    assert!(correction_m > 20.0, "{correction_m}");
    assert_eq!(jumps_at_once, 1, "published at once: one announced jump");
    assert_eq!(jumps_blended, 0, "blended: no jump");
    assert_eq!(
        blended.last().unwrap().reset_counter,
        at_once.last().unwrap().reset_counter - 1
    );
    for w in blended.windows(2) {
        let step_m = ell.distance_m(p(&w[0]), p(&w[1]));
        assert!(
            step_m <= w[1].horizontal_sigma_m,
            "{step_m} > σ {}",
            w[1].horizontal_sigma_m
        );
    }
    // σ covers the offset not yet applied.
    for i in 225..275 {
        let off_m = ell.distance_m(p(&at_once[i]), p(&blended[i]));
        assert!(blended[i].horizontal_sigma_m >= off_m, "{i}");
    }
    // 10 s (50 samples) later the published position is the bridged one.
    for i in 276..400 {
        assert!(ell.distance_m(p(&at_once[i]), p(&blended[i])) < 1e-6, "{i}");
    }
}

/// The `run_mission` world flown pitched and rolled (heading-sensor
/// roll/pitch on every heading sample, the DVL measuring in the
/// tilted body frame): the surface leg rolls ±3° in waves, the dive
/// pitches −4° trim with ±15° transitions.
fn pitched_world() -> World {
    use crate::nav::level::{unlevel_to_frd, Attitude};
    let mut w = World::new();
    w.run(400.0, 1.5, 0.0, true);
    w.depth_m = 10.0;
    w.run(600.0, 1.5, 0.15, false);
    w.run(400.0, 1.5, 0.0, false);
    w.depth_m = 0.0;
    w.run(30.0, 0.5, 0.0, true);
    let surface_end_us = 1_000_000 + 400 * 1_000_000;
    let dive_end_us = surface_end_us + 1000 * 1_000_000;
    let attitude_deg = |t_us: u64| -> (f64, f64) {
        let t = t_us as f64 * 1e-6;
        if t_us <= surface_end_us || t_us > dive_end_us {
            (
                3.0 * (t / 6.0 * std::f64::consts::TAU).sin(),
                1.5 * (t / 5.0 * std::f64::consts::TAU).cos(),
            )
        } else {
            let into = (t_us - surface_end_us) as f64 * 1e-6;
            let transition = 15.0 * (-into / 30.0).exp();
            (
                0.5 * (t / 9.0).sin(),
                -4.0 - transition + 2.0 * (t / 40.0).sin(),
            )
        }
    };
    for i in w.inputs.iter_mut() {
        match i {
            Input::Heading(h) => {
                let (r, p) = attitude_deg(h.time_us);
                h.roll_deg = Some(r);
                h.pitch_deg = Some(p);
            }
            Input::Dvl(d) => {
                let (r, p) = attitude_deg(d.time_us);
                d.velocity_frd_m_s =
                    unlevel_to_frd(d.velocity_frd_m_s, Attitude::from_degrees(r, p));
            }
            _ => {}
        }
    }
    w
}

fn dive_error(events: &[NavEvent]) -> f64 {
    events
        .iter()
        .filter_map(|e| match e {
            NavEvent::OriginReset {
                dr_error_m: Some(x),
                ..
            } => Some(*x),
            _ => None,
        })
        .next()
        .unwrap()
}

#[test]
fn pitched_and_rolled_vehicle_is_levelled_and_calibrates_exactly() {
    let w = pitched_world();
    let run = |source| {
        let mut nav = Navigator::new(NavConfig {
            attitude_source: source,
            ..NavConfig::default()
        })
        .unwrap();
        let mut events = Vec::new();
        for i in &w.inputs {
            events.extend(nav.push(i));
        }
        (events, nav)
    };
    let (ev3, nav3) = run(crate::nav::AttitudeSource::Auto);
    let cal = nav3.calibration();
    assert!((cal.k - K_TRUE).abs() < 0.002, "k {}", cal.k);
    assert!(
        (cal.beta_deg - BETA_TRUE_DEG).abs() < 0.1,
        "β {}",
        cal.beta_deg
    );
    let err3 = dive_error(&ev3);
    assert!(err3 < 3.0, "3-D dive error {err3}");
    assert!(ev3.iter().any(|e| matches!(
        e,
        NavEvent::Warning {
            warning: crate::nav::NavWarning::AttitudeSource {
                source: crate::nav::level::AttitudeUsed::HeadingSensor
            },
            ..
        }
    )));
    // The same samples, attitude ignored (2-D eq. 5): k absorbs the
    // wrong thing and the dive under-reads its distance.
    let (ev2, _) = run(crate::nav::AttitudeSource::Level);
    let err2 = dive_error(&ev2);
    assert!(err2 > 10.0 * err3 && err2 > 2.0, "2-D {err2} vs 3-D {err3}");
    // The down velocity is the levelled one: ~0 for a vehicle that
    // flies level over ground with its nose down.
    let s = nav3.solution().unwrap();
    assert!(
        s.velocity_ned_m_s[2].abs() < 0.05,
        "{:?}",
        s.velocity_ned_m_s
    );
}

fn push_pair(nav: &mut Navigator, t: u64, att: Option<(f64, f64)>) -> Vec<NavEvent> {
    let mut ev = nav.push(&Input::Heading(HeadingSample {
        time_us: t,
        heading_deg: 0.0,
        roll_deg: None,
        pitch_deg: None,
        valid: true,
    }));
    if let Some((r, p)) = att {
        ev.extend(nav.push(&Input::Attitude(crate::sample::AttitudeSample {
            time_us: t,
            roll_deg: r,
            pitch_deg: p,
        })));
    }
    ev.extend(nav.push(&Input::Dvl(DvlSample {
        time_us: t,
        velocity_frd_m_s: [1.0, 0.0, 0.0],
        valid: true,
        fom_m_s: None,
        covariance_frd: None,
        altitude_m: None,
        device_time_of_validity_us: None,
    })));
    ev
}

fn has(ev: &[NavEvent], want: crate::nav::NavWarning) -> bool {
    ev.iter()
        .any(|e| matches!(e, NavEvent::Warning { warning, .. } if *warning == want))
}

#[test]
fn autopilot_attitude_levels_and_stale_attitude_is_never_bridged() {
    use crate::nav::NavWarning as W;
    let mut nav = Navigator::new(NavConfig {
        attitude_source: crate::nav::AttitudeSource::Autopilot,
        ..NavConfig::default()
    })
    .unwrap();
    nav.set_origin(0, 10.0, 10.0, 1.0);
    let ev = push_pair(&mut nav, 100_000, Some((0.0, 30.0)));
    assert!(has(
        &ev,
        W::AttitudeSource {
            source: crate::nav::level::AttitudeUsed::Autopilot
        }
    ));
    let s = nav.solution().unwrap();
    assert!(s.velocity_valid);
    assert!((s.velocity_ned_m_s[0] - 30f64.to_radians().cos()).abs() < 1e-9);
    assert!((s.velocity_ned_m_s[2] + 0.5).abs() < 1e-9, "climbing");
    assert!((s.pitch_deg.unwrap() - 30.0).abs() < 1e-9);
    // Attitude stops: within heading_max_age_ms (500 ms) the nearest is
    // used, beyond it the velocity is refused, with a warning.
    push_pair(&mut nav, 400_000, None);
    assert!(nav.solution().unwrap().velocity_valid);
    let before = nav.rejected_dvl();
    let ev = push_pair(&mut nav, 800_000, None);
    assert!(has(&ev, W::DvlVelocityWithoutAttitude), "{ev:?}");
    assert!(!nav.solution().unwrap().velocity_valid);
    assert_eq!(nav.rejected_dvl(), before + 1);
    // Back after a 3 s hole: the hole itself is not interpolated across.
    push_pair(&mut nav, 3_800_000, Some((0.0, 0.0)));
    assert!(nav.att_autopilot.at(2_000_000).is_none());
    assert!(nav.solution().unwrap().velocity_valid);
}

#[test]
fn pitch_beyond_80_deg_is_refused_and_counted() {
    use crate::nav::NavWarning as W;
    let mut nav = Navigator::new(NavConfig::default()).unwrap();
    nav.set_origin(0, 10.0, 10.0, 1.0);
    push_pair(&mut nav, 100_000, Some((0.0, 10.0)));
    assert!(nav.solution().unwrap().velocity_valid);
    let ev = push_pair(&mut nav, 200_000, Some((0.0, 85.0)));
    assert!(ev.iter().any(|e| matches!(
        e,
        NavEvent::Warning { warning: W::AttitudeOutOfRange { pitch_deg }, .. } if (*pitch_deg - 85.0).abs() < 1e-9
    )), "{ev:?}");
    assert!(!nav.solution().unwrap().velocity_valid);
    assert_eq!(nav.rejected_dvl(), 1);
    push_pair(&mut nav, 300_000, Some((0.0, -79.0)));
    assert!(nav.solution().unwrap().velocity_valid);
}

#[test]
fn auto_warns_once_when_level_then_takes_the_autopilot() {
    use crate::nav::NavWarning as W;
    let mut nav = Navigator::new(NavConfig::default()).unwrap();
    nav.set_origin(0, 10.0, 10.0, 1.0);
    let level = W::AttitudeSource {
        source: crate::nav::level::AttitudeUsed::Level,
    };
    let mut n_level = 0;
    for i in 1..20u64 {
        let ev = push_pair(&mut nav, i * 100_000, None);
        n_level += usize::from(has(&ev, level.clone()));
        assert!(nav.solution().unwrap().velocity_valid);
    }
    assert_eq!(n_level, 1, "one warning");
    let ev = push_pair(&mut nav, 2_000_000, Some((2.0, -4.0)));
    assert!(has(
        &ev,
        W::AttitudeSource {
            source: crate::nav::level::AttitudeUsed::Autopilot
        }
    ));
    // Configured level: never a warning about it.
    let mut nav = Navigator::new(NavConfig {
        attitude_source: crate::nav::AttitudeSource::Level,
        ..NavConfig::default()
    })
    .unwrap();
    nav.set_origin(0, 10.0, 10.0, 1.0);
    let ev = push_pair(&mut nav, 100_000, Some((0.0, 30.0)));
    assert!(!ev.iter().any(|e| matches!(
        e,
        NavEvent::Warning {
            warning: W::AttitudeSource { .. },
            ..
        }
    )));
    assert!((nav.solution().unwrap().velocity_ned_m_s[0] - 1.0).abs() < 1e-12);
}
