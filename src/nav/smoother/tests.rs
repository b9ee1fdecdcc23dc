//! Tests of [`super::smooth_dive`] on the generated dives of `test_dives`:
//! removal of a known calibration error, refusals, bad input, determinism
//! and the CSV rows.

use super::test_dives::*;
use super::*;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

#[test]
fn known_calibration_error_is_removed_to_within_the_noise() {
    // The calibration in use during the dive is 1 % off in k and 1° off in
    // β (and says so through its σ): the real-time track ends ~30 m off.
    let cal = CalibrationState {
        k: K_TRUE * 1.01,
        beta_deg: BETA_TRUE_DEG + 1.0,
        k_sigma: 0.01,
        beta_sigma_deg: 1.0,
        baselines: 1,
    };
    let g = generate(3, cal);
    let s = smooth(&g.rec, &SmootherConfig::default()).unwrap();
    assert!(s.closure_m > 20.0, "closure {}", s.closure_m);
    assert!(s.recalibrated);
    // Re-identified to within its (now much smaller) σ.
    assert!(s.k_sigma < 0.5 * 0.01, "σ_k {}", s.k_sigma);
    assert!(
        (s.k - K_TRUE).abs() < 3.0 * s.k_sigma,
        "k {} ± {}",
        s.k,
        s.k_sigma
    );
    assert!(s.beta_sigma_deg < 0.5, "σ_β {}", s.beta_sigma_deg);
    assert!(
        (s.beta_deg - BETA_TRUE_DEG).abs() < 3.0 * s.beta_sigma_deg,
        "β {} ± {}",
        s.beta_deg,
        s.beta_sigma_deg
    );
    let e = errors(&g, &s);
    let max = e.iter().map(|x| x.0).fold(0.0, f64::max);
    // Within the noise: the GPS fixes are 2 m per axis.
    assert!(max < 8.0, "largest smoothed error {max} m");
    let rms = (e.iter().map(|x| x.0 * x.0).sum::<f64>() / e.len() as f64).sqrt();
    assert!(rms < 4.0, "rms smoothed error {rms} m");
    assert!(s.max_correction_m > 20.0, "{}", s.max_correction_m);
    // σ small at both ends, largest in between.
    let sig: Vec<f64> = s.points.iter().map(|p| p.sigma_m).collect();
    let mid = sig.iter().cloned().fold(0.0, f64::max);
    assert!((sig[0] - GPS_SIGMA_M).abs() < 0.3, "start σ {}", sig[0]);
    assert!(
        *sig.last().unwrap() < GPS_SIGMA_M,
        "end σ {}",
        sig.last().unwrap()
    );
    assert!(
        mid > 1.2 * sig[0] && mid > 1.2 * sig.last().unwrap(),
        "mid σ {mid}"
    );
    let imax = sig.iter().position(|&x| x == mid).unwrap();
    assert!(imax > sig.len() / 10 && imax < sig.len() * 9 / 10);
    // Which fixes closed it.
    assert_eq!(s.closed_by.start, g.rec.start_fix);
    assert_eq!(Some(s.closed_by.end), g.rec.end_fix);
    assert!((s.distance_m - 1800.0).abs() < 20.0, "{}", s.distance_m);
}

#[test]
fn a_dive_without_a_closing_fix_is_refused() {
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let (cal, _) = earlier_calibration(&mut rng);
    let mut g = generate(7, cal);
    g.rec.end_fix = None;
    let e = smooth(&g.rec, &SmootherConfig::default()).unwrap_err();
    assert_eq!(e, SmoothRefusal::NoEndFix);
    assert!(e.to_string().contains("without a good fix"), "{e}");
}

