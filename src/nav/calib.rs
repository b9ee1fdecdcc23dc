//! Identification of the DVL scale factor k and the heading misalignment β
//! (paper section 4), done exactly.
//!
//! Eq. 5 is linear in a1 = k cos β, a2 = k sin β. Over a baseline from fix A
//! to fix B, with `U = ∫ (u2, u1) dt` the integral of the *measured* DVL
//! velocity rotated by the gyro heading (north, east, m) and `L` the known
//! lever-arm contribution, the GPS displacement `D = B − A` obeys
//!
//! ```text
//! D_E − L_E = a1·U_E + a2·U_N
//! D_N − L_N = a1·U_N − a2·U_E
//! ```
//!
//! Stacking baselines gives weighted linear least squares with no small-angle
//! approximation: k = hypot(a1, a2), β = atan2(a2, a1). Because each row pair
//! is a scaled rotation, ΦᵀWΦ = Σ |U|²/σ² · I, so σ_k/k ≈ σ_β ≈ σ_D / |U|
//! (σ_D = √2·σ_GPS for two independent fixes): short net displacements
//! cannot tell k and β from GPS noise, and are refused.
//!
//! The paper's per-sample small-angle form (a1 = k(1 − β²/2), a2 = kβ over
//! per-sample GPS increments) is kept in [`solve_rows`] with
//! [`Interpretation::SmallAngle`] for comparison.

use nalgebra::{Matrix2, SVector, Vector2};
use serde::{Deserialize, Serialize};

use crate::nav::rls::{Rls, RlsParamError};

/// How a baseline was observed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum BaselineKind {
    /// GPS along a surface leg.
    SurfaceLeg,
    /// Dive-start fix → resurfacing fix.
    Dive,
}

/// One displacement baseline.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Baseline {
    pub kind: BaselineKind,
    pub start_time_us: u64,
    pub end_time_us: u64,
    /// ∫ R(H)·v_measured dt, (north, east) (m).
    pub u_ne_m: [f64; 2],
    /// The same integral weighted by cos H, sin H, cos 2H, sin 2H of the
    /// measured heading (the deviation model's regressors, `nav::deviation`),
    /// (north, east) (m). Zero for baselines formed without them.
    #[serde(default)]
    pub u_basis_ne_m: [[f64; 2]; 4],
    /// Lever-arm displacement −∫ R(H)·(ω × r) dt, (north, east) (m).
    pub lever_ne_m: [f64; 2],
    /// GPS displacement end − start, (north, east) (m).
    pub gps_ne_m: [f64; 2],
    /// 1σ per axis of the GPS displacement (m).
    pub sigma_m: f64,
}

impl Baseline {
    /// Net displacement the DVL measured (m).
    pub fn net_m(&self) -> f64 {
        self.u_ne_m[0].hypot(self.u_ne_m[1])
    }
}

/// How to read (a1, a2) back into (k, β).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Interpretation {
    /// a1 = k cos β, a2 = k sin β (exact).
    Exact,
    /// The paper's a1 = k(1 − β²/2), a2 = kβ.
    SmallAngle,
}

/// Result of an identification.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Estimate {
    pub k: f64,
    pub beta_rad: f64,
    pub k_sigma: f64,
    pub beta_sigma_rad: f64,
    /// Baselines (or rows/2) used.
    pub used: usize,
    /// Baselines down-weighted as outliers (IRLS weight < 1).
    pub downweighted: usize,
    /// Covariance of (a1, a2).
    pub cov_a: [[f64; 2]; 2],
}

impl Estimate {
    /// Relative determination (σ_k/k)² + σ_β²: smaller is better.
    pub fn spread(&self) -> f64 {
        (self.k_sigma / self.k).powi(2) + self.beta_sigma_rad.powi(2)
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, thiserror::Error)]
pub enum CalibError {
    #[error("no usable baseline: net displacement {net_m:.1} m is below the {min_m:.1} m needed to tell k and β from GPS noise")]
    TooShort { net_m: f64, min_m: f64 },
    #[error("identification is ill-conditioned or not finite")]
    Singular,
    #[error("identified k = {k:.4} is outside the plausible range 0.5–1.5")]
    Implausible { k: f64 },
}

