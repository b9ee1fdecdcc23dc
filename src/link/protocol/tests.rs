use super::*;

fn cfg() -> ProtocolConfig {
    ProtocolConfig {
        system_id: None,
        component_id: 191,
        heartbeat_period_us: 1_000_000,
        stream_interval_us: 200_000,
        bind_window_us: 0,
    }
}
fn hdr(s: u32, c: u8) -> MavHeader {
    MavHeader {
        system_id: s,
        component_id: c,
        sequence: 0,
    }
}
fn vehicle_hb() -> AnyMessage {
    AnyMessage::Apm(MavMessage::HEARTBEAT(apm::HEARTBEAT_DATA {
        mavtype: apm::MavType::MAV_TYPE_SUBMARINE,
        autopilot: apm::MavAutopilot::MAV_AUTOPILOT_ARDUPILOTMEGA,
        ..Default::default()
    }))
}
fn systime(ms: u32) -> AnyMessage {
    AnyMessage::Apm(MavMessage::SYSTEM_TIME(apm::SYSTEM_TIME_DATA {
        time_unix_usec: 0,
        time_boot_ms: ms,
    }))
}

#[test]
fn learns_the_vehicle_system_id_and_uses_it() {
    let mut p = LinkProtocol::new(cfg());
    assert_eq!(p.system_id(), PROVISIONAL_SYSTEM_ID);
    // A GCS heartbeat is not the vehicle.
    let gcs = AnyMessage::Apm(MavMessage::HEARTBEAT(apm::HEARTBEAT_DATA {
        mavtype: apm::MavType::MAV_TYPE_GCS,
        autopilot: apm::MavAutopilot::MAV_AUTOPILOT_INVALID,
        ..Default::default()
    }));
    assert!(!p.accept(0, &hdr(255, 190), &gcs).0);
    let (ok, ev) = p.accept(0, &hdr(7, 1), &vehicle_hb());
    assert!(ok);
    assert!(matches!(ev.as_slice(), [ProtocolEvent::VehicleFound(v)] if v.system_id == 7));
    assert_eq!(p.system_id(), 7);
    let h = p.next_header();
    assert_eq!((h.system_id, h.component_id), (7, 191));
    assert_eq!(p.next_header().sequence, h.sequence.wrapping_add(1));
    // Frames from other systems/components, and our own, are refused.
    assert!(!p.accept(0, &hdr(8, 1), &systime(5)).0);
    assert!(!p.accept(0, &hdr(7, 191), &systime(5)).0);
    assert!(p.accept(0, &hdr(7, 1), &systime(5)).0);
}

#[test]
fn heartbeat_is_an_onboard_controller_at_the_configured_rate() {
    let mut p = LinkProtocol::new(cfg());
    let (m, _) = p.poll(0);
    let [AnyMessage::Apm(MavMessage::HEARTBEAT(hb))] = m.as_slice() else {
        panic!("{m:?}")
    };
    assert_eq!(hb.mavtype, apm::MavType::MAV_TYPE_ONBOARD_CONTROLLER);
    assert_eq!(hb.autopilot, apm::MavAutopilot::MAV_AUTOPILOT_INVALID);
    assert!(p.poll(999_999).0.is_empty());
    assert_eq!(p.poll(1_000_000).0.len(), 1);
}

