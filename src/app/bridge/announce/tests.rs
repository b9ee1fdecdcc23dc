//! The announcements' tests (split from `announce.rs`).
use super::*;
use crate::app::bridge::tests::{bridge_cfg, texts, vehicle_found, CFG};
use crate::nav::CalibrationState;

#[test]
fn sensor_ports_going_silent_and_back_are_announced_once() {
    let cfg = bridge_cfg(CFG);
    let mut b = Bridge::new(&cfg, None).unwrap();
    let mut out = Vec::new();
    for s in [
        PortState::Opening,
        PortState::Open,
        PortState::Receiving,
        PortState::Silent,
        PortState::Silent,
        PortState::Receiving,
        PortState::Disconnected,
        PortState::Opening,
        PortState::Disconnected,
        PortState::Open,
        PortState::Receiving,
    ] {
        b.on_port_state("DVL", s, &mut out);
    }
    let texts: Vec<String> = out
        .iter()
        .filter_map(|a| match a {
            Action::Send(AnyMessage::Apm(crate::link::dialect::apm::MavMessage::STATUSTEXT(s))) => {
                Some(s.text.to_str().unwrap().to_string())
            }
            _ => None,
        })
        .collect();
    assert_eq!(
        texts,
        [
            "reckon: no valid DVL sample",
            "reckon: DVL receiving again",
            "reckon: DVL disconnected",
            "reckon: DVL receiving again"
        ]
    );
    assert_eq!(b.stats.announce.episodes.sensor_port.announced, 2);
}

#[test]
fn a_port_without_valid_samples_inside_a_dvl_gap_is_not_announced_again() {
    // The DVL sends frames without bottom lock: the gap says it; the
    // port's "no valid sample" (and its recovery) would say it twice.
    let cfg = bridge_cfg(CFG);
    let mut b = Bridge::new(&cfg, None).unwrap();
    let mut out = Vec::new();
    let lost = NavEvent::Warning {
        time_us: 1_000_000,
        warning: crate::nav::NavWarning::BottomLockLost,
    };
    b.on_nav_event(&lost, &mut out);
    b.on_port_state("DVL", PortState::Receiving, &mut out);
    b.on_port_state("DVL", PortState::Silent, &mut out);
    b.on_port_state("DVL", PortState::Receiving, &mut out);
    assert!(texts(&out).is_empty(), "{:?}", texts(&out));
    assert_eq!(b.stats.announce.episodes.sensor_port.not_announced, 1);
}

#[test]
fn every_text_passes_one_rate_limit_and_what_it_holds_back_is_counted() {
    let mut cfg = bridge_cfg(CFG);
    cfg.outputs.announce.statustext_per_minute = 6.0;
    cfg.outputs.announce.statustext_burst = 3;
    let mut b = Bridge::new(&cfg, None).unwrap();
    b.keep_events(true);
    let mut out = Vec::new();
    use crate::nav::NavWarning;
    // Navigator warnings of two kinds and a bridge text share the bucket.
    let w = |t: u64, warning: NavWarning| NavEvent::Warning {
        time_us: t,
        warning,
    };
    let glitch = || NavWarning::GpsFixGlitch {
        lat_deg: 1.0,
        lon_deg: 2.0,
    };
    let deviation = || NavWarning::PositionJump {
        distance_m: 3.0,
        sigma_m: 1.0,
        reset_counter: 1,
    };
    b.on_nav_event(&w(0, glitch()), &mut out);
    b.on_nav_event(&w(0, NavWarning::DvlVelocityAbsurd), &mut out);
    // The same kind again within 10 s: held, no token spent.
    b.on_nav_event(&w(0, glitch()), &mut out);
    b.on_recorder_dropped(5, &mut out);
    b.on_nav_event(&w(0, deviation()), &mut out);
    // The bucket (3) is empty: another kind is held too.
    b.on_nav_event(
        &w(0, NavWarning::DvlGapNotBridged { gap_s: 70.0 }),
        &mut out,
    );
    // A DVL edge is an episode, not a text: neither sent nor held.
    assert_eq!(texts(&out).len(), 3, "{:?}", texts(&out));
    assert_eq!(b.stats.announce.statustext_sent, 3);
    assert_eq!(b.stats.announce.statustext_held_back, 2);
    // 6 a minute: 10 s later one more goes.
    b.see_time(10_500_000);
    b.on_nav_event(&w(10_500_000, glitch()), &mut out);
    assert_eq!(texts(&out).len(), 4);
    // The page sees every one, held back or not.
    let kept: Vec<bool> = b.drain_announcements().map(|a| a.sent).collect();
    assert_eq!(kept, [true, false, true, true, false, true]);
}

