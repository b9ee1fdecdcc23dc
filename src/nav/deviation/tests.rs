//! Tests of the heading-deviation model: basis and gain, identification
//! of a known curve, refusals, the first-harmonic fallback and the
//! validation of a configured model.

use super::*;
use crate::nav::calib::BaselineKind;

/// Deterministic Gaussian-ish noise (sum of uniforms).
struct Lcg(u64);
impl Lcg {
    fn uniform(&mut self) -> f64 {
        self.0 = self
            .0
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (self.0 >> 11) as f64 / (1u64 << 53) as f64
    }
    fn gauss(&mut self) -> f64 {
        (0..12).map(|_| self.uniform()).sum::<f64>() - 6.0
    }
}

fn truth_model() -> DeviationModel {
    // k = 0.97, β = 1.8°, and a magnetic deviation of 3° first and 1°
    // second harmonic (as a complex gain: g(H) ≈ g0·(1 + i·δ(H))).
    let g0 = (
        0.97 * 1.8f64.to_radians().cos(),
        0.97 * 1.8f64.to_radians().sin(),
    );
    let i_times = |a_deg: f64| {
        let a = a_deg.to_radians();
        [-g0.1 * a, g0.0 * a]
    };
    DeviationModel {
        c0: [g0.0, g0.1],
        c1: i_times(2.0),
        s1: i_times(-2.2),
        c2: i_times(0.7),
        s2: i_times(0.6),
        sigma: None,
        baselines: 0,
    }
}

/// A straight-ish baseline along `heading_deg` (weaving ±`weave_deg`)
/// integrated like the navigator does, with GPS noise `gps_sigma_m` per
/// axis on the displacement.
fn leg(
    truth: &DeviationModel,
    heading_deg: f64,
    weave_deg: f64,
    length_m: f64,
    gps_sigma_m: f64,
    rng: &mut Lcg,
) -> Baseline {
    let dt = 0.25;
    let speed = 1.5;
    let steps = (length_m / speed / dt) as usize;
    let mut u = [0.0; 2];
    let mut ub = [[0.0; 2]; 4];
    let mut d = [0.0; 2];
    for i in 0..steps {
        let h = (heading_deg + weave_deg * (i as f64 * 0.02).sin()).to_radians();
        // Measured velocity rotated by the measured heading.
        let un = (speed * h.cos(), speed * h.sin());
        u[0] += un.0 * dt;
        u[1] += un.1 * dt;
        for (j, f) in harmonic_basis(h).iter().enumerate() {
            ub[j][0] += f * un.0 * dt;
            ub[j][1] += f * un.1 * dt;
        }
        let v = truth.apply(un, h);
        d[0] += v.0 * dt;
        d[1] += v.1 * dt;
    }
    Baseline {
        kind: BaselineKind::SurfaceLeg,
        start_time_us: 0,
        end_time_us: 1,
        u_ne_m: u,
        u_basis_ne_m: ub,
        lever_ne_m: [0.0; 2],
        gps_ne_m: [
            d[0] + gps_sigma_m * rng.gauss(),
            d[1] + gps_sigma_m * rng.gauss(),
        ],
        sigma_m: gps_sigma_m,
    }
}

#[test]
fn basis_and_gain_are_consistent() {
    for d in [-190.0f64, 0.0, 33.0, 90.0, 271.5] {
        let h = d.to_radians();
        let b = basis(h);
        let want = [1.0, h.cos(), h.sin(), (2.0 * h).cos(), (2.0 * h).sin()];
        for (x, y) in b.iter().zip(want) {
            assert!((x - y).abs() < 1e-12, "{d}: {b:?}");
        }
    }
    let m = truth_model();
    for d in [0.0f64, 37.0, 90.0, 181.0, 359.0] {
        let h = d.to_radians();
        let (k, b) = m.k_beta(h);
        let (gr, gi) = m.gain(h);
        assert!((k * b.cos() - gr).abs() < 1e-12 && (k * b.sin() - gi).abs() < 1e-12);
        // Applying the gain to a unit north velocity gives the gain.
        let v = m.apply((1.0, 0.0), h);
        assert!((v.0 - gr).abs() < 1e-12 && (v.1 - gi).abs() < 1e-12);
    }
    assert_eq!(m.harmonics(), 2);
    let (max, mean) = m.departure_deg();
    assert!(max > 2.5 && max < 5.0 && mean > 1.0, "{max} {mean}");
    assert!(m.validate().is_ok());
}

