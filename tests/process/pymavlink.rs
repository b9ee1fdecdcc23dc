//! Interoperability of reckon's tlogs with real pymavlink (2.4.50), using
//! bindings that pymavlink's own generator makes from `dialects/reckon.xml`:
//! pymavlink reads reckon's tlogs, reckon replays a tlog pymavlink wrote
//! (MAVProxy-style, interleaved with unrelated traffic), and a pymavlink
//! "autopilot" talks to a live `reckon run` whose recording is then
//! replayed and must reproduce what the live run said.
//!
//! These tests FAIL (never skip) when pymavlink is missing: see
//! `tests/python/requirements.txt` and `$RECKON_PYTHON`.

use crate::common;
use crate::synth;
use common::{process::*, pty::PtyDevice, python::*, tlog::*, wire::*};
use reckon::link::config::MavlinkConfig;
use reckon::nav::NavConfig;
use reckon::record::{RecorderConfig, TlogReader, TlogWriter};
use reckon::replay::{replay_file, ReplayOptions};
use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};
use synth::{live_run, Mission};

#[test]
fn pymavlink_reads_reckon_tlogs_with_the_dialect() {
    let d = tempfile::tempdir().unwrap();
    let w = TlogWriter::new(RecorderConfig {
        dir: d.path().to_path_buf(),
        ..Default::default()
    })
    .unwrap();
    let (_events, w) = live_run(
        &Mission::default(),
        NavConfig::default(),
        MavlinkConfig::default(),
        w,
    );
    let path = w.current_path().unwrap().to_path_buf();
    w.close().unwrap();

    let py = rec_tlog("read", &path);
    assert_eq!(py["bad"], 0, "pymavlink found bad data: {py}");
    let mine = tlog_counts(&path);
    for name in [
        "RECKON_DVL_RAW",
        "RECKON_HEADING_RAW",
        "RECKON_NAV_STATUS",
        "RECKON_CALIBRATION",
        "GPS_RAW_INT",
        "HEARTBEAT",
        "SCALED_PRESSURE2",
    ] {
        let n = mine.get(name).copied().unwrap_or(0);
        assert!(n > 0, "{name} missing from the tlog");
        assert_eq!(
            py["counts"][name].as_u64(),
            Some(n),
            "{name}: pymavlink {} vs reckon {n}",
            py["counts"][name]
        );
    }
    // Field values and timestamps agree.
    let mut r = TlogReader::open(&path).unwrap();
    let (t_first, dvl) = loop {
        let rec = r.next_record().unwrap().unwrap();
        use reckon::link::dialect::{reckon as rk, AnyMessage};
        if let Some(AnyMessage::Reckon(rk::MavMessage::RECKON_DVL_RAW(m))) =
            reckon::link::framing::decode(&rec.header, rec.frame)
        {
            break (rec.time_unix_us, reckon::sample::DvlSample::from(&m));
        }
    };
    let fd = &py["first_dvl"];
    assert_eq!(fd["time_usec"].as_u64(), Some(dvl.time_us));
    assert_eq!(fd["vx"].as_f64(), Some(dvl.velocity_frd_m_s[0]));
    assert_eq!(fd["vy"].as_f64(), Some(dvl.velocity_frd_m_s[1]));
    assert_eq!(fd["valid"], 1);
    let first_ts = py["first_timestamp"].as_f64().unwrap();
    assert!(
        first_ts * 1e6 <= t_first as f64 + 1.0,
        "pymavlink timestamps are the tlog's"
    );
}

