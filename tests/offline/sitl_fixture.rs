//! A real ArduSub SITL flight with reckon in the loop (tests/fixtures/ardusub-sitl,
//! see its README): the replay reproduces the live run, the dead reckoning
//! resurfaces within 1 m of the SITL's true position, and what ArduSub made
//! of reckon's GPS_INPUT (its GPS2_RAW, its EKF output) is what a real
//! ArduSub accepted. A change that breaks either side is caught here.

use crate::common;

use common::process::reckon;
use reckon::geo::{EllipsoidName, GeoPoint};
use reckon::link::dialect::apm::MavMessage;
use reckon::link::dialect::AnyMessage;
use reckon::link::framing;
use reckon::record::TlogReader;
use std::path::{Path, PathBuf};

fn fixture(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/fixtures/ardusub-sitl")
        .join(name)
}

/// One row of truth.csv (SIM_STATE at 20 Hz).
#[derive(Debug, Clone, Copy)]
struct Truth {
    t_unix_s: f64,
    lat_deg: f64,
    lon_deg: f64,
}

fn truth() -> Vec<Truth> {
    let text = std::fs::read_to_string(fixture("truth.csv")).unwrap();
    let mut lines = text.lines();
    assert_eq!(
        lines.next().unwrap(),
        "t_unix,lat_e7,lon_e7,alt_m,vn,ve,vd,yaw_deg,roll_deg,pitch_deg"
    );
    let rows: Vec<Truth> = lines
        .map(|l| {
            let f: Vec<f64> = l.split(',').map(|x| x.parse().unwrap()).collect();
            Truth {
                t_unix_s: f[0],
                lat_deg: f[1] * 1e-7,
                lon_deg: f[2] * 1e-7,
            }
        })
        .collect();
    assert!(rows.len() > 5000, "truth rows: {}", rows.len());
    rows
}

/// The truth at `t_unix_s`, linearly interpolated (20 Hz rows, ≤ 0.1 m apart).
fn truth_at(rows: &[Truth], t_unix_s: f64) -> GeoPoint {
    let i = rows.partition_point(|r| r.t_unix_s <= t_unix_s);
    assert!(i > 0 && i < rows.len(), "{t_unix_s} outside the truth");
    let (a, b) = (rows[i - 1], rows[i]);
    assert!(
        b.t_unix_s - a.t_unix_s < 0.5,
        "hole in the truth at {t_unix_s}"
    );
    let w = (t_unix_s - a.t_unix_s) / (b.t_unix_s - a.t_unix_s);
    GeoPoint::from_degrees(
        a.lat_deg + w * (b.lat_deg - a.lat_deg),
        a.lon_deg + w * (b.lon_deg - a.lon_deg),
    )
}

fn distance_m(a: GeoPoint, b: GeoPoint) -> f64 {
    EllipsoidName::Wgs84.ellipsoid().distance_m(a, b)
}

/// (event name → Unix time) from events.csv.
fn event(name: &str) -> f64 {
    let text = std::fs::read_to_string(fixture("events.csv")).unwrap();
    text.lines()
        .skip(1)
        .find_map(|l| {
            let (t, e) = l.split_once(',')?;
            (e == name).then(|| t.parse().unwrap())
        })
        .unwrap_or_else(|| panic!("no event {name}"))
}

