//! Heading-deviation model for magnetic headings (`[nav.calibration]
//! heading_model = "deviation"`).
//!
//! A magnetic compass or AHRS errs by a heading-dependent deviation (hard
//! and soft iron, thruster currents), which one constant β cannot absorb.
//! Written with complex numbers (north + i·east), eq. 5 is
//! `v = g·u` with `u` the measured DVL velocity rotated by the measured
//! heading and `g = k·e^{iβ}`. The deviation model lets the complex gain
//! depend on the measured heading H:
//!
//! ```text
//! g(H) = c0 + c1·cos H + s1·sin H + c2·cos 2H + s2·sin 2H      (c_j complex)
//! ```
//!
//! so that the scale is |g(H)| and the heading correction β(H) = arg g(H).
//! The GPS displacement of a baseline is then *exactly linear* in the ten
//! real unknowns: `D − L = Σ_j c_j·U_j` with `U_j = ∫ f_j(H)·u dt` the DVL
//! integral weighted by the basis function f_j ∈ {1, cos H, sin H, cos 2H,
//! sin 2H}, accumulated along the integration like the constant model's
//! `U_0` ([`crate::nav::calib::Baseline::u_basis_ne_m`]). One weighted,
//! Huber-robust linear solve gives the coefficients and their covariance.
//!
//! The terms beyond c0 are only separable when the baselines cover several
//! headings (a "compass swing" at the surface: a slow circle or a box with
//! GPS, and a survey at several headings). [`identify_deviation`] refuses
//! while the 1σ of any harmonic coefficient exceeds `max_sigma_deg` (as an
//! angle: a complex coefficient of magnitude 0.01 turns the velocity by
//! ≈ 0.57°), trying the first harmonic alone when the second cannot be
//! separated. A single-heading track is always refused.

use nalgebra::{DMatrix, DVector};
use serde::{Deserialize, Serialize};

use crate::nav::calib::{Baseline, CalibError};

/// Basis functions of the gain at heading `h_rad`: 1, cos H, sin H, cos 2H, sin 2H.
pub fn basis(h_rad: f64) -> [f64; 5] {
    let (s1, c1) = h_rad.sin_cos();
    // Double-angle formulas: one sin_cos per sample.
    [1.0, c1, s1, c1 * c1 - s1 * s1, 2.0 * s1 * c1]
}

/// The basis functions beyond the constant (cos H, sin H, cos 2H, sin 2H).
pub fn harmonic_basis(h_rad: f64) -> [f64; 4] {
    let b = basis(h_rad);
    [b[1], b[2], b[3], b[4]]
}

/// An identified (or configured) heading-dependent complex gain. Each
/// coefficient is `[re, im]` (north-from-north, east-from-north in the
/// complex sense); `c0 = [k cos β, k sin β]` is the constant model.
///
/// In the configuration: `[nav.calibration] deviation = { c0 = [re, im],
/// c1 = [re, im], s1 = [re, im], c2 = [re, im], s2 = [re, im] }`
/// (c2, s2 may be left out: zero).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DeviationModel {
    pub c0: [f64; 2],
    #[serde(default)]
    pub c1: [f64; 2],
    #[serde(default)]
    pub s1: [f64; 2],
    #[serde(default)]
    pub c2: [f64; 2],
    #[serde(default)]
    pub s2: [f64; 2],
    /// 1σ (complex magnitude) of c0, c1, s1, c2, s2; absent when configured by hand.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub sigma: Option<[f64; 5]>,
    /// Baselines it was identified from (0 when configured by hand).
    #[serde(default)]
    pub baselines: u32,
}

impl DeviationModel {
    /// The coefficients in basis order.
    pub fn coefficients(&self) -> [[f64; 2]; 5] {
        [self.c0, self.c1, self.s1, self.c2, self.s2]
    }

    /// Harmonics carried: 2 when c2 or s2 is non-zero, else 1.
    pub fn harmonics(&self) -> u8 {
        if self.c2 != [0.0; 2] || self.s2 != [0.0; 2] {
            2
        } else {
            1
        }
    }

    /// The complex gain g(H) = (re, im) at the measured heading `h_rad`.
    pub fn gain(&self, h_rad: f64) -> (f64, f64) {
        let f = basis(h_rad);
        let c = self.coefficients();
        let mut g = (0.0, 0.0);
        for j in 0..5 {
            g.0 += f[j] * c[j][0];
            g.1 += f[j] * c[j][1];
        }
        g
    }

    /// Scale |g(H)| and heading correction arg g(H) (rad) at heading `h_rad`.
    pub fn k_beta(&self, h_rad: f64) -> (f64, f64) {
        let (re, im) = self.gain(h_rad);
        (re.hypot(im), im.atan2(re))
    }