/// Every navigator warning, with worst-case numbers. The `match` has
/// no wildcard: a new warning does not compile until it is listed.
/// Long by design: one entry per warning, then the exhaustive match.
fn every_warning() -> Vec<crate::nav::NavWarning> {
    use crate::nav::calib::{BaselineKind, CalibError};
    use crate::nav::deviation::DeviationRefusal;
    use crate::nav::level::AttitudeUsed;
    use crate::nav::NavWarning as W;
    let big = 99_999.9;
    let all = vec![
        W::NoHeadingAtDvlTime,
        W::DvlVelocityValidAgain,
        W::BottomLockLost,
        W::DvlVelocityAbsurd,
        W::DvlVelocityWithoutHeading,
        W::DeadReckoningStepRefused {
            reason: crate::geo::GeoError::NearPole {
                lat_deg: -89.999999,
            }
            .to_string(),
        },
        W::DvlGapNotBridged { gap_s: 86_400.0 },
        W::GpsFixFarFromDeadReckoning {
            distance_m: big,
            limit_m: big,
        },
        W::DeadReckoningDrifted {
            fixes: usize::MAX,
            distance_m: big,
        },
        W::GpsFixGlitch {
            lat_deg: -89.123456789,
            lon_deg: -179.123456789,
        },
        W::DiveBaselineDiscarded {
            bridge_max_s: 3600.0,
        },
        W::BaselineTooShort {
            kind: BaselineKind::SurfaceLeg,
            net_m: big,
            min_m: big,
        },
        W::NotReidentified {
            kind: BaselineKind::SurfaceLeg,
            error: CalibError::TooShort {
                net_m: big,
                min_m: big,
            },
        },
        W::DeviationAdopted {
            harmonics: u8::MAX,
            baselines: u32::MAX,
            max_departure_deg: -179.99,
        },
        W::DeviationRefused {
            error: DeviationRefusal::Degenerate { term: "c2".into() },
            kept_model: true,
        },
        W::DeviationRefused {
            error: DeviationRefusal::Coverage {
                term: "s2".into(),
                worst_sigma_deg: big,
                max_sigma_deg: big,
            },
            kept_model: false,
        },
        W::PositionJump {
            distance_m: big,
            sigma_m: big,
            reset_counter: u8::MAX,
        },
        W::AttitudeSource {
            source: AttitudeUsed::HeadingSensor,
        },
        W::AttitudeSource {
            source: AttitudeUsed::Level,
        },
        W::DvlVelocityWithoutAttitude,
        W::AttitudeOutOfRange { pitch_deg: -179.99 },
    ];
    for w in &all {
        match w {
            W::NoHeadingAtDvlTime
            | W::DvlVelocityValidAgain
            | W::BottomLockLost
            | W::DvlVelocityAbsurd
            | W::DvlVelocityWithoutHeading
            | W::DeadReckoningStepRefused { .. }
            | W::DvlGapNotBridged { .. }
            | W::GpsFixFarFromDeadReckoning { .. }
            | W::DeadReckoningDrifted { .. }
            | W::GpsFixGlitch { .. }
            | W::DiveBaselineDiscarded { .. }
            | W::BaselineTooShort { .. }
            | W::NotReidentified { .. }
            | W::DeviationAdopted { .. }
            | W::DeviationRefused { .. }
            | W::PositionJump { .. }
            | W::AttitudeSource { .. }
            | W::DvlVelocityWithoutAttitude
            | W::AttitudeOutOfRange { .. } => {}
        }
    }
    all
}

