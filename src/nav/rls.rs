//! Fading-memory recursive least squares, exactly the paper's eq. 7–13.
//!
//! ```text
//! K(N)   = P(N) φ(N+1) / (λ + φᵀ(N+1) P(N) φ(N+1))
//! P(N+1) = (1/λ) [I − K(N) φᵀ(N+1)] P(N)
//! e      = y(N+1) − φᵀ(N+1) θ̂(N)
//! θ̂(N+1) = θ̂(N) + K(N) e
//! ```
//! with θ̂(0) = 0 and P(0) = α·I, α = 10¹⁰.
//!
//! **Memory.** With forgetting factor λ the weight of a sample j steps old is
//! λʲ, so the effective memory is Σλʲ = 1/(1 − λ) samples: λ = 0.94 (the
//! paper's value) remembers about 16.7 samples — about 17 s of a 1 Hz GPS,
//! and the weight of a sample has halved after ln 2 / −ln λ ≈ 11 samples.
//! λ = 1 is ordinary (growing-memory) least squares.

use nalgebra::{SMatrix, SVector};

/// The paper's initial covariance scale α.
pub const PAPER_ALPHA: f64 = 1e10;
/// The paper's forgetting factor.
pub const PAPER_LAMBDA: f64 = 0.94;

/// Effective memory (in samples) of a fading-memory filter with factor λ.
pub fn effective_memory_samples(lambda: f64) -> f64 {
    if lambda >= 1.0 {
        f64::INFINITY
    } else {
        1.0 / (1.0 - lambda)
    }
}

/// A fading-memory RLS estimator of an `N`-parameter linear model
/// y = φᵀθ + noise.
#[derive(Debug, Clone, PartialEq)]
pub struct Rls<const N: usize> {
    theta: SVector<f64, N>,
    p: SMatrix<f64, N, N>,
    lambda: f64,
    updates: u64,
}

/// λ outside (0, 1] or α not positive.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("RLS needs 0 < λ ≤ 1 and α > 0 (got λ = {lambda}, α = {alpha})")]
pub struct RlsParamError {
    pub lambda: f64,
    pub alpha: f64,
}

impl<const N: usize> Rls<N> {
    /// θ̂(0) = 0, P(0) = α·I.
    pub fn new(lambda: f64, alpha: f64) -> Result<Self, RlsParamError> {
        if !(lambda > 0.0 && lambda <= 1.0 && alpha > 0.0 && alpha.is_finite()) {
            return Err(RlsParamError { lambda, alpha });
        }
        Ok(Rls {
            theta: SVector::zeros(),
            p: SMatrix::identity() * alpha,
            lambda,
            updates: 0,
        })
    }

    /// The paper's filter: α = 10¹⁰ and the given λ.
    pub fn paper(lambda: f64) -> Result<Self, RlsParamError> {
        Self::new(lambda, PAPER_ALPHA)
    }

    pub fn lambda(&self) -> f64 {
        self.lambda
    }
    pub fn theta(&self) -> &SVector<f64, N> {
        &self.theta
    }
    pub fn p(&self) -> &SMatrix<f64, N, N> {
        &self.p
    }
    pub fn updates(&self) -> u64 {
        self.updates
    }

    /// One step of eq. 7–13 with forgetting factor `lambda` (normally
    /// `self.lambda()`; 1 for extra rows of a multi-row measurement so that
    /// forgetting is applied once per epoch). Returns the a-priori error e.
    pub fn update_with_lambda(&mut self, phi: &SVector<f64, N>, y: f64, lambda: f64) -> f64 {
        let p_phi = self.p * phi;
        let denom = lambda + phi.dot(&p_phi);
        if !(denom.is_finite() && denom > 0.0 && y.is_finite()) {
            return f64::NAN;
        }
        let k = p_phi / denom;
        let e = y - phi.dot(&self.theta);
        self.theta += k * e;
        self.p = (SMatrix::<f64, N, N>::identity() - k * phi.transpose()) * self.p / lambda;
        // Keep P symmetric against round-off.
        self.p = (self.p + self.p.transpose()) * 0.5;
        self.updates += 1;
        e
    }

