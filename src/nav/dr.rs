//! Dead reckoning: the paper's eq. 5 (velocity in the north–east frame with
//! scale k and misalignment β) and eq. 6 (integration on the ellipsoid), over
//! the real time between samples, with heading interpolated to each DVL
//! sample's time of validity.
//!
//! Frames: the DVL velocity is FRD (x forward, y starboard). The paper's
//! V_L (left) is −y. Eq. 5 then reads, with ψ = H + β,
//!
//! ```text
//! V_N = k ( V_F cos ψ − V_S sin ψ )
//! V_E = k ( V_F sin ψ + V_S cos ψ )
//! ```
//!
//! which is exactly linear in a1 = k cos β, a2 = k sin β:
//! `V_E = a1 u1 + a2 u2`, `V_N = −a2 u1 + a1 u2` with
//! `u1 = V_F sin H + V_S cos H` (east) and `u2 = V_F cos H − V_S sin H` (north).

use crate::geo::{wrap_pi, Ellipsoid, GeoError, GeoPoint};
use std::collections::VecDeque;

/// Paper regressors (u1 east, u2 north) of one measured FRD velocity at gyro heading H.
pub fn regressors_u(v_frd_m_s: [f64; 3], heading_rad: f64) -> (f64, f64) {
    let (s, c) = heading_rad.sin_cos();
    let (vf, vs) = (v_frd_m_s[0], v_frd_m_s[1]);
    (vf * s + vs * c, vf * c - vs * s)
}

/// Eq. 5: north/east velocity (m/s) from a measured FRD velocity, gyro heading
/// H (rad), scale factor k and misalignment β (rad).
pub fn velocity_ne_m_s(v_frd_m_s: [f64; 3], heading_rad: f64, k: f64, beta_rad: f64) -> (f64, f64) {
    let (u1, u2) = regressors_u(v_frd_m_s, heading_rad);
    let (a1, a2) = (k * beta_rad.cos(), k * beta_rad.sin());
    let ve = a1 * u1 + a2 * u2;
    let vn = -a2 * u1 + a1 * u2;
    (vn, ve)
}

/// The calibrated body (FRD) velocity of the DVL: k·R(β)·v.
pub fn calibrated_frd_m_s(v_frd_m_s: [f64; 3], k: f64, beta_rad: f64) -> [f64; 3] {
    let (s, c) = beta_rad.sin_cos();
    [
        k * (c * v_frd_m_s[0] - s * v_frd_m_s[1]),
        k * (s * v_frd_m_s[0] + c * v_frd_m_s[1]),
        k * v_frd_m_s[2],
    ]
}

/// Rotate an FRD horizontal vector into NE at heading H.
pub fn frd_to_ne(v_frd: [f64; 3], heading_rad: f64) -> (f64, f64) {
    let (s, c) = heading_rad.sin_cos();
    (c * v_frd[0] - s * v_frd[1], s * v_frd[0] + c * v_frd[1])
}

/// Rotate an NE vector into FRD (horizontal) at heading H.
pub fn ne_to_frd(n: f64, e: f64, heading_rad: f64) -> (f64, f64) {
    let (s, c) = heading_rad.sin_cos();
    (c * n + s * e, -s * n + c * e)
}

/// Velocity the DVL sees because it sits at `lever_frd_m` from the reference
/// point while the vehicle yaws at `yaw_rate_rad_s`: ω × r with ω = (0, 0, r).
pub fn lever_arm_velocity_frd(lever_frd_m: [f64; 3], yaw_rate_rad_s: f64) -> [f64; 3] {
    [
        -yaw_rate_rad_s * lever_frd_m[1],
        yaw_rate_rad_s * lever_frd_m[0],
        0.0,
    ]
}

/// A heading at some time, from interpolation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HeadingAt {
    pub heading_rad: f64,
    /// Yaw rate (rad/s) from the neighbouring samples, 0 if unknown.
    pub yaw_rate_rad_s: f64,
}

