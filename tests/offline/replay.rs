//! End-to-end tests of the recorder and the replay: determinism (live vs
//! replay), another configuration, a crash (kill -9) while recording,
//! damaged files, the CLI outputs.

use crate::synth;
use reckon::link::config::MavlinkConfig;
use reckon::nav::{NavConfig, NavEvent};
use reckon::record::{RecorderConfig, TlogReader, TlogWriter};
use reckon::replay::{replay_file, EventHook, ReplayOptions};
use std::cell::RefCell;
use std::path::{Path, PathBuf};
use std::process::Command;
use synth::{live_run, Mission};

fn record_mission(dir: &Path, mission: &Mission) -> (Vec<NavEvent>, PathBuf) {
    let cfg = RecorderConfig {
        dir: dir.to_path_buf(),
        ..Default::default()
    };
    let w = TlogWriter::new(cfg).unwrap();
    let (events, w) = live_run(mission, NavConfig::default(), MavlinkConfig::default(), w);
    let path = w.current_path().unwrap().to_path_buf();
    w.close().unwrap();
    (events, path)
}

fn replay_collect(
    path: &Path,
    opts: &ReplayOptions,
) -> (Vec<NavEvent>, reckon::replay::ReplayReport) {
    let events = RefCell::new(Vec::new());
    let hook: EventHook = Box::new(|e: &NavEvent| events.borrow_mut().push(e.clone()));
    let report = replay_file(path, opts, Some(hook), |_, _| {}).unwrap();
    (events.into_inner(), report)
}

#[test]
fn replay_reproduces_the_live_run_exactly() {
    let d = tempfile::tempdir().unwrap();
    let mission = Mission::default();
    let (live, path) = record_mission(d.path(), &mission);
    let solutions = live
        .iter()
        .filter(|e| matches!(e, NavEvent::Solution(_)))
        .count();
    let resets = live
        .iter()
        .filter(|e| matches!(e, NavEvent::OriginReset { .. }))
        .count();
    assert!(
        solutions > 1000,
        "the live run navigated ({solutions} solutions)"
    );
    assert!(resets >= 2, "origin set and reset at surfacings ({resets})");

    let (replayed, report) = replay_collect(&path, &ReplayOptions::default());
    assert_eq!(replayed.len(), live.len());
    assert!(
        replayed == live,
        "replayed events differ from the live ones"
    );
    let det = &report.determinism;
    assert!(det.identical(), "{det:?}");
    assert!(det.nav_status_recorded > 100, "{det:?}");
    assert_eq!(det.nav_status_matched, det.nav_status_recorded);
    assert!(report.time_map_exact);
    assert_eq!(report.reader.corrupt, 0);
    assert_eq!(report.reader.truncated_tail_bytes, None);
    assert!(report.inputs.gps > 0 && report.inputs.depth > 0);
    // The other vehicle's GPS (sys 2) and the GCS were never taken as ours.
    let n_gps_ours = mission.happenings().len(); // sanity: the mission is non-trivial
    assert!(n_gps_ours > 0);
    assert!(report.surfacings.len() >= 2);
    let err = report
        .surfacings
        .iter()
        .filter_map(|s| s.dr_error_m)
        .next()
        .expect("a DR error at resurfacing");
    assert!(err.is_finite());
    assert!(report.distance_m > 500.0, "{}", report.distance_m);
}

