//! Heading-deviation dives: re-identification of the deviation model with
//! the dive's own baseline, its prior, and the smoothing with the errors of
//! the model's complex coefficients as the calibration state (see the
//! module documentation of `nav::smoother`).

use super::integrate::Step;
use super::rts::{smooth_pass, smoothed_dive, track};
use super::{g_matrix, Dive, SmoothRefusal, SmoothedDive, SmootherConfig};
use crate::nav::calib::{Baseline, BaselineKind};
use crate::nav::deviation::{identify_deviation, DeviationModel, DeviationOptions};
use nalgebra::{Matrix2, SMatrix, SVector, Vector2};

/// A dive that ran on a heading-deviation model: re-integrate it with
/// g(H) as the navigator did live, re-identify the model with the dive's
/// baseline where the coverage allows (else keep the model in use), and
/// smooth the remaining closure with the errors of the model's complex
/// coefficients as the calibration state: 8 states for one harmonic, 12
/// for two.
pub(super) fn smooth_deviation(
    d: &Dive,
    cfg: &SmootherConfig,
    before: &DeviationModel,
) -> Result<SmoothedDive, SmoothRefusal> {
    let (new, recalibrated) = recalibrate_deviation(d, cfg, before);
    if before.harmonics().max(new.harmonics()) == 2 {
        smooth_deviation_n::<12>(d, cfg, before, new, recalibrated)
    } else {
        smooth_deviation_n::<8>(d, cfg, before, new, recalibrated)
    }
}

/// [`smooth_deviation`] with `(N − 2) / 2` complex coefficients in the
/// state: x = [e_N, e_E, δc0, δc1, δs1(, δc2, δs2)], each δc_j acting on
/// the step's basis-weighted increment ΔU_j (G_i = [G(ΔU_0) … G(ΔU_j)]),
/// so g(H)'s error is the model's own linear form; `new` is the model the
/// dive is re-integrated about.
fn smooth_deviation_n<const N: usize>(
    d: &Dive,
    cfg: &SmootherConfig,
    before: &DeviationModel,
    new: DeviationModel,
    recalibrated: bool,
) -> Result<SmoothedDive, SmoothRefusal> {
    let terms = (N - 2) / 2;
    let g_rows: Vec<SMatrix<f64, 2, N>> = d
        .steps
        .iter()
        .map(|s| {
            let mut r = SMatrix::<f64, 2, N>::zeros();
            let du = std::iter::once(&s.du_ne).chain(&s.du_basis_ne);
            for (j, du) in du.take(terms).enumerate() {
                r.fixed_view_mut::<2, 2>(0, 2 + 2 * j)
                    .copy_from(&g_matrix(*du));
            }
            r
        })
        .collect();
    let step_len: Vec<f64> = d
        .steps
        .iter()
        .map(|s| {
            let w = new.displacement(s.du_ne, &s.du_basis_ne);
            w[0].hypot(w[1])
        })
        .collect();
    let at = |m: DeviationModel| {
        move |s: &Step| {
            let w = m.displacement(s.u_ne, &s.u_basis_ne);
            Vector2::new(w[0] + s.lever_ne[0], w[1] + s.lever_ne[1])
        }
    };
    let dr = track(&d.steps, at(new));
    let rt = track(&d.steps, at(*before));
    let prior0 = deviation_prior::<N>(d, before, &new);
    let pass = smooth_pass(d, cfg, (&g_rows, &step_len), prior0, (&dr, &rt))?;
    let (x, p) = (&pass.x0_s, &pass.p0_s);
    let mut c = new.coefficients();
    let mut sigma = [0.0; 5];
    for j in 0..terms {
        c[j][0] += x[2 + 2 * j];
        c[j][1] += x[3 + 2 * j];
        sigma[j] = (p[(2 + 2 * j, 2 + 2 * j)] + p[(3 + 2 * j, 3 + 2 * j)])
            .max(0.0)
            .sqrt();
    }
    let smoothed = DeviationModel {
        c0: c[0],
        c1: c[1],
        s1: c[2],
        c2: c[3],
        s2: c[4],
        sigma: Some(sigma),
        baselines: new.baselines,
    };
    let cov_s = p.fixed_view::<2, 2>(2, 2).into_owned();
    let a_s = Vector2::new(c[0][0], c[0][1]);
    smoothed_dive(d, pass, a_s, cov_s, recalibrated, Some(smoothed))
}

