//! The real PX4 SITL flight at about −9° pitch (tests/fixtures/px4-sih-tilted,
//! see its README), flown with the reckon before issue 23.4: its ODOMETRY
//! carried the *levelled* velocity labelled BODY_FRD, and the velocity while
//! the GPS was good and no calibration identified yet. The recording is
//! replayed with the flight's own `reckon.toml` through today's outputs and
//! both (recorded = before, replayed = after) are held against PX4's true
//! body velocity (truth.csv: NED velocity and attitude).

use nalgebra::{Rotation3, Vector3};
use reckon::link::dialect::apm::{MavMessage, ODOMETRY_DATA};
use reckon::link::dialect::AnyMessage;
use reckon::link::framing;
use reckon::record::TlogReader;
use reckon::replay::{
    load_config, load_outputs_config, replay_file_with_outputs, scan, OutputHook, ReplayOptions,
};
use std::path::{Path, PathBuf};

fn fixture(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/fixtures/px4-sih-tilted")
        .join(name)
}

/// One row of truth.csv: Unix time (s), NED velocity (m/s), yaw, roll, pitch (deg).
struct Truth {
    t_unix_s: f64,
    v_ned: [f64; 3],
    ypr_deg: [f64; 3],
}

fn truth() -> Vec<Truth> {
    let text = std::fs::read_to_string(fixture("truth.csv")).unwrap();
    let mut lines = text.lines();
    let head: Vec<&str> = lines.next().unwrap().split(',').collect();
    let col = |n: &str| head.iter().position(|h| *h == n).unwrap();
    let c = [
        "t_unix",
        "vn",
        "ve",
        "vd",
        "yaw_deg",
        "roll_deg",
        "pitch_deg",
    ]
    .map(col);
    lines
        .map(|l| {
            let f: Vec<f64> = l.split(',').map(|x| x.parse().unwrap()).collect();
            Truth {
                t_unix_s: f[c[0]],
                v_ned: [f[c[1]], f[c[2]], f[c[3]]],
                ypr_deg: [f[c[4]], f[c[5]], f[c[6]]],
            }
        })
        .collect()
}

/// The true body-FRD velocity at `t` (nearest row): `C_nbᵀ · v_ned`.
fn true_body(rows: &[Truth], t_unix_s: f64) -> [f64; 3] {
    let i = rows
        .partition_point(|r| r.t_unix_s < t_unix_s)
        .min(rows.len() - 1);
    let r = &rows[i];
    let [y, roll, p] = r.ypr_deg.map(f64::to_radians);
    let c = Rotation3::from_euler_angles(roll, p, y);
    (c.inverse() * Vector3::from(r.v_ned)).into()
}

/// An event's Unix time (events.json).
fn event(name: &str) -> f64 {
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(fixture("events.json")).unwrap()).unwrap();
    v.as_array()
        .unwrap()
        .iter()
        .find(|e| e["name"] == name)
        .and_then(|e| e["t"].as_f64())
        .unwrap()
}

/// (Unix time of validity (s), ODOMETRY) sent live, as recorded.
fn recorded() -> Vec<(f64, ODOMETRY_DATA)> {
    let path = fixture("reckon.tlog");
    let s = scan(&path).unwrap();
    let map = s.time_map;
    let mut r = TlogReader::open(&path).unwrap();
    let mut out = Vec::new();
    while let Some(rec) = r.next_record().unwrap() {
        // reckon's own (PX4 streams its own ODOMETRY too).
        if (rec.header.sys_id, rec.header.comp_id) != s.reckon {
            continue;
        }
        if let Some(AnyMessage::Apm(MavMessage::ODOMETRY(o))) =
            framing::decode(&rec.header, rec.frame)
        {
            out.push((map.unix_us(o.time_usec) as f64 * 1e-6, o));
        }
    }
    out
}

