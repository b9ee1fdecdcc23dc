//! The [`Bridge`]'s tests through its public face (attitude rules, the
//! restored calibration, resume, the outputs' tick), and the fixtures the
//! child modules' tests share. Split from `bridge.rs`.

use super::*;
use crate::link::dialect::reckon;

pub(super) fn bridge_cfg(text: &str) -> BridgeConfig {
    BridgeConfig::from(&Config::from_toml(text, "t").unwrap())
}

pub(super) const CFG: &str = r#"
[mavlink]
url = "udpout:127.0.0.1:14550"
[dvl]
path = "/dev/null"
protocol = "wl-serial"
[heading]
path = "/dev/zero"
protocol = "nmea"
[outputs.gps_input]
enabled = true
"#;

#[test]
fn persisted_calibration_is_installed_at_start() {
    let cfg = bridge_cfg(CFG);
    let cal = CalibrationState {
        k: 1.021,
        beta_deg: -0.8,
        k_sigma: 0.001,
        beta_sigma_deg: 0.05,
        baselines: 4,
    };
    let b = Bridge::new(&cfg, Some(cal)).unwrap();
    assert_eq!(b.navigator().calibration(), cal);
    let fresh = Bridge::new(&cfg, None).unwrap();
    assert_eq!(fresh.navigator().calibration().k, cfg.nav.calibration.k);
}

#[test]
fn attitude_heading_is_used_only_as_configured() {
    use crate::link::dialect::apm;
    let att = |t: u64| LinkEvent::Frame {
        time_us: t,
        header: mavlink::MavHeader {
            system_id: 1,
            component_id: 1,
            sequence: 0,
        },
        msg: AnyMessage::Apm(apm::MavMessage::ATTITUDE(apm::ATTITUDE_DATA {
            yaw: 1.0,
            ..Default::default()
        })),
        raw: Vec::new(),
    };
    for (mode, serial_heading, used) in [
        (AttitudeHeading::Off, false, false),
        (AttitudeHeading::Always, true, true),
        (AttitudeHeading::Fallback, false, true),
        (AttitudeHeading::Fallback, true, false),
    ] {
        let mut cfg = bridge_cfg(CFG);
        cfg.mavlink.attitude_heading = mode;
        let mut b = Bridge::new(&cfg, None).unwrap();
        let mut out = Vec::new();
        if serial_heading {
            b.on_sensor(
                Decoded::Heading(crate::sample::HeadingSample {
                    time_us: 1_000_000,
                    heading_deg: 10.0,
                    roll_deg: None,
                    pitch_deg: None,
                    valid: true,
                }),
                &mut out,
            );
        }
        b.on_link(att(1_500_000), &mut out);
        assert_eq!(b.stats.autopilot_frames, 1);
        assert_eq!(
            b.stats.attitude_headings, used as u64,
            "{mode:?} serial={serial_heading}"
        );
        // A stale serial heading (> 1 s) lets the fallback take over.
        if mode == AttitudeHeading::Fallback && serial_heading {
            b.on_link(att(2_600_000), &mut out);
            assert_eq!(b.stats.attitude_headings, 1);
        }
    }
}

#[test]
fn attitude_roll_pitch_reach_the_navigator_whatever_the_heading_rule() {
    use crate::link::dialect::apm;
    for mode in [
        AttitudeHeading::Off,
        AttitudeHeading::Always,
        AttitudeHeading::Fallback,
    ] {
        let mut cfg = bridge_cfg(CFG);
        cfg.mavlink.attitude_heading = mode;
        let mut b = Bridge::new(&cfg, None).unwrap();
        let mut out = Vec::new();
        b.on_link(
            LinkEvent::Frame {
                time_us: 1_000_000,
                header: mavlink::MavHeader {
                    system_id: 1,
                    component_id: 1,
                    sequence: 0,
                },
                msg: AnyMessage::Apm(apm::MavMessage::ATTITUDE(apm::ATTITUDE_DATA {
                    roll: 0.05,
                    pitch: -0.2,
                    yaw: 1.0,
                    ..Default::default()
                })),
                raw: Vec::new(),
            },
            &mut out,
        );
        assert_eq!(b.stats.inputs.attitude, 1, "{mode:?}");
        let used = u64::from(mode != AttitudeHeading::Off);
        assert_eq!(b.stats.inputs.heading, used, "{mode:?}");
    }
}

/// The STATUSTEXT in `out`, chunks joined as a ground station joins them.
pub(super) fn texts(out: &[Action]) -> Vec<String> {
    let mut joiner = outbound::StatustextJoiner::default();
    out.iter()
        .filter_map(|a| match a {
            Action::Send(AnyMessage::Apm(crate::link::dialect::apm::MavMessage::STATUSTEXT(s))) => {
                joiner.push(s)
            }
            _ => None,
        })
        .collect()
}