/// A short history of heading samples, interpolated (shortest arc) to a DVL
/// sample's time of validity.
#[derive(Debug, Clone)]
pub struct HeadingBuffer {
    samples: VecDeque<(u64, f64)>,
    capacity: usize,
    max_age_us: u64,
}

impl HeadingBuffer {
    pub fn new(capacity: usize, max_age_us: u64) -> Self {
        HeadingBuffer {
            samples: VecDeque::with_capacity(capacity.max(2)),
            capacity: capacity.max(2),
            max_age_us,
        }
    }

    /// Add a heading (rad, any range). Out-of-order samples are dropped.
    pub fn push(&mut self, time_us: u64, heading_rad: f64) -> bool {
        if !heading_rad.is_finite() {
            return false;
        }
        if let Some(&(t_last, _)) = self.samples.back() {
            if time_us < t_last {
                return false;
            }
            if time_us == t_last {
                self.samples.pop_back();
            }
        }
        if self.samples.len() == self.capacity {
            self.samples.pop_front();
        }
        self.samples.push_back((time_us, wrap_pi(heading_rad)));
        true
    }

    pub fn latest(&self) -> Option<(u64, f64)> {
        self.samples.back().copied()
    }

    pub fn clear(&mut self) {
        self.samples.clear();
    }

    /// The times of the samples strictly between `after_us` and `before_us`.
    pub fn times_between(&self, after_us: u64, before_us: u64) -> impl Iterator<Item = u64> + '_ {
        let from = self.samples.partition_point(|&(t, _)| t <= after_us);
        self.samples
            .range(from..)
            .map(|&(t, _)| t)
            .take_while(move |&t| t < before_us)
    }

    /// Heading at `time_us`: interpolated between the two samples that
    /// bracket it; the nearest sample when `time_us` is outside the history
    /// but within `max_age`; `None` otherwise.
    pub fn at(&self, time_us: u64) -> Option<HeadingAt> {
        let n = self.samples.len();
        if n == 0 {
            return None;
        }
        let idx = self.samples.partition_point(|&(t, _)| t <= time_us);
        let rate = |i: usize, j: usize| -> f64 {
            let (t0, h0) = self.samples[i];
            let (t1, h1) = self.samples[j];
            if t1 > t0 {
                wrap_pi(h1 - h0) / ((t1 - t0) as f64 * 1e-6)
            } else {
                0.0
            }
        };
        if idx == 0 {
            let (t0, h0) = self.samples[0];
            if t0 - time_us > self.max_age_us {
                return None;
            }
            let r = if n > 1 { rate(0, 1) } else { 0.0 };
            return Some(HeadingAt {
                heading_rad: h0,
                yaw_rate_rad_s: r,
            });
        }
        if idx == n {
            let (t1, h1) = self.samples[n - 1];
            if time_us - t1 > self.max_age_us {
                return None;
            }
            let r = if n > 1 { rate(n - 2, n - 1) } else { 0.0 };
            return Some(HeadingAt {
                heading_rad: h1,
                yaw_rate_rad_s: r,
            });
        }
        let (t0, h0) = self.samples[idx - 1];
        let (t1, h1) = self.samples[idx];
        if t1 - t0 > 2 * self.max_age_us {
            // A hole in the heading stream: refuse to bridge it.
            return None;
        }
        let f = (time_us - t0) as f64 / (t1 - t0) as f64;
        Some(HeadingAt {
            heading_rad: wrap_pi(h0 + f * wrap_pi(h1 - h0)),
            yaw_rate_rad_s: rate(idx - 1, idx),
        })
    }
}

/// Uncertainty model inputs for one step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepNoise {
    /// 1σ white velocity noise per axis (m/s).
    pub velocity_sigma_m_s: f64,
    /// 1σ of k relative to k.
    pub k_rel_sigma: f64,
    /// 1σ of β (rad).
    pub beta_sigma_rad: f64,
}