#[test]
fn reckon_replays_a_tlog_written_by_pymavlink_with_foreign_traffic() {
    let d = tempfile::tempdir().unwrap();
    let path = d.path().join("mavproxy.tlog");
    let written = rec_tlog("write", &path);
    let report = replay_file(&path, &ReplayOptions::default(), None, |_, _| {}).unwrap();
    assert_eq!(report.reader.corrupt, 0, "{:?}", report.reader);
    assert_eq!(
        report.reader.unverified,
        written["unknown"].as_u64().unwrap(),
        "unknown-dialect frames are skipped whole"
    );
    assert_eq!(report.inputs.dvl, written["dvl"].as_u64().unwrap());
    assert_eq!(report.inputs.heading, written["heading"].as_u64().unwrap());
    // Only our vehicle's GPS, never the other vehicle's (system 2).
    assert_eq!(report.inputs.gps, written["gps_ours"].as_u64().unwrap());
    assert!(report.inputs.depth > 0);
    // MAVProxy's timestamps are not reckon's: the time map is approximate.
    assert!(!report.time_map_exact);
    assert!(
        report.time_map_max_deviation_us < 5_000,
        "{}",
        report.time_map_max_deviation_us
    );
    assert!(report.solutions > 1000);
    assert_eq!(report.surfacings.len(), 2, "{:?}", report.surfacings);
    let err = report.surfacings[1].dr_error_m.unwrap();
    assert!(err < 10.0, "DR error at resurfacing {err} m");
    assert!(
        (report.distance_m - 1.5 * 300.0).abs() < 100.0,
        "{}",
        report.distance_m
    );
}

/// How the live run ends.
#[derive(Clone, Copy, PartialEq)]
enum Stop {
    /// SIGTERM: clean shutdown, the log is synced and closed.
    Term,
    /// SIGKILL while recording: the log must replay up to its last whole record.
    Kill,
}