pub(super) fn vehicle_found(b: &mut Bridge, t: u64, out: &mut Vec<Action>) {
    b.on_link(
        LinkEvent::Protocol {
            time_us: t,
            event: ProtocolEvent::VehicleFound(crate::link::protocol::Vehicle {
                system_id: 1,
                component_id: 1,
                autopilot: crate::link::dialect::apm::MavAutopilot::MAV_AUTOPILOT_ARDUPILOTMEGA,
            }),
        },
        out,
    );
}

const UNIX0_US: u64 = 1_765_000_000_000_000;

fn saved(age_s: f64, surface_state: SurfaceState) -> PersistedNav {
    PersistedNav {
        unix_time_us: UNIX0_US - (age_s * 1e6) as u64,
        lat_deg: -36.8,
        lon_deg: 174.7,
        horizontal_sigma_m: 2.0,
        surface_state,
        reset_counter: 3,
    }
}

/// A bridge started at host time 1 s (UTC `UNIX0_US` at 0 s) with the
/// persisted state `p`, then the vehicle, a depth of `depth_m` at 2 s and
/// a few heading and DVL samples.
fn restart(
    p: PersistedNav,
    depth_m: f64,
    depth_source: Option<crate::link::config::DepthSource>,
) -> (Bridge, Vec<Action>) {
    let mut cfg = bridge_cfg(CFG);
    if let Some(d) = depth_source {
        cfg.mavlink.depth_source = d;
    }
    let mut b = Bridge::new(&cfg, None).unwrap();
    let mut out = Vec::new();
    b.start(1_000_000, Some(UNIX0_US + 1_000_000), Some(p), &mut out);
    vehicle_found(&mut b, 1_500_000, &mut out);
    b.push(
        &Input::Depth(crate::sample::DepthSample {
            time_us: 2_000_000,
            depth_m,
        }),
        &mut out,
    );
    push_still(&mut b, 5, &mut out);
    (b, out)
}

/// `n` heading and DVL samples of a vehicle standing still, 0.2 s apart
/// from 2.1 s.
fn push_still(b: &mut Bridge, n: u64, out: &mut Vec<Action>) {
    for i in 0..n {
        let t = 2_100_000 + i * 200_000;
        b.push(
            &Input::Heading(crate::sample::HeadingSample {
                time_us: t,
                heading_deg: 90.0,
                roll_deg: None,
                pitch_deg: None,
                valid: true,
            }),
            out,
        );
        b.push(
            &Input::Dvl(crate::sample::DvlSample {
                time_us: t + 1,
                velocity_frd_m_s: [0.0, 0.0, 0.0],
                valid: true,
                fom_m_s: None,
                covariance_frd: None,
                altitude_m: Some(5.0),
                device_time_of_validity_us: None,
            }),
            out,
        );
    }
}

#[test]
fn a_recent_submerged_state_is_resumed_at_the_first_depth_with_sigma_grown_by_the_outage() {
    let (mut b, mut out) = restart(saved(29.0, SurfaceState::Submerged), 10.0, None);
    // The outputs' clock ticks at the latest solution's time.
    let t_last = b.navigator().solution().unwrap().time_us;
    b.on_output_tick(t_last, &mut out);
    // Outage in UTC: saved 29 s before host time 0, resumed at 2 s.
    let resume: Vec<&reckon::RECKON_RESUME_DATA> = out
        .iter()
        .filter_map(|a| match a {
            Action::Log {
                msg: AnyMessage::Reckon(reckon::MavMessage::RECKON_RESUME(m)),
                ..
            } => Some(m),
            _ => None,
        })
        .collect();
    assert_eq!(resume.len(), 1);
    assert_eq!(resume[0].time_usec, 2_000_000);
    assert!((resume[0].outage - 31.0).abs() < 1e-3, "{:?}", resume[0]);
    assert!(texts(&out)
        .iter()
        .any(|t| t == "reckon: position resumed after 31 s, sigma 31 m"));
    let sol = b
        .navigator()
        .solution()
        .expect("no solution after the resume");
    assert!((sol.lat_deg + 36.8).abs() < 1e-9 && (sol.lon_deg - 174.7).abs() < 1e-9);
    let expect = 2.0f64.hypot(31.0);
    assert!(
        sol.horizontal_sigma_m >= expect && sol.horizontal_sigma_m < expect + 0.5,
        "σ {}",
        sol.horizontal_sigma_m
    );
    assert_eq!(sol.reset_counter, 4);
    // GPS_INPUT continues, honestly degraded.
    assert!(out.iter().any(|a| matches!(
        a,
        Action::Send(AnyMessage::Apm(crate::link::dialect::apm::MavMessage::GPS_INPUT(g)))
            if g.horiz_accuracy >= 31.0
    )));
    // The persisted state now carries on from it.
    let p = b.persisted_nav().unwrap();
    assert_eq!(p.reset_counter, 4);
    assert_eq!(p.surface_state, SurfaceState::Submerged);
}

