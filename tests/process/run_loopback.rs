//! End to end: the real `reckon run` binary against a simulated autopilot on
//! an ephemeral port, with pseudo-terminal sensors fed real wire formats
//! (Water Linked `wrz` with its CRC-8, NMEA `$HEHDT`). What the autopilot
//! received is decoded with pymavlink (bindings generated from
//! dialects/reckon.xml by pymavlink's mavgen) and checked against the truth.
//!
//! Scenario: a surfaced calibration leg in a straight line with a DVL that
//! under-reads speed by 3 % (k = 1.03), a dive, and (ArduSub case) a bottom
//! lock loss at the end.

use crate::common;

use common::{frames::*, process::*, pty::*, python::*, rig::Rig, wire::*};
use reckon::geo::{EllipsoidName, GeoPoint};
use reckon::link::dialect::apm::{self, MavMessage};
use reckon::link::dialect::{reckon as rk, AnyMessage};
use reckon::sim::autopilot::{Flavour, SimAutopilotConfig, SimTransport, TruthState};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

const LAT0: f64 = -33.85;
const LON0: f64 = 151.25;
/// 2026-01-01T00:00:00Z: GPS week 2399, 4 days + 18 s into it.
const UNIX0_US: u64 = 1_767_225_600_000_000;
const WEEK0_MS: f64 = ((4 * 86_400 + 18) * 1000) as f64;
const K_TRUE: f64 = 1.03;
const SPEED_M_S: f64 = 2.0;
const HEADING_DEG: f64 = 30.0;
const DIVE_DEPTH_M: f64 = 3.0;

#[derive(Clone, Copy)]
struct Scenario {
    surface_until_s: f64,
    lock_lost_from_s: f64,
    end_s: f64,
}

impl Scenario {
    fn truth(&self, t: f64) -> TruthState {
        let p = EllipsoidName::Wgs84.ellipsoid().direct(
            GeoPoint::from_degrees(LAT0, LON0),
            HEADING_DEG,
            SPEED_M_S * t,
        );
        TruthState {
            lat_deg: p.lat_deg(),
            lon_deg: p.lon_deg(),
            depth_m: if t < self.surface_until_s {
                0.0
            } else {
                DIVE_DEPTH_M
            },
            heading_deg: HEADING_DEG,
            roll_deg: 0.0,
            pitch_deg: 0.0,
            unix_time_us: UNIX0_US + (t * 1e6) as u64,
        }
    }
    fn bottom_lock(&self, t: f64) -> bool {
        t < self.lock_lost_from_s
    }
}

/// What the sensor thread did: its devices back, and the truth-clock time at
/// which it actually wrote the first report without bottom lock (a loaded
/// machine can write it later than the scenario's nominal second).
struct Written {
    devices: (PtyDevice, PtyDevice),
    lock_lost_written_s: Option<f64>,
}

/// Writes the DVL (5 Hz) and heading (10 Hz) sentences, paced by the truth clock.
fn spawn_sensors(
    sc: Scenario,
    t0: Instant,
    dvl: PtyDevice,
    hdg: PtyDevice,
    stop: Arc<AtomicBool>,
) -> std::thread::JoinHandle<Written> {
    std::thread::spawn(move || {
        let mut i = 0u64;
        let mut lock_lost_written_s = None;
        while !stop.load(Ordering::Relaxed) {
            let t = i as f64 * 0.1;
            if t > sc.end_s + 10.0 {
                break;
            }
            if let Some(wait) = Duration::from_secs_f64(t).checked_sub(t0.elapsed()) {
                std::thread::sleep(wait); // pacing the simulated sensors, not synchronisation
            }
            hdg.send(hehdt(HEADING_DEG).as_bytes());
            if i.is_multiple_of(2) {
                let lock = sc.bottom_lock(t);
                let v = if lock {
                    [SPEED_M_S / K_TRUE, 0.0, 0.0]
                } else {
                    [0.0; 3]
                };
                let alt = if lock { 10.0 } else { -1.0 };
                dvl.send(wrz(v, lock, alt, UNIX0_US + (t * 1e6) as u64).as_bytes());
                if !lock && lock_lost_written_s.is_none() {
                    lock_lost_written_s = Some(t0.elapsed().as_secs_f64());
                }
            }
            i += 1;
        }
        Written {
            devices: (dvl, hdg),
            lock_lost_written_s,
        }
    })
}