/// Dead-reckoning state since the last origin reset.
#[derive(Debug, Clone, PartialEq)]
pub struct DeadReckoner {
    ellipsoid: Ellipsoid,
    position: GeoPoint,
    /// Net NE displacement since the origin (m), from the integrated velocity.
    net_ne_m: (f64, f64),
    distance_m: f64,
    /// Variance per axis (m²) of the origin fix.
    origin_var_m2: f64,
    /// Accumulated white-noise position variance per axis (m²).
    random_walk_var_m2: f64,
    /// Linear growth while the velocity was not measured (m).
    lost_lock_sigma_m: f64,
    /// Fraction of distance travelled kept as unmodelled error (1σ).
    unmodelled_fraction: f64,
}

impl DeadReckoner {
    pub fn new(
        ellipsoid: Ellipsoid,
        origin: GeoPoint,
        origin_sigma_m: f64,
        unmodelled_fraction: f64,
    ) -> Self {
        DeadReckoner {
            ellipsoid,
            position: origin,
            net_ne_m: (0.0, 0.0),
            distance_m: 0.0,
            origin_var_m2: origin_sigma_m * origin_sigma_m,
            random_walk_var_m2: 0.0,
            lost_lock_sigma_m: 0.0,
            unmodelled_fraction,
        }
    }

    pub fn position(&self) -> GeoPoint {
        self.position
    }
    pub fn distance_m(&self) -> f64 {
        self.distance_m
    }
    pub fn net_ne_m(&self) -> (f64, f64) {
        self.net_ne_m
    }

    /// Integrate a north/east velocity (m/s) over `dt_s` (eq. 6 on the
    /// ellipsoid, curvature at the step's mid-latitude).
    pub fn step(
        &mut self,
        vn_m_s: f64,
        ve_m_s: f64,
        dt_s: f64,
        noise: StepNoise,
    ) -> Result<(), GeoError> {
        if !(vn_m_s.is_finite() && ve_m_s.is_finite() && dt_s.is_finite() && dt_s >= 0.0) {
            return Err(GeoError::NonFinite {
                what: "dead-reckoning step",
            });
        }
        let (dn, de) = (vn_m_s * dt_s, ve_m_s * dt_s);
        self.position = self.ellipsoid.offset(self.position, dn, de)?;
        self.net_ne_m.0 += dn;
        self.net_ne_m.1 += de;
        self.distance_m += dn.hypot(de);
        self.random_walk_var_m2 += (noise.velocity_sigma_m_s * dt_s).powi(2);
        Ok(())
    }

    /// Grow the uncertainty for `dt_s` of velocity not measured (bottom lock
    /// lost, or a bridged gap), as if the vehicle moved at `speed_m_s` in an
    /// unknown direction. The position does not move: the caller coasts it
    /// with [`DeadReckoner::step`] first when it should.
    pub fn grow_unmeasured_sigma(&mut self, dt_s: f64, speed_m_s: f64) {
        if dt_s.is_finite() && dt_s > 0.0 && speed_m_s.is_finite() {
            self.lost_lock_sigma_m += speed_m_s.abs() * dt_s;
        }
    }

    /// Move the solution onto a fix (used while surfaced with a good fix).
    pub fn slave_to(&mut self, p: GeoPoint, sigma_m: f64) {
        self.position = p;
        self.origin_var_m2 = sigma_m * sigma_m;
        self.random_walk_var_m2 = 0.0;
        self.lost_lock_sigma_m = 0.0;
        self.net_ne_m = (0.0, 0.0);
    }

