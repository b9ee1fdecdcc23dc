//! `reckon sim --live` for a minute, in real time, with the real `reckon
//! run` attached to its pseudo-terminals and to its simulated autopilot
//! exactly as a user would (the configuration `--write-config` wrote): every
//! GPS_INPUT reckon injected (read back from reckon's own flight recorder)
//! lies within its stated accuracy of the simulated truth (`--truth-csv`).

mod common;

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

fn free_udp_port() -> u16 {
    std::net::UdpSocket::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

#[test]
fn sim_live_for_60_s_with_reckon_run_attached_gps_input_tracks_the_truth_within_its_sigma() {
    let d = tempfile::tempdir().unwrap();
    let scenario =
        Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/sim-live/live-60s.toml");
    let config = d.path().join("reckon.toml");
    let truth_csv = d.path().join("truth.csv");
    let port = free_udp_port();
    let mut cmd = reckon();
    cmd.current_dir(d.path())
        .args(["sim", "--live", "--duration-s", "62", "--scenario"])
        .arg(&scenario)
        .args(["--mavlink", &format!("udpin:127.0.0.1:{port}")])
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
    assert!(
        stdout.contains(&format!("mavlink: udpout:127.0.0.1:{port}")),
        "{stdout}"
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
        run_log.contains("calibration"),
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
