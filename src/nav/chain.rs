//! Joint weighting of baselines that share GPS fixes (issue 16.5).
//!
//! Consecutive baselines — the stretches of a surface phase, the rest of
//! the phase, the dive that starts where the phase ended — are differences
//! of the *same* fixes: baseline j's GPS noise is `n_j = e(b_j) − e(a_j)`,
//! with `e(t)` the error of the filtered fix at time `t`. Two baselines
//! that share a fix have noises correlated by −σ² of that fix, and a GPS
//! receiver's error is itself correlated over minutes. Weighted as
//! independent two-fix baselines, a chain of short stretches is given the
//! wrong information (on a straight leg too little from the ends, and σ_k
//! ends up optimistic).
//!
//! The model of the fix errors, per axis:
//!
//! ```text
//! cov(e(t_x), e(t_y)) = σ_x·σ_y                    the same fix
//!                     = σ_x·σ_y·exp(−|t_x − t_y|/τ) different fixes
//! ```
//!
//! with σ the fix's reported 1σ and τ `[nav.calibration]
//! gps_error_correlation_s` (0: fixes independent; only shared fixes
//! correlate). Then `cov(n_i, n_j) = C(b_i,b_j) − C(b_i,a_j) − C(a_i,b_j)
//! + C(a_i,a_j)`.
//!
//! [`BaselineChain::whiten`] decorrelates the chain sequentially: with
//! `S = L·Lᵀ` (Cholesky) the m-th whitened baseline is
//! `x'_m = (x_m − Σ_{j<m} L_mj·w_j) / L_mm`, `w_j` the earlier whitened
//! (unit-σ) baselines. Appending a member adds one row to `L` and leaves
//! the earlier rows unchanged, so baselines already handed to the
//! identification stay valid: each new one is the part of the new
//! displacement the earlier ones did not already tell. The whitened
//! equations are independent with unit σ, which is exactly what
//! [`crate::nav::calib::identify`] and the recursive estimator assume; the
//! batch solve over them is the generalised least-squares solution of the
//! chain. Each is returned rescaled to the raw baseline's net length (a
//! scaled equation carries the same information), so the minimum-length
//! rule reads the same as for the raw baseline.
//!
//! The chain restarts (forgetting the correlation with older members) at
//! [`MAX_CHAIN`] members or when a baseline starts before the previous one
//! ended. Pure arithmetic, no I/O.

use crate::nav::calib::Baseline;

/// Members kept in one chain; older ones are forgotten (their correlation
/// with new fixes is a shared fix at most, long past).
pub const MAX_CHAIN: usize = 24;

/// The fix at one end of a baseline: time and reported 1σ per axis.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ChainFix {
    pub time_us: u64,
    pub sigma_m: f64,
}

#[derive(Debug, Clone)]
struct Member {
    start: ChainFix,
    end: ChainFix,
    /// Row of the Cholesky factor (entries for members 0..=this).
    l_row: Vec<f64>,
    /// The whitened, unit-σ equation (see [`pack`]).
    w: [f64; EQ],
}

/// The baselines since the chain last restarted, with the Cholesky factor
/// of their joint GPS-noise covariance.
#[derive(Debug, Clone, Default)]
pub struct BaselineChain {
    tau_s: f64,
    members: Vec<Member>,
}

impl BaselineChain {
    /// `tau_s`: the correlation time of the GPS error (0: independent fixes).
    pub fn new(tau_s: f64) -> Self {
        BaselineChain {
            tau_s: tau_s.max(0.0),
            members: Vec::new(),
        }
    }

    /// Members in the current chain.
    pub fn len(&self) -> usize {
        self.members.len()
    }

    pub fn is_empty(&self) -> bool {
        self.members.is_empty()
    }

    /// Forget the chain (the next baseline starts a new one).
    pub fn clear(&mut self) {
        self.members.clear();
    }