/// Long by design: the bridge made to say every text it can, then every
/// frame checked, in one place so that no text escapes the check.
#[test]
fn every_statustext_reckon_can_send_is_ascii_and_whole() {
    use crate::link::dialect::apm::{MavMessage, STATUSTEXT_DATA};
    use crate::link::outbound::{STATUSTEXT_CHUNK_BYTES, STATUSTEXT_MAX_CHUNKS};
    use crate::nav::{NavWarning, SurfaceState};
    // Given: a bridge with a limit that holds nothing back, made to say
    // everything it can say, with worst-case numbers.
    let mut cfg = bridge_cfg(CFG);
    cfg.outputs.announce.statustext_burst = 100;
    cfg.outputs.vision_position_delta.enabled = true;
    cfg.outputs.vision_speed_estimate.enabled = true;
    cfg.outputs.vision_position_estimate.enabled = true;
    cfg.outputs.global_vision_position_estimate.enabled = true;
    cfg.outputs.odometry.enabled = true;
    let mut b = Bridge::new(&cfg, None).unwrap();
    b.start_note = Some("no resume: state 31536000 s old, max 31536000 s".into());
    let mut out = Vec::new();
    vehicle_found(&mut b, 1, &mut out);
    let t = u64::MAX / 4;
    b.see_time(t);
    let origin = |dr_error_m| NavEvent::OriginReset {
        time_us: t,
        lat_deg: -89.123456,
        lon_deg: -179.123456,
        reset_counter: u8::MAX,
        dr_error_m,
        distance_m: 9_999_999.0,
    };
    b.on_nav_event(&origin(None), &mut out);
    b.on_nav_event(&origin(Some(9_999_999.9)), &mut out);
    for state in [
        SurfaceState::Unknown,
        SurfaceState::Submerged,
        SurfaceState::Surfaced,
        SurfaceState::SurfacedGoodFix,
    ] {
        b.on_nav_event(&NavEvent::SurfaceState { time_us: t, state }, &mut out);
    }
    for adopted in [true, false] {
        b.on_nav_event(
            &NavEvent::Calibration {
                time_us: t,
                estimate: CalibrationState {
                    k: -1.23456789,
                    beta_deg: -179.999,
                    k_sigma: 1.0,
                    beta_sigma_deg: 1.0,
                    baselines: u32::MAX,
                },
                adopted,
                reason: "why".into(),
            },
            &mut out,
        );
    }
    for w in every_warning() {
        // 11 s apart: a kind repeating within 10 s is held back.
        b.see_time(b.now_us + 11_000_000);
        let ev = NavEvent::Warning {
            time_us: b.now_us,
            warning: w,
        };
        b.on_nav_event(&ev, &mut out);
    }
    // Every episode kind, a day long: start and end.
    for w in [
        NavWarning::BottomLockLost,
        NavWarning::DvlVelocityAbsurd,
        NavWarning::DvlVelocityWithoutHeading,
        NavWarning::DvlVelocityWithoutAttitude,
    ] {
        let t0 = b.now_us;
        // (The edges among `every_warning` left a gap open: start afresh.)
        b.dvl_gap = None;
        b.on_nav_event(
            &NavEvent::Warning {
                time_us: t0,
                warning: w,
            },
            &mut out,
        );
        if let Some(g) = b.dvl_gap.as_mut() {
            g.coasted_m = 9_999_999.9;
            g.sigma_before_m = Some(0.0);
            g.sigma_max_m = Some(9_999_999.9);
        }
        b.see_time(t0 + 86_400_000_000);
        b.check_dvl_gap(&mut out);
        let back = NavEvent::Warning {
            time_us: b.now_us,
            warning: NavWarning::DvlVelocityValidAgain,
        };
        b.on_nav_event(&back, &mut out);
    }
    for s in [
        PortState::Receiving,
        PortState::Silent,
        PortState::Receiving,
        PortState::Disconnected,
        PortState::Receiving,
    ] {
        b.on_port_state("heading", s, &mut out);
    }
    b.on_recorder_dropped(u64::MAX, &mut out);
    for yielding in [true, false] {
        let (_, text) = handover_texts(yielding);
        b.text(&mut out, MavSeverity::MAV_SEVERITY_INFO, text.into());
    }
    // Then: every frame ASCII within 50 bytes; a longer text in chunks
    // as the MAVLink spec reassembles them, none cut.
    let frames: Vec<STATUSTEXT_DATA> = out
        .iter()
        .filter_map(|a| match a {
            Action::Send(AnyMessage::Apm(MavMessage::STATUSTEXT(s))) => Some(s.clone()),
            _ => None,
        })
        .collect();
    let mut whole = Vec::new();
    let mut i = 0;
    while i < frames.len() {
        let f = &frames[i];
        let len = |s: &STATUSTEXT_DATA| {
            let raw = s.text.as_slice();
            raw.iter().position(|c| *c == 0).unwrap_or(raw.len())
        };
        let mut text = String::new();
        if f.id == 0 {
            text.push_str(std::str::from_utf8(&f.text.as_slice()[..len(f)]).unwrap());
            i += 1;
        } else {
            let mut seq = 0u8;
            loop {
                let c = &frames[i];
                assert_eq!((c.id, c.chunk_seq), (f.id, seq), "chunk order: {c:?}");
                text.push_str(std::str::from_utf8(&c.text.as_slice()[..len(c)]).unwrap());
                i += 1;
                if len(c) < STATUSTEXT_CHUNK_BYTES {
                    break;
                }
                seq += 1;
            }
            assert!(
                text.len() > STATUSTEXT_CHUNK_BYTES,
                "chunked yet short: {text}"
            );
        }
        assert!(text.is_ascii(), "{text}");
        assert!(
            text.len() < STATUSTEXT_CHUNK_BYTES * STATUSTEXT_MAX_CHUNKS - 3,
            "cut: {text}"
        );
        whole.push(text);
    }
    // Everything was said (nothing held back) and said once.
    assert_eq!(b.stats.announce.statustext_held_back, 0);
    assert_eq!(whole.len() as u64, b.stats.announce.statustext_sent);
    let ids: Vec<u16> = frames.iter().filter(|f| f.id != 0).map(|f| f.id).collect();
    assert!(ids.windows(2).all(|w| w[0] <= w[1]), "ids reused: {ids:?}");
    for want in [
        "reckon: v",
        "no resume",
        "origin set",
        "origin reset",
        "surfaced with a good GPS fix",
        "cal adopted",
        "cal kept old",
        "GPS fix rejected as a glitch",
        "deviation refused",
        "DVL bottom lock lost",
        "DVL bottom lock back after 86400.0 s: coasted 10000000 m, sigma +9999999.9 m",
        "DVL velocity unusable: no heading",
        "DVL velocity unusable: no roll/pitch",
        "DVL velocity absurd",
        "no valid heading sample",
        "heading disconnected",
        "heading receiving again",
        "recorder dropped",
        "position jumped",
        "GPS handover: vehicle GPS",
    ] {
        assert!(
            whole.iter().any(|t| t.contains(want)),
            "no {want:?} in {whole:#?}"
        );
    }
    println!(
        "{} texts, longest {} bytes",
        whole.len(),
        whole.iter().map(String::len).max().unwrap_or(0)
    );
}

