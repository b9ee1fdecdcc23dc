//! End to end: the dive file `reckon run` writes at a resurfacing equals,
//! byte for byte, what `reckon replay --smoothed-track` makes of the log of
//! the same run (issue 13: the smoother reads only what the recorder holds).
//!
//! Scenario: the real `reckon run` against the simulated ArduSub on an
//! ephemeral UDP port, a Water Linked DVL (`wrz`, under-reading speed by
//! 3 %) and an NMEA heading on pseudo-terminals; a surface leg, a short
//! dive, a resurfacing with a good fix; then SIGTERM.

use crate::common;

use common::{frames::wait_frames, mission::Straight, process::*, rig::Rig};
use reckon::sim::autopilot::{Flavour, SimAutopilotConfig, SimTransport};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

const LAT0: f64 = 59.9;
const LON0: f64 = 10.7;
/// 2026-01-01T00:00:00Z.
const UNIX0_US: u64 = 1_767_225_600_000_000;
const K_TRUE: f64 = 1.03;
const SPEED_M_S: f64 = 2.0;
const HEADING_DEG: f64 = 60.0;
const DIVE_FROM_S: f64 = 10.0;
const DIVE_UNTIL_S: f64 = 20.0;
const END_S: f64 = 40.0;

const MISSION: Straight = Straight {
    lat0_deg: LAT0,
    lon0_deg: LON0,
    heading_deg: HEADING_DEG,
    speed_m_s: SPEED_M_S,
    k_true: K_TRUE,
    dive_from_s: DIVE_FROM_S,
    dive_until_s: DIVE_UNTIL_S,
    unix0_us: UNIX0_US,
    end_s: END_S,
    dvl_hz: 5.0,
    heading_hz: 10.0,
};

