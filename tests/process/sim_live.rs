//! `reckon sim --live` for a minute, in real time, with the real `reckon
//! run` attached to its pseudo-terminals and to its simulated autopilot
//! exactly as a user would (the configuration `--write-config` wrote): every
//! GPS_INPUT reckon injected (read back from reckon's own flight recorder)
//! lies within its stated accuracy of the simulated truth (`--truth-csv`).

use crate::common;

use common::process::{reckon, Reckon};
use common::tlog::find_tlog;
use reckon::geo::{EllipsoidName, GeoPoint};
use reckon::link::dialect::apm::MavMessage;
use reckon::link::dialect::AnyMessage;
use reckon::link::framing;
use reckon::record::TlogReader;
use std::path::Path;
use std::time::Duration;

struct TruthRow {
    t_unix_s: f64,
    lat_deg: f64,
    lon_deg: f64,
    depth_m: f64,
}

fn read_truth(path: &Path) -> Vec<TruthRow> {
    let text = std::fs::read_to_string(path).unwrap();
    let mut lines = text.lines();
    assert_eq!(
        lines.next(),
        Some("t_unix,lat_e7,lon_e7,alt_m,vn,ve,vd,yaw_deg,roll_deg,pitch_deg")
    );
    lines
        .map(|l| {
            let f: Vec<f64> = l.split(',').map(|x| x.parse().unwrap()).collect();
            assert_eq!(f.len(), 10, "{l}");
            TruthRow {
                t_unix_s: f[0],
                lat_deg: f[1] * 1e-7,
                lon_deg: f[2] * 1e-7,
                depth_m: -f[3],
            }
        })
        .collect()
}

/// The truth at `t` (linear between the 20 Hz rows), with its depth.
fn truth_at(rows: &[TruthRow], t: f64) -> Option<(GeoPoint, f64)> {
    let i = rows.partition_point(|r| r.t_unix_s <= t);
    if i == 0 || i >= rows.len() {
        return None;
    }
    let (a, b) = (&rows[i - 1], &rows[i]);
    let w = (t - a.t_unix_s) / (b.t_unix_s - a.t_unix_s).max(1e-6);
    Some((
        GeoPoint::from_degrees(
            a.lat_deg + w * (b.lat_deg - a.lat_deg),
            a.lon_deg + w * (b.lon_deg - a.lon_deg),
        ),
        a.depth_m,
    ))
}