#[test]
fn the_calibration_in_use_is_announced_when_the_vehicle_is_found() {
    let cal = CalibrationState {
        k: 1.021,
        beta_deg: -0.8,
        k_sigma: 0.001,
        beta_sigma_deg: 0.05,
        baselines: 4,
    };
    let mut cfg = bridge_cfg(CFG);
    cfg.outputs.announce.reckon_messages = true;
    let mut b = Bridge::new(&cfg, Some(cal)).unwrap();
    let mut out = Vec::new();
    b.start(1, None, None, &mut out);
    // Logged at once (a replay installs it), announced with the vehicle.
    assert!(matches!(
        out.as_slice(),
        [Action::Log { msg: AnyMessage::Reckon(reckon::MavMessage::RECKON_CALIBRATION(m)), .. }]
            if m.adopted == dialect::CALIBRATION_RESTORED && m.k == 1.021f32
    ));
    out.clear();
    vehicle_found(&mut b, 2, &mut out);
    vehicle_found(&mut b, 3, &mut out);
    let version = format!(
        "reckon: v{} running, configuration loaded; outputs: gps_input",
        env!("CARGO_PKG_VERSION")
    );
    assert_eq!(
        texts(&out),
        [
            version.as_str(),
            "reckon: cal restored k=1.0210 b=-0.80deg n=4"
        ]
    );
    let named: Vec<(String, f32)> = out
        .iter()
        .filter_map(|a| match a {
            Action::Send(AnyMessage::Apm(
                crate::link::dialect::apm::MavMessage::NAMED_VALUE_FLOAT(v),
            )) => Some((
                v.name.to_str().unwrap().trim_end_matches('\0').to_string(),
                v.value,
            )),
            _ => None,
        })
        .collect();
    assert_eq!(
        named,
        [
            ("DR_K".to_string(), 1.021f32),
            ("DR_BETA".to_string(), -0.8f32)
        ]
    );
    assert!(out.iter().any(|a| matches!(
        a,
        Action::Send(AnyMessage::Reckon(reckon::MavMessage::RECKON_CALIBRATION(m)))
            if m.adopted == dialect::CALIBRATION_RESTORED
    )));
    // Without a state file: the configured calibration, said so.
    let mut fresh = Bridge::new(&cfg, None).unwrap();
    let mut out = Vec::new();
    fresh.start(1, None, None, &mut out);
    assert!(out.is_empty());
    vehicle_found(&mut fresh, 2, &mut out);
    assert_eq!(
        texts(&out),
        [
            version.as_str(),
            "reckon: cal configured k=1.0000 b=0.00deg n=0"
        ]
    );
    // The version text is chunked (64 bytes): two frames, then the calibration.
    assert_eq!(out.len(), 3, "only the STATUSTEXT: {out:?}");
}
