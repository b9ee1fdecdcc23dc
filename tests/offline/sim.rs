//! Evidence for the simulator: its sensors carry the configured errors, its
//! truth is independent of the estimator, a seed repeats bit for bit, and in
//! closed loop the calibrated dead reckoning beats the uncalibrated one.

use reckon::geo::{wrap_180, Ellipsoid, GeoPoint};
use reckon::sample::Input;
use reckon::sim::decode::{PortDecoder, ReferenceDecoder};
use reckon::sim::run::{dives, truth_at};
use reckon::sim::{Output, Port, Scenario, Simulator};

/// Decode every serial emission of a simulator run back into samples with
/// the real parsers (`reckon::sensors`), and check that the independent
/// reference decoder reads the same bytes to the same samples.
fn decoded(sim: &mut Simulator) -> Vec<Input> {
    let scenario = sim.scenario().clone();
    let ports = [Port::Dvl, Port::Heading, Port::Gnss];
    let mut real = ports.map(|p| PortDecoder::new(&scenario, p));
    let mut reference = ports.map(ReferenceDecoder::new);
    let mut out = Vec::new();
    let mut out_ref = Vec::new();
    for e in sim.run_to_end() {
        match e.output {
            Output::Serial { port, bytes } => {
                let i = ports.iter().position(|p| *p == port).unwrap();
                out.extend(real[i].push(&bytes, e.time_us));
                out_ref.extend(reference[i].push(&bytes, e.time_us));
            }
            Output::Autopilot(i) => {
                out.push(i);
                out_ref.push(i);
            }
        }
    }
    for (d, r) in real.iter().zip(&reference) {
        assert_eq!(
            d.rejected(),
            0,
            "{:?}: the parser rejected emitted lines",
            d.port()
        );
        assert_eq!(
            r.rejected,
            0,
            "{:?}: the reference decoder rejected emitted lines",
            r.port()
        );
    }
    assert_eq!(out.len(), out_ref.len());
    for (a, b) in out.iter().zip(&out_ref) {
        let same = match (a, b) {
            (Input::Dvl(x), Input::Dvl(y)) => {
                x.time_us == y.time_us
                    && x.velocity_frd_m_s == y.velocity_frd_m_s
                    && x.valid == y.valid
            }
            (Input::Heading(x), Input::Heading(y)) => {
                x.time_us == y.time_us && x.heading_deg == y.heading_deg && x.valid == y.valid
            }
            (Input::Gps(x), Input::Gps(y)) => {
                x.time_us == y.time_us
                    && (x.lat_deg - y.lat_deg).abs() < 1e-12
                    && (x.lon_deg - y.lon_deg).abs() < 1e-12
                    && x.fix_type == y.fix_type
            }
            (x, y) => x == y,
        };
        assert!(same, "parsers disagree:\n real {a:?}\n ref  {b:?}");
    }
    out
}

fn clean_lake() -> Scenario {
    let mut s = Scenario::load("lake").unwrap();
    s.dvl.ping_dropout_probability = 0.0;
    s.dvl.burst_rate_per_hour = 0.0;
    s.dvl.outlier_probability = 0.0;
    s
}

fn mean_std(v: &[f64]) -> (f64, f64) {
    let n = v.len() as f64;
    let m = v.iter().sum::<f64>() / n;
    (
        m,
        (v.iter().map(|x| (x - m) * (x - m)).sum::<f64>() / (n - 1.0)).sqrt(),
    )
}

#[test]
fn dvl_bytes_carry_the_configured_scale_misalignment_and_noise() {
    for format in ["wrz", "pd6"] {
        let mut s = clean_lake();
        s.dvl.format = if format == "wrz" {
            reckon::sim::scenario::DvlFormat::Wrz
        } else {
            reckon::sim::scenario::DvlFormat::Pd6
        };
        s.dvl.k = 1.04;
        s.dvl.beta_deg = -3.0;
        s.dvl.noise_sigma_m_s = 0.02;
        let mut sim = Simulator::new(&s, 11).unwrap();
        sim.record_sensor_truth();
        let inputs = decoded(&mut sim);
        let dvl: Vec<_> = inputs
            .iter()
            .filter_map(|i| match i {
                Input::Dvl(d) => Some(*d),
                _ => None,
            })
            .collect();
        let rec = sim.dvl_records();
        assert_eq!(dvl.len(), rec.len());
        let (mut ratio, mut angle, mut resid) = (Vec::new(), Vec::new(), Vec::new());
        let (sb, cb) = s.dvl.beta_deg.to_radians().sin_cos();
        for (d, r) in dvl.iter().zip(rec) {
            assert!(d.valid);
            // Receive time = time of validity + latency.
            assert_eq!(d.time_us, r.time_us + (s.dvl.latency_ms * 1000.0) as u64);
            let [tx, ty, _] = r.true_velocity_frd_m_s;
            let [mx, my, _] = d.velocity_frd_m_s;
            let ts = tx.hypot(ty);
            if ts > 1.0 {
                ratio.push(mx.hypot(my) / ts);
                angle.push(wrap_180((my.atan2(mx) - ty.atan2(tx)).to_degrees()));
            }
            let ex = (tx * cb + ty * sb) / s.dvl.k;
            resid.push(mx - ex);
        }
        let (rm, _) = mean_std(&ratio);
        let (am, _) = mean_std(&angle);
        let (_, rs) = mean_std(&resid);
        assert!(
            (rm - 1.0 / s.dvl.k).abs() < 1e-3,
            "{format}: speed ratio {rm} vs 1/k {}",
            1.0 / s.dvl.k
        );
        // measured = R(−β)·v: the measured direction is the true one minus β.
        assert!(
            (am + s.dvl.beta_deg).abs() < 0.05,
            "{format}: angle {am} vs −β"
        );
        assert!(
            (rs / s.dvl.noise_sigma_m_s - 1.0).abs() < 0.1,
            "{format}: noise {rs}"
        );
    }
}