/// (a) for a deviation dive: the model re-identified over the earlier
/// baselines and the dive's own (with its basis-weighted regressors), when
/// the dive's baseline is long enough, has no break (no held step) and the
/// heading coverage separates the terms; otherwise the model in use, and
/// `false`.
fn recalibrate_deviation(
    d: &Dive,
    cfg: &SmootherConfig,
    before: &DeviationModel,
) -> (DeviationModel, bool) {
    if d.steps.iter().any(|s| s.held) {
        return (*before, false);
    }
    let last = d.steps.last().expect("not empty");
    let dive_baseline = Baseline {
        kind: BaselineKind::Dive,
        start_time_us: d.rec.start_fix.time_us,
        end_time_us: d.end.time_us,
        u_ne_m: last.u_ne,
        u_basis_ne_m: last.u_basis_ne,
        lever_ne_m: last.lever_ne,
        gps_ne_m: d.z_ne,
        sigma_m: d.sigma_start.hypot(d.sigma_end),
    };
    if dive_baseline.net_m() < cfg.min_baseline_m {
        return (*before, false);
    }
    let mut baselines = d.rec.earlier_baselines.clone();
    baselines.push(dive_baseline);
    let opts = DeviationOptions {
        min_baseline_m: cfg.min_baseline_m,
        huber_threshold: cfg.huber_threshold,
        max_iterations: 20,
        harmonics: cfg.deviation_harmonics,
        max_sigma_deg: cfg.deviation_max_sigma_deg,
    };
    match identify_deviation(&baselines, opts) {
        Ok(m) => (m, true),
        Err(_) => (*before, false),
    }
}

/// The state at the start fix of a deviation dive: position error ~ the
/// fix's σ, and the coefficients' errors relative to `new` (the model
/// re-integrated about) with the prior of the model in use, `before`: mean
/// c_before − c_new (zero when the model was kept), per-axis variance
/// σ_j² / 2 from its coefficients' σ (complex magnitudes; their
/// correlations are not kept, so the prior is diagonal). A term `before`
/// does not carry takes `new`'s σ; a model configured without σ takes the
/// constant calibration's σ_k, σ_β for c0 and the same per-axis variance
/// for each harmonic term.
fn deviation_prior<const N: usize>(
    d: &Dive,
    before: &DeviationModel,
    new: &DeviationModel,
) -> (SVector<f64, N>, SMatrix<f64, N, N>) {
    let terms = (N - 2) / 2;
    let (cb, cn) = (before.coefficients(), new.coefficients());
    let mut x0 = SVector::<f64, N>::zeros();
    let mut p0 = SMatrix::<f64, N, N>::zeros();
    let ss = d.sigma_start * d.sigma_start;
    (p0[(0, 0)], p0[(1, 1)]) = (ss, ss);
    // The constant calibration's covariance of (a1, a2), as for the
    // constant model.
    let cal = &d.cal;
    let (sb, cbeta) = cal.beta_deg.to_radians().sin_cos();
    let jac = Matrix2::new(cbeta, -cal.k * sb, sb, cal.k * cbeta);
    let k_sig = cal.k_sigma.max(1e-6);
    let b_sig = cal.beta_sigma_deg.to_radians().max(1e-6);
    let cov_cal = jac * Matrix2::new(k_sig * k_sig, 0.0, 0.0, b_sig * b_sig) * jac.transpose();
    for j in 0..terms {
        let (r, i) = (2 + 2 * j, 3 + 2 * j);
        x0[r] = cb[j][0] - cn[j][0];
        x0[i] = cb[j][1] - cn[j][1];
        let carried = j == 0 || usize::from(before.harmonics()) * 2 >= j;
        let sigma = match (before.sigma, new.sigma) {
            (Some(s), _) if carried => Some(s[j]),
            (_, Some(s)) if !carried => Some(s[j]),
            _ => None,
        };
        match sigma {
            Some(s) => {
                let v = (0.5 * s * s).max(1e-12);
                (p0[(r, r)], p0[(i, i)]) = (v, v);
            }
            None if j == 0 => p0.fixed_view_mut::<2, 2>(2, 2).copy_from(&cov_cal),
            None => {
                let v = (0.5 * cov_cal.trace()).max(1e-12);
                (p0[(r, r)], p0[(i, i)]) = (v, v);
            }
        }
    }
    (x0, p0)
}

