//! The recorder is a tap (issue "one dialect, one bridge, one recorder
//! tap"): what it records is what was on the wire, and recording changes
//! nothing that is computed.
//!
//! * autopilot frames — a pymavlink-written signed MAVLink 2 frame and
//!   MAVLink 1 frames — are in the tlog byte for byte as they arrived;
//! * a message dropped on a full link queue never reaches the recorder, and
//!   is counted;
//! * the navigation is the same with the recorder on and off, and the
//!   replay of the recorded run reproduces it.

use crate::common;
use crate::synth;

use common::{process::*, pty::*, python::*, tlog::*};
use std::collections::BTreeSet;
use std::net::UdpSocket;
use std::time::{Duration, Instant};

/// The frames pymavlink wrote, as (kind, bytes).
fn pymavlink_frames(dir: &std::path::Path) -> Vec<(String, Vec<u8>)> {
    let py = require_pymavlink();
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
    let out = std::process::Command::new(py)
        .arg(root.join("tests/python/rec_autopilot_frames.py"))
        .arg(dir.join("frames.bin"))
        .output()
        .expect("run python");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8(out.stdout)
        .unwrap()
        .lines()
        .map(|l| {
            let (kind, hex) = l.split_once(' ').unwrap();
            let bytes = (0..hex.len())
                .step_by(2)
                .map(|i| u8::from_str_radix(&hex[i..i + 2], 16).unwrap())
                .collect();
            (kind.to_string(), bytes)
        })
        .collect()
}

fn recorded_frames(dir: &std::path::Path) -> Vec<Vec<u8>> {
    let Some(tlog) = find_tlog(dir) else {
        return Vec::new();
    };
    let mut r = reckon::record::TlogReader::open(&tlog).unwrap();
    let mut out = Vec::new();
    while let Ok(Some(rec)) = r.next_record() {
        out.push(rec.frame.to_vec());
    }
    out
}

#[test]
fn signed_mavlink2_and_mavlink1_frames_are_recorded_byte_for_byte() {
    let d = tempfile::tempdir().unwrap();
    let frames = pymavlink_frames(d.path());
    assert!(frames.iter().any(|(k, _)| k == "v2s") && frames.iter().any(|(k, _)| k == "v1"));
    // The signed frames really are signed (incompatibility flag 0x01, 13 bytes more).
    for (k, f) in &frames {
        match k.as_str() {
            "v2s" => assert_eq!((f[0], f[2] & 1), (0xFD, 1)),
            _ => assert_eq!(f[0], 0xFE),
        }
    }
    let autopilot = UdpSocket::bind("127.0.0.1:0").unwrap();
    autopilot
        .set_read_timeout(Some(Duration::from_millis(200)))
        .unwrap();
    let (dvl, heading) = (PtyDevice::new(), PtyDevice::new());
    let logs = d.path().join("logs");
    let cfg = d.path().join("reckon.toml");
    std::fs::write(
        &cfg,
        format!(
            "[mavlink]\nurl = \"udpout:{}\"\n[dvl]\npath = \"{}\"\nprotocol = \"wl-serial\"\n\
             [heading]\npath = \"{}\"\nprotocol = \"nmea\"\n[outputs.gps_input]\nenabled = true\n\
             [recorder]\ndir = \"{}\"\n",
            autopilot.local_addr().unwrap(),
            dvl.slave_path.display(),
            heading.slave_path.display(),
            logs.display()
        ),
    )
    .unwrap();
    let mut r = Reckon::run(&cfg, d.path().join("reckon.log"));
    // reckon's heartbeat tells where it is.
    let mut buf = [0u8; 2048];
    let deadline = Instant::now() + Duration::from_secs(20);
    let peer = loop {
        assert!(Instant::now() < deadline, "no heartbeat from reckon");
        if let Ok((_, from)) = autopilot.recv_from(&mut buf) {
            break from;
        }
        r.assert_alive();
    };
    // reckon binds to the vehicle (system 1) once it has heard only it
    // through its start window: heartbeats of our own making (not among
    // the frames under test) until it asks for the streams.
    let hb = reckon::link::dialect::encode_v2(
        mavlink::MavHeader {
            system_id: 1,
            component_id: 1,
            sequence: 0,
        },
        &reckon::link::dialect::AnyMessage::Apm(reckon::link::dialect::apm::MavMessage::HEARTBEAT(
            reckon::link::dialect::apm::HEARTBEAT_DATA {
                mavtype: reckon::link::dialect::apm::MavType::MAV_TYPE_SUBMARINE,
                autopilot: reckon::link::dialect::apm::MavAutopilot::MAV_AUTOPILOT_ARDUPILOTMEGA,
                mavlink_version: 3,
                ..Default::default()
            },
        )),
    );
    let mut next_hb = Instant::now();
    while !r.log_text().contains("vehicle found") {
        assert!(Instant::now() < deadline, "not bound:\n{}", r.log_text());
        if Instant::now() >= next_hb {
            autopilot.send_to(&hb, peer).unwrap();
            next_hb += Duration::from_millis(500);
        }
        let _ = autopilot.recv_from(&mut buf);
        r.assert_alive();
    }
    // Each frame in a datagram of its own, and all of them once more in one datagram.
    for (_, f) in &frames {
        autopilot.send_to(f, peer).unwrap();
    }
    let all: Vec<u8> = frames.iter().flat_map(|(_, f)| f.clone()).collect();
    autopilot.send_to(&all, peer).unwrap();
    let want: BTreeSet<&Vec<u8>> = frames.iter().map(|(_, f)| f).collect();
    let deadline = Instant::now() + Duration::from_secs(20);
    loop {
        let got = recorded_frames(&logs);
        let have: BTreeSet<&Vec<u8>> = got.iter().filter(|f| want.contains(f)).collect();
        if have.len() == want.len() {
            // Each arrived twice (own datagram, then the batch): recorded twice.
            for w in &want {
                assert_eq!(got.iter().filter(|f| f == w).count(), 2, "{w:02x?}");
            }
            break;
        }
        assert!(
            Instant::now() < deadline,
            "{} of {} frames recorded as they arrived\n{}",
            have.len(),
            want.len(),
            r.log_text()
        );
        r.assert_alive();
        std::thread::sleep(Duration::from_millis(200));
    }
    let (status, _) = r.stop();
    assert!(status.success());
}