#[test]
fn replay_of_the_sitl_flight_reproduces_the_live_run_and_resurfaces_within_1_m() {
    let d = tempfile::tempdir().unwrap();
    let json = d.path().join("summary.json");
    let track = d.path().join("track.csv");
    let out = reckon()
        .arg("replay")
        .arg(fixture("reckon.tlog"))
        .arg("--config")
        .arg(fixture("reckon.toml"))
        .arg("--check")
        .arg("--json")
        .arg(&json)
        .arg("--track")
        .arg(&track)
        .output()
        .unwrap();
    let text = format!(
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(
        out.status.success(),
        "replay --check failed ({}):\n{text}",
        out.status
    );
    assert!(
        text.contains("live vs replay: 269/269 nav status and 2/2 calibration records identical"),
        "{text}"
    );
    let s: serde_json::Value = serde_json::from_slice(&std::fs::read(&json).unwrap()).unwrap();
    assert_eq!(s["reader"]["corrupt"], 0);
    assert_eq!(s["time_map_exact"], true);
    let offset_us = s["time_map"]["unix_offset_us"].as_u64().unwrap();
    let surfacings = s["surfacings"].as_array().unwrap();
    assert_eq!(surfacings.len(), 2, "{surfacings:?}");
    let resurface = &surfacings[1];
    let reset_time_us = resurface["time_us"].as_u64().unwrap();
    // Against the GPS fix (what reckon saw): the live run's 0.13 m over 263 m.
    let dr_vs_gps_m = resurface["dr_error_m"].as_f64().unwrap();
    assert!(
        dr_vs_gps_m < 1.0,
        "DR vs GPS at resurfacing {dr_vs_gps_m} m"
    );
    assert!(resurface["distance_m"].as_f64().unwrap() > 200.0);
    // Calibration as identified live: k_true 1.04, β_true +3°.
    let cal = &s["final_calibration"];
    let k = cal["k"].as_f64().unwrap();
    let beta_deg = cal["beta_deg"].as_f64().unwrap();
    assert!(
        (k - 1.04).abs() < 3.0 * cal["k_sigma"].as_f64().unwrap(),
        "k {k}"
    );
    assert!(
        (beta_deg - 3.0).abs() < 3.0 * cal["beta_sigma_deg"].as_f64().unwrap(),
        "β {beta_deg}"
    );

    // Against the SITL's truth: the last dead-reckoned solution before the
    // origin reset at resurfacing, at its own time.
    let rows = truth();
    let text = std::fs::read_to_string(&track).unwrap();
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let col = |n: &str| header.iter().position(|h| *h == n).unwrap();
    let (c_t, c_lat, c_lon, c_reset) = (
        col("time_us"),
        col("lat_deg"),
        col("lon_deg"),
        col("reset_counter"),
    );
    let last_dr = lines
        .map(|l| l.split(',').collect::<Vec<_>>())
        .rfind(|f| f[c_reset] == "1" && f[c_t].parse::<u64>().unwrap() < reset_time_us)
        .expect("a dead-reckoned solution before the resurfacing reset");
    let t_us: u64 = last_dr[c_t].parse().unwrap();
    assert!(
        reset_time_us - t_us < 1_000_000,
        "last DR solution {t_us} long before the reset {reset_time_us}"
    );
    let dr = GeoPoint::from_degrees(
        last_dr[c_lat].parse().unwrap(),
        last_dr[c_lon].parse().unwrap(),
    );
    let err_m = distance_m(dr, truth_at(&rows, (t_us + offset_us) as f64 * 1e-6));
    eprintln!("resurfacing error against truth.csv: {err_m:.3} m");
    assert!(err_m < 1.0, "resurfacing error against truth {err_m} m");
}

/// Every decodable message of the ground station's tlog, with its time (Unix s).
fn autopilot_view() -> Vec<(f64, MavMessage)> {
    let mut r = TlogReader::open(&fixture("autopilot-view.tlog")).unwrap();
    let mut out = Vec::new();
    while let Some(rec) = r.next_record().unwrap() {
        if let Some(AnyMessage::Apm(m)) = framing::decode(&rec.header, rec.frame) {
            out.push((rec.time_unix_us as f64 * 1e-6, m));
        }
    }
    assert_eq!(r.stats().corrupt, 0);
    out
}

#[test]
fn ardusub_took_reckons_gps_input_as_gps2_with_a_3d_fix_throughout_the_dive() {
    let msgs = autopilot_view();
    let (gps1_off, gps1_on) = (event("GPS1 disabled"), event("GPS1 enabled"));
    assert!(gps1_on - gps1_off > 100.0);
    // Allow the EKF its switch-over (0.6 s measured) on either side.
    let dive = |t: f64| t > gps1_off + 2.0 && t < gps1_on - 1.0;

    let gps2: Vec<(f64, _)> = msgs
        .iter()
        .filter_map(|(t, m)| match m {
            MavMessage::GPS2_RAW(g) if dive(*t) => Some((*t, g.clone())),
            _ => None,
        })
        .collect();
    let span_s = gps1_on - gps1_off - 3.0;
    assert!(
        gps2.len() as f64 > span_s * 2.0,
        "{} GPS2_RAW in {span_s:.0} s of dive",
        gps2.len()
    );
    let gaps_s = gps2.windows(2).map(|w| w[1].0 - w[0].0).fold(0.0, f64::max);
    assert!(gaps_s < 1.5, "GPS2_RAW gap of {gaps_s:.2} s in the dive");
    for (t, g) in &gps2 {
        assert_eq!(
            g.fix_type as u8, 3,
            "GPS2_RAW fix {:?} at {t:.3}",
            g.fix_type
        );
        assert_eq!(g.satellites_visible, 10, "at {t:.3}");
    }
    // GPS1 really was off: no 3D fix from the simulated receiver in the dive.
    let gps1_fixes = msgs
        .iter()
        .filter(|(t, m)| {
            dive(*t) && matches!(m, MavMessage::GPS_RAW_INT(g) if g.fix_type as u8 >= 3)
        })
        .count();
    assert_eq!(gps1_fixes, 0, "GPS1 fixes while it was disabled");

    // And the EKF navigated on it: GLOBAL_POSITION_INT against SIM_STATE
    // (both from ArduSub, paired by arrival) stays sub-metre.
    let mut sim_state = None;
    let mut errs = Vec::new();
    for (t, m) in &msgs {
        match m {
            MavMessage::SIM_STATE(s) => {
                sim_state = Some(GeoPoint::from_degrees(
                    s.lat_int as f64 * 1e-7,
                    s.lon_int as f64 * 1e-7,
                ))
            }
            MavMessage::GLOBAL_POSITION_INT(p) if dive(*t) => {
                if let Some(truth) = sim_state {
                    let ekf = GeoPoint::from_degrees(p.lat as f64 * 1e-7, p.lon as f64 * 1e-7);
                    errs.push(distance_m(ekf, truth));
                }
            }
            _ => {}
        }
    }
    assert!(errs.len() > 100, "{} EKF positions in the dive", errs.len());
    errs.sort_by(f64::total_cmp);
    let median = errs[errs.len() / 2];
    let max = errs[errs.len() - 1];
    eprintln!("EKF vs SIM_STATE in the dive: median {median:.3} m, max {max:.3} m");
    assert!(median < 0.5, "EKF median error {median} m");
    assert!(max < 1.5, "EKF max error {max} m");
}