    /// Covariance per axis of the errors of two fixes.
    fn fix_cov(&self, x: ChainFix, y: ChainFix) -> f64 {
        if x.time_us == y.time_us {
            return x.sigma_m * y.sigma_m;
        }
        if self.tau_s <= 0.0 {
            return 0.0;
        }
        let dt_s = x.time_us.abs_diff(y.time_us) as f64 * 1e-6;
        x.sigma_m * y.sigma_m * (-dt_s / self.tau_s).exp()
    }

    /// Covariance per axis of two baselines' GPS displacement noises.
    fn noise_cov(&self, a1: ChainFix, b1: ChainFix, a2: ChainFix, b2: ChainFix) -> f64 {
        self.fix_cov(b1, b2) - self.fix_cov(b1, a2) - self.fix_cov(a1, b2) + self.fix_cov(a1, a2)
    }

    /// Add a baseline formed between fixes `start` and `end` and return its
    /// whitened equation (see the module doc), or the baseline unchanged
    /// when it starts a chain. `raw.sigma_m` is replaced by the chain's σ.
    pub fn whiten(&mut self, raw: &Baseline, start: ChainFix, end: ChainFix) -> Baseline {
        let valid = |f: ChainFix| f.sigma_m.is_finite() && f.sigma_m > 0.0;
        let continues = self
            .members
            .last()
            .is_some_and(|m| start.time_us >= m.end.time_us);
        if !continues || self.members.len() >= MAX_CHAIN || !valid(start) || !valid(end) {
            self.members.clear();
        }
        let x = pack(raw);
        // New row of L: L_mj = (S_mj − Σ_{k<j} L_mk·L_jk) / L_jj.
        let mut l_row = Vec::with_capacity(self.members.len() + 1);
        for (j, mj) in self.members.iter().enumerate() {
            let s = self.noise_cov(start, end, mj.start, mj.end);
            let dot: f64 = (0..j).map(|k| l_row[k] * mj.l_row[k]).sum();
            l_row.push((s - dot) / mj.l_row[j]);
        }
        let s_mm = self.noise_cov(start, end, start, end);
        let rest = s_mm - l_row.iter().map(|l| l * l).sum::<f64>();
        if !(rest.is_finite() && rest > 1e-12 * s_mm.max(1e-12)) {
            // Numerically dependent on the chain (or σ invalid): start over
            // with this baseline alone rather than divide by ~0.
            self.members.clear();
            return self.start_chain(raw, start, end, x);
        }
        let l_mm = rest.sqrt();
        let mut w = x;
        for (lmj, mj) in l_row.iter().zip(&self.members) {
            for (wi, wj) in w.iter_mut().zip(&mj.w) {
                *wi -= lmj * wj;
            }
        }
        for wi in &mut w {
            *wi /= l_mm;
        }
        l_row.push(l_mm);
        self.members.push(Member {
            start,
            end,
            l_row,
            w,
        });
        rescaled(raw, &w)
    }

    fn start_chain(
        &mut self,
        raw: &Baseline,
        start: ChainFix,
        end: ChainFix,
        x: [f64; EQ],
    ) -> Baseline {
        let s = self.noise_cov(start, end, start, end);
        if !(s.is_finite() && s > 0.0) {
            return *raw;
        }
        let l = s.sqrt();
        let w = x.map(|v| v / l);
        self.members.push(Member {
            start,
            end,
            l_row: vec![l],
            w,
        });
        rescaled(raw, &w)
    }
}

/// Numbers of one baseline equation: u (2), lever (2), GPS (2) and the
/// deviation model's basis-weighted integrals (4 × 2) — every regressor and
/// the observation, all of which the whitening combines alike.
const EQ: usize = 14;

fn pack(b: &Baseline) -> [f64; EQ] {
    let mut x = [0.0; EQ];
    x[..2].copy_from_slice(&b.u_ne_m);
    x[2..4].copy_from_slice(&b.lever_ne_m);
    x[4..6].copy_from_slice(&b.gps_ne_m);
    for (j, u) in b.u_basis_ne_m.iter().enumerate() {
        x[6 + 2 * j..8 + 2 * j].copy_from_slice(u);
    }
    x
}