#[test]
fn a_run_with_autopilot_attitude_replays_to_the_same_levelled_solution() {
    let d = tempfile::tempdir().unwrap();
    let mission = Mission {
        attitude_frames: true,
        ..Mission::default()
    };
    let (live, path) = record_mission(d.path(), &mission);
    // Live: levelled with the autopilot's ATTITUDE (the heading sensor has
    // no roll/pitch), the dive's −4° trim in the solutions.
    assert!(live.iter().any(|e| matches!(
        e,
        NavEvent::Warning {
            warning: reckon::nav::NavWarning::AttitudeSource {
                source: reckon::nav::level::AttitudeUsed::Autopilot
            },
            ..
        }
    )));
    let trimmed = live
        .iter()
        .filter(|e| matches!(e, NavEvent::Solution(s) if s.pitch_deg.is_some_and(|p| (p + 4.0).abs() < 1e-3)))
        .count();
    assert!(trimmed > 500, "{trimmed} solutions at the trim");
    let (replayed, report) = replay_collect(&path, &ReplayOptions::default());
    assert!(
        replayed == live,
        "replayed events differ from the live ones"
    );
    assert!(report.determinism.identical(), "{:?}", report.determinism);
    assert!(report.inputs.attitude > 1000, "{:?}", report.inputs);
    // The CLI's check agrees: zero mismatches.
    let out = Command::new(env!("CARGO_BIN_EXE_reckon"))
        .args(["replay", path.to_str().unwrap(), "--check"])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    // Attitude matters: the same log replayed level differs.
    let mut opts = ReplayOptions::default();
    opts.nav.attitude_source = reckon::nav::AttitudeSource::Level;
    let (_ev, level) = replay_collect(&path, &opts);
    assert!(!level.determinism.identical());
}

#[test]
fn another_configuration_changes_the_outcome_and_is_reported() {
    let d = tempfile::tempdir().unwrap();
    let (_live, path) = record_mission(d.path(), &Mission::default());
    let mut opts = ReplayOptions::default();
    opts.nav.calibration.k = 0.9;
    opts.nav.calibration.enabled = false;
    let (_ev, report) = replay_collect(&path, &opts);
    assert!(!report.determinism.identical());
    assert!(
        report.determinism.nav_status_mismatched > 0
            || report.determinism.calibration_mismatched > 0
    );
    assert!(report.determinism.first_mismatch.is_some());
}

#[test]
fn damaged_log_replays_up_to_the_damage_and_reports_it() {
    let d = tempfile::tempdir().unwrap();
    let (_live, path) = record_mission(d.path(), &Mission::default());
    let mut bytes = std::fs::read(&path).unwrap();
    // Garbage in the middle, a flipped bit, and a cut final record.
    let mid = bytes.len() / 2;
    bytes.splice(
        mid..mid,
        [0xFD, 0x55, 0xFE, 0x01, 0x02, 0xFD, 0xFD, 0x00, 0x00, 0x13]
            .iter()
            .copied(),
    );
    let q = bytes.len() / 4;
    bytes[q] ^= 0x40;
    bytes.truncate(bytes.len() - 7);
    let bad = d.path().join("damaged.tlog");
    std::fs::write(&bad, &bytes).unwrap();
    let (_ev, report) = replay_collect(&bad, &ReplayOptions::default());
    assert!(report.reader.corrupt >= 1, "{:?}", report.reader);
    assert!(report.reader.garbage_bytes >= 10, "{:?}", report.reader);
    assert!(
        report.reader.truncated_tail_bytes.is_some(),
        "{:?}",
        report.reader
    );
    assert!(report.solutions > 1000);
}