#[test]
fn recovers_a_known_curve_within_its_covariance() {
    let truth = truth_model();
    let mut rng = Lcg(7);
    // A compass swing (twelve 100 m legs around the compass) and a
    // survey at several headings (600 m legs).
    let mut bs: Vec<Baseline> = (0..12)
        .map(|i| leg(&truth, 30.0 * i as f64, 3.0, 100.0, 2.0, &mut rng))
        .collect();
    for h in [10.0, 80.0, 150.0, 220.0, 290.0] {
        bs.push(leg(&truth, h, 3.0, 600.0, 2.0, &mut rng));
    }
    let m = identify_deviation(&bs, DeviationOptions::default()).expect("identified");
    assert_eq!(m.harmonics(), 2);
    let sigma = m.sigma.unwrap();
    for (j, (est, tru)) in m
        .coefficients()
        .iter()
        .zip(truth.coefficients())
        .enumerate()
    {
        let err = (est[0] - tru[0]).hypot(est[1] - tru[1]);
        assert!(
            err < 3.5 * sigma[j],
            "{}: {est:?} vs {tru:?} (σ {})",
            TERM_NAMES[j],
            sigma[j]
        );
    }
    // The curve itself: β(H) within a few tenths of a degree everywhere.
    for d in (0..360).step_by(15) {
        let h = f64::from(d).to_radians();
        let (k, b) = m.k_beta(h);
        let (kt, bt) = truth.k_beta(h);
        assert!((k - kt).abs() < 0.01, "k at {d}°: {k} vs {kt}");
        assert!(
            (b - bt).to_degrees().abs() < 0.6,
            "β at {d}°: {} vs {}",
            b.to_degrees(),
            bt.to_degrees()
        );
    }
    // Noise-free data recover the curve exactly.
    let exact: Vec<Baseline> = (0..12)
        .map(|i| leg(&truth, 30.0 * i as f64, 3.0, 200.0, 1e-9, &mut rng))
        .collect();
    let m = identify_deviation(&exact, DeviationOptions::default()).unwrap();
    for (est, tru) in m.coefficients().iter().zip(truth.coefficients()) {
        assert!((est[0] - tru[0]).abs() < 1e-9 && (est[1] - tru[1]).abs() < 1e-9);
    }
}

#[test]
fn a_single_heading_track_is_refused_and_says_why() {
    let truth = truth_model();
    let mut rng = Lcg(3);
    let refused_for_coverage = |bs: &[Baseline]| {
        let e = identify_deviation(bs, DeviationOptions::default()).unwrap_err();
        assert!(
            matches!(
                e,
                DeviationRefusal::Coverage { .. } | DeviationRefusal::Degenerate { .. }
            ),
            "not refused for coverage: {e:?}"
        );
        e
    };
    let bs: Vec<Baseline> = (0..10)
        .map(|_| leg(&truth, 45.0, 10.0, 500.0, 2.0, &mut rng))
        .collect();
    let e = refused_for_coverage(&bs);
    let text = e.to_string();
    assert!(text.contains("heading coverage"), "{text}");
    assert!(e.advice().contains("compass swing"));
    // Legs of different lengths along one weaving heading: the rows
    // differ, the harmonic terms are still far too poorly determined.
    let bs: Vec<Baseline> = (0..10)
        .map(|i| leg(&truth, 45.0, 10.0, 300.0 + 40.0 * i as f64, 2.0, &mut rng))
        .collect();
    refused_for_coverage(&bs);
    // Exactly one heading: the system is rank-deficient, refused too.
    let bs: Vec<Baseline> = (0..10)
        .map(|_| leg(&truth, 45.0, 0.0, 500.0, 2.0, &mut rng))
        .collect();
    let e = refused_for_coverage(&bs);
    assert!(e.to_string().contains("heading coverage"), "{e}");
    // Too few baselines for even the first harmonic.
    let few = [leg(&truth, 0.0, 0.0, 500.0, 2.0, &mut rng)];
    assert!(matches!(
        identify_deviation(&few, DeviationOptions::default()),
        Err(DeviationRefusal::TooFewBaselines { .. })
    ));
}

#[test]
fn falls_back_to_the_first_harmonic_when_the_second_cannot_be_separated() {
    // Four headings 90° apart: cos 2H is ±1 and sin 2H is 0 on every
    // leg, so s2 cannot be told from c0; the first harmonic can.
    let mut truth = truth_model();
    truth.c2 = [0.0; 2];
    truth.s2 = [0.0; 2];
    let mut rng = Lcg(11);
    let bs: Vec<Baseline> = (0..3)
        .flat_map(|_| [0.0, 90.0, 180.0, 270.0])
        .map(|h| leg(&truth, h, 0.0, 400.0, 1.0, &mut rng))
        .collect::<Vec<_>>();
    let m = identify_deviation(&bs, DeviationOptions::default()).unwrap();
    assert_eq!(m.harmonics(), 1);
    let s = m.sigma.unwrap();
    for (j, (est, tru)) in m
        .coefficients()
        .iter()
        .zip(truth.coefficients())
        .enumerate()
        .take(3)
    {
        assert!((est[0] - tru[0]).hypot(est[1] - tru[1]) < 3.5 * s[j], "{j}");
    }
}

#[test]
fn a_configured_model_is_validated() {
    let mut m = truth_model();
    assert!(m.validate().is_ok());
    m.c1 = [0.8, 0.0];
    assert!(m.validate().unwrap_err().contains("outside 0.5–1.5"));
    m.c1 = [f64::NAN, 0.0];
    assert!(m.validate().is_err());
    let t: DeviationModel = toml::from_str("c0 = [0.97, 0.03]\nc1 = [0.0, 0.02]").unwrap();
    assert_eq!(t.s2, [0.0; 2]);
    assert_eq!(t.harmonics(), 1);
    assert!(toml::from_str::<DeviationModel>("c0 = [1, 0]\nc3 = [0, 0]").is_err());
}