/// Options of the batch solve.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SolveOptions {
    /// Baselines whose net DVL displacement is below this are not used (m).
    pub min_baseline_m: f64,
    /// Huber threshold in σ units (IRLS); `f64::INFINITY` disables.
    pub huber_threshold: f64,
    pub max_iterations: usize,
}

impl Default for SolveOptions {
    fn default() -> Self {
        SolveOptions {
            min_baseline_m: 50.0,
            huber_threshold: 2.5,
            max_iterations: 20,
        }
    }
}

/// Rows of one baseline: ([φ_E], y_E), ([φ_N], y_N).
fn rows(b: &Baseline) -> [(Vector2<f64>, f64); 2] {
    let (un, ue) = (b.u_ne_m[0], b.u_ne_m[1]);
    [
        (Vector2::new(ue, un), b.gps_ne_m[1] - b.lever_ne_m[1]),
        (Vector2::new(un, -ue), b.gps_ne_m[0] - b.lever_ne_m[0]),
    ]
}

/// Turn (a1, a2) and its covariance into (k, β) and σ.
pub fn to_k_beta(
    a: Vector2<f64>,
    cov_a: Matrix2<f64>,
    interp: Interpretation,
) -> Option<(f64, f64, f64, f64)> {
    let (a1, a2) = (a[0], a[1]);
    let (k, beta, j) = match interp {
        Interpretation::Exact => {
            let k = a1.hypot(a2);
            if k <= 0.0 {
                return None;
            }
            let j = Matrix2::new(a1 / k, a2 / k, -a2 / (k * k), a1 / (k * k));
            (k, a2.atan2(a1), j)
        }
        Interpretation::SmallAngle => {
            // k(1 − β²/2) = a1, kβ = a2 → k² − a1 k − a2²/2 = 0.
            let disc = a1 * a1 + 2.0 * a2 * a2;
            let k = 0.5 * (a1 + disc.sqrt());
            if k <= 0.0 {
                return None;
            }
            let dk_da1 = 0.5 * (1.0 + a1 / disc.sqrt());
            let dk_da2 = a2 / disc.sqrt();
            let beta = a2 / k;
            let j = Matrix2::new(
                dk_da1,
                dk_da2,
                -a2 / (k * k) * dk_da1,
                1.0 / k - a2 / (k * k) * dk_da2,
            );
            (k, beta, j)
        }
    };
    let cov = j * cov_a * j.transpose();
    let (ks, bs) = (cov[(0, 0)].max(0.0).sqrt(), cov[(1, 1)].max(0.0).sqrt());
    if [k, beta, ks, bs].iter().all(|x| x.is_finite()) {
        Some((k, beta, ks, bs))
    } else {
        None
    }
}

/// Weighted least squares over arbitrary rows (φ, y, σ), with the given interpretation.
pub fn solve_rows(
    rows: &[(Vector2<f64>, f64, f64)],
    interp: Interpretation,
) -> Result<Estimate, CalibError> {
    let mut n = Matrix2::zeros();
    let mut b = Vector2::zeros();
    for (phi, y, s) in rows {
        if !(s.is_finite() && *s > 0.0 && y.is_finite() && phi.iter().all(|x| x.is_finite())) {
            continue;
        }
        let w = 1.0 / (s * s);
        n += phi * phi.transpose() * w;
        b += phi * (y * w);
    }
    let cov_a = n.try_inverse().ok_or(CalibError::Singular)?;
    let a = cov_a * b;
    let (k, beta_rad, k_sigma, beta_sigma_rad) =
        to_k_beta(a, cov_a, interp).ok_or(CalibError::Singular)?;
    Ok(Estimate {
        k,
        beta_rad,
        k_sigma,
        beta_sigma_rad,
        used: rows.len() / 2,
        downweighted: 0,
        cov_a: [
            [cov_a[(0, 0)], cov_a[(0, 1)]],
            [cov_a[(1, 0)], cov_a[(1, 1)]],
        ],
    })
}