fn live_session(duration_s: f64, stop: Stop) {
    let py = require_pymavlink();
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let d = tempfile::tempdir().unwrap();
    let ap_json = d.path().join("autopilot.json");
    let mut autopilot = Reaped(
        Command::new(&py)
            .arg(root.join("tests/python/rec_autopilot.py"))
            .arg(root.join("dialects/reckon.xml"))
            .arg("0")
            .arg(duration_s.to_string())
            .arg(&ap_json)
            .stdout(Stdio::piped())
            .stderr(Stdio::inherit())
            .spawn()
            .unwrap(),
    );
    // Start reckon once pymavlink listens (mavgen takes a moment).
    let ready = autopilot.0.stdout.take().unwrap();
    let line = wait_stdout_line(ready, "listening", Duration::from_secs(120));
    let port: u16 = line
        .trim()
        .strip_prefix("listening ")
        .and_then(|p| p.parse().ok())
        .unwrap_or_else(|| panic!("no port on {line:?}"));
    let (dvl, hdg) = (PtyDevice::new(), PtyDevice::new());
    let config = d.path().join("reckon.toml");
    std::fs::write(
        &config,
        format!(
            r#"
[mavlink]
url = "udpout:127.0.0.1:{port}"
stream_hz = 5.0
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
gps_id = 1
fix3_max_sigma_m = 5.0
[recorder]
dir = "logs"
raw_capture = true
"#,
            dvl = dvl.slave_path.display(),
            hdg = hdg.slave_path.display()
        ),
    )
    .unwrap();
    let mut reckon = Reckon::run(&config, d.path().join("reckon.log"));
    // Sensors: DVL 5 Hz forward at 1.5/k m/s, heading 30° at 10 Hz, paced by the clock.
    let t0 = Instant::now();
    let mut i = 0u64;
    while t0.elapsed().as_secs_f64() < duration_s - 1.0 {
        let t = i as f64 * 0.1;
        if let Some(w) = Duration::from_secs_f64(t).checked_sub(t0.elapsed()) {
            std::thread::sleep(w); // pacing the simulated sensors
        }
        hdg.send(hehdt(30.0).as_bytes());
        if i.is_multiple_of(2) {
            dvl.send(
                wrz(
                    [1.5 / 1.02, 0.0, 0.0],
                    true,
                    8.0,
                    1_797_300_000_000_000 + (t * 1e6) as u64,
                )
                .as_bytes(),
            );
        }
        i += 1;
    }
    if stop == Stop::Kill {
        // kill -9 while everything is still flowing.
        reckon.kill();
    }
    let st = autopilot.0.wait().unwrap();
    assert!(st.success(), "rec_autopilot.py failed");
    if stop == Stop::Term {
        // SIGTERM: reckon shuts down cleanly and closes the log.
        let _ = reckon.stop();
    }
    let log_text = reckon.log_text();

    // What the pymavlink autopilot received from reckon.
    let ap: serde_json::Value = serde_json::from_slice(&std::fs::read(&ap_json).unwrap()).unwrap();
    let rx = &ap["received"];
    assert!(
        rx["HEARTBEAT"].as_u64().unwrap_or(0) >= 10,
        "{ap}\n{log_text}"
    );
    assert!(
        rx["GPS_INPUT"].as_u64().unwrap_or(0) > 10,
        "{ap}\n{log_text}"
    );
    assert!(
        rx["RECKON_NAV_STATUS"].as_u64().unwrap_or(0) > 5,
        "{ap}\n{log_text}"
    );
    assert_eq!(rx.get("BAD_DATA"), None, "{ap}");

    // The recording: pymavlink reads it, reckon replays it and reproduces it.
    let tlog =
        find_tlog(&d.path().join("logs")).unwrap_or_else(|| panic!("no tlog recorded\n{log_text}"));
    // Raw serial capture: one file per port, the bytes as read.
    let raw_text = raw_capture_text(&d.path().join("logs"));
    assert!(
        raw_text.contains("wrz,") && raw_text.contains("$HEHDT,30.00"),
        "raw capture: {} bytes",
        raw_text.len()
    );
    let pyr = rec_tlog("read", &tlog);
    // A killed log may end in a cut record, which pymavlink reports as bad data.
    assert!(
        pyr["bad"].as_u64().unwrap() <= u64::from(stop == Stop::Kill),
        "{pyr}"
    );
    let mine = tlog_counts(&tlog);
    for name in [
        "RECKON_DVL_RAW",
        "RECKON_HEADING_RAW",
        "GPS_RAW_INT",
        "GPS_INPUT",
        "RECKON_NAV_STATUS",
    ] {
        assert!(
            mine.get(name).copied().unwrap_or(0) > 0,
            "{name} not recorded: {mine:?}"
        );
        assert_eq!(
            pyr["counts"][name].as_u64(),
            mine.get(name).copied(),
            "{name}"
        );
    }
    let opts = {
        let (nav, mavlink) = reckon::replay::load_config(&config).unwrap();
        let outputs = reckon::replay::load_outputs_config(&config).unwrap();
        ReplayOptions {
            nav,
            mavlink,
            outputs,
            ..Default::default()
        }
    };
    let report = replay_file(&tlog, &opts, None, |_, _| {}).unwrap();
    let det = &report.determinism;
    assert_eq!(report.reader.corrupt, 0, "{:?}", report.reader);
    if stop == Stop::Term {
        assert_eq!(
            report.reader.truncated_tail_bytes, None,
            "a clean shutdown closes the log cleanly"
        );
    }
    assert!(report.time_map_exact, "a reckon tlog maps time exactly");
    let n = duration_s as u64; // DVL 5 Hz, GPS 5 Hz
    assert!(
        report.inputs.dvl > 3 * n && report.inputs.gps > 2 * n,
        "{:?}",
        report.inputs
    );
    assert!(det.nav_status_recorded > 5, "{det:?}");
    assert!(
        det.identical(),
        "replay differs from the live run: {det:?}\n{log_text}"
    );
    assert!(!report.surfacings.is_empty(), "origin set from the GPS");
    // The replay's outputs (same [outputs]) would inject what the live run injected.
    let live_gps = report
        .recorded_outputs
        .get("GPS_INPUT")
        .copied()
        .unwrap_or(0);
    let replay_gps = report.outputs.get("GPS_INPUT").copied().unwrap_or(0);
    assert!(live_gps > 10, "{:?}", report.recorded_outputs);
    // The replay ticks the outputs' clock on a simulated clock at the
    // configured rate (docs/recorder.md), the live run on its own: the
    // counts agree to a tick or two at each start and stop of the
    // solutions, whatever the DVL did.
    let slack = 2 + live_gps / 50;
    match stop {
        Stop::Term | Stop::Kill => assert!(
            replay_gps.abs_diff(live_gps) <= slack,
            "{replay_gps} vs {live_gps}"
        ),
    }
}

#[test]
fn live_reckon_run_with_a_pymavlink_autopilot_records_a_replayable_log() {
    live_session(44.0, Stop::Term);
}

#[test]
fn live_reckon_run_killed_with_sigkill_replays_up_to_its_last_whole_record() {
    live_session(20.0, Stop::Kill);
}