#[test]
fn dvl_dropouts_bursts_and_altitude_limit() {
    let mut s = clean_lake();
    s.dvl.ping_dropout_probability = 0.05;
    let mut sim = Simulator::new(&s, 3).unwrap();
    let n = decoded(&mut sim);
    let (all, bad) = n.iter().fold((0, 0), |(a, b), i| match i {
        Input::Dvl(d) => (a + 1, b + usize::from(!d.valid)),
        _ => (a, b),
    });
    let f = bad as f64 / all as f64;
    assert!((f - 0.05).abs() < 0.01, "dropout fraction {f}");

    let mut s = clean_lake();
    s.dvl.burst_rate_per_hour = 6.0;
    s.dvl.burst_min_s = 20.0;
    s.dvl.burst_max_s = 20.0;
    let mut sim = Simulator::new(&s, 5).unwrap();
    sim.record_sensor_truth();
    decoded(&mut sim);
    // Bursts come as runs of 20 s of invalid pings.
    let rec = sim.dvl_records();
    let mut runs = Vec::new();
    let mut len = 0;
    for r in rec {
        if !r.valid {
            len += 1;
        } else if len > 0 {
            runs.push(len);
            len = 0;
        }
    }
    assert!(!runs.is_empty());
    let expect = (20.0 * s.dvl.rate_hz) as i64;
    assert!(
        runs.iter().all(|&l| (l as i64 - expect).abs() <= 1),
        "{runs:?}"
    );

    let mut s = clean_lake();
    s.environment.water_depth_m = 20.0;
    s.dvl.max_altitude_m = 17.0;
    let mut sim = Simulator::new(&s, 5).unwrap();
    let inputs = decoded(&mut sim);
    for i in &inputs {
        if let Input::Dvl(d) = i {
            if let Some(a) = d.altitude_m.filter(|_| d.valid) {
                assert!(a <= 17.0);
            }
        }
    }
    // At the surface the altitude is 20 m > 17 m: no lock there.
    assert!(inputs
        .iter()
        .any(|i| matches!(i, Input::Dvl(d) if !d.valid)));
}

#[test]
fn dvl_outliers_have_the_configured_rate_and_size() {
    let mut s = clean_lake();
    s.dvl.outlier_probability = 0.02;
    s.dvl.outlier_sigma_m_s = 0.4;
    s.dvl.noise_sigma_m_s = 0.005;
    let mut sim = Simulator::new(&s, 8).unwrap();
    sim.record_sensor_truth();
    decoded(&mut sim);
    let rec = sim.dvl_records();
    let out: Vec<_> = rec.iter().filter(|r| r.outlier).collect();
    let f = out.len() as f64 / rec.len() as f64;
    assert!((f - 0.02).abs() < 0.004, "outlier fraction {f}");
    assert!(out.iter().all(|r| r.valid), "outliers are flagged valid");
    let (sb, cb) = s.dvl.beta_deg.to_radians().sin_cos();
    let dev: Vec<f64> = out
        .iter()
        .map(|r| {
            let [tx, ty, _] = r.true_velocity_frd_m_s;
            r.measured_velocity_frd_m_s[0] - (tx * cb + ty * sb) / s.dvl.k
        })
        .collect();
    let (_, sd) = mean_std(&dev);
    assert!((sd - 0.4).abs() < 0.06, "outlier σ {sd}");
}

#[test]
fn gps_outages_and_multipath_jumps() {
    let text = r#"
name = "harbour"
[start]
lat_deg = 43.3
lon_deg = 5.37
[gps]
sigma_m = 1.0
white_sigma_m = 0.0
tau_s = 600.0
time_to_fix_s = 0.0
outage_rate_per_hour = 6.0
outage_min_s = 30.0
outage_max_s = 30.0
multipath_probability = 0.01
multipath_jump_m = 20.0
multipath_duration_s = 5.0
[[mission]]
type = "surface"
duration_s = 7200.0
"#;
    let s = Scenario::from_toml(text, "harbour").unwrap();
    let mut sim = Simulator::new(&s, 4).unwrap();
    sim.record_truth();
    let inputs = decoded(&mut sim);
    let truth = sim.truth_history().to_vec();
    let fixes: Vec<_> = inputs
        .iter()
        .filter_map(|i| match i {
            Input::Gps(g) => Some(*g),
            _ => None,
        })
        .collect();
    // ≈ 12 outages of 30 s in 2 h: ≈ 5 % of the epochs missing, in 30 s gaps.
    let missing = 7200 - fixes.len() as i64;
    assert!((150..=700).contains(&missing), "missing fixes {missing}");
    let gaps = fixes
        .windows(2)
        .filter(|w| w[1].time_us - w[0].time_us > 29_000_000)
        .count();
    assert!(gaps >= 4, "{gaps} outages");
    // Multipath: 20 m jumps stand out of a 1 m error.
    let e = Ellipsoid::WGS84;
    let big = fixes
        .iter()
        .filter(|g| {
            let t = truth_at(&truth, g.time_us);
            e.distance_m(t.position(), GeoPoint::from_degrees(g.lat_deg, g.lon_deg)) > 12.0
        })
        .count();
    // ≈ 0.01 × 6800 jumps × 5 epochs each.
    assert!((150..=600).contains(&big), "{big} fixes in multipath");
}

fn heading_errors(s: &Scenario, seed: u64) -> (Vec<f64>, Vec<f64>) {
    let mut sim = Simulator::new(s, seed).unwrap();
    sim.record_truth();
    let inputs = decoded(&mut sim);
    let truth = sim.truth_history().to_vec();
    let mut err = Vec::new();
    let mut psi = Vec::new();
    for i in &inputs {
        if let Input::Heading(h) = i {
            let t = truth_at(&truth, h.time_us);
            err.push(wrap_180(h.heading_deg - t.heading_deg));
            psi.push(t.heading_deg);
        }
    }
    (err, psi)
}