#[test]
fn sim_live_for_60_s_with_reckon_run_attached_gps_input_tracks_the_truth_within_its_sigma() {
    let d = tempfile::tempdir().unwrap();
    let scenario =
        Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/sim-live/live-60s.toml");
    let config = d.path().join("reckon.toml");
    let truth_csv = d.path().join("truth.csv");
    let mut cmd = reckon();
    cmd.current_dir(d.path())
        .args(["sim", "--live", "--duration-s", "62", "--scenario"])
        .arg(&scenario)
        // Port 0: the simulated autopilot binds a free port and says which
        // (a port picked here could be taken before it binds).
        .args(["--mavlink", "udpin:127.0.0.1:0"])
        .arg("--write-config")
        .arg(&config)
        .arg("--truth-csv")
        .arg(&truth_csv)
        .stdout(std::fs::File::create(d.path().join("sim.out")).unwrap());
    let mut sim = Reckon::spawn(cmd, d.path().join("sim.log"));
    sim.wait_log_line("live simulation: point", Duration::from_secs(30));
    let stdout = std::fs::read_to_string(d.path().join("sim.out")).unwrap();
    assert!(stdout.contains("dvl: /dev/pts/"), "{stdout}");
    assert!(stdout.contains("heading: /dev/pts/"), "{stdout}");
    let port: u16 = stdout
        .lines()
        .find_map(|l| l.strip_prefix("mavlink: udpout:127.0.0.1:"))
        .and_then(|p| p.parse().ok())
        .unwrap_or_else(|| panic!("no mavlink line: {stdout}"));
    assert_ne!(port, 0, "{stdout}");
    let written = std::fs::read_to_string(&config).unwrap();
    assert!(
        written.contains(&format!("udpout:127.0.0.1:{port}")),
        "{written}"
    );
    assert!(stdout.lines().any(|l| l == "ready"), "{stdout}");

    let mut cmd = reckon();
    cmd.current_dir(d.path())
        .args(["--log", "info", "run", "--config"])
        .arg(&config)
        .stdout(std::process::Stdio::null());
    let mut run = Reckon::spawn(cmd, d.path().join("run.log"));
    // The status lines show reckon's injection as it happens.
    sim.wait_log_line("gps_inputs=", Duration::from_secs(30));
    sim.wait_log_line("--duration-s reached", Duration::from_secs(120));
    let (st, sim_log) = sim.stop();
    assert!(st.success(), "sim --live: {st}\n{sim_log}");
    assert!(sim_log.contains("live simulation stopped"), "{sim_log}");
    let (st, run_log) = run.stop();
    assert!(st.success(), "reckon run: {st}\n{run_log}");
    assert!(
        run_log.contains("adopted=true"),
        "reckon calibrated on the surface leg:\n{run_log}"
    );

    let truth = read_truth(&truth_csv);
    assert!(truth.len() > 1000, "{} truth rows in a minute", truth.len());
    let tlog = find_tlog(&d.path().join("logs")).expect("reckon's tlog");
    let mut r = TlogReader::open(&tlog).unwrap();
    let mut rows = Vec::new(); // (error m, σ m, depth m, fix)
    while let Some(rec) = r.next_record().unwrap() {
        let Some(AnyMessage::Apm(MavMessage::GPS_INPUT(g))) =
            framing::decode(&rec.header, rec.frame)
        else {
            continue;
        };
        let t = rec.time_unix_us as f64 * 1e-6;
        let Some((p, depth_m)) = truth_at(&truth, t) else {
            continue;
        };
        let fix = GeoPoint::from_degrees(g.lat as f64 * 1e-7, g.lon as f64 * 1e-7);
        let err_m = EllipsoidName::Wgs84.ellipsoid().distance_m(fix, p);
        rows.push((err_m, g.horiz_accuracy as f64, depth_m, g.fix_type as u8));
    }
    let under: Vec<_> = rows.iter().filter(|r| r.2 > 1.0).collect();
    let n = rows.len();
    assert!(n > 150, "{n} GPS_INPUT in a minute");
    assert!(under.len() > 50, "{} GPS_INPUT underwater", under.len());
    // Stated σ is per axis; a radial error within 3σ has probability 98.9 %.
    // Allow 0.5 m for the real-time pairing (≤ 0.3 s of lag at 1.5 m/s).
    let outside: Vec<_> = rows
        .iter()
        .filter(|(e, s, _, _)| *e > 3.0 * s + 0.5)
        .collect();
    let worst = rows.iter().map(|r| r.0 / r.1).fold(0.0, f64::max);
    let mut errs: Vec<f64> = under.iter().map(|r| r.0).collect();
    errs.sort_by(f64::total_cmp);
    eprintln!(
        "{n} GPS_INPUT ({} underwater): underwater error median {:.2} m, max {:.2} m; worst error/σ {worst:.2}; σ at the end {:.2} m",
        under.len(),
        errs[errs.len() / 2],
        errs[errs.len() - 1],
        rows[n - 1].1
    );
    assert!(
        outside.len() * 100 <= n,
        "{} of {n} GPS_INPUT beyond 3σ + 0.5 m: {:?}",
        outside.len(),
        &outside[..outside.len().min(10)]
    );
    assert!(
        under.iter().all(|r| r.3 == 3),
        "fix 3 underwater with bottom lock"
    );
    assert!(
        errs[errs.len() / 2] < 3.0,
        "underwater median error {} m",
        errs[errs.len() / 2]
    );
}