#[test]
fn requests_streams_until_acknowledged_and_again_after_reboot() {
    let mut p = LinkProtocol::new(cfg());
    p.accept(0, &hdr(1, 1), &vehicle_hb());
    let (m, _) = p.poll(0);
    let reqs: Vec<_> = m
        .iter()
        .filter_map(|m| match m {
            AnyMessage::Apm(MavMessage::COMMAND_LONG(c)) => Some(c),
            _ => None,
        })
        .collect();
    assert_eq!(reqs.len(), STREAMS.len());
    assert!(reqs
        .iter()
        .all(|c| c.command == apm::MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL
            && c.param2 == 200_000.0
            && c.target_system == 1));
    assert_eq!(reqs[0].param1, 24.0);
    // Not acknowledged: repeated after 2 s.
    assert!(p.poll(1_000_000).0.iter().all(|m| m.message_id() == 0));
    let cmds = |m: Vec<AnyMessage>| m.iter().filter(|m| m.message_id() == 76).count();
    assert_eq!(cmds(p.poll(2_000_000).0), STREAMS.len());
    let ack = AnyMessage::Apm(MavMessage::COMMAND_ACK(apm::COMMAND_ACK_DATA {
        command: apm::MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL,
        result: apm::MavResult::MAV_RESULT_ACCEPTED,
        ..Default::default()
    }));
    // Acks addressed to a GCS do not count.
    let AnyMessage::Apm(MavMessage::COMMAND_ACK(a)) = &ack else {
        unreachable!()
    };
    let gcs_ack = AnyMessage::Apm(MavMessage::COMMAND_ACK(apm::COMMAND_ACK_DATA {
        target_system: 255,
        target_component: 190,
        ..a.clone()
    }));
    for _ in STREAMS {
        p.accept(2_050_000, &hdr(1, 1), &gcs_ack);
    }
    assert_eq!(cmds(p.poll(4_050_000).0), STREAMS.len(), "still pending");
    for _ in STREAMS {
        p.accept(4_100_000, &hdr(1, 1), &ack);
    }
    assert!(p.poll(6_500_000).0.iter().all(|m| m.message_id() == 0));
    // Boot time runs forward: no reboot. Backwards: reboot, streams again.
    assert!(p
        .accept(4_600_000, &hdr(1, 1), &systime(60_000))
        .1
        .is_empty());
    assert!(p
        .accept(4_700_000, &hdr(1, 1), &systime(60_100))
        .1
        .is_empty());
    let (_, ev) = p.accept(4_800_000, &hdr(1, 1), &systime(300));
    assert_eq!(ev, vec![ProtocolEvent::VehicleRebooted]);
    assert_eq!(p.boots(), 1);
    assert_eq!(cmds(p.poll(4_800_000).0), STREAMS.len());
}

#[test]
fn answers_timesync_requests_with_our_clock_in_ns() {
    let mut p = LinkProtocol::new(cfg());
    p.accept(0, &hdr(1, 1), &vehicle_hb());
    let req = |tc1| {
        AnyMessage::Apm(MavMessage::TIMESYNC(apm::TIMESYNC_DATA {
            tc1,
            ts1: 123_456_789,
            target_system: 0,
            target_component: 0,
        }))
    };
    assert!(p.accept(2_500_000, &hdr(1, 1), &req(0)).0);
    let r = p.take_replies();
    let [AnyMessage::Apm(MavMessage::TIMESYNC(t))] = r.as_slice() else {
        panic!("{r:?}")
    };
    assert_eq!(
        (t.tc1, t.ts1, t.target_system, t.target_component),
        (2_500_000_000, 123_456_789, 1, 1)
    );
    assert!(p.take_replies().is_empty());
    // A reply (tc1 != 0) is not answered; nor a request from another system.
    p.accept(2_600_000, &hdr(1, 1), &req(5));
    p.accept(2_600_000, &hdr(9, 1), &req(0));
    assert!(p.take_replies().is_empty());
}

#[test]
fn vehicle_lost_after_five_silent_seconds_and_found_again() {
    let mut p = LinkProtocol::new(cfg());
    p.accept(0, &hdr(1, 1), &vehicle_hb());
    assert!(p.poll(5_000_000).1.is_empty());
    assert_eq!(p.poll(5_000_001).1, vec![ProtocolEvent::VehicleLost]);
    let (_, ev) = p.accept(6_000_000, &hdr(1, 1), &vehicle_hb());
    assert!(matches!(ev.as_slice(), [ProtocolEvent::VehicleFound(_)]));
}

#[test]
fn configured_system_id_only_accepts_that_vehicle() {
    let mut p = LinkProtocol::new(ProtocolConfig {
        system_id: Some(2),
        ..cfg()
    });
    assert_eq!(p.system_id(), 2);
    assert!(!p.accept(0, &hdr(1, 1), &vehicle_hb()).0);
    assert!(p.accept(0, &hdr(2, 1), &vehicle_hb()).0);
}

fn hb_at(p: &mut LinkProtocol, t_s: f64, sys: u32) -> (bool, Vec<ProtocolEvent>) {
    p.accept((t_s * 1e6) as u64, &hdr(sys, 1), &vehicle_hb())
}

#[test]
fn one_autopilot_is_bound_at_the_end_of_the_start_window_not_before() {
    let mut p = LinkProtocol::new(ProtocolConfig {
        bind_window_us: BIND_WINDOW_US,
        ..cfg()
    });
    // 1 Hz heartbeats: refused (and nothing announced) inside the window.
    assert_eq!(hb_at(&mut p, 10.0, 3), (false, vec![]));
    assert!(!p.accept(10_500_000, &hdr(3, 1), &systime(5)).0);
    assert_eq!(hb_at(&mut p, 11.0, 3), (false, vec![]));
    assert_eq!(p.vehicle(), None);
    assert_eq!(p.system_id(), PROVISIONAL_SYSTEM_ID);
    // The first heartbeat at or after 1.5 s binds it.
    let (ok, ev) = hb_at(&mut p, 12.0, 3);
    assert!(ok);
    assert!(matches!(ev.as_slice(), [ProtocolEvent::VehicleFound(v)] if v.system_id == 3));
    assert!(p.accept(12_100_000, &hdr(3, 1), &systime(6)).0);
    assert_eq!(p.system_id(), 3);
    assert!(p.other_vehicles().is_empty());
}