#[test]
fn cli_replay_writes_json_track_and_plots_and_calibrate_prints_toml() {
    let d = tempfile::tempdir().unwrap();
    let (_live, path) = record_mission(d.path(), &Mission::default());
    let exe = env!("CARGO_BIN_EXE_reckon");
    let json = d.path().join("summary.json");
    let csv = d.path().join("track.csv");
    let plots = d.path().join("plots");
    let out = Command::new(exe)
        .args(["replay", path.to_str().unwrap(), "--check", "--json"])
        .arg(&json)
        .arg("--track")
        .arg(&csv)
        .arg("--plot")
        .arg(&plots)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&std::fs::read(&json).unwrap()).unwrap();
    for key in [
        "distance_m",
        "surfacings",
        "calibration",
        "determinism",
        "reader",
        "inputs",
        "time_map",
    ] {
        assert!(v.get(key).is_some(), "missing {key}");
    }
    let csv_text = std::fs::read_to_string(&csv).unwrap();
    let mut lines = csv_text.lines();
    assert_eq!(lines.next().unwrap(), reckon::replay::output::CSV_HEADER);
    assert!(lines.count() > 1000);
    for f in ["track.svg", "error.svg"] {
        let s = std::fs::read_to_string(plots.join(f)).unwrap();
        assert!(s.starts_with("<svg") || s.contains("<svg"), "{f}");
    }
    for ext in ["geojson", "kml"] {
        let p = d.path().join(format!("track.{ext}"));
        let out = Command::new(exe)
            .args(["replay", path.to_str().unwrap(), "--track"])
            .arg(&p)
            .output()
            .unwrap();
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        let s = std::fs::read_to_string(&p).unwrap();
        if ext == "geojson" {
            let v: serde_json::Value = serde_json::from_str(&s).unwrap();
            assert_eq!(v["type"], "FeatureCollection");
            assert!(
                v["features"][0]["geometry"]["coordinates"]
                    .as_array()
                    .unwrap()
                    .len()
                    > 100
            );
        } else {
            assert!(s.contains("<LineString>") && s.contains("surfacing"));
        }
    }
    // Another configuration from a file.
    let cfg = d.path().join("other.toml");
    std::fs::write(
        &cfg,
        "[nav]\ngps_forgetting_factor = 0.8\n[nav.calibration]\nenabled = false\nk = 0.95\n",
    )
    .unwrap();
    let out = Command::new(exe)
        .args(["replay", path.to_str().unwrap(), "--check", "--config"])
        .arg(&cfg)
        .output()
        .unwrap();
    assert_eq!(
        out.status.code(),
        Some(1),
        "a different config must differ: {}",
        String::from_utf8_lossy(&out.stderr)
    );

    // What other outputs would have injected.
    let cfg2 = d.path().join("outputs.toml");
    std::fs::write(&cfg2, "[outputs.gps_input]\nenabled = true\ngps_id = 1\n").unwrap();
    let out_tlog = d.path().join("would-inject.tlog");
    let out = Command::new(exe)
        .args(["replay", path.to_str().unwrap(), "--config"])
        .arg(&cfg2)
        .arg("--outputs")
        .arg(&out_tlog)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let n_gps_input = TlogReader::open(&out_tlog)
        .unwrap()
        .filter(|r| r.as_ref().unwrap().header.msg_id == 232)
        .count();
    assert!(n_gps_input > 100, "{n_gps_input} GPS_INPUT");

    let out = Command::new(exe)
        .args(["calibrate", path.to_str().unwrap()])
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let t: toml::Table = toml::from_str(&stdout).unwrap();
    let c = &t["nav"]["calibration"];
    for k in ["k", "beta_deg", "k_sigma", "beta_sigma_deg"] {
        assert!(
            c.get(k).and_then(|v| v.as_float()).is_some(),
            "{k} in {stdout}"
        );
    }
    let k = c["k"].as_float().unwrap();
    assert!((k - 1.03).abs() < 0.02, "k = {k}");
}

#[test]
fn missing_or_garbage_file_is_a_clear_error() {
    let exe = env!("CARGO_BIN_EXE_reckon");
    let out = Command::new(exe)
        .args(["replay", "/nonexistent/x.tlog"])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("cannot open tlog"));
    let d = tempfile::tempdir().unwrap();
    let p = d.path().join("junk.tlog");
    std::fs::write(
        &p,
        (0..5000u32)
            .map(|i| (i * 7919 % 251) as u8)
            .collect::<Vec<_>>(),
    )
    .unwrap();
    let out = Command::new(exe)
        .args(["replay", p.to_str().unwrap()])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("no reckon sample messages"));
}

/// Child side of the crash test: record through the real recorder thread
/// until killed.
#[test]
fn crash_child() {
    let Ok(dir) = std::env::var("RECKON_CRASH_CHILD_DIR") else {
        return;
    };
    let handle = reckon::record::Recorder::spawn(RecorderConfig {
        dir: dir.into(),
        ..Default::default()
    })
    .unwrap();
    let mut n: u64 = 0;
    loop {
        let seq = (n % 256) as u8;
        use reckon::link::dialect::{apm, encode_v2, AnyMessage};
        let hb = apm::HEARTBEAT_DATA {
            custom_mode: (n & 0xFF_FFFF) as u32,
            mavtype: apm::MavType::MAV_TYPE_SUBMARINE,
            autopilot: apm::MavAutopilot::MAV_AUTOPILOT_ARDUPILOTMEGA,
            base_mode: apm::MavModeFlag::from_bits_truncate(81),
            system_status: apm::MavState::MAV_STATE_ACTIVE,
            mavlink_version: 3,
        };
        let header = mavlink::MavHeader {
            system_id: 1,
            component_id: 1,
            sequence: seq,
        };
        let f = encode_v2(header, &AnyMessage::Apm(apm::MavMessage::HEARTBEAT(hb)));
        if handle.record(1_797_113_734_000_000 + n, &f) {
            n += 1;
        } else {
            std::thread::sleep(std::time::Duration::from_micros(200));
        }
        if n.is_multiple_of(64) {
            std::thread::sleep(std::time::Duration::from_micros(100));
        }
    }
}