#[test]
fn no_resume_from_an_old_state_at_the_surface_or_when_surfaced_and_the_gcs_is_told_why() {
    for (p, depth_m, why) in [
        (
            saved(200.0, SurfaceState::Submerged),
            10.0,
            "reckon: no resume: state 201 s old, max 120 s",
        ),
        (
            saved(10.0, SurfaceState::SurfacedGoodFix),
            10.0,
            "reckon: no resume: saved at the surface",
        ),
        (
            saved(10.0, SurfaceState::Submerged),
            0.2,
            "reckon: no resume: vehicle at the surface",
        ),
    ] {
        let (b, out) = restart(p, depth_m, None);
        assert!(texts(&out).iter().any(|t| t == why), "{:?}", texts(&out));
        assert!(!b.resume_pending());
        assert!(b.navigator().solution().is_none());
        assert!(!out.iter().any(|a| matches!(
            a,
            Action::Log {
                msg: AnyMessage::Reckon(reckon::MavMessage::RECKON_RESUME(_)),
                ..
            }
        )));
    }
}

#[test]
fn without_a_depth_source_nothing_is_resumed_and_nothing_waits() {
    let (b, out) = restart(
        saved(10.0, SurfaceState::Submerged),
        10.0,
        Some(crate::link::config::DepthSource::None),
    );
    assert!(
        !b.resume_pending(),
        "the state file would never be written again"
    );
    assert!(texts(&out)
        .iter()
        .any(|t| t == "reckon: no resume: no depth source"));
    assert!(b.navigator().solution().is_none());
}

#[test]
fn with_the_dvl_silent_degrade_sends_the_held_position_with_a_growing_sigma_and_stop_sends_nothing()
{
    use crate::link::dialect::apm::{GpsFixType, MavMessage};
    let gps_inputs = |out: &[Action]| -> Vec<(f32, GpsFixType, u16, i32)> {
        out.iter()
            .filter_map(|a| match a {
                Action::Send(AnyMessage::Apm(MavMessage::GPS_INPUT(g))) => {
                    Some((g.horiz_accuracy, g.fix_type, g.ignore_flags.bits(), g.lat))
                }
                _ => None,
            })
            .collect()
    };
    for mode in [OnDvlSilent::Stop, OnDvlSilent::Degrade] {
        let mut cfg = bridge_cfg(CFG);
        cfg.outputs.gps_input.on_dvl_silent = mode;
        // A resumed submerged state gives a solution (σ 2.0, then DVL at 2–2.9 s).
        let mut b = Bridge::new(&cfg, None).unwrap();
        let mut out = Vec::new();
        b.start(
            1_000_000,
            Some(UNIX0_US + 1_000_000),
            Some(saved(0.0, SurfaceState::Submerged)),
            &mut out,
        );
        b.push(
            &Input::Depth(crate::sample::DepthSample {
                time_us: 2_000_000,
                depth_m: 10.0,
            }),
            &mut out,
        );
        push_still(&mut b, 3, &mut out);
        let last = *b.navigator().solution().unwrap();
        let solutions_before = b.stats.solutions;
        out.clear();
        // Within the DVL gap tolerance (2 s): nothing either way.
        b.on_output_tick(last.time_us + 1_500_000, &mut out);
        assert!(gps_inputs(&out).is_empty());
        let ticks = [4.0, 10.0, 40.0];
        for dt in ticks {
            b.on_output_tick(last.time_us + (dt * 1e6) as u64, &mut out);
        }
        let sent = gps_inputs(&out);
        assert_eq!(b.stats.solutions, solutions_before, "navigation changed");
        assert_eq!(*b.navigator().solution().unwrap(), last);
        match mode {
            OnDvlSilent::Stop => {
                assert!(!b.degrades_on_dvl_silence());
                assert!(sent.is_empty(), "{sent:?}");
            }
            OnDvlSilent::Degrade => {
                assert_eq!(sent.len(), 3, "{sent:?}");
                for ((acc, _, flags, lat), dt) in sent.iter().zip(ticks) {
                    let expect = last.horizontal_sigma_m + dt;
                    assert!(
                        (*acc as f64 - expect).abs() < 1e-3,
                        "σ {acc}, expected {expect}"
                    );
                    assert_eq!(flags & (8 | 16 | 32), 8 | 16 | 32, "velocity not ignored");
                    assert_eq!(*lat, outbound::deg_e7(last.lat_deg).unwrap());
                }
                // The fix type falls as configured (3 → 2 → none).
                assert_eq!(sent[0].1, GpsFixType::GPS_FIX_TYPE_2D_FIX);
                assert_eq!(sent[1].1, GpsFixType::GPS_FIX_TYPE_2D_FIX);
                assert_eq!(sent[2].1, GpsFixType::GPS_FIX_TYPE_NO_FIX);
            }
        }
    }
}