/// One row of `--truth-csv` with what the DVL model needs.
struct StateRow {
    t_us: u64,
    v_ned_m_s: [f64; 3],
    yaw_deg: f64,
}

fn read_states(path: &Path) -> Vec<StateRow> {
    let text = std::fs::read_to_string(path).unwrap();
    text.lines()
        .skip(1)
        .map(|l| {
            let f: Vec<f64> = l.split(',').map(|x| x.parse().unwrap()).collect();
            StateRow {
                t_us: (f[0] * 1e6).round() as u64,
                v_ned_m_s: [f[4], f[5], f[6]],
                yaw_deg: f[7],
            }
        })
        .collect()
}

/// Read a pseudo-terminal slave until the other side goes away.
fn drain_tty(path: std::path::PathBuf) -> std::thread::JoinHandle<Vec<u8>> {
    std::thread::spawn(move || {
        use std::io::Read;
        let mut f = std::fs::File::open(&path).expect("open the pty slave");
        let mut got = Vec::new();
        let mut buf = [0u8; 4096];
        loop {
            match f.read(&mut buf) {
                Ok(0) | Err(_) => break, // EIO: the simulator closed the master
                Ok(n) => got.extend_from_slice(&buf[..n]),
            }
        }
        got
    })
}

/// `--truth-from` against a small pymavlink "SITL" that plays the SIM_STATE
/// stream ArduSub SITL sent in the fixture flight (autopilot-view.tlog):
/// SIM_STATE is requested at 20 Hz, the DVL's velocities are the truth's
/// body velocity rotated by −β and divided by k within the configured
/// noise, the heading is the truth's yaw, and SIM_GPS1_ENABLE is set to 0
/// once below 4 m and restored at exit.
#[test]
fn truth_from_a_sitl_sim_state_stream_drives_the_dvl_and_switches_the_gps() {
    use std::io::BufRead;
    let py = common::python::require_pymavlink();
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let d = tempfile::tempdir().unwrap();
    let out_json = d.path().join("sitl.json");
    // 22 s of the fixture: the end of the surface leg and the dive through 4 m.
    let mut player = std::process::Command::new(&py)
        .arg(root.join("tests/python/sitl_sim_state_player.py"))
        .arg(root.join("tests/fixtures/ardusub-sitl/autopilot-view.tlog"))
        .args(["1797303003.0", "22"])
        .arg(&out_json)
        .stdout(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let mut lines = std::io::BufReader::new(player.stdout.take().unwrap()).lines();
    let first = lines.next().expect("the player's port line").unwrap();
    let port: u16 = first.strip_prefix("port ").expect(&first).parse().unwrap();
    let _player = common::process::Reaped(player);

    let scenario = root.join("tests/fixtures/sim-live/live-60s.toml");
    let truth_csv = d.path().join("truth.csv");
    let sim_out = d.path().join("sim.out");
    let mut cmd = reckon();
    cmd.current_dir(d.path())
        .args(["sim", "--live", "--duration-s", "28", "--scenario"])
        .arg(&scenario)
        .args(["--truth-from", &format!("tcpout:127.0.0.1:{port}")])
        .arg("--truth-csv")
        .arg(&truth_csv)
        .stdout(std::fs::File::create(&sim_out).unwrap());
    let mut sim = Reckon::spawn(cmd, d.path().join("sim.log"));
    sim.wait_log_line("live simulation from the SITL", Duration::from_secs(30));
    let stdout = std::fs::read_to_string(&sim_out).unwrap();
    let path_of = |key: &str| {
        stdout
            .lines()
            .find_map(|l| l.strip_prefix(key))
            .unwrap_or_else(|| panic!("no {key} in {stdout}"))
            .into()
    };
    let dvl = drain_tty(path_of("dvl: "));
    let hdg = drain_tty(path_of("heading: "));
    sim.wait_log_line("SIM_STATE requested at 20 Hz", Duration::from_secs(30));
    sim.wait_log_line("live simulation stopped", Duration::from_secs(90));
    let (st, log) = sim.stop();
    assert!(st.success(), "{st}\n{log}");
    assert!(log.contains("SIM_GPS1_ENABLE = 0"), "{log}");
    assert!(
        log.contains("SIM_GPS1_ENABLE = 1 (restored at exit)"),
        "{log}"
    );
    let dvl = String::from_utf8_lossy(&dvl.join().unwrap()).into_owned();
    let hdg = String::from_utf8_lossy(&hdg.join().unwrap()).into_owned();

    // What the "SITL" received.
    assert_eq!(lines.next().map(|l| l.unwrap()).as_deref(), Some("done"));
    let got: serde_json::Value =
        serde_json::from_slice(&std::fs::read(&out_json).unwrap()).unwrap();
    assert!(got["sim_states_sent"].as_u64().unwrap() > 200, "{got}");
    assert!(got["heartbeats"].as_u64().unwrap() >= 10, "{got}");
    assert!(
        got["commands"]
            .as_array()
            .unwrap()
            .iter()
            .any(|c| c["command"] == 511
                && c["param1"] == 108.0
                && c["param2"] == 50000.0
                && c["target_system"] == 1),
        "{got}"
    );
    let sets = got["param_sets"].as_array().unwrap();
    assert_eq!(sets.len(), 2, "{got}");
    assert_eq!(sets[0]["param_id"], "SIM_GPS1_ENABLE");
    assert_eq!(sets[0]["value"], 0.0);
    let at_m = sets[0]["depth_m"].as_f64().unwrap();
    assert!(at_m > 4.0 && at_m < 4.3, "switched off at {at_m} m");
    assert_eq!(sets[1]["param_id"], "SIM_GPS1_ENABLE");
    assert_eq!(sets[1]["value"], 1.0);

    // The DVL: R(−β)·(v_body / k) + noise, v_body from the SIM_STATE the
    // ping fell before (the model samples between consecutive states).
    let states = read_states(&truth_csv);
    assert!(states.len() > 200, "{} states", states.len());
    let (k, beta_rad, sigma) = (1.03f64, 2.0f64.to_radians(), 0.01f64);
    let (sb, cb) = beta_rad.sin_cos();
    let mut n = 0;
    let mut worst = 0.0f64;
    let mut moving = 0;
    for line in dvl.lines().filter(|l| l.starts_with("wrz,")) {
        let f: Vec<&str> = line.split(',').collect();
        if f[4] != "y" {
            continue;
        }
        let v: Vec<f64> = f[1..4].iter().map(|x| x.parse().unwrap()).collect();
        let tov_us: u64 = f[8].parse().unwrap();
        let i = states.partition_point(|s| s.t_us < tov_us);
        if i == 0 || i >= states.len() {
            continue;
        }
        let (a, b) = (&states[i - 1], &states[i]);
        let w = (tov_us - a.t_us) as f64 / (b.t_us - a.t_us) as f64;
        let dy = (b.yaw_deg - a.yaw_deg + 540.0).rem_euclid(360.0) - 180.0;
        let (s, c) = (a.yaw_deg + w * dy).to_radians().sin_cos();
        let [vn, ve, vd] = b.v_ned_m_s;
        let body = [vn * c + ve * s, -vn * s + ve * c, vd];
        let want = [
            (body[0] * cb + body[1] * sb) / k,
            (-body[0] * sb + body[1] * cb) / k,
            body[2] / k,
        ];
        for j in 0..3 {
            worst = worst.max((v[j] - want[j]).abs());
        }
        if body[0].hypot(body[1]) > 0.5 {
            moving += 1;
        }
        n += 1;
    }
    eprintln!(
        "{n} DVL pings ({moving} moving > 0.5 m/s): worst axis error {worst:.4} m/s (σ {sigma})"
    );
    assert!(n > 120, "{n} DVL pings in ~20 s at 8 Hz");
    assert!(moving > 40, "{moving} pings while moving");
    // 5σ of the configured noise plus the 1 mm/s of the sentence.
    assert!(worst < 5.0 * sigma + 0.001, "worst {worst} m/s");
    // The heading: $HEHDT of the truth's yaw (a FOG: errors well under 1°).
    let hdts: Vec<f64> = hdg
        .lines()
        .filter_map(|l| l.strip_prefix("$HEHDT,"))
        .map(|l| l.split(',').next().unwrap().parse().unwrap())
        .collect();
    assert!(hdts.len() > 150, "{} headings", hdts.len());
    let yaws: Vec<f64> = states.iter().map(|s| s.yaw_deg).collect();
    for h in &hdts {
        let near = yaws
            .iter()
            .map(|y| ((h - y + 540.0f64).rem_euclid(360.0) - 180.0).abs())
            .fold(f64::MAX, f64::min);
        assert!(near < 1.0, "heading {h} far from every true yaw");
    }
}

/// `--truth-from` without `--live` is refused (it used to run the offline
/// scenario silently), and so are `--fly` / `--set-params` without `--truth-from`.
#[test]
fn truth_from_without_live_and_fly_without_truth_from_are_refused() {
    for args in [
        &["sim", "--truth-from", "tcpout:127.0.0.1:5760"][..],
        &["sim", "--live", "--fly"][..],
        &["sim", "--live", "--set-params"][..],
    ] {
        let out = reckon().args(args).output().unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{args:?}: {err}");
        let needed = if args.contains(&"--truth-from") {
            "--live"
        } else {
            "--truth-from"
        };
        assert!(
            err.contains("required arguments were not provided") && err.contains(needed),
            "{args:?}: {err}"
        );
        assert!(out.stdout.is_empty(), "{args:?} ran something");
    }
}

/// `--truth-from … --fly` against reckon's simulated ArduSub in SITL mode
/// (a vehicle flown by MANUAL_CONTROL as ALT_HOLD flies it, SIM_STATE,
/// PARAM_SET, SIM_GPS1_ENABLE) on a port that refuses the first
/// connections (bound, not yet listening, as ArduSub before it has
/// started): reckon sim retries, connects, sets the experiment's parameters
/// (each read back), puts the vehicle in ALT_HOLD, arms, flies the
/// mission's legs, switches GPS1 off below 1.5 m and on again near the
/// surface, disarms and prints the report.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn truth_from_retries_a_refused_connection_then_flies_the_mission() {
    use reckon::sim::autopilot::{self, SimAutopilot, SimAutopilotConfig, TruthState};
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let d = tempfile::tempdir().unwrap();
    let sock = tokio::net::TcpSocket::new_v4().unwrap();
    sock.bind("127.0.0.1:0".parse().unwrap()).unwrap();
    let port = sock.local_addr().unwrap().port();
    let truth_csv = d.path().join("truth.csv");
    let sim_out = d.path().join("sim.out");
    let mut cmd = reckon();
    cmd.current_dir(d.path())
        .args([
            "sim",
            "--live",
            "--fly",
            "--duration-s",
            "400",
            "--scenario",
        ])
        .arg(root.join("tests/fixtures/sim-live/fly-sitl.toml"))
        .args(["--truth-from", &format!("tcpout:127.0.0.1:{port}")])
        .args(["--gps-off-depth-m", "1.5", "--gps-on-depth-m", "0.8"])
        .arg("--truth-csv")
        .arg(&truth_csv)
        .stdout(std::fs::File::create(&sim_out).unwrap());
    let mut sim = Reckon::spawn(cmd, d.path().join("sim.log"));
    // Refused twice (0.5 s, then 1.0 s of back-off), then the port listens.
    tokio::task::block_in_place(|| sim.wait_log_line("retrying in 1.0 s", Duration::from_secs(60)));
    let start = std::time::Instant::now();
    let cfg = SimAutopilotConfig {
        sitl: true,
        ..Default::default()
    };
    let ap = SimAutopilot::start_on(
        cfg,
        move |t: f64| TruthState {
            lat_deg: 47.6,
            lon_deg: -122.3,
            depth_m: 0.0,
            heading_deg: 0.0,
            roll_deg: 0.0,
            pitch_deg: 0.0,
            unix_time_us: 1_800_000_000_000_000 + (t * 1e6) as u64,
        },
        sock.listen(8).unwrap(),
    )
    .unwrap();
    tokio::task::block_in_place(|| {
        sim.wait_log_line("connected to the SITL", Duration::from_secs(60));
        sim.wait_log_line("live simulation stopped", Duration::from_secs(360));
    });
    let (st, log) = sim.stop();
    assert!(st.success(), "{st}\n{log}");
    eprintln!(
        "flown in {:.0} s after the port listened",
        start.elapsed().as_secs_f64()
    );
    assert!(
        log.matches("the SITL is not answering yet").count() >= 2,
        "{log}"
    );
    assert!(log.contains("--fly: mission flown, disarmed"), "{log}");
    // The parameters, each read back, and in the autopilot.
    for (name, value) in [
        ("GPS1_TYPE", 5.0),
        ("GPS2_TYPE", 14.0),
        ("GPS_AUTO_SWITCH", 1.0),
        ("EK3_SRC1_POSXY", 3.0),
        ("SIM_GPS1_TYPE", 5.0),
    ] {
        assert!(
            log.contains(&format!("parameter {name} = {value}: read back")),
            "{name}:\n{log}"
        );
        assert_eq!(ap.param(name), Some(value as f32), "{name}");
    }
    assert_eq!(ap.param("SIM_GPS1_ENABLE"), Some(1.0), "GPS1 on at the end");

    // What the autopilot received, in order: ALT_HOLD, arm, sticks, disarm.
    use reckon::link::dialect::apm::{MavCmd, MavMessage as M};
    let rx = ap.received();
    let pos = |f: &dyn Fn(&M) -> bool| {
        rx.iter()
            .position(|r| matches!(&r.msg, AnyMessage::Apm(m) if f(m)))
    };
    let mode = pos(&|m| matches!(m, M::COMMAND_LONG(c) if c.command == MavCmd::MAV_CMD_DO_SET_MODE && c.param2 == 2.0))
        .expect("DO_SET_MODE ALT_HOLD");
    let arm = pos(&|m| matches!(m, M::COMMAND_LONG(c) if c.command == MavCmd::MAV_CMD_COMPONENT_ARM_DISARM && c.param1 == 1.0))
        .expect("arm");
    let first_push = pos(&|m| matches!(m, M::MANUAL_CONTROL(mc) if mc.x != 0 || mc.z != 500))
        .expect("sticks moved");
    let disarm = pos(&|m| matches!(m, M::COMMAND_LONG(c) if c.command == MavCmd::MAV_CMD_COMPONENT_ARM_DISARM && c.param1 == 0.0))
        .expect("disarm");
    assert!(mode < arm && arm < first_push && first_push < disarm);
    let manual: Vec<f64> = rx
        .iter()
        .filter(|r| r.msg_id() == 69)
        .map(|r| r.time_s)
        .collect();
    assert!(manual.len() > 200, "{} MANUAL_CONTROL", manual.len());
    let worst_gap = manual.windows(2).map(|w| w[1] - w[0]).fold(0.0, f64::max);
    assert!(
        worst_gap < 3.0,
        "MANUAL_CONTROL silent {worst_gap:.2} s (pilot failsafe)"
    );
    let gps_sets: Vec<f32> = rx
        .iter()
        .filter_map(|r| match &r.msg {
            AnyMessage::Apm(M::PARAM_SET(p))
                if p.param_id
                    .to_str()
                    .is_ok_and(|s| s.starts_with("SIM_GPS1_ENABLE")) =>
            {
                Some(p.param_value)
            }
            _ => None,
        })
        .collect();
    assert_eq!(
        gps_sets,
        [1.0, 0.0, 1.0],
        "set, off under water, on at the surface"
    );
    assert_eq!(
        autopilot::count(&rx, 232),
        0,
        "no GPS_INPUT: reckon run is not attached"
    );

    // The flight, from the truth reckon sim recorded (SIM_STATE).
    let truth = read_truth(&truth_csv);
    let states = read_states(&truth_csv);
    let deepest = truth.iter().map(|r| r.depth_m).fold(0.0, f64::max);
    assert!((deepest - 2.5).abs() < 0.5, "deepest {deepest} m");
    assert!(
        states.iter().zip(&truth).any(|(s, t)| t.depth_m < 0.8
            && (s.yaw_deg - 90.0).abs() < 5.0
            && s.v_ned_m_s[1] > 0.8),
        "the surface leg east at 1 m/s"
    );
    assert!(
        states.iter().zip(&truth).any(|(s, t)| t.depth_m > 2.0
            && (s.yaw_deg - 180.0).abs() < 5.0
            && s.v_ned_m_s[0] < -0.8),
        "the straight south under water"
    );
    assert!(truth.last().unwrap().depth_m < 0.8, "ends at the surface");

    // The report: the autopilot's EKF (here the stand-in's truth) against
    // SIM_STATE, and the switches.
    let stdout = std::fs::read_to_string(&sim_out).unwrap();
    assert!(
        stdout.contains("the autopilot against SIM_STATE"),
        "{stdout}"
    );
    let row = stdout
        .lines()
        .find(|l| l.starts_with("GLOBAL_POSITION_INT (EKF), GPS1 off"))
        .unwrap_or_else(|| panic!("{stdout}"));
    let f: Vec<&str> = row.split_whitespace().collect();
    let (n, median): (usize, f64) = (
        f[f.len() - 4].parse().unwrap(),
        f[f.len() - 3].parse().unwrap(),
    );
    assert!(n > 20, "{row}");
    assert!(median < 0.3, "{row}");
    assert!(stdout.contains("no GPS2_RAW with a fix"), "{stdout}");
    assert!(
        stdout.contains("SIM_GPS1_ENABLE = 0 at") && stdout.contains("SIM_GPS1_ENABLE = 1 at"),
        "{stdout}"
    );
    assert!(
        stdout
            .lines()
            .any(|l| l.starts_with("SIM_GPS1_ENABLE = 1 at") && l.contains("GPS_RAW_INT 3D fix +")),
        "{stdout}"
    );
}