    /// Honest 1σ horizontal uncertainty per axis (m): origin fix, white
    /// velocity noise, the k and β uncertainty acting on the net displacement
    /// (a k error scales it, a β error rotates it), an unmodelled fraction of
    /// distance travelled, and growth while the velocity was not measured.
    pub fn sigma_m(&self, noise: StepNoise) -> f64 {
        let net = self.net_ne_m.0.hypot(self.net_ne_m.1);
        let cal_var = 0.5 * (noise.k_rel_sigma.powi(2) + noise.beta_sigma_rad.powi(2)) * net * net;
        let unmodelled = (self.unmodelled_fraction * self.distance_m).powi(2);
        (self.origin_var_m2
            + self.random_walk_var_m2
            + cal_var
            + unmodelled
            + self.lost_lock_sigma_m.powi(2))
        .sqrt()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::PI;

    fn close(a: f64, b: f64, tol: f64) -> bool {
        (a - b).abs() <= tol
    }

    #[test]
    fn eq5_identity_cases() {
        // GIVEN k = 1, β = 0, H = 0: V_N = V_F and V_E = V_S (= −V_L).
        let (vn, ve) = velocity_ne_m_s([1.0, 0.5, 0.0], 0.0, 1.0, 0.0);
        assert!(close(vn, 1.0, 1e-12) && close(ve, 0.5, 1e-12));
        // Facing east, forward is east and starboard is south.
        let (vn, ve) = velocity_ne_m_s([1.0, 0.5, 0.0], PI / 2.0, 1.0, 0.0);
        assert!(close(vn, -0.5, 1e-12) && close(ve, 1.0, 1e-12));
    }

    #[test]
    fn eq5_matches_paper_matrix_form() {
        // The paper's matrix with V_L = −V_S, swept over headings and β.
        for hi in 0..36 {
            for bi in -5..=5 {
                let h = hi as f64 * 10f64.to_radians();
                let b = bi as f64 * 4f64.to_radians();
                let k = 1.03;
                let (vf, vs) = (1.2, -0.3);
                let vl = -vs;
                let x = h.sin() * vf - h.cos() * vl;
                let y = h.cos() * vf + h.sin() * vl;
                let ve = k * (b.cos() * x + b.sin() * y);
                let vn = k * (-b.sin() * x + b.cos() * y);
                let (n2, e2) = velocity_ne_m_s([vf, vs, 0.0], h, k, b);
                assert!(close(vn, n2, 1e-12) && close(ve, e2, 1e-12));
                // β acts exactly as a heading offset.
                let (n3, e3) = velocity_ne_m_s([vf, vs, 0.0], h + b, k, 0.0);
                assert!(close(n3, n2, 1e-12) && close(e3, e2, 1e-12));
                // And as a body rotation k·R(β)·v followed by R(H).
                let (n4, e4) = frd_to_ne(calibrated_frd_m_s([vf, vs, 0.0], k, b), h);
                assert!(close(n4, n2, 1e-12) && close(e4, e2, 1e-12));
            }
        }
    }

    #[test]
    fn ne_frd_round_trip() {
        let (f, s) = ne_to_frd(3.0, -4.0, 1.1);
        let (n, e) = frd_to_ne([f, s, 0.0], 1.1);
        assert!(close(n, 3.0, 1e-12) && close(e, -4.0, 1e-12));
    }

    #[test]
    fn heading_interpolates_across_north() {
        let mut b = HeadingBuffer::new(16, 500_000);
        b.push(0, 359f64.to_radians());
        b.push(100_000, 1f64.to_radians());
        let h = b.at(50_000).unwrap();
        assert!(
            close(wrap_pi(h.heading_rad), 0.0, 1e-9),
            "{}",
            h.heading_rad
        );
        // 2° in 0.1 s = 20°/s clockwise.
        assert!(close(h.yaw_rate_rad_s.to_degrees(), 20.0, 1e-6));
        let h = b.at(75_000).unwrap();
        assert!(close(h.heading_rad.to_degrees(), 0.5, 1e-9));
    }

    #[test]
    fn heading_not_taken_when_stale_or_bridging_a_hole() {
        let mut b = HeadingBuffer::new(16, 200_000);
        assert!(b.at(0).is_none());
        b.push(1_000_000, 0.5);
        assert!(b.at(1_100_000).is_some());
        assert!(b.at(1_300_000).is_none());
        assert!(b.at(700_000).is_none());
        b.push(2_000_000, 0.6);
        assert!(b.at(1_500_000).is_none(), "0.8 s hole must not be bridged");
        assert!(!b.push(1_900_000, 0.1), "out of order is dropped");
    }

    #[test]
    fn lever_arm_velocity_of_a_turning_vehicle() {
        // DVL 1 m forward, vehicle yawing clockwise at 0.1 rad/s: the DVL
        // moves to starboard at 0.1 m/s.
        let v = lever_arm_velocity_frd([1.0, 0.0, 0.0], 0.1);
        assert!(close(v[0], 0.0, 1e-12) && close(v[1], 0.1, 1e-12));
        // DVL 0.5 m to starboard: it moves backwards.
        let v = lever_arm_velocity_frd([0.0, 0.5, 0.0], 0.1);
        assert!(close(v[0], -0.05, 1e-12));
    }

    #[test]
    fn integrates_a_straight_run_on_the_ellipsoid() {
        let ell = Ellipsoid::WGS84;
        let o = GeoPoint::from_degrees(45.0, 10.0);
        let mut dr = DeadReckoner::new(ell, o, 0.0, 0.0);
        let noise = StepNoise {
            velocity_sigma_m_s: 0.0,
            k_rel_sigma: 0.0,
            beta_sigma_rad: 0.0,
        };
        // 1 m/s north-east for 1000 s in uneven steps.
        let (vn, ve) = (1.0 / 2f64.sqrt(), 1.0 / 2f64.sqrt());
        let mut t = 0.0;
        let mut i = 0;
        while t < 1000.0 {
            let dt: f64 = if i % 3 == 0 { 0.07 } else { 0.21 };
            let dt = dt.min(1000.0 - t);
            dr.step(vn, ve, dt, noise).unwrap();
            t += dt;
            i += 1;
        }
        // Reference: the same constant-azimuth (rhumb) track built from 1 m
        // geodesic steps (Karney's direct problem, independent of eq. 6).
        let mut expected = o;
        for _ in 0..1000 {
            expected = ell.direct(expected, 45.0, 1.0);
        }
        let err = ell.distance_m(dr.position(), expected);
        assert!(err < 0.005, "error {err} m");
        // North-only: the meridian is a geodesic.
        let mut dr = DeadReckoner::new(ell, o, 0.0, 0.0);
        for _ in 0..500 {
            dr.step(2.0, 0.0, 0.5, noise).unwrap();
        }
        let err = ell.distance_m(dr.position(), ell.direct(o, 0.0, 500.0));
        assert!(err < 1e-4, "meridian error {err} m");
        assert!(close(dr.distance_m(), 500.0, 1e-6));
    }

    #[test]
    fn sigma_grows_with_distance_and_calibration_uncertainty() {
        let ell = Ellipsoid::WGS84;
        let o = GeoPoint::from_degrees(10.0, 10.0);
        let mut dr = DeadReckoner::new(ell, o, 1.0, 0.001);
        let good = StepNoise {
            velocity_sigma_m_s: 0.01,
            k_rel_sigma: 0.001,
            beta_sigma_rad: 0.001,
        };
        let poor = StepNoise {
            k_rel_sigma: 0.03,
            beta_sigma_rad: 0.03,
            ..good
        };
        let s0 = dr.sigma_m(good);
        assert!(close(s0, 1.0, 1e-9));
        for _ in 0..1000 {
            dr.step(1.0, 0.0, 1.0, good).unwrap();
        }
        let s_good = dr.sigma_m(good);
        let s_poor = dr.sigma_m(poor);
        assert!(
            s_good > s0 && s_poor > 10.0 * s_good.min(3.0),
            "{s_good} {s_poor}"
        );
        dr.grow_unmeasured_sigma(10.0, 1.0);
        assert!(dr.sigma_m(good) > s_good + 5.0);
    }

    #[test]
    fn near_pole_is_an_error_not_nan() {
        let ell = Ellipsoid::WGS84;
        let mut dr = DeadReckoner::new(ell, GeoPoint::from_degrees(89.995, 0.0), 0.0, 0.0);
        let noise = StepNoise {
            velocity_sigma_m_s: 0.0,
            k_rel_sigma: 0.0,
            beta_sigma_rad: 0.0,
        };
        assert!(dr.step(1.0, 1.0, 1.0, noise).is_err());
        assert!(dr.step(f64::NAN, 1.0, 1.0, noise).is_err());
    }
}