#[cfg(test)]
mod tests {
    use crate::nav::smoother::test_dives::*;
    use crate::nav::smoother::*;

    #[test]
    fn a_deviation_dive_is_smoothed_with_g_of_h_to_within_the_noise() {
        // Given a dive at five headings flown with a known 3°/1° deviation,
        // and the deviation model (identified from a compass swing) in use.
        let g = generate_deviation(21);
        let before = g.rec.deviation_before.unwrap();
        assert_eq!(before.harmonics(), 2);
        // When it is smoothed.
        let s = smooth(&g.rec, &SmootherConfig::default()).unwrap();
        // Then it was re-integrated with g(H): the real-time closure is the
        // model's few metres, not the constant model's tens.
        eprintln!(
            "closure {:.2} m, χ² {:.2}, max correction {:.2} m",
            s.closure_m, s.closure_chi2, s.max_correction_m
        );
        assert!(s.closure_m < 15.0, "closure {}", s.closure_m);
        assert!(s.closure_chi2 < DEFAULT_CLOSURE_GATE_CHI2);
        // Re-identified with the dive's baseline, and the model says so.
        assert!(s.recalibrated);
        let m = s.deviation.expect("smoothed with the deviation model");
        assert_eq!(m.harmonics(), 2);
        let (k0, b0) = (m.c0[0].hypot(m.c0[1]), m.c0[1].atan2(m.c0[0]));
        assert!((s.k - k0).abs() < 1e-12 && (s.beta_deg.to_radians() - b0).abs() < 1e-12);
        assert!(
            (s.k - K_TRUE).abs() < 3.0 * s.k_sigma,
            "k {} ± {}",
            s.k,
            s.k_sigma
        );
        // The smoothed curve is the truth's within a few tenths of a degree.
        for d in (0..360).step_by(30) {
            let h = f64::from(d).to_radians();
            let (b, bt) = (m.k_beta(h).1, deviation_truth().k_beta(h).1);
            assert!((b - bt).to_degrees().abs() < 0.6, "β at {d}°");
        }
        // Within the noise everywhere (GPS fixes 2 m per axis).
        let e = errors(&g, &s);
        let max = e.iter().map(|x| x.0).fold(0.0, f64::max);
        let rms = (e.iter().map(|x| x.0 * x.0).sum::<f64>() / e.len() as f64).sqrt();
        eprintln!("smoothed: largest {max:.2} m, rms {rms:.2} m");
        assert!(max < 8.0, "largest smoothed error {max} m");
        assert!(rms < 4.0, "rms smoothed error {rms} m");
        // 2000 s at |g(H)·u| ≈ 0.97 m/s.
        let expected_m = K_TRUE * 1.0f64.hypot(0.05) * 2000.0;
        assert!((s.distance_m - expected_m).abs() < 20.0, "{}", s.distance_m);
    }

    #[test]
    fn deviation_dive_sigma_covers_the_actual_error_on_at_least_90_percent_of_points() {
        let (mut inside95, mut inside1, mut total) = (0usize, 0usize, 0usize);
        for seed in 0..16 {
            let g = generate_deviation(300 + seed);
            let s = smooth(&g.rec, &SmootherConfig::default()).unwrap();
            assert!(s.deviation.is_some());
            for (r, sig, en) in errors(&g, &s).into_iter().step_by(25) {
                total += 1;
                inside95 += usize::from(r <= 2.45 * sig);
                inside1 += usize::from(en <= sig);
            }
        }
        let f95 = inside95 as f64 / total as f64;
        let f1 = inside1 as f64 / total as f64;
        eprintln!("deviation coverage: 2.45σ circle {f95:.3}, per-axis 1σ {f1:.3}");
        assert!(f95 >= 0.90, "2.45σ circle covers {f95:.3}");
        assert!((0.55..=0.95).contains(&f1), "per-axis 1σ covers {f1:.3}");
    }