#[test]
fn two_autopilots_in_the_start_window_bind_neither_and_name_both() {
    let mut p = LinkProtocol::new(ProtocolConfig {
        bind_window_us: BIND_WINDOW_US,
        ..cfg()
    });
    let mut events = Vec::new();
    for i in 0..6 {
        let t = f64::from(i);
        for (dt, sys) in [(0.0, 1), (0.4, 2)] {
            let (ok, ev) = hb_at(&mut p, t + dt, sys);
            assert!(!ok, "heartbeat of {sys} at {} s taken", t + dt);
            events.extend(ev);
        }
        assert!(
            !p.accept(((t + 0.2) * 1e6) as u64, &hdr(1, 1), &systime(5))
                .0
        );
    }
    // Said once, naming both, in the order heard; neither ever bound.
    let [ProtocolEvent::VehiclesAmbiguous(vs)] = events.as_slice() else {
        panic!("{events:?}")
    };
    let ids: Vec<u8> = vs.iter().map(|v| v.system_id).collect();
    assert_eq!(ids, [1, 2]);
    assert_eq!(p.vehicle(), None);
    assert_eq!(p.other_vehicles().len(), 2);
    assert!(
        p.poll(7_000_000).0.iter().all(|m| m.message_id() == 0),
        "no stream requests"
    );
    // A third one heard later: said again, with all three.
    let (ok, ev) = hb_at(&mut p, 7.0, 9);
    assert!(!ok);
    assert!(matches!(ev.as_slice(), [ProtocolEvent::VehiclesAmbiguous(vs)] if vs.len() == 3));
    assert!(hb_at(&mut p, 8.0, 9).1.is_empty());
}

#[test]
fn an_autopilot_heard_after_binding_is_named_once_and_never_used() {
    let mut p = LinkProtocol::new(ProtocolConfig {
        bind_window_us: BIND_WINDOW_US,
        ..cfg()
    });
    for t in [0.0, 1.0, 2.0] {
        hb_at(&mut p, t, 1);
    }
    assert_eq!(p.vehicle().map(|v| v.system_id), Some(1));
    let (ok, ev) = hb_at(&mut p, 3.0, 2);
    assert!(!ok);
    assert!(matches!(ev.as_slice(), [ProtocolEvent::OtherVehicle(v)] if v.system_id == 2));
    for t in [4.0, 5.0] {
        assert_eq!(hb_at(&mut p, t, 2), (false, vec![]));
        assert!(!p.accept((t * 1e6) as u64 + 1, &hdr(2, 1), &systime(9)).0);
    }
    // Another autopilot component of the vehicle's system is another autopilot too.
    let (ok, ev) = p.accept(5_500_000, &hdr(1, 2), &vehicle_hb());
    assert!(!ok);
    assert!(matches!(ev.as_slice(), [ProtocolEvent::OtherVehicle(v)] if v.component_id == 2));
    assert_eq!(p.other_vehicles().len(), 2);
    // The vehicle lost and back: still the vehicle, the other still not.
    assert_eq!(p.poll(11_000_000).1, vec![ProtocolEvent::VehicleLost]);
    assert!(!hb_at(&mut p, 11.5, 2).0);
    assert!(hb_at(&mut p, 12.0, 1).0);
}

#[test]
fn a_configured_system_id_binds_at_once_and_names_the_others() {
    let mut p = LinkProtocol::new(ProtocolConfig {
        system_id: Some(2),
        bind_window_us: BIND_WINDOW_US,
        ..cfg()
    });
    let (ok, ev) = hb_at(&mut p, 0.0, 1);
    assert!(!ok);
    assert!(matches!(ev.as_slice(), [ProtocolEvent::OtherVehicle(v)] if v.system_id == 1));
    let (ok, ev) = hb_at(&mut p, 0.1, 2);
    assert!(ok);
    assert!(matches!(ev.as_slice(), [ProtocolEvent::VehicleFound(v)] if v.system_id == 2));
    assert!(hb_at(&mut p, 1.0, 1).1.is_empty());
}