    /// The calibrated (north, east) velocity g(H)·u for a measured-rotated
    /// velocity `u_ne` at heading `h_rad`.
    pub fn apply(&self, u_ne: (f64, f64), h_rad: f64) -> (f64, f64) {
        self.apply_basis(u_ne, harmonic_basis(h_rad))
    }

    /// [`apply`](Self::apply) with the heading's [`harmonic_basis`] already computed.
    pub fn apply_basis(&self, u_ne: (f64, f64), f: [f64; 4]) -> (f64, f64) {
        let c = self.coefficients();
        let mut g = (c[0][0], c[0][1]);
        for j in 0..4 {
            g.0 += f[j] * c[j + 1][0];
            g.1 += f[j] * c[j + 1][1];
        }
        let (gr, gi) = g;
        (gr * u_ne.0 - gi * u_ne.1, gr * u_ne.1 + gi * u_ne.0)
    }

    /// The calibrated displacement (north, east) Σ_j c_j·U_j of integrated
    /// regressors: `u_ne` the DVL integral U_0 and `u_basis_ne` the
    /// basis-weighted ones (cos H, sin H, cos 2H, sin 2H), as in
    /// [`Baseline`]. The trapezoid of g(H)·u over a step is this of its
    /// regressors' increments (the gain is linear in the coefficients).
    pub fn displacement(&self, u_ne: [f64; 2], u_basis_ne: &[[f64; 2]; 4]) -> [f64; 2] {
        let c = self.coefficients();
        let mut d = [0.0; 2];
        for (cj, uj) in c.iter().zip(std::iter::once(&u_ne).chain(u_basis_ne)) {
            d[0] += cj[0] * uj[0] - cj[1] * uj[1];
            d[1] += cj[0] * uj[1] + cj[1] * uj[0];
        }
        d
    }

    /// Refuse a model that is not finite or whose scale leaves 0.5–1.5 at
    /// some heading (checked every degree).
    pub fn validate(&self) -> Result<(), String> {
        if !self.coefficients().iter().flatten().all(|x| x.is_finite()) {
            return Err("coefficients must be finite".into());
        }
        for d in 0..360 {
            let (k, _) = self.k_beta(f64::from(d).to_radians());
            if !(0.5..=1.5).contains(&k) {
                return Err(format!(
                    "the scale |g(H)| = {k:.3} at H = {d}° is outside 0.5–1.5"
                ));
            }
        }
        Ok(())
    }

    /// The largest and the mean |β(H) − arg c0| over headings (deg): how
    /// far the model departs from a constant heading correction.
    pub fn departure_deg(&self) -> (f64, f64) {
        let b0 = self.c0[1].atan2(self.c0[0]);
        let mut max: f64 = 0.0;
        let mut sum = 0.0;
        for d in 0..360 {
            let (_, b) = self.k_beta(f64::from(d).to_radians());
            let e = (b - b0 + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU)
                - std::f64::consts::PI;
            max = max.max(e.abs());
            sum += e.abs();
        }
        (max.to_degrees(), (sum / 360.0).to_degrees())
    }
}

/// Options of the deviation solve.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DeviationOptions {
    pub min_baseline_m: f64,
    pub huber_threshold: f64,
    pub max_iterations: usize,
    /// Highest harmonic tried (1 or 2); a lower one is tried when it is refused.
    pub harmonics: u8,
    /// Largest 1σ of a harmonic coefficient accepted (deg, as an angle).
    pub max_sigma_deg: f64,
}

impl Default for DeviationOptions {
    fn default() -> Self {
        DeviationOptions {
            min_baseline_m: 50.0,
            huber_threshold: 2.5,
            max_iterations: 20,
            harmonics: 2,
            max_sigma_deg: 1.0,
        }
    }
}

/// Why no deviation model was identified (the constant model stays).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, thiserror::Error)]
pub enum DeviationRefusal {
    #[error("{usable} usable baselines, {needed} needed for {harmonics} harmonic(s)")]
    TooFewBaselines {
        usable: usize,
        needed: usize,
        harmonics: u8,
    },
    #[error("the baselines' heading coverage cannot separate the deviation terms (1σ {worst_sigma_deg:.2}° > {max_sigma_deg:.2}° on {term})")]
    Coverage {
        /// The worst-determined term (`c1`, `s1`, `c2`, `s2`).
        term: String,
        worst_sigma_deg: f64,
        max_sigma_deg: f64,
    },
    /// The system is rank-deficient: the baselines are (nearly) all at
    /// one heading, or one term has no regressor at all.
    #[error("the baselines' heading coverage cannot separate the deviation terms ({term} cannot be told from the others: too few distinct headings)")]
    Degenerate { term: String },
    #[error("{0}")]
    Calib(CalibError),
}