/// Huber weights from the normalised residual of each baseline; true when
/// any weight changed.
fn huber_reweight(
    usable: &[&Baseline],
    weights: &mut [f64],
    a: &Vector2<f64>,
    huber_threshold: f64,
) -> bool {
    let mut changed = false;
    for (b, w) in usable.iter().zip(weights.iter_mut()) {
        let r: f64 = rows(b)
            .iter()
            .map(|(phi, y)| (y - phi.dot(a)).powi(2))
            .sum::<f64>()
            .sqrt()
            / b.sigma_m;
        let new_w = if r <= huber_threshold {
            1.0
        } else {
            huber_threshold / r
        };
        if (new_w - *w).abs() > 1e-9 {
            changed = true;
        }
        *w = new_w;
    }
    changed
}

/// The a-posteriori variance factor to inflate the covariance by, when
/// there is redundancy and the data scatter more than their stated σ.
fn variance_factor(usable: &[&Baseline], weights: &[f64], a: &Vector2<f64>) -> Option<f64> {
    let dof = 2 * usable.len() as i64 - 2;
    if dof <= 0 {
        return None;
    }
    let chi2: f64 = usable
        .iter()
        .zip(weights)
        .map(|(b, w)| {
            rows(b)
                .iter()
                .map(|(phi, y)| w * (y - phi.dot(a)).powi(2) / (b.sigma_m * b.sigma_m))
                .sum::<f64>()
        })
        .sum();
    let s2 = chi2 / dof as f64;
    (s2 > 1.0).then_some(s2)
}

/// Exact, weighted, robust (Huber IRLS) identification over baselines.
pub fn identify(baselines: &[Baseline], opts: SolveOptions) -> Result<Estimate, CalibError> {
    let usable: Vec<&Baseline> = baselines
        .iter()
        .filter(|b| b.net_m() >= opts.min_baseline_m && b.sigma_m > 0.0 && b.sigma_m.is_finite())
        .collect();
    if usable.is_empty() {
        let net_m = baselines.iter().map(|b| b.net_m()).fold(0.0, f64::max);
        return Err(CalibError::TooShort {
            net_m,
            min_m: opts.min_baseline_m,
        });
    }
    let mut weights = vec![1.0; usable.len()];
    let mut a = Vector2::zeros();
    let mut cov_a = Matrix2::zeros();
    for _ in 0..opts.max_iterations.max(1) {
        let mut n = Matrix2::zeros();
        let mut rhs = Vector2::zeros();
        for (b, w) in usable.iter().zip(&weights) {
            let wi = w / (b.sigma_m * b.sigma_m);
            for (phi, y) in rows(b) {
                n += phi * phi.transpose() * wi;
                rhs += phi * (y * wi);
            }
        }
        cov_a = n.try_inverse().ok_or(CalibError::Singular)?;
        let a_new = cov_a * rhs;
        let converged = (a_new - a).norm() < 1e-12;
        a = a_new;
        let changed = huber_reweight(&usable, &mut weights, &a, opts.huber_threshold);
        if converged && !changed {
            break;
        }
    }
    if let Some(s2) = variance_factor(&usable, &weights, &a) {
        cov_a *= s2;
    }
    let (k, beta_rad, k_sigma, beta_sigma_rad) =
        to_k_beta(a, cov_a, Interpretation::Exact).ok_or(CalibError::Singular)?;
    if !(0.5..=1.5).contains(&k) {
        return Err(CalibError::Implausible { k });
    }
    Ok(Estimate {
        k,
        beta_rad,
        k_sigma,
        beta_sigma_rad,
        used: usable.len(),
        downweighted: weights.iter().filter(|w| **w < 1.0).count(),
        cov_a: [
            [cov_a[(0, 0)], cov_a[(0, 1)]],
            [cov_a[(1, 0)], cov_a[(1, 1)]],
        ],
    })
}

/// One per-sample row pair of the paper's form: the GPS increment over one
/// sample (north, east, m) against the measured DVL increment `u·Δt`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SampleIncrement {
    pub u_ne_m: [f64; 2],
    pub gps_ne_m: [f64; 2],
    pub sigma_m: f64,
}

