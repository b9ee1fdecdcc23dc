//! Smoothing of surface GPS fixes with the paper's fading-memory RLS
//! (eq. 7–13).
//!
//! **Regressor choice.** The paper's ARX regressor leaves the order n and the
//! input u undefined for a position series. Here each horizontal axis (north,
//! east, in metres on a local tangent plane at the first fix) is modelled as
//! a local constant-velocity polynomial in time,
//! `y(t) = θ₀ + θ₁·(t − t_ref)`, i.e. `φ = [1, t − t_ref]`, fitted with
//! fading memory λ (0.94 by default: ≈ 17 fixes of memory, see
//! [`crate::nav::rls`]). The filtered position is `φ(t_now)ᵀθ̂`.
//!
//! A fix whose innovation exceeds `gate_m` (after the filter has settled) is
//! rejected as a glitch (multipath jump). Only when every fix has been
//! rejected for [`RESTART_AFTER_US`] (and at least
//! [`MIN_CONSECUTIVE_REJECTS`] fixes) does the filter conclude that the GPS,
//! not the filter, is right and restart on the new fixes — at 5 Hz, five
//! fixes would be a single second of multipath.

use crate::geo::{Ellipsoid, GeoPoint};
use crate::nav::rls::{Rls, PAPER_ALPHA};
use nalgebra::Vector2;

/// Fixes before the innovation gate is armed.
const SETTLE_FIXES: u64 = 3;
/// Consecutive gated fixes needed before a restart…
pub const MIN_CONSECUTIVE_REJECTS: u32 = 5;
/// …spanning at least this long (µs).
pub const RESTART_AFTER_US: u64 = 30_000_000;

#[derive(Debug, Clone)]
pub struct GpsFilter {
    ellipsoid: Ellipsoid,
    lambda: f64,
    gate_m: f64,
    origin: Option<GeoPoint>,
    t_ref_us: u64,
    north: Rls<2>,
    east: Rls<2>,
    last_time_us: u64,
    last_sigma_m: f64,
    consecutive_rejects: u32,
    first_reject_us: u64,
    rejected: u64,
    /// Distance of the latest rejected fix from the prediction (m).
    last_innovation_m: f64,
    /// Time of the first fix of the current run of accepted fixes (no
    /// rejection in between); `None` right after a rejection.
    run_since_us: Option<u64>,
}

/// What happened to one fix.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FixOutcome {
    Accepted,
    /// Innovation above the gate: treated as a glitch.
    Rejected,
    /// Too many glitches in a row: the filter restarted on this fix.
    Restarted,
}

impl GpsFilter {
    /// `lambda` in (0, 1]; `gate_m` the innovation gate (m).
    pub fn new(ellipsoid: Ellipsoid, lambda: f64, gate_m: f64) -> Self {
        let lambda = if lambda > 0.0 && lambda <= 1.0 {
            lambda
        } else {
            0.94
        };
        GpsFilter {
            ellipsoid,
            lambda,
            gate_m,
            origin: None,
            t_ref_us: 0,
            north: Rls::new(lambda, PAPER_ALPHA).expect("lambda checked"),
            east: Rls::new(lambda, PAPER_ALPHA).expect("lambda checked"),
            last_time_us: 0,
            last_sigma_m: f64::INFINITY,
            consecutive_rejects: 0,
            first_reject_us: 0,
            rejected: 0,
            last_innovation_m: 0.0,
            run_since_us: None,
        }
    }

    /// Forget everything (e.g. on diving).
    pub fn reset(&mut self) {
        *self = GpsFilter::new(self.ellipsoid, self.lambda, self.gate_m);
    }

    pub fn is_empty(&self) -> bool {
        self.origin.is_none()
    }
    pub fn fixes(&self) -> u64 {
        self.north.updates()
    }
    pub fn rejected(&self) -> u64 {
        self.rejected
    }
    /// While fixes are being rejected: how far the latest one was from the
    /// prediction (m); 0 otherwise.
    pub fn disagreement_m(&self) -> f64 {
        if self.consecutive_rejects > 0 {
            self.last_innovation_m
        } else {
            0.0
        }
    }

    /// Time of the latest accepted fix, if any.
    pub fn last_fix_us(&self) -> Option<u64> {
        self.origin.map(|_| self.last_time_us)
    }

    /// How long (µs) the current run of accepted fixes — mutually
    /// consistent, none rejected in between — has held at `time_us`;
    /// 0 when the latest fix was rejected.
    pub fn consistent_run_us(&self, time_us: u64) -> u64 {
        self.run_since_us.map_or(0, |t| time_us.saturating_sub(t))
    }

    /// True once the innovation gate is armed.
    pub fn settled(&self) -> bool {
        self.north.updates() >= SETTLE_FIXES
    }

    fn phi(&self, time_us: u64) -> Vector2<f64> {
        let dt_s = (time_us as f64 - self.t_ref_us as f64) * 1e-6;
        Vector2::new(1.0, dt_s)
    }

