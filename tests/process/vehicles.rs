//! One vehicle, chosen on purpose (issue 25 item 4): with `[mavlink]
//! system_id` unset, `reckon run` binds only when a single autopilot is
//! heard through its start window. Two at start-up: it binds to neither,
//! names both (log, `reckon check`) and never uses their frames. Another
//! one heard after binding: one warning naming it, counted, never used.

use crate::common::process::reckon;
use crate::common::rig::Rig;
use crate::common::tlog::find_tlog;
use mavlink::MavHeader;
use reckon::link::dialect::apm::{self, MavMessage};
use reckon::link::dialect::{encode_v2, AnyMessage};
use reckon::sim::autopilot::{count, Flavour, SimAutopilotConfig, SimTransport, TruthState};
use std::time::{Duration, Instant};

const GPS_INPUT: u32 = 232;
const COMMAND_LONG: u32 = 76;

fn truth(_t: f64) -> TruthState {
    TruthState {
        lat_deg: 47.0,
        lon_deg: 8.0,
        depth_m: 0.0,
        heading_deg: 0.0,
        roll_deg: 0.0,
        pitch_deg: 0.0,
        unix_time_us: 1_767_225_600_000_000,
    }
}

/// A second ArduSub, system 2: its HEARTBEAT, and a GPS fix 1 km north of
/// the vehicle's (a position reckon must never take), in one datagram.
fn second_vehicle() -> Vec<Vec<u8>> {
    let hdr = |seq| MavHeader {
        system_id: 2,
        component_id: 1,
        sequence: seq,
    };
    let mut d = encode_v2(
        hdr(0),
        &AnyMessage::Apm(MavMessage::HEARTBEAT(apm::HEARTBEAT_DATA {
            mavtype: apm::MavType::MAV_TYPE_SUBMARINE,
            autopilot: apm::MavAutopilot::MAV_AUTOPILOT_ARDUPILOTMEGA,
            mavlink_version: 3,
            ..Default::default()
        })),
    );
    d.extend(encode_v2(
        hdr(1),
        &AnyMessage::Apm(MavMessage::GPS_RAW_INT(apm::GPS_RAW_INT_DATA {
            lat: 470_090_000,
            lon: 80_000_000,
            fix_type: apm::GpsFixType::GPS_FIX_TYPE_3D_FIX,
            eph: 80,
            satellites_visible: 14,
            h_acc: 500,
            ..Default::default()
        })),
    ));
    vec![d]
}

const CONFIG: &str = r#"
[mavlink]
url = "{url}"
[dvl]
path = "{dvl}"
protocol = "wl-serial"
[heading]
path = "{hdg}"
protocol = "nmea"
[outputs.gps_input]
enabled = true
[recorder]
enabled = true
dir = "logs"
"#;

async fn rig() -> Rig {
    Rig::builder()
        .autopilot(SimAutopilotConfig {
            flavour: Flavour::ArduSub,
            transport: SimTransport::Udp,
            default_interval_s: 0.1,
            ..Default::default()
        })
        .truth(truth)
        .dvl_pty()
        .heading_pty()
        .config(CONFIG)
        .start()
        .await
}

/// Frames from system `sys` in the recorder's tlogs under `dir`.
fn recorded_from(dir: &std::path::Path, sys: u8) -> u64 {
    let Some(p) = find_tlog(dir) else { return 0 };
    let mut r = reckon::record::TlogReader::open(&p).expect("open tlog");
    let mut n = 0;
    while let Some(rec) = r.next_record().expect("read tlog") {
        n += u64::from(rec.header.sys_id == sys && rec.header.comp_id == 1);
    }
    n
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn two_autopilots_at_start_up_bind_neither_and_both_are_named() {
    let rig = rig().await;
    // The second vehicle talks from the first datagram on, twice a second.
    rig.sim.set_storm(2.0, second_vehicle());
    let mut run = rig.reckon();
    let line = run.wait_log_line("more than one autopilot heard", Duration::from_secs(30));
    assert!(
        line.contains("system 1 component 1") && line.contains("system 2 component 1"),
        "{line}"
    );
    assert!(line.contains("system_id"), "asks for system_id: {line}");
    // Five seconds on: still bound to neither — no stream request, no
    // GPS_INPUT, nothing of either vehicle recorded.
    let t = Instant::now();
    rig.sim
        .wait_for(Duration::from_secs(20), |_| {
            t.elapsed() > Duration::from_secs(5)
        })
        .await
        .expect("time passes");
    run.assert_alive();
    let (_, log) = run.stop();
    assert!(!log.contains("vehicle found"), "{log}");
    assert_eq!(
        log.matches("more than one autopilot heard").count(),
        1,
        "{log}"
    );
    let rx = rig.sim.received();
    assert_eq!(
        count(&rx, COMMAND_LONG),
        0,
        "streams requested from someone"
    );
    assert_eq!(count(&rx, GPS_INPUT), 0);
    let logs = rig.path("logs");
    assert_eq!(recorded_from(&logs, 1) + recorded_from(&logs, 2), 0);

    // `reckon check` says the same and fails.
    let out = reckon()
        .args(["check", "--probe-s", "5", "--config"])
        .arg(&rig.config)
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&out.stdout);
    assert_eq!(out.status.code(), Some(1), "{text}");
    let line = text
        .lines()
        .find(|l| l.contains("2 autopilots heard ("))
        .unwrap_or_else(|| panic!("{text}"));
    assert!(
        line.contains("system 1 component 1")
            && line.contains("system 2 component 1")
            && line.contains("set [mavlink] system_id"),
        "{text}"
    );
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_second_vehicle_heard_later_is_named_once_counted_and_never_used() {
    let rig = rig().await;
    let mut run = rig.reckon();
    let found = run.wait_log_line("vehicle found", Duration::from_secs(30));
    assert!(found.contains("system_id=1"), "{found}");
    rig.sim.set_storm(5.0, second_vehicle());
    let line = run.wait_log_line("another autopilot heard", Duration::from_secs(20));
    assert!(line.contains("system_id=2"), "{line}");
    // The link counters' line counts it (logged every few seconds on change).
    run.wait_log_line("other_autopilots=1", Duration::from_secs(30));
    let sent = rig.sim.storm_sent();
    assert!(sent >= 5, "{sent} datagrams of the second vehicle");
    let (_, log) = run.stop();
    assert_eq!(log.matches("another autopilot heard").count(), 1, "{log}");
    // Its frames never reached the navigator: none recorded, the vehicle's were.
    let logs = rig.path("logs");
    assert_eq!(recorded_from(&logs, 2), 0);
    assert!(recorded_from(&logs, 1) > 10);
}