/// `--write-parm` writes the parameters `--set-params` sets, one `NAME
/// VALUE` a line as ArduPilot's `--defaults` reads them, and exits.
#[test]
fn write_parm_writes_the_experiments_parameters_for_defaults() {
    let d = tempfile::tempdir().unwrap();
    for (gps1, sim_type) in [("3d", "5"), ("rtk", "1")] {
        let p = d.path().join(format!("{gps1}.parm"));
        let out = reckon()
            .args(["sim", "--write-parm"])
            .arg(&p)
            .args(["--gps1", gps1])
            .output()
            .unwrap();
        assert!(out.status.success(), "{out:?}");
        let text = std::fs::read_to_string(&p).unwrap();
        let lines: Vec<&str> = text.lines().filter(|l| !l.starts_with('#')).collect();
        assert!(lines.contains(&"GPS2_TYPE 14"), "{text}");
        assert!(lines.contains(&"EK3_SRC1_POSXY 3"), "{text}");
        assert!(
            lines.contains(&format!("SIM_GPS1_TYPE {sim_type}").as_str()),
            "{text}"
        );
        assert!(
            lines.contains(&format!("GPS1_TYPE {sim_type}").as_str()),
            "{text}"
        );
        assert!(
            lines.iter().all(|l| l.split(' ').count() == 2
                && l.split(' ').nth(1).unwrap().parse::<f32>().is_ok()),
            "{text}"
        );
    }
    // With --live it is refused (it would not run the live mode).
    let out = reckon()
        .args(["sim", "--live", "--write-parm", "x.parm"])
        .current_dir(d.path())
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(!d.path().join("x.parm").exists());
}