#[test]
fn fog_heading_carries_its_bias_and_noise() {
    let mut s = clean_lake();
    s.heading.bias_deg = Some(0.04);
    s.heading.random_walk_deg_per_sqrt_h = Some(0.0);
    let (err, _) = heading_errors(&s, 21);
    let (m, sd) = mean_std(&err);
    assert!((m - 0.04).abs() < 0.003, "mean heading error {m}");
    assert!((sd - 0.05).abs() < 0.006, "heading noise {sd}");
}

#[test]
fn ahrs_heading_carries_bias_and_heading_dependent_deviation() {
    let s = Scenario::load("ahrs").unwrap();
    let e = s.heading.errors();
    assert!(e.a1_deg > 0.5 && e.white_sigma_deg >= 0.4);
    let (err, psi) = heading_errors(&s, 22);
    let resid: Vec<f64> = err
        .iter()
        .zip(&psi)
        .map(|(x, p)| {
            let r = p.to_radians();
            x - e.a1_deg * (r + e.phi1_deg.to_radians()).sin()
                - e.a2_deg * (2.0 * r + e.phi2_deg.to_radians()).sin()
        })
        .collect();
    let (m, sd) = mean_std(&resid);
    // Bias plus a slow random walk of 0.1°/√h over ≈ 50 min.
    assert!((m - e.bias_deg).abs() < 0.15, "{m}");
    assert!(
        sd < e.white_sigma_deg + 0.15 && sd > e.white_sigma_deg - 0.05,
        "{sd}"
    );
    // Without the deviation model the error would spread much more.
    let (_, sd_raw) = mean_std(&err);
    assert!(sd_raw > sd + 0.1, "{sd_raw} vs {sd}");
}

#[test]
fn gps_only_at_the_surface_with_gauss_markov_error() {
    let text = r#"
name = "gps"
[start]
lat_deg = 45.0
lon_deg = 7.0
[gps]
sigma_m = 2.0
tau_s = 120.0
white_sigma_m = 0.0
time_to_fix_s = 10.0
[[mission]]
type = "surface"
duration_s = 12000.0
[[mission]]
type = "dive"
depth_m = 3.0
[[mission]]
type = "straight"
heading_deg = 0.0
distance_m = 300.0
"#;
    let s = Scenario::from_toml(text, "gps").unwrap();
    let mut sim = Simulator::new(&s, 31).unwrap();
    sim.record_truth();
    let inputs = decoded(&mut sim);
    let truth = sim.truth_history().to_vec();
    let e = Ellipsoid::WGS84;
    let mut n_err = Vec::new();
    for i in &inputs {
        if let Input::Gps(g) = i {
            let t = truth_at(&truth, g.time_us);
            assert!(t.depth_m <= s.gps.antenna_depth_m, "a fix while submerged");
            assert!(g.time_us >= 10_000_000, "a fix before the time to fix");
            assert_eq!(g.fix_type, 3);
            let (n, _) = e
                .local_ne_m(t.position(), GeoPoint::from_degrees(g.lat_deg, g.lon_deg))
                .unwrap();
            n_err.push(n);
        }
    }
    let (m, sd) = mean_std(&n_err);
    assert!(
        m.abs() < 0.8 && (sd - 2.0).abs() < 0.35,
        "north error mean {m} σ {sd}"
    );
    // First-order Gauss–Markov: correlation at lag τ ≈ e^-1.
    let lag = 120;
    let c: f64 = n_err
        .windows(lag + 1)
        .map(|w| (w[0] - m) * (w[lag] - m))
        .sum::<f64>()
        / (n_err.len() - lag) as f64;
    let rho = c / (sd * sd);
    assert!(
        (rho - (-1.0f64).exp()).abs() < 0.15,
        "autocorrelation at τ: {rho}"
    );
}

#[test]
fn serial_gnss_emits_gga_that_decodes_to_fixes() {
    let mut s = clean_lake();
    s.gps.output = reckon::sim::scenario::GpsOutput::Nmea;
    let mut sim = Simulator::new(&s, 1).unwrap();
    let mut gnss_lines = 0;
    let mut d = PortDecoder::new(&s, Port::Gnss);
    let mut fixes = 0;
    for e in sim.run_to_end() {
        match e.output {
            Output::Serial {
                port: Port::Gnss,
                bytes,
            } => {
                assert!(bytes.starts_with(b"$GNGGA,"));
                gnss_lines += 1;
                fixes += d
                    .push(&bytes, e.time_us)
                    .iter()
                    .filter(|i| matches!(i, Input::Gps(g) if g.fix_type >= 3))
                    .count();
            }
            Output::Autopilot(Input::Gps(_)) => panic!("GPS must go to the serial port"),
            _ => {}
        }
    }
    assert_eq!(d.rejected(), 0);
    assert!(fixes > 100 && gnss_lines > fixes);
}