#[test]
fn bad_input_is_refused_or_skipped_never_a_panic() {
    let mut rng = ChaCha8Rng::seed_from_u64(9);
    let (cal, _) = earlier_calibration(&mut rng);
    let g = generate(10, cal);
    let cfg = SmootherConfig::default();
    // No samples at all.
    let mut r = g.rec.clone();
    r.dvl.clear();
    assert_eq!(smooth(&r, &cfg), Err(SmoothRefusal::NoDvlSteps));
    let mut r = g.rec.clone();
    r.heading.clear();
    assert_eq!(smooth(&r, &cfg), Err(SmoothRefusal::NoDvlSteps));
    // Non-finite fixes.
    let mut r = g.rec.clone();
    r.start_fix.lat_deg = f64::NAN;
    assert_eq!(
        smooth(&r, &cfg),
        Err(SmoothRefusal::BadFix { which: "start" })
    );
    let mut r = g.rec.clone();
    r.end_fix.as_mut().unwrap().sigma_m = f64::INFINITY;
    assert_eq!(
        smooth(&r, &cfg),
        Err(SmoothRefusal::BadFix { which: "end" })
    );
    let mut r = g.rec.clone();
    r.end_fix.as_mut().unwrap().time_us = r.start_fix.time_us;
    assert_eq!(smooth(&r, &cfg), Err(SmoothRefusal::EndBeforeStart));
    // NaN and absurd samples are skipped; the result stays finite and
    // matches the clean record closely.
    let clean = smooth(&g.rec, &cfg).unwrap();
    let mut r = g.rec.clone();
    for (i, d) in r.dvl.iter_mut().enumerate() {
        if i % 97 == 5 {
            d.velocity_frd_m_s[0] = f64::NAN;
        } else if i % 97 == 50 {
            d.velocity_frd_m_s[1] = 1e6;
        }
    }
    for (i, h) in r.heading.iter_mut().enumerate() {
        if i % 89 == 3 {
            h.heading_deg = f64::NAN;
        }
    }
    let dirty = smooth(&r, &cfg).unwrap();
    assert!(dirty
        .points
        .iter()
        .all(|p| p.north_m.is_finite() && p.lat_deg.is_finite() && p.sigma_m.is_finite()));
    let a = clean.points.last().unwrap();
    let b = dirty.points.last().unwrap();
    assert!((a.north_m - b.north_m).hypot(a.east_m - b.east_m) < 1.0);
    // A non-finite calibration is refused, not used.
    let mut r = g.rec.clone();
    r.calibration_before.k = f64::NAN;
    assert!(matches!(smooth(&r, &cfg), Err(SmoothRefusal::Numerical(_))));
}

#[test]
fn deterministic_and_csv_rows_match_the_points() {
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    let (cal, bs) = earlier_calibration(&mut rng);
    let mut g = generate(12, cal);
    g.rec.earlier_baselines = bs;
    let cfg = SmootherConfig::default();
    let a = smooth(&g.rec, &cfg).unwrap();
    let b = smooth(&g.rec, &cfg).unwrap();
    assert_eq!(a, b);
    let rows = a.to_csv_rows();
    assert_eq!(rows.len(), a.points.len());
    let header: Vec<&str> = SMOOTHED_CSV_HEADER.split(',').collect();
    let col = |name: &str| header.iter().position(|h| *h == name).unwrap();
    let num = |f: &[&str], name: &str| f[col(name)].parse::<f64>().unwrap();
    let mut last_distance_m = 0.0;
    for (i, (row, p)) in rows.iter().zip(&a.points).enumerate() {
        let f: Vec<&str> = row.split(',').collect();
        assert_eq!(f.len(), header.len());
        assert_eq!(f[0].parse::<u64>().unwrap(), p.time_us);
        assert!((num(&f, "smoothed_sigma_m") - p.sigma_m).abs() < 1e-3);
        assert!((num(&f, "north_m") - p.north_m).abs() < 1e-3);
        // The track columns hold the smoothed track's own values.
        let d = num(&f, "distance_since_reset_m");
        assert!(d >= last_distance_m - 1e-3, "distance runs forward");
        last_distance_m = d;
        let speed = num(&f, "velocity_north_m_s").hypot(num(&f, "velocity_east_m_s"));
        assert!(speed > 0.5 && speed < 3.0, "row {i}: speed {speed}");
        assert!(num(&f, "heading_deg").is_finite());
        assert_eq!(f[col("bottom_lock")], "1");
        let surface = f[col("surface_state")];
        let at_a_fix = i == 0 || i + 1 == rows.len();
        assert_eq!(
            surface == "surfaced_good_fix",
            at_a_fix,
            "row {i}: {surface}"
        );
        assert_eq!(f[col("reset_counter")], "1");
        // Without its closing fix the forward σ grows; smoothing only shrinks it.
        assert!(num(&f, "horizontal_sigma_m") >= p.sigma_m - 1e-3, "row {i}");
    }
    assert!((last_distance_m - a.distance_m).abs() < 0.02 * a.distance_m);
    // Without earlier baselines, identification still includes the dive.
    let mut r = g.rec.clone();
    r.earlier_baselines.clear();
    assert!(smooth(&r, &cfg).unwrap().recalibrated);
}