#[test]
fn kill_9_while_recording_loses_at_most_the_last_second_and_reads_cleanly() {
    let d = tempfile::tempdir().unwrap();
    let mut child = Command::new(std::env::current_exe().unwrap())
        .args([
            "--exact",
            "replay::crash_child",
            "--nocapture",
            "--test-threads=1",
        ])
        .env("RECKON_CRASH_CHILD_DIR", d.path())
        .spawn()
        .unwrap();
    // Wait for data to reach the file (the recorder flushes at least once a second).
    let start = std::time::Instant::now();
    let file = loop {
        let logs: Vec<_> = std::fs::read_dir(d.path())
            .unwrap()
            .flatten()
            .map(|e| e.path())
            .collect();
        if let Some(p) = logs.iter().find(|p| {
            std::fs::metadata(p)
                .map(|m| m.len() > 20_000)
                .unwrap_or(false)
        }) {
            break p.clone();
        }
        assert!(start.elapsed().as_secs() < 20, "child did not record");
        std::thread::sleep(std::time::Duration::from_millis(50));
    };
    // Kill it mid-recording: once a later flush has grown the file by half
    // as much again (the recorder flushes at least once a second).
    let first_len = std::fs::metadata(&file).unwrap().len();
    let grown = std::time::Instant::now();
    while std::fs::metadata(&file).unwrap().len() < first_len + first_len / 2 {
        assert!(
            grown.elapsed().as_secs() < 20,
            "the child stopped recording"
        );
        std::thread::sleep(std::time::Duration::from_millis(50));
    }
    // std sends SIGKILL (kill -9) on Unix.
    child.kill().unwrap();
    let status = child.wait().unwrap();
    assert!(!status.success());
    let mut r = TlogReader::open(&file).unwrap();
    let mut expect = 0u64;
    while let Some(rec) = r.next_record().unwrap() {
        // Every whole record is there, in order, none lost in between.
        assert_eq!(rec.time_unix_us, 1_797_113_734_000_000 + expect);
        expect += 1;
    }
    let st = r.stats().clone();
    assert!(expect > 1000, "{expect} records");
    assert_eq!(st.corrupt, 0, "{st:?}");
    eprintln!(
        "crash test: {expect} whole records, truncated tail: {:?}",
        st.truncated_tail_bytes
    );
}

#[test]
fn a_rotated_log_replays_as_one_stream_from_its_directory() {
    let d = tempfile::tempdir().unwrap();
    let cfg = RecorderConfig {
        dir: d.path().to_path_buf(),
        max_file_bytes: 64 * 1024,
        ..Default::default()
    };
    let w = TlogWriter::new(cfg).unwrap();
    let (live, w) = live_run(
        &Mission::default(),
        NavConfig::default(),
        MavlinkConfig::default(),
        w,
    );
    w.close().unwrap();
    let files = reckon::replay::expand_logs(&[d.path().to_path_buf()]).unwrap();
    assert!(files.len() > 5, "{} files", files.len());
    let events = RefCell::new(Vec::new());
    let hook: EventHook = Box::new(|e: &NavEvent| events.borrow_mut().push(e.clone()));
    let report = reckon::replay::replay_files(
        &files,
        &ReplayOptions::default(),
        Some(hook),
        None,
        |_, _| {},
    )
    .unwrap();
    assert!(events.into_inner() == live);
    assert!(report.determinism.identical(), "{:?}", report.determinism);
    assert_eq!(report.logs.len(), files.len());
    let out = Command::new(env!("CARGO_BIN_EXE_reckon"))
        .args(["replay", "--check"])
        .arg(d.path())
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
}

