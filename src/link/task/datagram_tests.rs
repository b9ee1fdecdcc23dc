//! The link task over UDP with junk in its datagrams: every valid frame
//! taken, and what it skipped and ignored counted (issue 25 item 1).

use super::tests::{cfg, clock};
use super::*;
use crate::link::dialect::{apm, encode_v2};

fn frame(sys: u8, comp: u8, seq: u8, m: apm::MavMessage) -> Vec<u8> {
    let h = MavHeader {
        system_id: sys as u32,
        component_id: comp,
        sequence: seq,
    };
    encode_v2(h, &AnyMessage::Apm(m))
}

fn heartbeat() -> apm::MavMessage {
    apm::MavMessage::HEARTBEAT(apm::HEARTBEAT_DATA {
        mavtype: apm::MavType::MAV_TYPE_SUBMARINE,
        autopilot: apm::MavAutopilot::MAV_AUTOPILOT_ARDUPILOTMEGA,
        ..Default::default()
    })
}

fn system_time(ms: u32) -> apm::MavMessage {
    apm::MavMessage::SYSTEM_TIME(apm::SYSTEM_TIME_DATA {
        time_unix_usec: 1_767_225_600_000_000,
        time_boot_ms: ms,
    })
}

#[tokio::test]
async fn udp_datagrams_with_stray_markers_lose_no_frame_and_are_counted() {
    let (_stop_tx, stop) = watch::channel(false);
    let (mut h, fut) = link_task(
        cfg(LinkUrl::UdpIn("127.0.0.1:0".parse().unwrap())),
        clock(),
        stop,
    );
    // The link task runs beside the test's body (no task spawned here).
    tokio::select! {
        _ = fut => panic!("the link task ended"),
        _ = body(&mut h) => {}
    }
}

async fn body(h: &mut LinkHandle) {
    let port: u16 = loop {
        match tokio::time::timeout(Duration::from_secs(3), h.events.recv()).await {
            Ok(Some(LinkEvent::Connected { peer })) => {
                break peer.rsplit(':').next().unwrap().parse().unwrap()
            }
            Ok(Some(_)) => {}
            other => panic!("no Connected event: {other:?}"),
        }
    };
    let to = format!("127.0.0.1:{port}");
    let vehicle = tokio::net::UdpSocket::bind("127.0.0.1:0").await.unwrap();
    // One datagram: a stray marker claiming more than the datagram holds,
    // the vehicle's heartbeat, another stray marker, its SYSTEM_TIME, then
    // a second vehicle's heartbeat and a camera's frame (both ignored).
    let mut d = vec![0xFD, 0x40, 0x00];
    d.extend(frame(1, 1, 0, heartbeat()));
    d.extend([0xFE, 0xFF]);
    d.extend(frame(1, 1, 1, system_time(5_000)));
    d.extend(frame(2, 1, 0, heartbeat()));
    d.extend(frame(1, 100, 0, system_time(7)));
    vehicle.send_to(&d, &to).await.unwrap();
    let mut times = Vec::new();
    let mut found = false;
    while times.is_empty() {
        match tokio::time::timeout(Duration::from_secs(3), h.events.recv()).await {
            Ok(Some(LinkEvent::Protocol {
                event: crate::link::protocol::ProtocolEvent::VehicleFound(v),
                ..
            })) => {
                assert_eq!((v.system_id, v.component_id), (1, 1));
                found = true;
            }
            Ok(Some(LinkEvent::Frame { header, msg, .. })) => {
                assert_eq!((header.system_id, header.component_id), (1, 1));
                if let AnyMessage::Apm(apm::MavMessage::SYSTEM_TIME(t)) = msg {
                    times.push(t.time_boot_ms);
                }
            }
            Ok(Some(_)) => {}
            other => panic!("the vehicle's frames did not come: {other:?}"),
        }
    }
    assert!(found, "the heartbeat behind the stray marker was taken");
    assert_eq!(times, vec![5_000]);
    // The counters are added once the datagram is handled: poll them.
    let deadline = std::time::Instant::now() + Duration::from_secs(3);
    let s = loop {
        let s = h.counters.read();
        if s.other_component > 0 || std::time::Instant::now() > deadline {
            break s;
        }
        tokio::task::yield_now().await;
    };
    assert_eq!(s.frames, 4, "{s:?}");
    assert_eq!(s.skipped_bytes, 5, "the two stray markers, {s:?}");
    assert_eq!((s.other_system, s.other_component), (1, 1), "{s:?}");
    // `FD 40 00` claims 76 bytes, which this datagram holds: a whole
    // candidate whose id (taken from the heartbeat's header) is unknown.
    // `FE FF` claims 263 bytes, past the datagram's end: junk.
    assert_eq!((s.unknown_id, s.crc_failed), (1, 0), "{s:?}");
    assert_eq!(s.rejected(), 1, "{s:?}");
}