/// The navigator's events and the bytes recorded for a synthetic mission
/// driven through the Bridge, with the recorder on or off.
#[test]
fn navigation_is_identical_with_the_recorder_on_or_off_and_replays_exactly() {
    use reckon::app::bridge::{Bridge, BridgeConfig};
    use reckon::sensors::Decoded;
    let mission = synth::Mission {
        dives: 2,
        dive_s: 200.0,
        ..Default::default()
    };
    // Full-precision samples: the bridge must reduce them to the dialect's
    // precision whether or not anything records them.
    let jitter = |x: f64, k: u64| x + 1e-9 * (k % 7) as f64;
    let off = {
        let mut b = Bridge::new(&BridgeConfig::default(), None).unwrap();
        b.keep_events(true);
        let mut protocol =
            reckon::link::protocol::LinkProtocol::new(reckon::link::protocol::ProtocolConfig {
                system_id: None,
                component_id: 191,
                heartbeat_period_us: 1_000_000,
                stream_interval_us: 200_000,
                bind_window_us: reckon::link::protocol::BIND_WINDOW_US,
            });
        let mut out = Vec::new();
        let mut events = Vec::new();
        for (k, (t, h)) in mission.happenings().into_iter().enumerate() {
            match h {
                synth::Happening::Frame(f) => {
                    for rf in reckon::link::framing::frames_in(&f, None) {
                        for ev in reckon::link::task::link_events_for(&mut protocol, t, rf) {
                            b.on_link(ev, &mut out);
                        }
                    }
                }
                synth::Happening::Dvl(mut s) => {
                    s.velocity_frd_m_s[0] = jitter(s.velocity_frd_m_s[0], k as u64);
                    b.on_sensor(Decoded::Dvl(s), &mut out);
                }
                synth::Happening::Heading(mut s) => {
                    s.heading_deg = jitter(s.heading_deg, k as u64);
                    b.on_sensor(Decoded::Heading(s), &mut out);
                }
            }
            out.clear();
            events.extend(b.drain_events());
        }
        events
    };
    let solutions = |ev: &[reckon::nav::NavEvent]| -> Vec<reckon::nav::NavSolution> {
        ev.iter()
            .filter_map(|e| match e {
                reckon::nav::NavEvent::Solution(s) => Some(*s),
                _ => None,
            })
            .collect()
    };
    // The same mission with the recorder on (synth taps every input), same jitter.
    let (on, records) = synth::live_run_with(
        &mission,
        Default::default(),
        Default::default(),
        Vec::<(u64, Vec<u8>)>::new(),
        |k, s| s.velocity_frd_m_s[0] = jitter(s.velocity_frd_m_s[0], k),
        |k, s| s.heading_deg = jitter(s.heading_deg, k),
    );
    let (a, b) = (solutions(&off), solutions(&on));
    assert!(a.len() > 1000, "{} solutions", a.len());
    assert_eq!(a, b, "recorder on and off navigate differently");
    // And the replay of what was recorded navigates the same again.
    let d = tempfile::tempdir().unwrap();
    let path = d.path().join("run.tlog");
    let mut bytes = Vec::new();
    for (t, f) in &records {
        bytes.extend_from_slice(&t.to_be_bytes());
        bytes.extend_from_slice(f);
    }
    std::fs::write(&path, bytes).unwrap();
    let replayed = std::cell::RefCell::new(Vec::new());
    let hook: reckon::replay::EventHook = Box::new(|e| replayed.borrow_mut().push(e.clone()));
    let report = reckon::replay::replay_file(
        &path,
        &reckon::replay::ReplayOptions::default(),
        Some(hook),
        |_, _| {},
    )
    .unwrap();
    assert!(report.determinism.identical(), "{:?}", report.determinism);
    assert_eq!(solutions(&replayed.borrow()), a, "replay differs");
}