/// The paper's per-sample regression (eq. 14–17) with the chosen interpretation.
pub fn identify_per_sample(
    samples: &[SampleIncrement],
    interp: Interpretation,
) -> Result<Estimate, CalibError> {
    let mut all = Vec::with_capacity(samples.len() * 2);
    for s in samples {
        let b = Baseline {
            kind: BaselineKind::SurfaceLeg,
            start_time_us: 0,
            end_time_us: 0,
            u_ne_m: s.u_ne_m,
            u_basis_ne_m: [[0.0; 2]; 4],
            lever_ne_m: [0.0; 2],
            gps_ne_m: s.gps_ne_m,
            sigma_m: s.sigma_m,
        };
        for (phi, y) in rows(&b) {
            all.push((phi, y, s.sigma_m));
        }
    }
    solve_rows(&all, interp)
}

/// Prior covariance scale of the recursive form. The paper's α = 10¹⁰ makes
/// the first covariance update cancel catastrophically in double precision
/// for rows of |φ| ~ 10³ (P loses ~30 % of its accuracy); whitened rows and
/// α = 10⁴ (a prior σ of 100 on a1, a2, still uninformative) keep it exact.
pub const RECURSIVE_ALPHA: f64 = 1e4;

/// On-line form: recursive least squares with a forgetting factor over
/// baselines (each baseline one epoch of two whitened rows).
#[derive(Debug, Clone)]
pub struct RecursiveCalibration {
    rls: Rls<2>,
    min_baseline_m: f64,
}

impl RecursiveCalibration {
    pub fn new(forgetting_factor: f64, min_baseline_m: f64) -> Result<Self, RlsParamError> {
        Ok(RecursiveCalibration {
            rls: Rls::new(forgetting_factor, RECURSIVE_ALPHA)?,
            min_baseline_m,
        })
    }

    /// Add a baseline; returns false when it is too short to use.
    pub fn add(&mut self, b: &Baseline) -> bool {
        if b.net_m() < self.min_baseline_m || !(b.sigma_m > 0.0) {
            return false;
        }
        let r: Vec<(SVector<f64, 2>, f64)> = rows(b)
            .iter()
            .map(|(phi, y)| (phi / b.sigma_m, y / b.sigma_m))
            .collect();
        self.rls.update_rows(&r);
        true
    }