impl DeviationRefusal {
    /// What the user can do about it.
    pub fn advice(&self) -> &'static str {
        "do a compass swing at the surface with GPS (a slow circle, or a box of 100–150 m sides) and survey at several headings"
    }
}

const TERM_NAMES: [&str; 5] = ["c0", "c1", "s1", "c2", "s2"];

/// The complex regressors U_0..U_{n−1} of a baseline (north, east).
fn regressors(b: &Baseline, n: usize) -> Vec<[f64; 2]> {
    let mut z = Vec::with_capacity(n);
    z.push(b.u_ne_m);
    z.extend(b.u_basis_ne_m.iter().take(n - 1).copied());
    z
}

/// The two real rows (north, east) of a baseline over the 2n unknowns
/// (re c0, im c0, re c1, im c1, …) and their observations.
fn rows(b: &Baseline, n: usize) -> [(Vec<f64>, f64); 2] {
    let z = regressors(b, n);
    let mut north = vec![0.0; 2 * n];
    let mut east = vec![0.0; 2 * n];
    for (j, [un, ue]) in z.iter().enumerate() {
        north[2 * j] = *un;
        north[2 * j + 1] = -*ue;
        east[2 * j] = *ue;
        east[2 * j + 1] = *un;
    }
    [
        (north, b.gps_ne_m[0] - b.lever_ne_m[0]),
        (east, b.gps_ne_m[1] - b.lever_ne_m[1]),
    ]
}

fn dot(a: &[f64], x: &DVector<f64>) -> f64 {
    a.iter().zip(x.iter()).map(|(a, x)| a * x).sum()
}

/// Rows of one baseline: (regressors, observation) for north and east.
type Rows = [(Vec<f64>, f64); 2];

/// Parameters, their covariance and the final IRLS weights.
type Solved = (DVector<f64>, DMatrix<f64>, Vec<f64>);

/// The Huber-IRLS weighted solve: the parameters, their covariance and the
/// final weights; refuses a rank-deficient system.
fn irls(
    usable: &[&Baseline],
    all_rows: &[Rows],
    n: usize,
    opts: &DeviationOptions,
) -> Result<Solved, DeviationRefusal> {
    let mut weights = vec![1.0; usable.len()];
    let mut x = DVector::<f64>::zeros(2 * n);
    let mut cov = DMatrix::<f64>::zeros(2 * n, 2 * n);
    for _ in 0..opts.max_iterations.max(1) {
        let mut nm = DMatrix::<f64>::zeros(2 * n, 2 * n);
        let mut rhs = DVector::<f64>::zeros(2 * n);
        for ((b, w), rr) in usable.iter().zip(&weights).zip(all_rows) {
            let wi = w / (b.sigma_m * b.sigma_m);
            for (phi, y) in rr {
                let p = DVector::from_column_slice(phi);
                nm += &p * p.transpose() * wi;
                rhs += &p * (y * wi);
            }
        }
        // Scale to unit diagonal before inverting (the columns differ in
        // magnitude by the coverage), and refuse a rank-deficient system.
        let d: Vec<f64> = (0..2 * n).map(|i| nm[(i, i)].max(0.0).sqrt()).collect();
        if let Some(i) = d.iter().position(|v| !(*v > 0.0 && v.is_finite())) {
            return Err(coverage_refusal(TERM_NAMES[i / 2]));
        }
        let dinv =
            DMatrix::from_diagonal(&DVector::from_iterator(2 * n, d.iter().map(|v| 1.0 / v)));
        let scaled = &dinv * &nm * &dinv;
        let eig = scaled.clone().symmetric_eigen();
        let (lo, hi) = eig
            .eigenvalues
            .iter()
            .fold((f64::INFINITY, 0.0f64), |(lo, hi), e| {
                (lo.min(*e), hi.max(*e))
            });
        if !(lo > hi * 1e-12) {
            return Err(coverage_refusal("the harmonic terms"));
        }
        let inv = scaled
            .try_inverse()
            .ok_or(DeviationRefusal::Calib(CalibError::Singular))?;
        cov = &dinv * inv * &dinv;
        let x_new = &cov * rhs;
        let converged = (&x_new - &x).norm() < 1e-12;
        x = x_new;
        let mut changed = false;
        for ((b, w), rr) in usable.iter().zip(weights.iter_mut()).zip(all_rows) {
            let r = rr
                .iter()
                .map(|(phi, y)| (y - dot(phi, &x)).powi(2))
                .sum::<f64>()
                .sqrt()
                / b.sigma_m;
            let new_w = if r <= opts.huber_threshold {
                1.0
            } else {
                opts.huber_threshold / r
            };
            changed |= (new_w - *w).abs() > 1e-9;
            *w = new_w;
        }
        if converged && !changed {
            break;
        }
    }
    Ok((x, cov, weights))
}