/// The same flight replayed through today's outputs.
fn replayed() -> Vec<(f64, ODOMETRY_DATA)> {
    let path = fixture("reckon.tlog");
    let (nav, mavlink) = load_config(&fixture("reckon.toml")).unwrap();
    let opts = ReplayOptions {
        nav,
        mavlink,
        outputs: load_outputs_config(&fixture("reckon.toml")).unwrap(),
        ..Default::default()
    };
    let map = scan(&path).unwrap().time_map;
    let sent = std::cell::RefCell::new(Vec::new());
    let hook: OutputHook = Box::new(|_t: u64, m: &AnyMessage| {
        if let AnyMessage::Apm(MavMessage::ODOMETRY(o)) = m {
            sent.borrow_mut()
                .push((map.unix_us(o.time_usec) as f64 * 1e-6, o.clone()));
        }
    });
    replay_file_with_outputs(&path, &opts, None, Some(hook), |_, _| {}).unwrap();
    sent.into_inner()
}

fn known(o: &ODOMETRY_DATA) -> bool {
    o.vx.is_finite() && o.velocity_covariance[0] < 1.0
}

/// RMS of the body-frame velocity error (x, y, z) over `[t0, t1]`.
fn body_rms(odo: &[(f64, ODOMETRY_DATA)], rows: &[Truth], t0: f64, t1: f64) -> ([f64; 3], usize) {
    let mut sum = [0.0; 3];
    let mut n = 0;
    for (t, o) in odo.iter().filter(|(t, o)| (t0..t1).contains(t) && known(o)) {
        let b = true_body(rows, *t);
        let sent = [o.vx as f64, o.vy as f64, o.vz as f64];
        for i in 0..3 {
            sum[i] += (sent[i] - b[i]).powi(2);
        }
        n += 1;
    }
    (sum.map(|s| (s / n.max(1) as f64).sqrt()), n)
}

#[test]
fn the_tilted_px4_flight_gets_its_body_velocity_in_the_body_frame() {
    let rows = truth();
    let (before, after) = (recorded(), replayed());
    // Submerged (GPS off) with bottom lock, nose about 9° down.
    let (t0, t1) = (event("gps_off") + 5.0, event("gps_on") - 2.0);
    let (b, nb) = body_rms(&before, &rows, t0, t1);
    let (a, na) = body_rms(&after, &rows, t0, t1);
    eprintln!("body velocity error RMS (x, y, z), GPS off: recorded {b:.3?} ({nb}), replayed {a:.3?} ({na})");
    assert!(nb > 500 && na > 500, "{nb} {na}");
    assert!(b[2] > 0.15, "the recorded flight's body vz error: {b:?}");
    assert!(a[2] < 0.05, "body vz error after the fix: {a:?}");
    assert!(a[2] < b[2] / 4.0);
    assert!(a[0] < 0.06, "{a:?}");
}

#[test]
fn the_px4_flight_steps_aside_at_the_surface_before_the_first_calibration() {
    // Flying at the surface with PX4's GPS good, k/β not yet identified
    // (the first identification came at the "dive").
    let (t0, t1) = (event("armed") + 10.0, event("dive_home_up") - 2.0);
    let count = |odo: &[(f64, ODOMETRY_DATA)]| {
        let w: Vec<_> = odo.iter().filter(|(t, _)| (t0..t1).contains(t)).collect();
        (w.iter().filter(|(_, o)| known(o)).count(), w.len())
    };
    let (before, after) = (recorded(), replayed());
    let (kb, nb) = count(&before);
    let (ka, na) = count(&after);
    eprintln!("ODOMETRY with a velocity at the surface: recorded {kb}/{nb}, replayed {ka}/{na}");
    assert!(
        nb > 500 && kb == nb,
        "the live run sent its velocity: {kb}/{nb}"
    );
    assert!(na > 500, "{na}");
    assert_eq!(ka, 0, "stepped aside: velocity unknown, position kept");
    // Once submerged (GPS off) the velocity is back.
    let under = after
        .iter()
        .filter(|(t, o)| *t > event("gps_off") + 2.0 && *t < event("dvl_invalid") && known(o))
        .count();
    assert!(under > 100, "{under}");
}