    /// One step of eq. 7–13; returns the a-priori error e.
    pub fn update(&mut self, phi: &SVector<f64, N>, y: f64) -> f64 {
        self.update_with_lambda(phi, y, self.lambda)
    }

    /// Several rows observed at one epoch: forgetting applied once.
    pub fn update_rows(&mut self, rows: &[(SVector<f64, N>, f64)]) {
        let n = rows.len();
        for (i, (phi, y)) in rows.iter().enumerate() {
            let lambda = if i + 1 == n { self.lambda } else { 1.0 };
            self.update_with_lambda(phi, *y, lambda);
        }
    }

    /// The filtered output y = φᵀθ̂ (eq. 13's use of the estimate).
    pub fn predict(&self, phi: &SVector<f64, N>) -> f64 {
        phi.dot(&self.theta)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Vector2;

    #[test]
    fn memory_of_paper_lambda() {
        let m = effective_memory_samples(0.94);
        assert!((m - 16.666_666).abs() < 1e-3);
        assert!(effective_memory_samples(1.0).is_infinite());
    }

    #[test]
    fn rejects_bad_parameters() {
        assert!(Rls::<2>::new(0.0, 1e10).is_err());
        assert!(Rls::<2>::new(1.1, 1e10).is_err());
        assert!(Rls::<2>::new(0.9, -1.0).is_err());
        assert!(Rls::<2>::paper(0.94).is_ok());
    }

    #[test]
    fn initial_state_is_papers() {
        let r = Rls::<3>::paper(0.94).unwrap();
        assert_eq!(r.theta(), &SVector::<f64, 3>::zeros());
        assert_eq!(r.p()[(0, 0)], 1e10);
        assert_eq!(r.p()[(0, 1)], 0.0);
    }

    #[test]
    fn lambda_one_equals_batch_least_squares() {
        // y = 2 + 0.5 t with deterministic "noise".
        let mut r = Rls::<2>::new(1.0, 1e10).unwrap();
        let mut ata = nalgebra::Matrix2::<f64>::zeros();
        let mut aty = Vector2::<f64>::zeros();
        for i in 0..50 {
            let t = i as f64 * 0.1;
            let y = 2.0 + 0.5 * t + 0.01 * ((i * 7919) % 13) as f64 - 0.06;
            let phi = Vector2::new(1.0, t);
            r.update(&phi, y);
            ata += phi * phi.transpose();
            aty += phi * y;
        }
        let batch = ata.try_inverse().unwrap() * aty;
        assert!(
            (r.theta() - batch).norm() < 1e-6,
            "{} vs {}",
            r.theta(),
            batch
        );
    }

    #[test]
    fn forgetting_tracks_a_change() {
        // Constant model that jumps from 0 to 10: λ = 0.94 forgets the old
        // level, λ = 1 averages both.
        let mut fast = Rls::<1>::paper(0.94).unwrap();
        let mut slow = Rls::<1>::paper(1.0).unwrap();
        let one = SVector::<f64, 1>::new(1.0);
        for i in 0..200 {
            let y = if i < 100 { 0.0 } else { 10.0 };
            fast.update(&one, y);
            slow.update(&one, y);
        }
        assert!((fast.theta()[0] - 10.0).abs() < 0.05);
        assert!((slow.theta()[0] - 5.0).abs() < 0.01);
    }

    #[test]
    fn non_finite_input_is_ignored() {
        let mut r = Rls::<1>::paper(0.94).unwrap();
        let one = SVector::<f64, 1>::new(1.0);
        r.update(&one, 3.0);
        assert!(r.update(&one, f64::NAN).is_nan());
        assert!((r.theta()[0] - 3.0).abs() < 1e-6);
        assert_eq!(r.updates(), 1);
    }
}