/// A-posteriori variance factor: inflate `cov` when the data scatter more
/// than their stated σ.
fn inflate_by_variance_factor(
    usable: &[&Baseline],
    weights: &[f64],
    all_rows: &[Rows],
    x: &DVector<f64>,
    cov: &mut DMatrix<f64>,
    n: usize,
) {
    let dof = 2 * usable.len() as i64 - 2 * n as i64;
    if dof > 0 {
        let chi2: f64 = usable
            .iter()
            .zip(weights)
            .zip(all_rows)
            .map(|((b, w), rr)| {
                rr.iter()
                    .map(|(phi, y)| w * (y - dot(phi, x)).powi(2) / (b.sigma_m * b.sigma_m))
                    .sum::<f64>()
            })
            .sum();
        let s2 = chi2 / dof as f64;
        if s2 > 1.0 {
            *cov *= s2;
        }
    }
}

/// One weighted robust solve with `harmonics` harmonics.
fn solve(
    usable: &[&Baseline],
    harmonics: u8,
    opts: &DeviationOptions,
) -> Result<DeviationModel, DeviationRefusal> {
    let n = 1 + 2 * harmonics as usize;
    if usable.len() < n {
        return Err(DeviationRefusal::TooFewBaselines {
            usable: usable.len(),
            needed: n,
            harmonics,
        });
    }
    let all_rows: Vec<Rows> = usable.iter().map(|b| rows(b, n)).collect();
    let (x, mut cov, weights) = irls(usable, &all_rows, n, opts)?;
    inflate_by_variance_factor(usable, &weights, &all_rows, &x, &mut cov, n);
    let mut c = [[0.0; 2]; 5];
    let mut sigma = [0.0; 5];
    for j in 0..n {
        c[j] = [x[2 * j], x[2 * j + 1]];
        sigma[j] = (cov[(2 * j, 2 * j)] + cov[(2 * j + 1, 2 * j + 1)])
            .max(0.0)
            .sqrt();
    }
    if !c
        .iter()
        .flatten()
        .chain(sigma.iter())
        .all(|v| v.is_finite())
    {
        return Err(DeviationRefusal::Calib(CalibError::Singular));
    }
    let (worst, worst_j) =
        (1..n)
            .map(|j| (sigma[j], j))
            .fold((0.0, 1), |a, b| if b.0 > a.0 { b } else { a });
    if worst.to_degrees() > opts.max_sigma_deg {
        return Err(DeviationRefusal::Coverage {
            term: TERM_NAMES[worst_j].to_string(),
            worst_sigma_deg: worst.to_degrees(),
            max_sigma_deg: opts.max_sigma_deg,
        });
    }
    let model = DeviationModel {
        c0: c[0],
        c1: c[1],
        s1: c[2],
        c2: c[3],
        s2: c[4],
        sigma: Some(sigma),
        baselines: usable.len() as u32,
    };
    if let Err(_reason) = model.validate() {
        let k = c[0][0].hypot(c[0][1]);
        return Err(DeviationRefusal::Calib(CalibError::Implausible { k }));
    }
    Ok(model)
}

/// A rank-deficient system: `term` cannot be told from the others at all.
fn coverage_refusal(term: &str) -> DeviationRefusal {
    DeviationRefusal::Degenerate {
        term: term.to_string(),
    }
}

/// Exact, weighted, robust identification of the deviation model over
/// baselines: the highest harmonic count the coverage separates, down from
/// `opts.harmonics` to 1; the refusal of the lowest when none is.
pub fn identify_deviation(
    baselines: &[Baseline],
    opts: DeviationOptions,
) -> Result<DeviationModel, DeviationRefusal> {
    let usable: Vec<&Baseline> = baselines
        .iter()
        .filter(|b| b.net_m() >= opts.min_baseline_m && b.sigma_m > 0.0 && b.sigma_m.is_finite())
        .filter(|b| {
            b.u_basis_ne_m.iter().flatten().all(|x| x.is_finite())
                && b.gps_ne_m.iter().all(|x| x.is_finite())
        })
        .collect();
    let mut last = None;
    for h in (1..=opts.harmonics.clamp(1, 2)).rev() {
        match solve(&usable, h, &opts) {
            Ok(m) => return Ok(m),
            Err(e) => last = Some(e),
        }
    }
    Err(last.expect("at least one harmonic tried"))
}

#[cfg(test)]
mod tests;