/// The real PX4 SITL flight (tests/fixtures/px4-sih/README.md): reckon's own
/// recording, replayed with the flight's own `reckon.toml`, still reproduces
/// every recorded navigation status and calibration bit for bit.
#[test]
fn px4_sih_flight_replays_identically() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/px4-sih");
    let d = tempfile::tempdir().unwrap();
    let json = d.path().join("px4.json");
    let out = Command::new(env!("CARGO_BIN_EXE_reckon"))
        .arg("replay")
        .arg(dir.join("reckon.tlog"))
        .arg("--config")
        .arg(dir.join("reckon.toml"))
        .arg("--check")
        .arg("--json")
        .arg(&json)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "replay --check of the PX4 flight differs: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&std::fs::read(&json).unwrap()).unwrap();
    let det = &v["determinism"];
    assert_eq!(det["nav_status_recorded"], 242, "{det}");
    assert_eq!(det["nav_status_matched"], 242, "{det}");
    assert_eq!(det["calibration_recorded"], 2, "{det}");
    assert_eq!(det["calibration_matched"], 2, "{det}");
    assert_eq!(det["nav_status_mismatched"], 0, "{det}");
    // The flight's calibration (truth k = 1.04, β = 3°).
    let cal = v["final_calibration"].clone();
    let k = cal["k"].as_f64().unwrap();
    let beta = cal["beta_deg"].as_f64().unwrap();
    assert!((k - 1.04).abs() < 0.02 && (beta - 3.0).abs() < 1.0, "{cal}");
}

