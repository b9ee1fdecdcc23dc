use super::*;
use crate::link::dialect::apm::MavMessage;
use crate::link::outbound::Announcement;

fn cal(k: f64) -> CalibrationState {
    CalibrationState {
        k,
        beta_deg: 0.5,
        k_sigma: 0.01,
        beta_sigma_deg: 0.2,
        baselines: 1,
    }
}

fn sol(t_us: u64, north_m: f64, state: SurfaceState) -> NavSolution {
    let p = EllipsoidName::Wgs84.ellipsoid().offset(
        GeoPoint::from_degrees(-33.85, 151.25),
        north_m,
        0.0,
    );
    let p = p.unwrap();
    NavSolution {
        time_us: t_us,
        lat_deg: p.lat_deg(),
        lon_deg: p.lon_deg(),
        depth_m: Some(2.0),
        position_ned_m: [north_m, 0.0, 2.0],
        origin_lat_deg: -33.85,
        origin_lon_deg: 151.25,
        origin_alt_m: None,
        velocity_ned_m_s: [1.0, 0.0, 0.0],
        velocity_frd_m_s: [1.0, 0.0, 0.0],
        delta_position_frd_m: [0.1, 0.0, 0.0],
        delta_time_us: 100_000,
        delta_yaw_rad: 0.0,
        heading_deg: 0.0,
        roll_deg: None,
        pitch_deg: None,
        level_attitude_deg: None,
        horizontal_sigma_m: 1.5,
        velocity_sigma_m_s: 0.01,
        velocity_valid: true,
        reset_counter: 1,
        surface_state: state,
        distance_since_reset_m: north_m,
        k: 1.0,
        beta_deg: 0.0,
    }
}

#[test]
fn track_is_decimated_to_one_point_a_second_and_bounded() {
    let mut b = StatusBoard::new(0, cal(1.0));
    // 10 Hz for 100 s: 1000 solutions, 100 track points at 1 s spacing.
    for i in 0..1000u64 {
        b.on_nav_event(&NavEvent::Solution(sol(
            i * 100_000,
            i as f64 * 0.1,
            SurfaceState::Submerged,
        )));
    }
    let v = b.publish(100_000_000);
    assert_eq!(v.track.len(), 100);
    assert!(v
        .track
        .windows(2)
        .all(|w| w[1].seq == w[0].seq + 1 && w[1].time_us - w[0].time_us == 1_000_000));
    // Local metres from the first point: 0.1 m per solution, north.
    let last = v.track.last().unwrap();
    assert!((last.north_m - 99.0).abs() < 0.01, "{}", last.north_m);
    assert!(last.east_m.abs() < 0.01);
    // A state change adds a point at once.
    b.on_nav_event(&NavEvent::Solution(sol(
        100_050_000,
        100.0,
        SurfaceState::Surfaced,
    )));
    assert_eq!(b.publish(101_000_000).track.len(), 101);
    // Bounded: two hours and a half of points keep the last TRACK_CAPACITY.
    for i in 0..9000u64 {
        b.on_nav_event(&NavEvent::Solution(sol(
            200_000_000 + i * 1_000_000,
            0.0,
            SurfaceState::Submerged,
        )));
    }
    let v = b.publish(10_000_000_000);
    assert_eq!(v.track.len(), TRACK_CAPACITY);
    assert_eq!(v.track.last().unwrap().seq, 101 + 9000 - 1);
}

#[test]
fn rates_come_from_the_counters_over_the_last_interval() {
    let mut b = StatusBoard::new(0, cal(1.0));
    b.add_port("DVL", "/dev/x", "wl-serial");
    let _ = b.publish(1_000_000);
    for i in 0..20u64 {
        b.on_nav_event(&NavEvent::Solution(sol(
            1_000_000 + i * 100_000,
            0.0,
            SurfaceState::Submerged,
        )));
    }
    for _ in 0..30 {
        b.on_sent(
            1,
            &AnyMessage::Apm(MavMessage::HEARTBEAT(Default::default())),
        );
    }
    let h = SensorHealth {
        state: PortState::Receiving,
        samples: 16,
        last_sample_time_us: Some(2_500_000),
        ..Default::default()
    };
    b.on_port_health("DVL", &h);
    let s = b.publish(3_000_000).status;
    assert_eq!(s.solutions_per_s, 10.0);
    assert_eq!(s.outputs_per_s, 15.0);
    assert_eq!(s.sensors[0].samples_per_s, 8.0);
    assert_eq!(s.sensors[0].state, "receiving");
    assert_eq!(s.sensors[0].last_sample_age_s, Some(0.5));
    // Nothing new: the rates fall to zero.
    let s = b.publish(4_000_000).status;
    assert_eq!((s.solutions_per_s, s.outputs_per_s), (0.0, 0.0));
    assert_eq!(s.solution_age_s, Some(4.0 - 2.9));
}