/// Dead reckoning with the *true* k and β (eq. 5, forward Euler in a local
/// north/east frame) from the decoded bytes must land on the truth: this
/// ties the sign conventions of the DVL model to the paper's equation, and
/// uses an integrator that shares nothing with the truth's geodesic steps.
#[test]
fn eq5_with_the_true_k_and_beta_recovers_the_truth() {
    let s = clean_lake();
    let mut sim = Simulator::new(&s, 41).unwrap();
    sim.record_truth();
    let inputs = decoded(&mut sim);
    let truth = sim.truth_history().to_vec();
    let (a, b) = *dives(&truth, 0.5).last().unwrap();
    let (t0, t1) = (truth[a].time_us, truth[b].time_us);
    let latency_us = (s.dvl.latency_ms * 1000.0) as u64;
    let bias = s.heading.errors().bias_deg;
    let e = Ellipsoid::WGS84;
    let origin = truth_at(&truth, t0).position();
    let (mut n, mut east) = (0.0, 0.0);
    let mut heading: Option<f64> = None;
    let mut last: Option<(u64, [f64; 2])> = None;
    let mut end_t = t0;
    for i in &inputs {
        match i {
            Input::Heading(h) => heading = Some(h.heading_deg),
            Input::Dvl(d) if d.valid => {
                let t = d.time_us - latency_us;
                if t < t0 || t > t1 {
                    continue;
                }
                let Some(hd) = heading else { continue };
                if let Some((tp, v)) = last {
                    let dt = (t - tp) as f64 * 1e-6;
                    n += v[0] * dt;
                    east += v[1] * dt;
                }
                // eq. 5: course = H + β (the known heading bias removed).
                let h = (hd - bias + s.dvl.beta_deg).to_radians();
                let [x, y, _] = d.velocity_frd_m_s;
                let vn = s.dvl.k * (x * h.cos() - y * h.sin());
                let ve = s.dvl.k * (x * h.sin() + y * h.cos());
                last = Some((t, [vn, ve]));
                end_t = t;
            }
            _ => {}
        }
    }
    let tr = truth_at(&truth, end_t);
    let (tn, te) = e.local_ne_m(origin, tr.position()).unwrap();
    let err = (tn - n).hypot(te - east);
    let dist = tr.distance_m - truth_at(&truth, t0).distance_m;
    assert!(dist > 2000.0);
    assert!(
        err / dist < 1e-3,
        "eq. 5 with the true k, β: {err:.2} m over {dist:.0} m"
    );
    // The uncorrected solution is off by several per cent.
    let raw = {
        let (mut n2, mut e2) = (0.0, 0.0);
        let mut heading = None;
        let mut last: Option<(u64, [f64; 2])> = None;
        for i in &inputs {
            match i {
                Input::Heading(h) => heading = Some(h.heading_deg),
                Input::Dvl(d) if d.valid => {
                    let t = d.time_us - latency_us;
                    if t < t0 || t > end_t {
                        continue;
                    }
                    let Some(hd) = heading else { continue };
                    if let Some((tp, v)) = last {
                        let dt = (t - tp) as f64 * 1e-6;
                        n2 += v[0] * dt;
                        e2 += v[1] * dt;
                    }
                    let h: f64 = hd.to_radians();
                    let [x, y, _] = d.velocity_frd_m_s;
                    last = Some((t, [x * h.cos() - y * h.sin(), x * h.sin() + y * h.cos()]));
                }
                _ => {}
            }
        }
        (tn - n2).hypot(te - e2)
    };
    assert!(raw / dist > 0.02, "uncorrected {raw}");
}

#[test]
fn truth_does_not_depend_on_the_estimator_or_the_sensors() {
    let s = Scenario::load("lake").unwrap();
    let mut a = Simulator::new(&s, 1).unwrap();
    a.record_truth();
    a.run_to_end();
    // Different seed, different sensor errors, different wire format: same truth.
    let mut s2 = s.clone();
    s2.dvl.k = 1.05;
    s2.dvl.beta_deg = -4.0;
    s2.dvl.format = reckon::sim::scenario::DvlFormat::Pd6;
    s2.heading.class = reckon::sim::scenario::HeadingClass::Ahrs;
    s2.gps.sigma_m = 10.0;
    let mut b = Simulator::new(&s2, 99).unwrap();
    b.record_truth();
    b.run_to_end();
    assert_eq!(a.truth_history(), b.truth_history());
    // The fast run (with both navigators) sees exactly that truth too.
    let r = reckon::sim::run(&s, 1).unwrap();
    assert_eq!(r.truth.as_slice(), a.truth_history());
}

#[test]
fn a_seed_repeats_bit_for_bit() {
    let s = Scenario::load("lake").unwrap();
    let bytes = |seed| {
        let mut sim = Simulator::new(&s, seed).unwrap();
        sim.run_to_end()
    };
    assert_eq!(bytes(5), bytes(5));
    assert_ne!(bytes(5), bytes(6));
}

// ---- closed loop: needs the lead's navigator (branch main) ----

#[test]
fn same_seed_gives_identical_json() {
    let s = Scenario::load("lake").unwrap();
    let json = |seed| {
        let r = reckon::sim::run(&s, seed).unwrap().report().unwrap();
        serde_json::to_string(&r).unwrap()
    };
    let a = json(3);
    assert_eq!(a, json(3));
    assert_ne!(a, json(4));
}

#[test]
fn closed_loop_calibration_removes_most_of_the_error() {
    let s = Scenario::load("lake").unwrap();
    let r = reckon::sim::run(&s, 1).unwrap().report().unwrap();
    eprintln!("{}", r.table());
    assert!(r.uncalibrated.target_relative_error > 0.02, "{r:?}");
    assert!(r.calibrated.target_relative_error < 0.01, "{r:?}");
    assert!(r.calibrated.target_error_m < 0.25 * r.uncalibrated.target_error_m);
    assert!(r.calibrated.terminal_error_m < 0.25 * r.uncalibrated.terminal_error_m);
    assert!(r.calibration_baselines >= 1);
    assert!(r.calibration_fixed_during_dive, "scored out of sample");
    assert!(
        (r.beta_est_deg - r.beta_true_deg).abs() < 0.5,
        "β {} vs {}",
        r.beta_est_deg,
        r.beta_true_deg
    );
}