fn dive_files(dir: &Path) -> Vec<PathBuf> {
    let mut v: Vec<PathBuf> = std::fs::read_dir(dir)
        .map(|rd| {
            rd.filter_map(|e| e.ok().map(|e| e.path()))
                .filter(|p| {
                    p.file_name()
                        .and_then(|n| n.to_str())
                        .is_some_and(|n| n.starts_with("dive-") && n.ends_with(".csv"))
                })
                .collect()
        })
        .unwrap_or_default();
    v.sort();
    v
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn run_dive_file_equals_replay_smoothed_track() {
    let mut rig = Rig::builder()
        .autopilot(SimAutopilotConfig {
            flavour: Flavour::ArduSub,
            transport: SimTransport::Udp,
            default_interval_s: 0.1,
            ..Default::default()
        })
        .truth(|t| MISSION.truth(t))
        .dvl_pty()
        .heading_pty()
        .config(
            r#"
[mavlink]
url = "{url}"
stream_hz = 10.0
reconnect_max_s = 1.0
[nav.surfacing]
dwell_s = 2.0
[nav.calibration]
min_baseline_m = 15.0
[dvl]
path = "{dvl}"
protocol = "wl-serial"
[heading]
path = "{hdg}"
protocol = "nmea"
[outputs.gps_input]
enabled = true
[recorder]
dir = "{dir}/logs"
"#,
        )
        .start()
        .await;
    let (dvl, hdg) = rig.take_ptys();
    let (dir, t0, config) = (&rig.dir, rig.t0, rig.config.clone());
    let logs = dir.path().join("logs");
    let mut run = rig.reckon();
    let stop = Arc::new(AtomicBool::new(false));
    let writer = MISSION.spawn_sensors(t0, dvl, hdg, stop.clone());

    // The dive file appears at the resurfacing (good fix after the 2 s dwell).
    let deadline = Instant::now() + Duration::from_secs(60);
    while dive_files(&logs).is_empty() && Instant::now() < deadline {
        run.assert_alive();
        tokio::time::sleep(Duration::from_millis(100)).await;
    }
    let written_at_s = t0.elapsed().as_secs_f64();
    // A little more surface time (2 s more of GPS_INPUT at the autopilot), then stop.
    wait_frames(
        &rig.sim,
        "GPS_INPUT 2 s after the dive file",
        Duration::from_secs(20),
        Some(&run),
        |rx| {
            rx.iter()
                .any(|r| r.msg_id() == 232 && r.time_s >= written_at_s + 2.0)
        },
    )
    .await;
    stop.store(true, Ordering::Relaxed);
    let (status, log) = run.stop();
    let _devices = writer.join().unwrap();
    assert!(status.success(), "reckon exited with {status}:\n{log}");
    let files = dive_files(&logs);
    assert_eq!(files.len(), 1, "one dive, one file: {files:?}\n{log}");
    assert!(
        written_at_s < DIVE_UNTIL_S + 15.0,
        "the dive file came {written_at_s:.1} s into the run (resurfaced at {DIVE_UNTIL_S} s)"
    );
    assert!(log.contains("smoothed dive written"), "{log}");
    // Written atomically: no temporary file is left behind.
    let leftovers: Vec<_> = std::fs::read_dir(&logs)
        .unwrap()
        .filter_map(|e| e.ok())
        .filter(|e| e.file_name().to_string_lossy().ends_with(".tmp"))
        .collect();
    assert!(leftovers.is_empty(), "{leftovers:?}");
    let live = std::fs::read_to_string(&files[0]).unwrap();
    let name = files[0].file_name().unwrap().to_str().unwrap().to_string();

    // The dive file: the smoother's header, one row per DVL step of the dive.
    let mut lines = live.lines();
    assert_eq!(
        lines.next(),
        Some(reckon::nav::smoother::SMOOTHED_CSV_HEADER)
    );
    let header: Vec<&str> = reckon::nav::smoother::SMOOTHED_CSV_HEADER
        .split(',')
        .collect();
    let col = |name: &str| header.iter().position(|h| *h == name).unwrap();
    let rows: Vec<Vec<&str>> = lines.map(|l| l.split(',').collect()).collect();
    // ~10 s dive plus the dwell at each end, at 5 Hz.
    assert!(rows.len() > 40 && rows.len() < 200, "{} rows", rows.len());
    let last = rows.last().unwrap();
    let num = |name: &str| last[col(name)].parse::<f64>().unwrap();
    // The dive went ~20–30 m along the heading from its start fix.
    let (n, e) = (num("north_m"), num("east_m"));
    let along = n * HEADING_DEG.to_radians().cos() + e * HEADING_DEG.to_radians().sin();
    assert!(along > 15.0 && along < 40.0, "along {along} ({n}, {e})");

    // The replay of the log directory, with the same configuration.
    let out = dir.path().join("smoothed.csv");
    let summary = dir.path().join("summary.json");
    let r = reckon()
        .arg("replay")
        .arg(&logs)
        .arg("--config")
        .arg(&config)
        .arg("--smoothed-track")
        .arg(&out)
        .arg("--json")
        .arg(&summary)
        .output()
        .unwrap();
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    let replayed = std::fs::read_to_string(&out).unwrap();
    assert_eq!(
        replayed, live,
        "reckon replay --smoothed-track differs from the live dive file"
    );
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&summary).unwrap()).unwrap();
    let dives = json["dives"].as_array().unwrap();
    assert_eq!(dives.len(), 1, "{dives:?}");
    let d = &dives[0];
    eprintln!("{name}: {} rows, summary {d}", rows.len());
    assert_eq!(d["smoothed"], true, "{d}");
    assert_eq!(d["file"], name.as_str(), "{d}");
    assert!(d.get("reason").is_none(), "{d}");
    let closure = d["closure_m"].as_f64().unwrap();
    let corr = d["max_correction_m"].as_f64().unwrap();
    assert!(
        closure.is_finite() && corr.is_finite() && corr >= 0.0,
        "{d}"
    );
    let t_start = d["start_time_us"].as_u64().unwrap();
    let t_end = d["end_time_us"].as_u64().unwrap();
    assert!(t_end > t_start, "{d}");
    assert!(
        rows[0][0].parse::<u64>().unwrap() >= t_start && last[0].parse::<u64>().unwrap() <= t_end,
        "{d}"
    );
    assert!(
        json["determinism"]["nav_status_mismatched"] == 0,
        "{}",
        json["determinism"]
    );
}