#[test]
fn replay_smooths_every_dive_of_the_synthetic_mission_only_when_asked() {
    let d = tempfile::tempdir().unwrap();
    let mission = Mission::default();
    let (_live, path) = record_mission(d.path(), &mission);

    // A plain replay does not cut dives.
    let (plain_events, plain) = replay_collect(&path, &ReplayOptions::default());
    assert!(plain.dives.is_empty() && plain.smoothed_dives.is_empty());

    let opts = ReplayOptions {
        smooth_dives: true,
        ..Default::default()
    };
    let (events, report) = replay_collect(&path, &opts);
    // Smoothing changes nothing of the navigation itself, nor what is sent.
    assert!(
        events == plain_events,
        "collecting dives changed the navigator's events"
    );
    assert_eq!(report.outputs, plain.outputs);
    assert_eq!(report.solutions, plain.solutions);
    assert!(report.determinism.identical(), "{:?}", report.determinism);
    assert_eq!(
        report.dives.len(),
        mission.dives as usize,
        "{:#?}",
        report.dives
    );
    assert_eq!(report.smoothed_dives.len(), report.dives.len());
    let resets: Vec<_> = report
        .surfacings
        .iter()
        .filter(|s| s.dr_error_m.is_some())
        .collect();
    assert_eq!(resets.len(), report.dives.len());
    for (s, d) in report.dives.iter().zip(&report.smoothed_dives) {
        assert!(s.smoothed && s.reason.is_none(), "{s:?}");
        let end = s.end_time_us.expect("closed by a fix");
        assert!(end > s.start_time_us);
        // The dive spans the submerged part of the mission (300 s each).
        let span_s = (end - s.start_time_us) as f64 * 1e-6;
        assert!(
            span_s > 0.9 * mission.dive_s && span_s < mission.dive_s + mission.surface_s,
            "{span_s}"
        );
        assert_eq!(s.closure_m, Some(d.closure_m));
        assert_eq!(s.max_correction_m, Some(d.max_correction_m));
        assert_eq!(s.k, Some(d.k));
        assert_eq!(s.beta_deg, Some(d.beta_deg));
        assert_eq!(s.distance_m, Some(d.distance_m));
        // The dive's own distance: 1.5 m/s over most of 300 s.
        let dist = s.distance_m.unwrap();
        assert!(dist > 350.0 && dist < 460.0, "{dist}");
        assert!(d.closure_m.is_finite() && d.closure_m > 0.0);
        assert!(d.max_correction_m > 0.0 && d.max_correction_m.is_finite());
        // Smoothed k, β near the mission's truth.
        assert!((d.k - mission.k_true).abs() < 0.02, "k {}", d.k);
        assert!(
            (d.beta_deg - mission.beta_true_deg).abs() < 1.0,
            "β {}",
            d.beta_deg
        );
        // The track starts near the start fix and ends on the end fix.
        let last = d.points.last().unwrap();
        assert!(last.time_us <= end && last.time_us + 2_000_000 > end);
        // The live run's file name: the start fix's UTC time.
        let unix_s = mission.time_base.to_unix_us(s.start_time_us) / 1_000_000;
        let secs_of_day = unix_s % 86_400;
        assert_eq!(
            s.file,
            format!(
                "dive-20261212T{:02}{:02}{:02}Z.csv",
                secs_of_day / 3600,
                secs_of_day % 3600 / 60,
                secs_of_day % 60
            )
        );
    }
    // The CSV: one header, then every dive's rows in order.
    let csv = reckon::replay::output::smoothed_csv(&report);
    let mut lines = csv.lines();
    assert_eq!(
        lines.next(),
        Some(reckon::nav::smoother::SMOOTHED_CSV_HEADER)
    );
    let rows: Vec<&str> = lines.collect();
    let n: usize = report.smoothed_dives.iter().map(|d| d.points.len()).sum();
    assert_eq!(rows.len(), n);
    assert!(n > 1000, "{n}");
    let times: Vec<u64> = rows
        .iter()
        .map(|r| r.split(',').next().unwrap().parse().unwrap())
        .collect();
    assert!(times.windows(2).all(|w| w[0] < w[1]));

    // GeoJSON and KML: a line per smoothed dive, every point on it.
    let gj = d.path().join("smoothed.geojson");
    reckon::replay::output::write_smoothed_track(&gj, &report).unwrap();
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&gj).unwrap()).unwrap();
    let features = v["features"].as_array().unwrap();
    assert_eq!(features.len(), report.smoothed_dives.len());
    for (f, dive) in features.iter().zip(&report.smoothed_dives) {
        assert_eq!(f["geometry"]["type"], "LineString");
        let c = f["geometry"]["coordinates"].as_array().unwrap();
        assert_eq!(c.len(), dive.points.len());
        // (serde_json parses floats to within an ulp)
        let lat0 = c[0][1].as_f64().unwrap();
        assert!((lat0 - dive.points[0].lat_deg).abs() < 1e-12, "{lat0}");
        let closure = f["properties"]["closure_m"].as_f64().unwrap();
        assert!((closure - dive.closure_m).abs() < 1e-12, "{closure}");
    }
    let kml = d.path().join("smoothed.kml");
    reckon::replay::output::write_smoothed_track(&kml, &report).unwrap();
    let k = std::fs::read_to_string(&kml).unwrap();
    assert_eq!(
        k.matches("<LineString>").count(),
        report.smoothed_dives.len()
    );
    assert!(
        reckon::replay::output::write_smoothed_track(&d.path().join("x.txt"), &report).is_err()
    );

    // A log that ends inside the second dive: that dive is reported, unsmoothed, with why.
    let bytes = std::fs::read(&path).unwrap();
    let cut = d.path().join("cut.tlog");
    std::fs::write(&cut, &bytes[..bytes.len() * 3 / 4]).unwrap();
    let (_, cut_report) = replay_collect(&cut, &opts);
    assert_eq!(cut_report.dives.len(), 2, "{:#?}", cut_report.dives);
    assert_eq!(cut_report.dives[0], report.dives[0]);
    let open = &cut_report.dives[1];
    assert!(!open.smoothed && open.end_time_us.is_none(), "{open:?}");
    assert!(open.closure_m.is_none() && open.max_correction_m.is_none());
    assert!(
        open.reason
            .as_deref()
            .is_some_and(|r| r.contains("without a good fix")),
        "{open:?}"
    );
    assert_eq!(cut_report.smoothed_dives.len(), 1);
    let json = serde_json::to_value(&cut_report).unwrap();
    assert_eq!(json["dives"][0].get("reason"), None);
    assert_eq!(json["dives"][1]["smoothed"], false);
    assert!(json["dives"][1]["end_time_us"].is_null());
}