/// Without DVL dropouts the identified k and β match the truth within the
/// navigator's own σ (β shifted by the heading bias it cannot tell apart).
#[test]
fn closed_loop_identifies_k_and_beta_within_their_sigma() {
    let s = clean_lake();
    let r = reckon::sim::run(&s, 1).unwrap().report().unwrap();
    eprintln!("{}", r.table());
    let beta_eff = r.beta_true_deg - r.heading_bias_deg;
    assert!(
        (r.k_est - r.k_true).abs() < 4.0 * r.k_sigma + 1e-3,
        "k {} ± {} vs {}",
        r.k_est,
        r.k_sigma,
        r.k_true
    );
    assert!(
        (r.beta_est_deg - beta_eff).abs() < 4.0 * r.beta_sigma_deg + 0.02,
        "β {} ± {} vs {beta_eff}",
        r.beta_est_deg,
        r.beta_sigma_deg
    );
    assert!(r.calibrated.target_relative_error < 0.005, "{r:?}");
}

/// GPS from a serial NMEA receiver (`$GNGGA` bytes through the real parser)
/// instead of MAVLink samples: the same calibration behaviour.
#[test]
fn closed_loop_with_a_serial_nmea_gnss() {
    let mut s = Scenario::load("lake").unwrap();
    s.gps.output = reckon::sim::scenario::GpsOutput::Nmea;
    let r = reckon::sim::run(&s, 1).unwrap().report().unwrap();
    assert!(r.counts.gps > 300, "{:?}", r.counts);
    assert_eq!(r.counts.rejected_lines, 0);
    assert!(r.calibrated.target_relative_error < 0.01, "{r:?}");
    assert!(r.calibrated.target_error_m < 0.25 * r.uncalibrated.target_error_m);
}

/// Found by the simulator (and fixed in the navigator at 0776988): single
/// dropped pings used to break the integration, so the distance lost in
/// dropouts (≈ twice the dropout fraction) showed up as a bias of k.
#[test]
fn dvl_dropouts_do_not_bias_k() {
    let mut s = clean_lake();
    s.dvl.ping_dropout_probability = 0.05;
    let r = reckon::sim::run(&s, 1).unwrap().report().unwrap();
    assert!(
        (r.k_est - r.k_true).abs() < 4.0 * r.k_sigma + 1e-3,
        "k {} ± {} vs {}",
        r.k_est,
        r.k_sigma,
        r.k_true
    );
    assert!(r.calibrated.target_relative_error < 0.005, "{r:?}");
}

/// Bursts of lost bottom lock (5–30 s): the navigator coasts, then holds;
/// the calibration must not absorb the gaps.
#[test]
fn dvl_dropout_bursts_do_not_bias_k() {
    let mut s = clean_lake();
    s.dvl.burst_rate_per_hour = 4.0;
    s.dvl.burst_min_s = 5.0;
    s.dvl.burst_max_s = 30.0;
    let r = reckon::sim::run(&s, 2).unwrap().report().unwrap();
    assert!(r.counts.dvl_invalid > 100, "{:?}", r.counts);
    assert!(
        (r.k_est - r.k_true).abs() < 4.0 * r.k_sigma + 2e-3,
        "k {} ± {} vs {}",
        r.k_est,
        r.k_sigma,
        r.k_true
    );
}

/// Found by the simulator (Monte Carlo of `lake-5km`, `lake-2800m`,
/// `lawnmower`: every run whose k was off by more than 3 %) and fixed in the
/// navigator at 4b7040d: a loss of bottom lock inside the first surface leg
/// was absorbed into k by the surface-leg baseline; after the next dive the
/// DR was so far off that the GPS glitch gate rejected every fix at
/// resurfacing, so neither the origin nor the calibration recovered.
#[test]
fn a_lock_gap_across_the_dive_start_does_not_bias_k() {
    let mut s = clean_lake();
    s.dvl.dropout_windows_s = vec![[220.0, 290.0]];
    let r = reckon::sim::run(&s, 1).unwrap().report().unwrap();
    // 70 s of scripted loss at 8 Hz.
    assert_eq!(r.counts.dvl_invalid, 560, "{:?}", r.counts);
    eprintln!("{}", r.table());
    assert!(
        (r.k_est - r.k_true).abs() < 4.0 * r.k_sigma + 2e-3,
        "k {} ± {} vs {}",
        r.k_est,
        r.k_sigma,
        r.k_true
    );
    assert!(r.calibrated.target_relative_error < 0.01, "{r:?}");
}

/// Found by the Monte Carlo (`lawnmower` seed 64) and fixed in the navigator
/// at e42ee8f (consistent fixes override the DR glitch gate): a 43 s loss of
/// bottom lock at the start of the first surface transit (51–94 s; the
/// vehicle sits still until 60 s) gave a surface-leg k of 1.087 ± 0.012 for
/// a true 1.030; the DR was then ≈ 60 m off after the calibration dive and
/// the glitch gate rejected every fix of the next surfacing, so no dive
/// baseline corrected it. Only the scripted window here (no bursts, outages
/// or multipath); seed 2 reproduced it.
#[test]
fn a_lock_gap_early_in_the_surface_leg_does_not_bias_k() {
    let mut s = Scenario::load("lawnmower").unwrap();
    s.dvl.burst_rate_per_hour = 0.0;
    s.gps.outage_rate_per_hour = 0.0;
    s.gps.multipath_probability = 0.0;
    s.dvl.dropout_windows_s = vec![[51.0, 94.0]];
    let r = reckon::sim::run(&s, 2).unwrap().report().unwrap();
    assert!(
        (r.k_est - r.k_true).abs() < 4.0 * r.k_sigma + 2e-3,
        "k {} ± {} vs {}",
        r.k_est,
        r.k_sigma,
        r.k_true
    );
}