    /// The current estimate (P of whitened rows is the covariance of a).
    pub fn estimate(&self) -> Option<Estimate> {
        if self.rls.updates() < 2 {
            return None;
        }
        let a = *self.rls.theta();
        let cov = *self.rls.p();
        let (k, beta_rad, k_sigma, beta_sigma_rad) = to_k_beta(a, cov, Interpretation::Exact)?;
        Some(Estimate {
            k,
            beta_rad,
            k_sigma,
            beta_sigma_rad,
            used: (self.rls.updates() / 2) as usize,
            downweighted: 0,
            cov_a: [[cov[(0, 0)], cov[(0, 1)]], [cov[(1, 0)], cov[(1, 1)]]],
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::nav::dr::{regressors_u, velocity_ne_m_s};

    /// Deterministic pseudo-random numbers in [−1, 1).
    struct Lcg(u64);
    impl Lcg {
        fn next(&mut self) -> f64 {
            self.0 = self
                .0
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((self.0 >> 11) as f64 / (1u64 << 53) as f64) * 2.0 - 1.0
        }
    }

    /// A generated baseline: truth velocity along a track, DVL measures
    /// v/k rotated by −β, GPS noise `gps_noise_m` on each end.
    fn baseline(
        heading_deg: f64,
        length_m: f64,
        k: f64,
        beta_deg: f64,
        gps_noise: (f64, f64, f64, f64),
    ) -> Baseline {
        let beta = beta_deg.to_radians();
        let dt = 0.2;
        let speed = 1.5;
        let steps = (length_m / speed / dt) as usize;
        let mut u = [0.0; 2];
        let mut truth = [0.0; 2];
        for i in 0..steps {
            // Gently weaving track.
            let h = (heading_deg + 10.0 * (i as f64 * 0.01).sin()).to_radians();
            // True body velocity along the vehicle axis; the DVL sees it
            // scaled by 1/k and rotated by −β.
            let (s, c) = (-beta).sin_cos();
            let vm = [c * speed / k, s * speed / k, 0.0];
            let (u1, u2) = regressors_u(vm, h);
            u[0] += u2 * dt;
            u[1] += u1 * dt;
            let (vn, ve) = velocity_ne_m_s(vm, h, k, beta);
            truth[0] += vn * dt;
            truth[1] += ve * dt;
        }
        Baseline {
            kind: BaselineKind::Dive,
            start_time_us: 0,
            end_time_us: (steps as f64 * dt * 1e6) as u64,
            u_ne_m: u,
            u_basis_ne_m: [[0.0; 2]; 4],
            lever_ne_m: [0.0; 2],
            gps_ne_m: [
                truth[0] + gps_noise.0 - gps_noise.2,
                truth[1] + gps_noise.1 - gps_noise.3,
            ],
            sigma_m: 2.0 * 2f64.sqrt(),
        }
    }

    #[test]
    fn recovers_k_and_beta_from_noise_free_baseline() {
        let b = baseline(37.0, 2000.0, 1.04, 3.0, (0.0, 0.0, 0.0, 0.0));
        let e = identify(&[b], SolveOptions::default()).unwrap();
        assert!((e.k - 1.04).abs() < 1e-9, "k {}", e.k);
        assert!(
            (e.beta_rad.to_degrees() - 3.0).abs() < 1e-7,
            "β {}",
            e.beta_rad.to_degrees()
        );
        // σ bound: σ_k/k ≈ σ_β ≈ σ_D / |U|.
        let bound = b.sigma_m / b.net_m();
        assert!(
            (e.k_sigma / e.k - bound).abs() / bound < 0.05,
            "{} vs {bound}",
            e.k_sigma
        );
        assert!((e.beta_sigma_rad - bound).abs() / bound < 0.05);
    }

    #[test]
    fn exact_is_unbiased_at_20_degrees_where_small_angle_is_not() {
        let b = baseline(80.0, 3000.0, 0.97, 20.0, (0.0, 0.0, 0.0, 0.0));
        let exact = identify(&[b], SolveOptions::default()).unwrap();
        assert!((exact.beta_rad.to_degrees() - 20.0).abs() < 1e-6);
        assert!((exact.k - 0.97).abs() < 1e-9);
        // The same data read with the paper's small-angle interpretation.
        let rows: Vec<_> = rows(&b).iter().map(|(p, y)| (*p, *y, b.sigma_m)).collect();
        let sa = solve_rows(&rows, Interpretation::SmallAngle).unwrap();
        let ex = solve_rows(&rows, Interpretation::Exact).unwrap();
        assert!((ex.beta_rad.to_degrees() - 20.0).abs() < 1e-6);
        assert!(
            (sa.beta_rad.to_degrees() - 20.0).abs() > 0.3,
            "small-angle β {}",
            sa.beta_rad.to_degrees()
        );
        assert!((sa.k - 0.97).abs() > 1e-3, "small-angle k {}", sa.k);
    }

    #[test]
    fn per_sample_form_recovers_noise_free_truth() {
        let (k, beta) = (1.02, 4.0f64.to_radians());
        let samples: Vec<SampleIncrement> = (0..300)
            .map(|i| {
                let h = (i as f64 * 1.7).to_radians();
                let (s, c) = (-beta).sin_cos();
                let vm = [c * 1.5 / k, s * 1.5 / k, 0.0];
                let (u1, u2) = regressors_u(vm, h);
                let (vn, ve) = velocity_ne_m_s(vm, h, k, beta);
                SampleIncrement {
                    u_ne_m: [u2, u1],
                    gps_ne_m: [vn, ve],
                    sigma_m: 2.0,
                }
            })
            .collect();
        let exact = identify_per_sample(&samples, Interpretation::Exact).unwrap();
        assert!((exact.k - k).abs() < 1e-9 && (exact.beta_rad - beta).abs() < 1e-9);
        let sa = identify_per_sample(&samples, Interpretation::SmallAngle).unwrap();
        assert!((sa.beta_rad - beta).abs() > 1e-5 && (sa.beta_rad - beta).abs() < 1e-3);
    }

    #[test]
    fn refuses_out_and_back_dive() {
        // 1 km out and 1 km back: net displacement ~ 0.
        let mut b = baseline(0.0, 1000.0, 1.0, 1.0, (0.0, 0.0, 0.0, 0.0));
        let back = baseline(180.0, 1000.0, 1.0, 1.0, (0.0, 0.0, 0.0, 0.0));
        b.u_ne_m[0] += back.u_ne_m[0];
        b.u_ne_m[1] += back.u_ne_m[1];
        b.gps_ne_m[0] += back.gps_ne_m[0];
        b.gps_ne_m[1] += back.gps_ne_m[1];
        assert!(b.net_m() < 50.0, "net {}", b.net_m());
        match identify(&[b], SolveOptions::default()) {
            Err(CalibError::TooShort { .. }) => {}
            other => panic!("expected TooShort, got {other:?}"),
        }
    }

    #[test]
    fn huber_resists_an_outlier_baseline() {
        let mut bs: Vec<Baseline> = (0..6)
            .map(|i| {
                let mut r = Lcg(100 + i);
                let n = (
                    2.0 * r.next(),
                    2.0 * r.next(),
                    2.0 * r.next(),
                    2.0 * r.next(),
                );
                baseline(30.0 + 50.0 * i as f64, 800.0, 1.03, 2.5, n)
            })
            .collect();
        // A multipath jump of 60 m on one resurfacing fix.
        bs[2].gps_ne_m[0] += 60.0;
        let robust = identify(&bs, SolveOptions::default()).unwrap();
        let plain = identify(
            &bs,
            SolveOptions {
                huber_threshold: f64::INFINITY,
                ..SolveOptions::default()
            },
        )
        .unwrap();
        let err = |e: &Estimate| (e.k - 1.03).abs() + (e.beta_rad.to_degrees() - 2.5).abs() / 57.3;
        assert!(robust.downweighted >= 1);
        assert!(
            err(&robust) < 0.5 * err(&plain),
            "robust {:?} plain {:?}",
            robust,
            plain
        );
    }

    #[test]
    fn recursive_matches_batch_with_lambda_one_and_forgets_otherwise() {
        let bs: Vec<Baseline> = (0..4)
            .map(|i| {
                let mut r = Lcg(40 + i);
                let n = (
                    2.0 * r.next(),
                    2.0 * r.next(),
                    2.0 * r.next(),
                    2.0 * r.next(),
                );
                baseline(10.0 + 80.0 * i as f64, 1500.0, 0.98, -1.5, n)
            })
            .collect();
        let mut rec = RecursiveCalibration::new(1.0, 50.0).unwrap();
        for b in &bs {
            assert!(rec.add(b));
        }
        let r = rec.estimate().unwrap();
        let batch = identify(
            &bs,
            SolveOptions {
                huber_threshold: f64::INFINITY,
                ..SolveOptions::default()
            },
        )
        .unwrap();
        assert!(
            (r.k - batch.k).abs() < 1e-6 && (r.beta_rad - batch.beta_rad).abs() < 1e-6,
            "{r:?} vs {batch:?}"
        );
        // With forgetting, a changed k (new sound speed) is followed.
        let mut fading = RecursiveCalibration::new(0.5, 50.0).unwrap();
        for b in &bs {
            fading.add(b);
        }
        for i in 0..6 {
            fading.add(&baseline(
                20.0 * i as f64,
                1500.0,
                1.05,
                -1.5,
                (0.0, 0.0, 0.0, 0.0),
            ));
        }
        assert!((fading.estimate().unwrap().k - 1.05).abs() < 0.002);
    }

    #[test]
    fn nan_rows_are_ignored_and_singular_is_an_error() {
        let rows = vec![(Vector2::new(f64::NAN, 1.0), 1.0, 1.0)];
        assert_eq!(
            solve_rows(&rows, Interpretation::Exact),
            Err(CalibError::Singular)
        );
    }
}