    #[test]
    fn the_same_dive_smoothed_as_a_constant_model_dive_is_refused() {
        // Given the deviation dive, but recorded as if it had run on the
        // constant k, β (identified from the same earlier baselines): the
        // constant β cannot absorb the deviation at five headings.
        for seed in 0..6 {
            let g = generate_deviation(400 + seed);
            let dev = smooth(&g.rec, &SmootherConfig::default()).unwrap();
            let mut r = g.rec.clone();
            r.deviation_before = None;
            // When it is smoothed as a constant-model dive, then the closure
            // (the constant model's real-time track) is inconsistent with
            // its σ and the dive is refused (measured: 6 of 6 seeds).
            match smooth(&r, &SmootherConfig::default()) {
                Err(SmoothRefusal::InconsistentClosure {
                    closure_m, chi2, ..
                }) => {
                    eprintln!(
                        "seed {seed}: constant refused, closure {closure_m:.1} m, χ² {chi2:.0} (deviation {:.1} m, χ² {:.1})",
                        dev.closure_m, dev.closure_chi2
                    );
                    assert!(closure_m > dev.closure_m);
                    assert!(dev.closure_chi2 < DEFAULT_CLOSURE_GATE_CHI2);
                }
                other => panic!("seed {seed}: expected a refusal, got {other:?}"),
            }
        }
    }

    #[test]
    fn a_deviation_dive_that_cannot_be_reidentified_keeps_the_model_in_use() {
        // Given a deviation dive with no earlier baselines kept (one baseline
        // cannot separate the harmonic terms).
        let g = generate_deviation(22);
        let full = smooth(&g.rec, &SmootherConfig::default()).unwrap();
        let mut r = g.rec.clone();
        r.earlier_baselines.clear();
        let before = r.deviation_before.unwrap();
        // When it is smoothed.
        let s = smooth(&r, &SmootherConfig::default()).unwrap();
        // Then it says it was not recalibrated and smooths about the model
        // in use; the model is linear, so the smoothed track is the one
        // smoothed about the re-identified model (the prior is the model in
        // use either way).
        assert!(full.recalibrated && !s.recalibrated);
        let m = s.deviation.unwrap();
        assert_eq!(m.harmonics(), before.harmonics());
        let far = s
            .points
            .iter()
            .zip(&full.points)
            .map(|(a, b)| (a.north_m - b.north_m).hypot(a.east_m - b.east_m))
            .fold(0.0, f64::max);
        let dsig = s
            .points
            .iter()
            .zip(&full.points)
            .map(|(a, b)| (a.sigma_m - b.sigma_m).abs())
            .fold(0.0, f64::max);
        eprintln!("kept vs re-identified: {far:.3} m apart, σ within {dsig:.3} m");
        assert!(far < 0.5 && dsig < 0.2, "{far} m, σ {dsig} m");
        // The closure is the same real-time track's either way.
        assert!((s.closure_m - full.closure_m).abs() < 1e-9);
        // A held step (a gap too long to bridge) also keeps the model.
        let mut r = g.rec.clone();
        r.dvl
            .retain(|d| !(1_500_000_000..1_590_000_000).contains(&d.time_us));
        let s = smooth(&r, &SmootherConfig::default()).unwrap();
        assert!(!s.recalibrated && s.points.iter().any(|p| !p.bottom_lock));
        assert!(s.deviation.is_some());
        // An implausible model is refused, not used.
        let mut r = g.rec.clone();
        r.deviation_before.as_mut().unwrap().c1 = [0.8, 0.0];
        assert!(matches!(
            smooth(&r, &SmootherConfig::default()),
            Err(SmoothRefusal::Numerical(why)) if why.contains("deviation model")
        ));
    }
}