#[test]
fn cli_writes_the_json_contract() {
    let dir = tempfile::tempdir().unwrap();
    let json = dir.path().join("r.json");
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_reckon"))
        .args(["sim", "--seed", "2", "--json"])
        .arg(&json)
        .arg("--plot")
        .arg(dir.path())
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let table = String::from_utf8(out.stdout).unwrap();
    assert!(table.contains("before calibration") && table.contains("after calibration"));
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    assert_eq!(v["scenario"], "lake");
    assert_eq!(v["seed"], 2);
    for key in [
        "distance_m",
        "k_true",
        "k_est",
        "k_sigma",
        "beta_true_deg",
        "beta_est_deg",
        "beta_sigma_deg",
    ] {
        assert!(v[key].is_number(), "{key}");
    }
    for nav in ["uncalibrated", "calibrated"] {
        assert!(v[nav]["terminal_error_m"].is_number());
        let rel = v[nav]["relative_error"].as_f64().unwrap();
        assert!(rel > 0.0 && rel < 1.0, "relative_error is a fraction");
    }
    for nav in ["uncalibrated", "calibrated"] {
        assert!(v[nav]["median_error_m"].is_number(), "{nav}");
    }
    // The smoothed track of the scored dive.
    assert_eq!(v["smoothed"]["smoothed"], true);
    for key in [
        "closure_m",
        "max_correction_m",
        "k",
        "beta_deg",
        "sigma_coverage_95",
        "terminal_error_ratio",
        "max_error_ratio",
        "median_error_ratio",
    ] {
        assert!(v["smoothed"][key].is_number(), "smoothed.{key}");
    }
    for key in ["terminal_error_m", "max_error_m", "median_error_m"] {
        assert!(
            v["smoothed"]["score"][key].is_number(),
            "smoothed.score.{key}"
        );
    }
    assert!(table.contains("smoothed after resurfacing"));
    for f in [
        "fig4_track_before.svg",
        "fig5_error_before.svg",
        "fig6_track_after.svg",
        "fig7_error_after.svg",
        "fig8_track_smoothed.svg",
        "fig9_error_smoothed.svg",
    ] {
        let svg = std::fs::read_to_string(dir.path().join(f)).unwrap();
        assert!(svg.starts_with("<svg") && svg.contains("polyline"), "{f}");
    }
}

// ---- closure smoother (nav::smoother) on simulated dives ----

/// A straight 3 km dive on a calibration learnt from a 240 m surface leg:
/// after resurfacing, the smoothed track is much closer to the truth than
/// the real-time one, its σ covers its error, and the dive says it was
/// smoothed, with its closure.
#[test]
fn smoothed_track_beats_the_real_time_one_on_a_straight_transect() {
    let s = Scenario::load("straight").unwrap();
    for seed in [1, 2, 3] {
        let r = reckon::sim::run(&s, seed).unwrap().report().unwrap();
        eprintln!("{}", r.table());
        let sm = &r.smoothed;
        assert!(sm.smoothed, "{:?}", sm.reason);
        let sc = sm.score.unwrap();
        assert!(sc.max_error_m < 0.5 * r.calibrated.max_error_m, "{sm:?}");
        assert!(
            sc.median_error_m < 0.6 * r.calibrated.median_error_m,
            "{sm:?}"
        );
        assert!(
            sc.terminal_error_m < r.calibrated.terminal_error_m,
            "{sm:?}"
        );
        assert!(sm.sigma_coverage_95.unwrap() >= 0.9, "{sm:?}");
        // The closure is what the real-time track missed at resurfacing.
        let closure = sm.closure_m.unwrap();
        assert!(closure > 0.5 * r.calibrated.terminal_error_m, "{sm:?}");
        assert!(sm.max_correction_m.unwrap() > 0.5 * closure);
    }
}

/// `--monte-carlo` reports the smoothed/real-time ratios over the runs.
#[test]
fn monte_carlo_reports_smoothing_ratios() {
    let s = Scenario::load("straight").unwrap();
    let (mc, reports) = reckon::sim::monte_carlo(&s, 10, 3, |_| {}).unwrap();
    let m = mc.smoothing;
    assert_eq!(m.smoothed_runs + m.refused_runs, reports.len());
    assert_eq!(m.smoothed_runs, 3);
    let mean_max: f64 = reports
        .iter()
        .map(|r| r.smoothed.score.unwrap().max_error_m)
        .sum::<f64>()
        / 3.0;
    assert!((m.smoothed_max_error_mean_m - mean_max).abs() < 1e-9);
    assert!(
        (m.max_error_ratio - m.smoothed_max_error_mean_m / m.realtime_max_error_mean_m).abs()
            < 1e-12
    );
    // The issue's targets, on the scenario where the real-time error
    // dominates the fixes' (largest ≤ 1/3, median ≤ 1/4).
    assert!(
        m.max_error_ratio <= 1.0 / 3.0 && m.median_error_ratio <= 0.25,
        "{m:?}"
    );
    assert!(mc.table().contains("smoothed vs real-time"));
}

/// The two-fix floor measures the fixes that closed the dive: about the
/// GPS error with the scenario's receiver, next to nothing with error-free
/// fixes.
#[test]
fn the_two_fix_floor_is_the_error_of_the_closing_fixes() {
    let noisy = Scenario::load("straight").unwrap();
    let mut exact = noisy.clone();
    exact.gps.sigma_m = 0.0;
    exact.gps.white_sigma_m = 0.0;
    let (mc, _) = reckon::sim::monte_carlo(&noisy, 1, 4, |_| {}).unwrap();
    let m = mc.smoothing;
    assert!(
        m.two_fix_floor_mean_m > 0.5 && m.two_fix_floor_mean_m < 2.0 * noisy.gps.sigma_m,
        "{m:?}"
    );
    assert!(
        (m.two_fix_floor_median_ratio - m.two_fix_floor_mean_m / m.realtime_median_error_mean_m)
            .abs()
            < 1e-12
    );
    assert!(mc.table().contains("two-fix floor"));
    let (mc0, _) = reckon::sim::monte_carlo(&exact, 1, 2, |_| {}).unwrap();
    assert!(
        mc0.smoothing.two_fix_floor_mean_m < 0.1,
        "{:?}",
        mc0.smoothing
    );
}