    /// Add one fix with its 1σ horizontal accuracy (m).
    pub fn push(&mut self, time_us: u64, p: GeoPoint, sigma_m: f64) -> FixOutcome {
        let origin = match self.origin {
            Some(o) => o,
            None => {
                self.origin = Some(p);
                self.t_ref_us = time_us;
                p
            }
        };
        let Ok((n, e)) = self.ellipsoid.local_ne_m(origin, p) else {
            self.rejected += 1;
            return FixOutcome::Rejected;
        };
        let phi = self.phi(time_us);
        if self.north.updates() >= SETTLE_FIXES {
            let dn = n - self.north.predict(&phi);
            let de = e - self.east.predict(&phi);
            if dn.hypot(de) > self.gate_m.max(4.0 * sigma_m) {
                if self.consecutive_rejects == 0 {
                    self.first_reject_us = time_us;
                }
                self.consecutive_rejects += 1;
                self.rejected += 1;
                self.last_innovation_m = dn.hypot(de);
                self.run_since_us = None;
                if self.consecutive_rejects < MIN_CONSECUTIVE_REJECTS
                    || time_us.saturating_sub(self.first_reject_us) < RESTART_AFTER_US
                {
                    return FixOutcome::Rejected;
                }
                self.reset();
                self.push(time_us, p, sigma_m);
                return FixOutcome::Restarted;
            }
        }
        self.consecutive_rejects = 0;
        self.run_since_us.get_or_insert(time_us);
        self.north.update(&phi, n);
        self.east.update(&phi, e);
        self.last_time_us = time_us;
        // Honest accuracy: GPS error is time-correlated (minutes), so
        // averaging a few fixes does not shrink it; keep the receiver's σ.
        self.last_sigma_m = sigma_m;
        FixOutcome::Accepted
    }

    /// The filtered position at the latest accepted fix, with its 1σ (m).
    pub fn position(&self) -> Option<(u64, GeoPoint, f64)> {
        self.position_at(self.last_time_us)
    }

    /// The filtered position evaluated at `time_us`.
    pub fn position_at(&self, time_us: u64) -> Option<(u64, GeoPoint, f64)> {
        let origin = self.origin?;
        let phi = self.phi(time_us);
        let n = self.north.predict(&phi);
        let e = self.east.predict(&phi);
        let p = self.ellipsoid.offset(origin, n, e).ok()?;
        Some((time_us, p, self.last_sigma_m))
    }

    /// The filtered horizontal velocity (north, east) (m/s).
    pub fn velocity_ne_m_s(&self) -> Option<(f64, f64)> {
        self.origin?;
        if self.north.updates() < 2 {
            return None;
        }
        Some((self.north.theta()[1], self.east.theta()[1]))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn track(t_s: f64) -> (f64, f64) {
        (0.5 * t_s, -0.3 * t_s) // 0.5 m/s north, 0.3 m/s west
    }

    #[test]
    fn smooths_white_noise_and_tracks_velocity() {
        let ell = Ellipsoid::WGS84;
        let o = GeoPoint::from_degrees(30.0, 120.0);
        let mut f = GpsFilter::new(ell, 0.94, 30.0);
        let mut seed = 12345u64;
        let mut noise = || {
            seed = seed
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((seed >> 11) as f64 / (1u64 << 53) as f64 - 0.5) * 3.0 // ±1.5 m
        };
        let mut raw_err = 0.0;
        let mut filt_err = 0.0;
        for i in 0..120 {
            let t = i as f64;
            let (n, e) = track(t);
            let (nn, ne) = (n + noise(), e + noise());
            let p = ell.offset(o, nn, ne).unwrap();
            assert_eq!(f.push((t * 1e6) as u64, p, 2.0), FixOutcome::Accepted);
            if i >= 40 {
                let (_, fp, _) = f.position().unwrap();
                let truth = ell.offset(o, n, e).unwrap();
                raw_err += ell.distance_m(p, truth).powi(2);
                filt_err += ell.distance_m(fp, truth).powi(2);
            }
        }
        assert!(
            filt_err < 0.5 * raw_err,
            "filtered {filt_err} raw {raw_err}"
        );
        let (vn, ve) = f.velocity_ne_m_s().unwrap();
        assert!(
            (vn - 0.5).abs() < 0.1 && (ve + 0.3).abs() < 0.1,
            "{vn} {ve}"
        );
    }

    #[test]
    fn rejects_a_50_m_jump_then_restarts_if_it_persists() {
        let ell = Ellipsoid::WGS84;
        let o = GeoPoint::from_degrees(-33.0, 151.0);
        let mut f = GpsFilter::new(ell, 0.94, 25.0);
        for i in 0..10 {
            f.push(i * 1_000_000, o, 2.0);
        }
        let jumped = ell.offset(o, 50.0, 0.0).unwrap();
        assert_eq!(f.push(10_000_000, jumped, 2.0), FixOutcome::Rejected);
        let (_, p, _) = f.position().unwrap();
        assert!(ell.distance_m(p, o) < 1.0);
        assert!((f.disagreement_m() - 50.0).abs() < 1.0);
        // A 5 Hz receiver stuck 50 m off for 10 s is still a glitch…
        for i in 0..50 {
            assert_eq!(
                f.push(10_200_000 + i * 200_000, jumped, 2.0),
                FixOutcome::Rejected
            );
        }
        // …but after 30 s of it, the GPS wins.
        let mut last = FixOutcome::Rejected;
        for i in 21..45 {
            last = f.push(i * 1_000_000, jumped, 2.0);
            if last == FixOutcome::Restarted {
                assert!(i >= 40, "restarted after {} s", i - 10);
                break;
            }
        }
        assert_eq!(last, FixOutcome::Restarted);
        assert_eq!(f.disagreement_m(), 0.0);
        let (_, p, _) = f.position().unwrap();
        assert!(ell.distance_m(p, jumped) < 1.0);
    }
}