fn ne_error_m(lat: f64, lon: f64, truth: &TruthState) -> f64 {
    let e = EllipsoidName::Wgs84.ellipsoid();
    e.distance_m(
        GeoPoint::from_degrees(lat, lon),
        GeoPoint::from_degrees(truth.lat_deg, truth.lon_deg),
    )
}

fn f(v: &serde_json::Value) -> f64 {
    v.as_f64().unwrap_or_else(|| panic!("not a number: {v}"))
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn ardusub_gps_input_end_to_end() {
    require_pymavlink();
    let sc = Scenario {
        surface_until_s: 16.0,
        lock_lost_from_s: 24.5,
        end_s: 29.5,
    };
    let mut rig = Rig::builder()
        .autopilot(SimAutopilotConfig {
            flavour: Flavour::ArduSub,
            transport: SimTransport::Udp,
            default_interval_s: 0.1,
            ..Default::default()
        })
        .truth(move |t| sc.truth(t))
        .dvl_pty()
        .heading_pty()
        .config(
            r#"
state_file = "state.json"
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
gps_id = 1
fix3_max_sigma_m = 5.0
[outputs.vision_position_delta]
enabled = true
[outputs.vision_position_estimate]
enabled = true
[outputs.odometry]
enabled = true
flavour = "ardupilot"
[outputs.set_gps_global_origin]
enabled = true
"#,
        )
        .start()
        .await;
    let (dvl, hdg) = rig.take_ptys();
    let (sim, t0) = (&rig.sim, rig.t0);
    let mut reckon = rig.reckon();
    let stop = Arc::new(AtomicBool::new(false));
    let writer = spawn_sensors(sc, t0, dvl, hdg, stop.clone());

    // Synchronise on what the autopilot sees: a GPS_INPUT after the end of the scenario.
    let end = sc.end_s;
    let waited = sim
        .wait_for(Duration::from_secs(50), |rx| {
            rx.iter().any(|r| r.time_s >= end && r.msg_id() == 232)
        })
        .await;
    stop.store(true, Ordering::Relaxed);
    let (status, log) = reckon.stop();
    // Keep the ptys open: the restart below opens them again.
    let written = writer.join().unwrap();
    let _devices = written.devices;
    waited.unwrap_or_else(|rx| panic!("no GPS_INPUT by t={end} s ({} frames):\n{log}", rx.len()));
    // The loss is judged from when the no-lock report really reached the pty,
    // not from the scenario's nominal second: reckon must react within
    // REACT_S of the byte arriving, however late the writer was scheduled —
    // after the 2 s of `[outputs.announce] short_gap_s`, during which
    // GPS_INPUT keeps its fix type (a dropped ping is not a lost fix).
    const REACT_S: f64 = 2.0 + 0.8;
    let lost_at = written
        .lock_lost_written_s
        .expect("the sensor thread wrote the no-lock report");
    assert!(
        lost_at >= sc.lock_lost_from_s && lost_at + REACT_S < sc.end_s,
        "no-lock report written at t={lost_at:.2} s: the scenario has no loss window left"
    );
    assert!(
        status.success(),
        "reckon exited with {status} after SIGTERM:\n{log}"
    );

    // Everything reckon sent decodes with pymavlink, reckon's own messages included.
    // (A consistent snapshot after reckon exited: frames and their bytes.)
    let (rx, raw) = sim.snapshot();
    let py = pymavlink_decode(&raw);
    let summary = of_type(&py, "_SUMMARY");
    assert_eq!(summary[0]["bad"], 0, "pymavlink found bad data");
    assert_eq!(
        py.len() - 1,
        rx.len(),
        "pymavlink and reckon's decoder disagree on the frame count"
    );

    // HEARTBEAT: an onboard controller with the vehicle's system id, component 191.
    let hb = of_type(&py, "HEARTBEAT");
    assert!(hb.len() >= 20, "{} heartbeats in ~30 s", hb.len());
    assert!(hb.iter().all(|h| h["type"] == 18
        && h["autopilot"] == 8
        && h["_sysid"] == 1
        && h["_compid"] == 191));
    // Streams requested with MAV_CMD_SET_MESSAGE_INTERVAL (511) at 10 Hz.
    let cmds = of_type(&py, "COMMAND_LONG");
    for id in [24.0, 137.0, 2.0] {
        assert!(
            cmds.iter().any(|c| c["command"] == 511
                && f(&c["param1"]) == id
                && f(&c["param2"]) == 100_000.0),
            "stream {id} not requested"
        );
    }
    // SET_GPS_GLOBAL_ORIGIN once, at the first surface fix.
    let origins = of_type(&py, "SET_GPS_GLOBAL_ORIGIN");
    assert_eq!(origins.len(), 1, "origin must be set exactly once per boot");
    let o_lat = f(&origins[0]["latitude"]) * 1e-7;
    let o_lon = f(&origins[0]["longitude"]) * 1e-7;
    assert!(
        ne_error_m(o_lat, o_lon, &sc.truth(0.0)) < 20.0,
        "origin {o_lat} {o_lon}"
    );
    assert_eq!(origins[0]["target_system"], 1);
    assert_eq!(sim.origin_attempts_refused(), 0);

    // GPS_INPUT: typed (with receive times) and pymavlink agree field by field.
    let gi = typed(&rx, |m| match m {
        MavMessage::GPS_INPUT(d) => Some(d.clone()),
        _ => None,
    });
    let gi_py = of_type(&py, "GPS_INPUT");
    assert_eq!(gi.len(), gi_py.len());
    assert!(gi.len() > 60, "{} GPS_INPUT", gi.len());
    let (mut dived, mut lost) = (0, 0);
    for ((t, d), p) in gi.iter().zip(&gi_py) {
        assert_eq!(p["lat"].as_i64(), Some(d.lat as i64));
        assert_eq!(p["lon"].as_i64(), Some(d.lon as i64));
        assert_eq!(p["gps_id"], 1);
        assert_eq!(p["time_week"], 2399, "GPS week of 2026-01-01");
        let want_ms = WEEK0_MS + t * 1000.0;
        assert!(
            (f(&p["time_week_ms"]) - want_ms).abs() < 1500.0,
            "week ms {} vs {want_ms}",
            p["time_week_ms"]
        );
        let truth = sc.truth(*t);
        if (sc.surface_until_s + 2.0..lost_at).contains(t) {
            dived += 1;
            let err = ne_error_m(f(&p["lat"]) * 1e-7, f(&p["lon"]) * 1e-7, &truth);
            assert!(err < 3.0, "t={t:.1}: DR error {err:.2} m");
            assert_eq!(p["fix_type"], 3, "t={t:.1}: {p}");
            assert_eq!(
                p["ignore_flags"], 4,
                "only VDOP ignored while bottom-locked: {p}"
            );
            assert!(
                (f(&p["alt"]) + DIVE_DEPTH_M).abs() < 0.2,
                "alt {} for depth {DIVE_DEPTH_M}",
                p["alt"]
            );
            assert!(
                (f(&p["yaw"]) - HEADING_DEG * 100.0).abs() <= 5.0,
                "yaw {}",
                p["yaw"]
            );
            let (vn, ve) = (f(&p["vn"]), f(&p["ve"]));
            assert!(
                (vn - SPEED_M_S * HEADING_DEG.to_radians().cos()).abs() < 0.1,
                "vn {vn}"
            );
            assert!(
                (ve - SPEED_M_S * HEADING_DEG.to_radians().sin()).abs() < 0.1,
                "ve {ve}"
            );
            let acc = f(&p["horiz_accuracy"]);
            assert!(acc > 0.0 && acc < 5.0, "horiz_accuracy {acc}");
        }
        if (lost_at + REACT_S..sc.end_s).contains(t) {
            lost += 1;
            let flags = p["ignore_flags"].as_u64().unwrap();
            assert_eq!(
                flags & (8 | 16 | 32),
                8 | 16 | 32,
                "velocity must be ignored without bottom lock: {p}"
            );
            assert_eq!((f(&p["vn"]), f(&p["ve"]), f(&p["vd"])), (0.0, 0.0, 0.0));
            assert!(
                p["fix_type"].as_u64().unwrap() <= 2,
                "fix must degrade without bottom lock: {p}"
            );
        }
    }
    assert!(dived > 20 && lost > 5, "dived {dived}, lost {lost}");

    // VISION_POSITION_DELTA: body-frame deltas while locked, nothing after the loss.
    let vpd = typed(&rx, |m| match m {
        MavMessage::VISION_POSITION_DELTA(d) => Some(d.clone()),
        _ => None,
    });
    assert_eq!(vpd.len(), of_type(&py, "VISION_POSITION_DELTA").len());
    let locked: Vec<_> = vpd
        .iter()
        .filter(|(t, _)| (sc.surface_until_s + 2.0..lost_at).contains(t))
        .collect();
    assert!(locked.len() > 20);
    for (_, d) in &locked {
        let dt = d.time_delta_usec as f64 * 1e-6;
        assert!(
            (d.position_delta[0] as f64 - SPEED_M_S * dt).abs() < 0.2 * SPEED_M_S * dt + 0.02,
            "{d:?}"
        );
        assert!((d.position_delta[1] as f64).abs() < 0.05, "{d:?}");
        assert!(d.confidence > 50.0, "{d:?}");
    }
    let after = vpd.iter().filter(|(t, _)| *t >= lost_at + REACT_S).count();
    assert_eq!(after, 0, "VISION_POSITION_DELTA sent without bottom lock");

    // VISION_POSITION_ESTIMATE: NED metres from the EKF origin, learned back
    // from the autopilot's GPS_GLOBAL_ORIGIN after reckon set it.
    let e = EllipsoidName::Wgs84.ellipsoid();
    let o = GeoPoint::from_degrees(o_lat, o_lon);
    let vpe = typed(&rx, |m| match m {
        MavMessage::VISION_POSITION_ESTIMATE(d) => Some(d.clone()),
        _ => None,
    });
    let vpe_py = of_type(&py, "VISION_POSITION_ESTIMATE");
    assert_eq!(vpe.len(), vpe_py.len());
    let mut checked = 0;
    for ((t, _), p) in vpe.iter().zip(&vpe_py) {
        if (sc.surface_until_s + 2.0..lost_at).contains(t) {
            checked += 1;
            let truth = sc.truth(*t);
            let (n, east) = e
                .local_ne_m(o, GeoPoint::from_degrees(truth.lat_deg, truth.lon_deg))
                .unwrap();
            let err = (f(&p["x"]) - n).hypot(f(&p["y"]) - east);
            assert!(
                err < 3.0,
                "t={t:.1}: VPE ({}, {}) vs ({n:.1}, {east:.1})",
                p["x"],
                p["y"]
            );
            assert!((f(&p["z"]) - DIVE_DEPTH_M).abs() < 0.2);
            let c = p["covariance"].as_array().unwrap();
            assert!(
                f(&c[0]) > 0.0 && f(&c[6]) == f(&c[0]) && f(&c[11]) > 0.0,
                "{p}"
            );
        }
    }
    assert!(
        checked > 20,
        "{checked} VISION_POSITION_ESTIMATE while dived"
    );
    // ODOMETRY in the ArduPilot flavour: LOCAL_FRD / BODY_FRD, or ArduPilot drops it.
    let odo = of_type(&py, "ODOMETRY");
    assert!(odo.len() > 20);
    assert!(
        odo.iter()
            .all(|p| p["frame_id"] == 20 && p["child_frame_id"] == 12),
        "ODOMETRY frames"
    );

    // Announcements: the origin (at start the surface states are not
    // announced: "origin set" says it), diving, calibration, bottom lock loss.
    let texts: Vec<String> = of_type(&py, "STATUSTEXT")
        .iter()
        .map(|s| s["text"].as_str().unwrap_or("").to_string())
        .collect();
    for want in ["origin set", "submerged", "cal adopted", "bottom lock lost"] {
        assert!(
            texts.iter().any(|t| t.contains(want)),
            "no STATUSTEXT with {want:?} in {texts:?}\n{log}"
        );
    }
    let k_values: Vec<f64> = of_type(&py, "NAMED_VALUE_FLOAT")
        .iter()
        .filter(|n| n["name"] == "DR_K")
        .map(|n| f(&n["value"]))
        .collect();
    assert!(!k_values.is_empty(), "no DR_K");
    assert!((k_values[0] - K_TRUE).abs() < 0.02, "DR_K {k_values:?}");
    // reckon's own dialect, decoded by pymavlink-generated bindings.
    let status = of_type(&py, "RECKON_NAV_STATUS");
    assert!(
        status
            .iter()
            .any(|s| s["surface_state"] == 1 && s["bottom_lock"] == 1),
        "no submerged RECKON_NAV_STATUS"
    );
    let cal = of_type(&py, "RECKON_CALIBRATION");
    assert!(cal
        .iter()
        .any(|c| c["adopted"] == 1 && (f(&c["k"]) - K_TRUE).abs() < 0.02));
    // The GPS2_RAW echo of our own fix never became truth: the only origin reset is the surface one.
    assert!(rx.iter().all(|r| !matches!(r.msg, AnyMessage::Reckon(rk::MavMessage::RECKON_NAV_STATUS(ref s)) if s.reset_counter > 1)));

    // Calibration persisted (atomic JSON) for the next start.
    let state: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(rig.path("state.json")).expect("state file"))
            .unwrap();
    assert!(
        (f(&state["calibration"]["k"]) - K_TRUE).abs() < 0.02,
        "{state}"
    );

    // A restart loads it: synchronise on the start-up log line (bounded).
    let mut again = rig.reckon_logging_to("reckon2.log");
    let restored = again.wait_log_line(
        "calibration restored from the state file",
        Duration::from_secs(10),
    );
    let k: f64 = restored
        .split("k=")
        .nth(1)
        .and_then(|r| r.split_whitespace().next())
        .and_then(|v| v.parse().ok())
        .unwrap_or(f64::NAN);
    assert!((k - K_TRUE).abs() < 0.02, "{restored}");
    let (status, log) = again.stop();
    assert!(status.success(), "{log}");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn px4_odometry_end_to_end() {
    require_pymavlink();
    let sc = Scenario {
        surface_until_s: 10.0,
        lock_lost_from_s: f64::INFINITY,
        end_s: 17.0,
    };
    let mut rig = Rig::builder()
        .autopilot(SimAutopilotConfig {
            flavour: Flavour::Px4,
            transport: SimTransport::Tcp,
            default_interval_s: 0.1,
            ..Default::default()
        })
        .truth(move |t| sc.truth(t))
        .dvl_pty()
        .heading_pty()
        .config_file(
            "px4.toml",
            r#"
[mavlink]
url = "{url}"
component_id = 197
depth_source = "relative_alt"
stream_hz = 10.0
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
[outputs.odometry]
enabled = true
flavour = "px4"
[outputs.set_gps_global_origin]
enabled = true
"#,
        )
        .start()
        .await;
    let (dvl, hdg) = rig.take_ptys();
    let (sim, t0) = (&rig.sim, rig.t0);
    let mut reckon = rig.reckon();
    let stop = Arc::new(AtomicBool::new(false));
    let writer = spawn_sensors(sc, t0, dvl, hdg, stop.clone());
    let end = sc.end_s;
    let waited = sim
        .wait_for(Duration::from_secs(40), |rx| {
            rx.iter().any(|r| r.time_s >= end && r.msg_id() == 331)
        })
        .await;
    // Then the autopilot reboots: reckon sets the origin again (once for the new
    // boot) and bumps reset_counter.
    let rebooted = if waited.is_ok() {
        sim.reboot();
        sim.wait_for(Duration::from_secs(10), |rx| {
            let second = rx
                .iter()
                .filter(|r| r.msg_id() == 48)
                .nth(1)
                .map(|r| r.time_s);
            second.is_some_and(|t2| rx.iter().any(|r| r.time_s > t2 && r.msg_id() == 331))
        })
        .await
        .is_ok()
    } else {
        false
    };
    stop.store(true, Ordering::Relaxed);
    let (status, log) = reckon.stop();
    writer.join().unwrap();
    waited.unwrap_or_else(|rx| panic!("no ODOMETRY by t={end} s ({} frames):\n{log}", rx.len()));
    assert!(
        rebooted,
        "no second SET_GPS_GLOBAL_ORIGIN after the reboot:\n{log}"
    );
    let (rx, raw) = sim.snapshot();
    assert!(status.success(), "{status}:\n{log}");

    let py = pymavlink_decode(&raw);
    assert_eq!(of_type(&py, "_SUMMARY")[0]["bad"], 0);
    assert!(
        of_type(&py, "GPS_INPUT").is_empty(),
        "PX4 configuration must not send GPS_INPUT"
    );
    assert!(of_type(&py, "HEARTBEAT")
        .iter()
        .all(|h| h["_compid"] == 197 && h["type"] == 18));
    // TIMESYNC requests answered: tc1 = reckon's clock (ns), ts1 echoed.
    let ts = of_type(&py, "TIMESYNC");
    assert!(ts.len() >= 5, "{} TIMESYNC replies", ts.len());
    for t in &ts {
        // (pymavlink 2.4.50 common.xml predates the TIMESYNC target fields.)
        let ok = t["tc1"].as_i64().unwrap() > 0 && t["ts1"].as_i64().unwrap() >= 0;
        assert!(ok, "{t}");
    }
    let replies = typed(&rx, |m| match m {
        MavMessage::TIMESYNC(d) => Some(d.clone()),
        _ => None,
    });
    assert!(replies
        .iter()
        .all(|(_, d)| d.target_system == 1 && d.target_component == 1));
    let origin = sim
        .ekf_origin()
        .expect("SET_GPS_GLOBAL_ORIGIN accepted by the simulated PX4");
    let o = GeoPoint::from_degrees(
        origin.latitude as f64 * 1e-7,
        origin.longitude as f64 * 1e-7,
    );

    let odo = typed(&rx, |m| match m {
        MavMessage::ODOMETRY(d) => Some(d.clone()),
        _ => None,
    });
    let odo_py = of_type(&py, "ODOMETRY");
    assert_eq!(odo.len(), odo_py.len());
    let mut dived = 0;
    let e = EllipsoidName::Wgs84.ellipsoid();
    for ((t, d), p) in odo.iter().zip(&odo_py) {
        assert_eq!(p["frame_id"], 1, "MAV_FRAME_LOCAL_NED for PX4");
        assert_eq!(p["child_frame_id"], 12, "MAV_FRAME_BODY_FRD");
        assert_eq!(p["estimator_type"], 3, "MAV_ESTIMATOR_TYPE_VIO");
        assert!(
            (f(&p["x"]) - d.x as f64).abs() < 1e-5,
            "pymavlink x {} vs {}",
            p["x"],
            d.x
        );
        if (sc.surface_until_s + 2.0..sc.end_s).contains(t) {
            dived += 1;
            let truth = sc.truth(*t);
            // The ODOMETRY pose is NED metres from the EKF origin reckon set.
            let (n, east) = e
                .local_ne_m(o, GeoPoint::from_degrees(truth.lat_deg, truth.lon_deg))
                .unwrap();
            let err = (f(&p["x"]) - n).hypot(f(&p["y"]) - east);
            assert!(
                err < 3.0,
                "t={t:.1}: ODOMETRY ({}, {}) vs truth ({n:.1}, {east:.1})",
                p["x"],
                p["y"]
            );
            assert!((f(&p["z"]) - DIVE_DEPTH_M).abs() < 0.2, "z {}", p["z"]);
            assert!(
                (f(&p["vx"]) - SPEED_M_S).abs() < 0.1 && f(&p["vy"]).abs() < 0.1,
                "body velocity {p}"
            );
            let cov = p["pose_covariance"].as_array().unwrap();
            assert!(f(&cov[0]) > 0.0 && f(&cov[6]) == f(&cov[0]));
            assert!(p["quality"].as_i64().unwrap() > 0);
            let q: Vec<f64> = p["q"].as_array().unwrap().iter().map(f).collect();
            let yaw =
                (2.0 * (q[0] * q[3] + q[1] * q[2])).atan2(1.0 - 2.0 * (q[2] * q[2] + q[3] * q[3]));
            assert!(
                (yaw.to_degrees() - HEADING_DEG).abs() < 0.5,
                "yaw {}",
                yaw.to_degrees()
            );
        }
    }
    assert!(dived > 10, "{dived} ODOMETRY while dived");
    // EKF2's external-vision rules (sim::px4_ev): every ODOMETRY reaches the
    // position fusion, and no move is an unannounced jump.
    let ev = sim.px4_ev_counts();
    assert!(ev.odometry > 10, "{ev:?}");
    assert_eq!(ev.position_fused, ev.odometry, "{ev:?}");
    assert_eq!(ev.unannounced_jumps, 0, "{ev:?}");
    let rc: std::collections::BTreeSet<u64> = odo_py
        .iter()
        .zip(&odo)
        .filter(|(_, (t, _))| *t > sc.surface_until_s && *t < sc.end_s)
        .map(|(p, _)| p["reset_counter"].as_u64().unwrap())
        .collect();
    assert_eq!(
        rc.len(),
        1,
        "reset_counter must not change during the dive: {rc:?}"
    );
    // Once per boot: exactly one origin per boot, and the EKF jump is signalled.
    let origin_times: Vec<f64> = rx
        .iter()
        .filter(|r| r.msg_id() == 48)
        .map(|r| r.time_s)
        .collect();
    assert_eq!(
        origin_times.len(),
        2,
        "one SET_GPS_GLOBAL_ORIGIN per boot: {origin_times:?}"
    );
    assert!(origin_times[1] > sc.end_s);
    let before = rc.iter().next().copied().unwrap();
    let after: Vec<u8> = odo
        .iter()
        .filter(|(t, _)| *t > origin_times[1])
        .map(|(_, d)| d.reset_counter)
        .collect();
    assert!(
        !after.is_empty() && after.iter().all(|r| *r as u64 != before),
        "reset_counter {before} not bumped after the reboot: {after:?}"
    );
}

#[test]
fn reckon_dialect_decodes_in_pymavlink() {
    // Rust encodes each reckon message; pymavlink-generated bindings decode it.
    let h = mavlink::MavHeader {
        system_id: 1,
        component_id: 191,
        sequence: 0,
    };
    let mut bytes = Vec::new();
    let msgs = [
        AnyMessage::Reckon(rk::MavMessage::RECKON_DVL_RAW(rk::RECKON_DVL_RAW_DATA {
            time_usec: 77,
            vx: 0.5,
            vy: -0.25,
            vz: 0.125,
            fom: 0.01,
            altitude: 7.5,
            valid: 1,
        })),
        AnyMessage::Reckon(rk::MavMessage::RECKON_HEADING_RAW(
            rk::RECKON_HEADING_RAW_DATA {
                time_usec: 78,
                heading: 359.5,
                roll: 1.5,
                pitch: -2.5,
                valid: 1,
            },
        )),
        AnyMessage::Reckon(rk::MavMessage::RECKON_CALIBRATION(
            rk::RECKON_CALIBRATION_DATA {
                time_usec: 79,
                k: 1.25,
                beta: -0.5,
                k_sigma: 0.125,
                beta_sigma: 0.25,
                baselines: 12,
                adopted: 1,
            },
        )),
        AnyMessage::Reckon(rk::MavMessage::RECKON_NAV_STATUS(
            rk::RECKON_NAV_STATUS_DATA {
                time_usec: 80,
                horizontal_sigma: 2.5,
                distance: 1234.5,
                surface_state: rk::ReckonSurfaceState::RECKON_SURFACE_STATE_SURFACED_GOOD_FIX,
                bottom_lock: 0,
                reset_counter: 9,
            },
        )),
        AnyMessage::Reckon(rk::MavMessage::RECKON_RESUME(rk::RECKON_RESUME_DATA {
            time_usec: 81,
            lat: -33.850_123_456_789,
            lon: 151.250_987_654_321,
            horizontal_sigma: 3.5,
            outage: 12.25,
            reset_counter: 4,
        })),
        AnyMessage::Apm(MavMessage::HEARTBEAT(apm::HEARTBEAT_DATA::default())),
    ];
    for m in &msgs {
        bytes.extend(reckon::link::dialect::encode_v2(h, m));
    }
    let py = pymavlink_decode(&bytes);
    assert_eq!(of_type(&py, "_SUMMARY")[0]["bad"], 0);
    let dvl = &of_type(&py, "RECKON_DVL_RAW")[0];
    assert_eq!(
        (dvl["_id"].as_u64(), dvl["time_usec"].as_u64()),
        (Some(42900), Some(77))
    );
    assert_eq!(
        (
            f(&dvl["vx"]),
            f(&dvl["vy"]),
            f(&dvl["vz"]),
            f(&dvl["altitude"])
        ),
        (0.5, -0.25, 0.125, 7.5)
    );
    let hd = &of_type(&py, "RECKON_HEADING_RAW")[0];
    assert_eq!(
        (hd["_id"].as_u64(), f(&hd["heading"]), f(&hd["pitch"])),
        (Some(42901), 359.5, -2.5)
    );
    let cal = &of_type(&py, "RECKON_CALIBRATION")[0];
    assert_eq!(
        (
            cal["_id"].as_u64(),
            f(&cal["k"]),
            cal["baselines"].as_u64(),
            cal["adopted"].as_u64()
        ),
        (Some(42902), 1.25, Some(12), Some(1))
    );
    let st = &of_type(&py, "RECKON_NAV_STATUS")[0];
    assert_eq!(
        (
            st["_id"].as_u64(),
            st["surface_state"].as_u64(),
            st["reset_counter"].as_u64(),
            f(&st["distance"])
        ),
        (Some(42903), Some(3), Some(9), 1234.5)
    );
    // RECKON_RESUME's doubles come through exactly.
    let rs = &of_type(&py, "RECKON_RESUME")[0];
    assert_eq!(
        (
            rs["_id"].as_u64(),
            rs["lat"].as_f64(),
            rs["lon"].as_f64(),
            f(&rs["horizontal_sigma"]),
            f(&rs["outage"]),
            rs["reset_counter"].as_u64()
        ),
        (
            Some(42904),
            Some(-33.850_123_456_789),
            Some(151.250_987_654_321),
            3.5,
            12.25,
            Some(4)
        )
    );
    assert_eq!(of_type(&py, "HEARTBEAT").len(), 1);
}

#[test]
fn bad_configurations_are_refused_at_start_naming_the_key() {
    let dir = tempfile::tempdir().unwrap();
    let dev = PtyDevice::new();
    let good = format!(
        "[mavlink]\nurl = \"udpout:127.0.0.1:9\"\n[dvl]\npath = \"{p}\"\nprotocol = \"wl-serial\"\n[heading]\npath = \"{p}x\"\nprotocol = \"nmea\"\n",
        p = dev.slave_path.display()
    );
    let cases = [
        (
            good.replace("udpout:127.0.0.1:9", "udp:1.2.3.4"),
            "mavlink.url",
        ),
        (
            good.replace("[dvl]\n", "[dvl]\nparity = \"none\"\n"),
            "dvl.parity",
        ),
        (
            good.replace("[mavlink]\n", "[mavlink]\ncomponent_id = 0\n"),
            "mavlink.component_id",
        ),
        (good.clone(), "heading.path"), // "<pty>x" does not exist
    ];
    for (i, (text, key)) in cases.iter().enumerate() {
        let path = dir.path().join(format!("bad{i}.toml"));
        std::fs::write(&path, text).unwrap();
        let out = reckon()
            .args(["run", "--config"])
            .arg(&path)
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{key}: {err}");
        let lines: Vec<&str> = err.lines().filter(|l| l.contains("error")).collect();
        assert_eq!(lines.len(), 1, "one message expected: {err}");
        assert!(
            lines[0].contains(&format!("{}: {key}: ", path.display())),
            "{key}: {err}"
        );
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn check_validates_and_probes_the_autopilot() {
    let rig = Rig::builder()
        .autopilot(SimAutopilotConfig {
            system_id: 7,
            ..Default::default()
        })
        .truth(|_t| {
            Scenario {
                surface_until_s: 1e9,
                lock_lost_from_s: 1e9,
                end_s: 0.0,
            }
            .truth(0.0)
        })
        .dvl_pty()
        .heading_pty()
        .config_file(
            "check.toml",
            "[mavlink]\nurl = \"{url}\"\n[dvl]\npath = \"{dvl}\"\nprotocol = \"wl-serial\"\n[heading]\npath = \"{hdg}\"\nprotocol = \"nmea\"\n[outputs.odometry]\nenabled = true\nflavour = \"ardupilot\"\n",
        )
        .start()
        .await;
    let path = rig.config.clone();
    let out = tokio::task::spawn_blocking(move || {
        reckon()
            .args(["check", "--probe-s", "10", "--config"])
            .arg(&path)
            .output()
            .unwrap()
    })
    .await
    .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{stdout}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(
        stdout.contains("output odometry: ArduPilot: VISO_TYPE=1"),
        "{stdout}"
    );
    assert!(
        stdout.contains("autopilot: system 7 component 1 (MAV_AUTOPILOT_ARDUPILOTMEGA)"),
        "{stdout}"
    );
    drop(rig);
}

#[test]
fn signed_frames_verify_in_pymavlink() {
    use mavlink::{SigningConfig, SigningData};
    let key = [0x5au8; 32];
    let key_hex: String = key.iter().map(|b| format!("{b:02x}")).collect();
    let signing = SigningData::from_config(SigningConfig::new(key, 1, true, false));
    let mut bytes = Vec::new();
    for seq in 0..5u8 {
        let h = mavlink::MavHeader {
            system_id: 1,
            component_id: 191,
            sequence: seq,
        };
        let m = AnyMessage::Apm(MavMessage::NAMED_VALUE_FLOAT(apm::NAMED_VALUE_FLOAT_DATA {
            time_boot_ms: seq as u32,
            value: seq as f32,
            name: "DR_SIG".into(),
        }));
        bytes.extend(reckon::link::dialect::encode_v2_signed(h, &m, &signing));
    }
    let py = pymavlink_decode_signed(&bytes, Some(&key_hex));
    let s = of_type(&py, "_SUMMARY")[0];
    assert_eq!(
        (
            s["signed"].as_u64(),
            s["goodsig"].as_u64(),
            s["badsig"].as_u64()
        ),
        (Some(5), Some(5), Some(0)),
        "{s}"
    );
    assert_eq!(of_type(&py, "NAMED_VALUE_FLOAT").len(), 5);
    let wrong: String = "11".repeat(32);
    let py = pymavlink_decode_signed(&bytes, Some(&wrong));
    let s = of_type(&py, "_SUMMARY")[0];
    assert_eq!(s["badsig"].as_u64(), Some(5), "{s}");
    assert!(of_type(&py, "NAMED_VALUE_FLOAT").is_empty());
}