/// Every dive of a lake run is smoothed; the smoothed σ covers the error.
#[test]
fn every_closed_dive_of_a_lake_run_is_smoothed() {
    let s = Scenario::load("lake").unwrap();
    let run = reckon::sim::run(&s, 4).unwrap();
    assert_eq!(run.smoothed_dives.len(), 2, "{:?}", run.smoothed_dives);
    for d in &run.smoothed_dives {
        let d = d.as_ref().unwrap();
        assert!(d.recalibrated && d.points.len() > 1000);
        assert!(d.closed_by.end.time_us > d.closed_by.start.time_us);
    }
    let r = run.report().unwrap();
    assert!(r.smoothed.smoothed);
    assert!(
        r.smoothed.sigma_coverage_95.unwrap() >= 0.9,
        "{:?}",
        r.smoothed
    );
}

/// A mission that ends underwater: the last dive never closes, so it is
/// left unsmoothed and the report says why.
#[test]
fn a_dive_without_a_closing_fix_is_left_unsmoothed() {
    let mut s = Scenario::load("lake").unwrap();
    s.mission.pop();
    let run = reckon::sim::run(&s, 1).unwrap();
    let last = run.smoothed_dives.last().unwrap();
    assert!(
        matches!(last, Err(reckon::nav::smoother::SmoothRefusal::NoEndFix)),
        "{last:?}"
    );
    let r = run.report().unwrap();
    assert!(!r.smoothed.smoothed);
    assert!(r.smoothed.score.is_none());
    assert!(
        r.smoothed
            .reason
            .as_deref()
            .unwrap()
            .contains("without a good fix"),
        "{:?}",
        r.smoothed.reason
    );
    assert!(r.table().contains("not smoothed"));
}

#[test]
fn cli_refuses_a_bad_scenario_file_naming_the_key() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("bad.toml");
    let text = Scenario::load("lake").unwrap();
    let mut toml_text = toml::to_string(&text).unwrap();
    toml_text = toml_text.replacen("[dvl]\n", "[dvl]\nscale_factor = 0.9\n", 1);
    std::fs::write(&p, toml_text).unwrap();
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_reckon"))
        .args(["sim", "--scenario"])
        .arg(&p)
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("scale_factor"), "{err}");
    assert!(!err.contains("panicked"), "{err}");
}

/// Issue 16.6: with 30 s DVL outages, coasting on the last velocity up to
/// `bridge_max_s` (the default policy) keeps the largest along-dive error
/// well below "coast 10 s, then hold", with the same terminal error and σ
/// still covering the error (docs/sim.md has the 200-run figures).
#[test]
fn coasting_through_lock_loss_beats_holding() {
    use reckon::nav::LostLockPolicy;
    let sc = reckon::sim::Scenario::load("lake-bursts").unwrap();
    assert_eq!(
        sc.nav.lost_lock_policy,
        LostLockPolicy::Coast,
        "the default"
    );
    let s =
        reckon::sim::lost_lock::compare(&sc, 1, 5, &[LostLockPolicy::Hold, LostLockPolicy::Coast])
            .unwrap();
    let (hold, coast) = (&s[0], &s[1]);
    assert_eq!((hold.runs, coast.runs), (5, 5));
    assert!(
        coast.max_error_median_m < 0.7 * hold.max_error_median_m,
        "{coast:?} vs {hold:?}"
    );
    assert!(coast.max_error_worst_m < hold.max_error_worst_m);
    assert!(
        (coast.terminal_cep50_percent - hold.terminal_cep50_percent).abs() < 0.02,
        "{coast:?} vs {hold:?}"
    );
    assert!(coast.sigma_coverage_95 >= 0.95, "{coast:?}");
}

// ---- heading-deviation model (magnetic headings) ----

#[test]
fn magnetic_heading_carries_a_few_degrees_of_first_and_second_harmonic_deviation() {
    let s = Scenario::load("magnetic").unwrap();
    let e = s.heading.errors();
    assert!(
        e.a1_deg >= 2.0 && e.a1_deg <= 5.0 && e.a2_deg >= 0.5,
        "{e:?}"
    );
    let (err, psi) = heading_errors(&s, 23);
    let resid: Vec<f64> = err
        .iter()
        .zip(&psi)
        .map(|(x, p)| {
            let r = p.to_radians();
            x - e.a1_deg * (r + e.phi1_deg.to_radians()).sin()
                - e.a2_deg * (2.0 * r + e.phi2_deg.to_radians()).sin()
        })
        .collect();
    let (m, sd) = mean_std(&resid);
    assert!((m - e.bias_deg).abs() < 0.15, "{m}");
    assert!(sd < e.white_sigma_deg + 0.15, "{sd}");
    // The swing and the survey cover the compass: the raw error spans
    // most of the deviation curve's range.
    let (lo, hi) = err
        .iter()
        .fold((f64::MAX, f64::MIN), |(lo, hi), x| (lo.min(*x), hi.max(*x)));
    assert!(hi - lo > 2.0 * e.a1_deg, "range {lo}..{hi}");
}