/// The unit-σ equation `w` as a baseline with `raw`'s net length.
fn rescaled(raw: &Baseline, w: &[f64; EQ]) -> Baseline {
    let net_w = w[0].hypot(w[1]);
    let net_raw = raw.net_m();
    let scale = if net_w > 0.0 && net_raw > 0.0 {
        net_raw / net_w
    } else {
        1.0
    };
    let v = |i: usize| [w[i] * scale, w[i + 1] * scale];
    Baseline {
        u_ne_m: v(0),
        lever_ne_m: v(2),
        gps_ne_m: v(4),
        u_basis_ne_m: std::array::from_fn(|j| v(6 + 2 * j)),
        sigma_m: scale,
        ..*raw
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::nav::calib::{identify, BaselineKind, SolveOptions};
    use nalgebra::{DMatrix, DVector};

    fn fix(t_s: f64, sigma_m: f64) -> ChainFix {
        ChainFix {
            time_us: (t_s * 1e6) as u64,
            sigma_m,
        }
    }

    fn baseline(a: ChainFix, b: ChainFix, u: [f64; 2], gps: [f64; 2]) -> Baseline {
        Baseline {
            kind: BaselineKind::SurfaceLeg,
            start_time_us: a.time_us,
            end_time_us: b.time_us,
            u_ne_m: u,
            u_basis_ne_m: [[0.0; 2]; 4],
            lever_ne_m: [0.0, 0.0],
            gps_ne_m: gps,
            sigma_m: a.sigma_m.hypot(b.sigma_m),
        }
    }

    /// Generalised least squares on the stacked chain, computed directly
    /// with the dense covariance: the reference the whitened solve must equal.
    fn gls(chain_tau_s: f64, fixes: &[ChainFix], bl: &[Baseline]) -> (f64, f64) {
        let c = BaselineChain::new(chain_tau_s);
        let n = bl.len();
        let mut s = DMatrix::zeros(n, n);
        for i in 0..n {
            for j in 0..n {
                s[(i, j)] = c.noise_cov(fixes[i], fixes[i + 1], fixes[j], fixes[j + 1]);
            }
        }
        let s_inv = s.try_inverse().unwrap();
        // Unknown a = (a1, a2): gps_N = a1 u_N − a2 u_E, gps_E = a2 u_N + a1 u_E.
        let mut n_mat = nalgebra::Matrix2::zeros();
        let mut rhs = nalgebra::Vector2::zeros();
        for axis in 0..2 {
            let phi = DMatrix::from_fn(n, 2, |i, k| {
                let u = bl[i].u_ne_m;
                match (axis, k) {
                    (0, 0) => u[0],
                    (0, _) => -u[1],
                    (_, 0) => u[1],
                    _ => u[0],
                }
            });
            let y = DVector::from_fn(n, |i, _| bl[i].gps_ne_m[axis]);
            let nn = phi.transpose() * &s_inv * &phi;
            let r = phi.transpose() * &s_inv * y;
            n_mat += nalgebra::Matrix2::from_fn(|i, j| nn[(i, j)]);
            rhs += nalgebra::Vector2::from_fn(|i, _| r[i]);
        }
        let a = n_mat.try_inverse().unwrap() * rhs;
        (a[0], a[1])
    }

    fn chain_of() -> (Vec<ChainFix>, Vec<Baseline>) {
        // A box swing and a dive: directions change, σ differs per fix.
        let fixes = [
            fix(0.0, 2.0),
            fix(80.0, 2.2),
            fix(160.0, 1.8),
            fix(240.0, 2.0),
            fix(1500.0, 2.5),
            fix(1580.0, 2.0),
        ];
        let u = [
            [100.0, 5.0],
            [3.0, 110.0],
            [-95.0, 2.0],
            [800.0, 600.0],
            [20.0, -105.0],
        ];
        let (a1, a2) = (0.97 * 0.03f64.cos(), 0.97 * 0.03f64.sin());
        let noise = [
            [0.7, -1.1],
            [-0.4, 0.9],
            [1.3, 0.2],
            [-2.0, 1.5],
            [0.3, -0.6],
        ];
        let bl = (0..5)
            .map(|i| {
                let g = [
                    a1 * u[i][0] - a2 * u[i][1] + noise[i][0],
                    a2 * u[i][0] + a1 * u[i][1] + noise[i][1],
                ];
                baseline(fixes[i], fixes[i + 1], u[i], g)
            })
            .collect();
        (fixes.to_vec(), bl)
    }

    #[test]
    fn whitened_batch_solve_equals_dense_generalised_least_squares() {
        for tau_s in [0.0, 60.0, 180.0] {
            let (fixes, bl) = chain_of();
            let mut chain = BaselineChain::new(tau_s);
            let whitened: Vec<Baseline> = bl
                .iter()
                .enumerate()
                .map(|(i, b)| chain.whiten(b, fixes[i], fixes[i + 1]))
                .collect();
            assert_eq!(chain.len(), 5);
            let opts = SolveOptions {
                min_baseline_m: 50.0,
                huber_threshold: 1e9,
                max_iterations: 1,
            };
            let e = identify(&whitened, opts).unwrap();
            let (a1, a2) = gls(tau_s, &fixes, &bl);
            let a = (e.k * e.beta_rad.cos(), e.k * e.beta_rad.sin());
            assert!(
                (a.0 - a1).abs() < 1e-12 && (a.1 - a2).abs() < 1e-12,
                "τ {tau_s}: {a:?} vs ({a1}, {a2})"
            );
            // Independent weighting gives a different answer: the test can fail.
            let naive = identify(&bl, opts).unwrap();
            assert!((naive.k - e.k).abs() > 1e-6, "τ {tau_s}");
        }
    }

    #[test]
    fn first_member_is_the_raw_baseline_and_net_length_is_kept() {
        let (fixes, bl) = chain_of();
        let mut chain = BaselineChain::new(0.0);
        let w0 = chain.whiten(&bl[0], fixes[0], fixes[1]);
        for i in 0..2 {
            assert!((w0.u_ne_m[i] - bl[0].u_ne_m[i]).abs() < 1e-9);
            assert!((w0.gps_ne_m[i] - bl[0].gps_ne_m[i]).abs() < 1e-9);
        }
        assert!((w0.sigma_m - bl[0].sigma_m).abs() < 1e-9);
        let w1 = chain.whiten(&bl[1], fixes[1], fixes[2]);
        assert!((w1.net_m() - bl[1].net_m()).abs() < 1e-9);
        assert_ne!(
            w1.gps_ne_m, bl[1].gps_ne_m,
            "the shared fix changes the equation"
        );
    }

    #[test]
    fn a_baseline_that_does_not_follow_the_chain_restarts_it() {
        let (fixes, bl) = chain_of();
        let mut chain = BaselineChain::new(0.0);
        chain.whiten(&bl[0], fixes[0], fixes[1]);
        chain.whiten(&bl[1], fixes[1], fixes[2]);
        // Starts before the last member ended: not a continuation.
        let again = chain.whiten(&bl[0], fixes[0], fixes[1]);
        assert_eq!(chain.len(), 1);
        assert!((again.gps_ne_m[0] - bl[0].gps_ne_m[0]).abs() < 1e-9);
        // Bad σ: returned unchanged, nothing kept.
        let mut c2 = BaselineChain::new(0.0);
        let bad = c2.whiten(&bl[0], fix(0.0, f64::NAN), fixes[1]);
        assert_eq!(bad, bl[0]);
        assert!(c2.is_empty());
    }

    #[test]
    fn the_chain_is_bounded() {
        let mut chain = BaselineChain::new(120.0);
        for i in 0..(3 * MAX_CHAIN) {
            let a = fix(i as f64 * 60.0, 2.0);
            let b = fix((i + 1) as f64 * 60.0, 2.0);
            let w = chain.whiten(&baseline(a, b, [100.0, 0.0], [97.0, 3.0]), a, b);
            assert!(w.u_ne_m.iter().chain(&w.gps_ne_m).all(|v| v.is_finite()));
            assert!(chain.len() <= MAX_CHAIN);
        }
    }
}