#[test]
fn surfacings_calibrations_and_messages_are_kept_bounded() {
    let mut b = StatusBoard::new(0, cal(1.0));
    for i in 0..(HISTORY_CAPACITY as u64 + 10) {
        b.on_nav_event(&NavEvent::OriginReset {
            time_us: i,
            lat_deg: -33.85,
            lon_deg: 151.25,
            reset_counter: i as u8,
            dr_error_m: Some(f64::NAN),
            distance_m: 100.0,
        });
        b.on_nav_event(&NavEvent::Calibration {
            time_us: i,
            estimate: cal(1.0 + i as f64 * 1e-4),
            adopted: i % 2 == 0,
            reason: "test".into(),
        });
    }
    let v = b.publish(1);
    assert_eq!(v.status.surfacings.len(), HISTORY_CAPACITY);
    assert_eq!(
        v.status.surfacings.last().unwrap().index,
        HISTORY_CAPACITY as u32 + 10
    );
    // A NaN DR error never reaches the JSON: null.
    assert!(v.status.surfacings.iter().all(|s| s.dr_error_m.is_none()));
    let json = serde_json::to_string(&v).unwrap();
    assert!(!json.contains("NaN"));
    assert_eq!(v.calibration.history.len(), HISTORY_CAPACITY);
    // The calibration in use is the last adopted one.
    let last_adopted = v
        .calibration
        .history
        .iter()
        .rev()
        .find(|h| h.adopted)
        .unwrap();
    assert_eq!(v.calibration.current.k, last_adopted.k);
    assert_eq!(v.status.calibration.k, last_adopted.k);
}

#[test]
fn messages_are_the_bridges_announcements_folded_and_bounded() {
    let mut b = StatusBoard::new(0, cal(1.0));
    // Messages: the bridge's announcements, newest first, repeats folded,
    // bounded; a navigator warning itself adds none (its announcement
    // does: one per episode, not one per sample).
    b.on_nav_event(&NavEvent::Warning {
        time_us: 1,
        warning: crate::nav::NavWarning::BottomLockLost,
    });
    assert!(b.publish(2).status.messages.is_empty());
    for i in 0..100u64 {
        b.on_announcement(&Announcement {
            time_us: i,
            severity: MavSeverity::MAV_SEVERITY_WARNING,
            text: format!("DVL gap of {i} s not bridged"),
            sent: i % 2 == 0,
        });
    }
    for _ in 0..3 {
        b.on_announcement(&Announcement {
            time_us: 200,
            severity: MavSeverity::MAV_SEVERITY_WARNING,
            text: "no valid DVL sample".into(),
            sent: true,
        });
    }
    let mut counts = crate::link::outbound::AnnounceCounts {
        statustext_sent: 53,
        statustext_held_back: 50,
        ..Default::default()
    };
    counts.episodes.bottom_lock.not_announced = 7;
    b.on_announce_counts(counts);
    let st = b.publish(1_000_200).status;
    let m = st.messages;
    assert_eq!(m.len(), MESSAGE_CAPACITY);
    assert_eq!(m[0].text, "no valid DVL sample");
    assert_eq!(
        (m[0].kind, m[0].severity, m[0].count),
        ("statustext", "warning", 3)
    );
    assert_eq!(m[0].age_s, 1.0);
    assert_eq!(m[1].text, "DVL gap of 99 s not bridged");
    assert_eq!(m[1].kind, "held_back");
    assert_eq!(st.announcements, counts);
    // The page's JSON carries the counts.
    let json = serde_json::to_value(st.announcements).unwrap();
    assert_eq!(json["statustext_held_back"], 50);
    assert_eq!(json["episodes"]["bottom_lock"]["not_announced"], 7);
}

#[test]
fn link_events_give_heartbeat_age_reboots_and_rates() {
    let mut b = StatusBoard::new(0, cal(1.0));
    b.on_link_event(&LinkEvent::Connected { peer: "p".into() });
    let hb = |t: u64| LinkEvent::Frame {
        time_us: t,
        header: mavlink::MavHeader::default(),
        msg: AnyMessage::Apm(MavMessage::HEARTBEAT(Default::default())),
        raw: Vec::new(),
    };
    let _ = b.publish(0);
    for t in [100_000, 1_100_000] {
        b.on_link_event(&hb(t));
    }
    b.on_link_event(&LinkEvent::Protocol {
        time_us: 1,
        event: ProtocolEvent::VehicleRebooted,
    });
    let l = b.publish(2_000_000).status.link;
    assert!(l.connected);
    assert_eq!(l.heartbeat_age_s, Some(0.9));
    assert_eq!(l.reboots, 1);
    assert_eq!(l.frames, 2);
    assert_eq!(l.rates_hz["HEARTBEAT"], 1.0);
    b.on_link_event(&LinkEvent::Disconnected {
        reason: "gone".into(),
    });
    let l = b.publish(3_000_000).status.link;
    assert!(!l.connected);
    assert_eq!(l.last_disconnect.as_deref(), Some("gone"));
    assert_eq!(l.rates_hz["HEARTBEAT"], 0.0);
}

#[test]
fn the_link_counters_reach_the_status_json() {
    let mut b = StatusBoard::new(0, cal(1.0));
    let zero = serde_json::to_value(b.publish(1_000_000).status).unwrap();
    assert_eq!(zero["link"]["counters"]["skipped_bytes"], 0);
    b.on_link_stats(crate::link::task::LinkStats {
        frames: 9,
        skipped_bytes: 300,
        crc_failed: 2,
        other_system: 4,
        ..Default::default()
    });
    let v = serde_json::to_value(b.publish(2_000_000).status).unwrap();
    let c = &v["link"]["counters"];
    assert_eq!(
        (
            &c["frames"],
            &c["skipped_bytes"],
            &c["crc_failed"],
            &c["other_system"]
        ),
        (&9.into(), &300.into(), &2.into(), &4.into())
    );
    assert_eq!(c["unknown_id"], 0);
    assert_eq!(c["other_component"], 0);
}