#[test]
fn the_deviation_model_beats_the_constant_model_on_the_magnetic_scenario() {
    let s = Scenario::load("magnetic").unwrap();
    for seed in [1, 2] {
        let r = reckon::sim::run(&s, seed).unwrap().report().unwrap();
        let d = r
            .deviation
            .expect("a deviation model in use for the scored dive");
        assert_eq!(d.harmonics(), 2, "{:?}", r.deviation_message);
        let constant = r
            .constant_model
            .expect("constant model on the same samples");
        assert!(
            r.calibrated.relative_error < 0.012,
            "seed {seed}: deviation model {:.3} %",
            100.0 * r.calibrated.relative_error
        );
        assert!(
            r.calibrated.relative_error < 0.5 * constant.relative_error,
            "seed {seed}: deviation {:.3} % vs constant {:.3} %",
            100.0 * r.calibrated.relative_error,
            100.0 * constant.relative_error
        );
        // The constant β cannot absorb a 3° deviation on the scored headings.
        assert!(constant.relative_error > 0.02, "{constant:?}");
        assert!(r.calibration_fixed_during_dive);
    }
}

/// A compass user gets a smoothed track: every dive of the `magnetic`
/// scenario ran on the deviation model and is smoothed with it (g(H)), so
/// its closure is the real-time track's, not the constant model's.
#[test]
fn every_dive_of_the_magnetic_scenario_is_smoothed_with_the_deviation_model() {
    let s = Scenario::load("magnetic").unwrap();
    let run = reckon::sim::run(&s, 1).unwrap();
    assert_eq!(run.smoothed_dives.len(), 6, "{:?}", run.smoothed_dives);
    // The first survey dive runs on the constant k, β (the surface swing
    // alone does not separate the deviation terms): with a magnetic heading
    // that dive is refused and says why; every later one ran on the
    // deviation model and is smoothed with it.
    assert_eq!(
        run.smoothed_dives[0].as_ref().unwrap_err(),
        &reckon::nav::smoother::SmoothRefusal::NoDeviationModel
    );
    for (i, d) in run.smoothed_dives.iter().enumerate().skip(1) {
        let d = d.as_ref().expect("smoothed, not refused");
        eprintln!(
            "dive {i}: deviation {}, recalibrated {}, closure {:.2} m, χ² {:.2}",
            d.deviation.is_some(),
            d.recalibrated,
            d.closure_m,
            d.closure_chi2
        );
        assert!(d.deviation.is_some(), "dive {i}");
        assert!(d.closure_chi2 < reckon::nav::smoother::DEFAULT_CLOSURE_GATE_CHI2);
    }
    let r = run.report().unwrap();
    eprintln!("{}", r.table());
    let sm = &r.smoothed;
    assert!(sm.smoothed, "{:?}", sm.reason);
    let sc = sm.score.unwrap();
    let constant = r
        .constant_model
        .expect("constant model on the same samples");
    // The closure is what the real-time (deviation) track missed at
    // resurfacing, within the fixes' noise; far from the constant model's.
    let closure = sm.closure_m.unwrap();
    assert!(
        (closure - r.calibrated.terminal_error_m).abs() < 6.0,
        "closure {closure} vs real-time end error {}",
        r.calibrated.terminal_error_m
    );
    assert!(closure < 0.5 * constant.terminal_error_m, "{closure}");
    assert!(sc.max_error_m < r.calibrated.max_error_m, "{sm:?}");
    assert!(
        sc.terminal_error_m < r.calibrated.terminal_error_m,
        "{sm:?}"
    );
    assert!(sm.sigma_coverage_95.unwrap() >= 0.9, "{sm:?}");
}

#[test]
fn the_ahrs_scenario_refuses_the_deviation_model_and_says_why() {
    // Learnt at one heading (45°), scored at 100°/140°: no coverage.
    let s = Scenario::load("ahrs").unwrap();
    let r = reckon::sim::run(&s, 1).unwrap().report().unwrap();
    assert!(r.deviation.is_none());
    // Nor is the scored dive smoothed by a constant k, β: it says why.
    assert!(!r.smoothed.smoothed);
    assert!(
        r.smoothed
            .reason
            .as_deref()
            .unwrap()
            .contains("compass swing"),
        "{:?}",
        r.smoothed.reason
    );
    let m = r.deviation_message.expect("a refusal message");
    assert!(
        m.starts_with("deviation refused: do a compass swing")
            && m.contains("keeping the constant"),
        "{m}"
    );
    // The constant model on the same samples gives exactly the same track.
    assert_eq!(r.constant_model.unwrap(), r.calibrated);
    // FOG scenarios keep the constant model and run no second navigator.
    let r = reckon::sim::run(&Scenario::load("lake").unwrap(), 1)
        .unwrap()
        .report()
        .unwrap();
    assert_eq!(r.heading_model, reckon::nav::HeadingModel::Constant);
    assert!(r.constant_model.is_none() && r.deviation.is_none());
}

/// Issue 11, short version of the `auv` Monte Carlo (docs/sim.md has the
/// 200-run figures): the pitching AUV, levelled, is about as good as the
/// same vehicle flown level, and better than with attitude ignored.
#[test]
fn auv_levelled_is_close_to_level_flight_and_beats_attitude_ignored() {
    use reckon::sim::monte_carlo;
    let auv = Scenario::load("auv").unwrap();
    let level = Scenario::load("auv-level").unwrap();
    let (a, _) = monte_carlo(&auv, 1, 3, |_| {}).unwrap();
    let (l, _) = monte_carlo(&level, 1, 3, |_| {}).unwrap();
    assert_eq!(a.failed + l.failed, 0);
    let a2 = a
        .calibrated_2d
        .expect("2-D comparison for a pitching truth");
    assert!(l.calibrated_2d.is_none(), "no 2-D run for a level truth");
    let (a3, l3) = (a.calibrated.cep50_pct, l.calibrated.cep50_pct);
    assert!(a3 < 1.5 * l3, "3-D {a3} % vs level {l3} %");
    assert!(
        a2.cep50_pct > 1.2 * a3,
        "2-D {} % vs 3-D {a3} %",
        a2.cep50_pct
    );
    // k identified on the pitched vehicle is unbiased.
    assert!((a.k_mean - auv.dvl.k).abs() < 0.004, "k {}", a.k_mean);
}
