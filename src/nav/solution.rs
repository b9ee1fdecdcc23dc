//! Solution assembly: the σ model's per-step noise (velocity white noise,
//! k and β uncertainty) and the [`NavSolution`] built after each DVL
//! sample — position, calibrated velocities (NaN when the step's velocity
//! was unusable), the step's FRD displacement for VISION_POSITION_DELTA,
//! and the honest 1σ position and velocity uncertainty.

use crate::geo::{wrap_360, wrap_pi, Ellipsoid, GeoPoint};
use crate::nav::dr::{ne_to_frd, HeadingAt, StepNoise};
use crate::nav::dvl_aid::PrevDvl;
use crate::nav::navigator::{NavEvent, Navigator};
use crate::nav::warning::NavWarning;
use crate::nav::SurfaceState;
use serde::{Deserialize, Serialize};

/// A move below this is never a jump, whatever σ says (m): GPS-slaved
/// solutions at the surface have σ near the receiver's accuracy.
pub const JUMP_FLOOR_M: f64 = 0.5;

/// A bridged correction being blended into the published position
/// (`[nav] bridge_blend_s`): the published position is the dead reckoner's
/// plus `offset_ne_m`, shrinking linearly to zero over `duration_s` from
/// `start_us`, and its σ covers the offset still applied. The calibration
/// integrals and the dead reckoner itself took the bridge at once.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct Blend {
    /// Coasted position − bridged position at `start_us`, (north, east) (m).
    pub(super) offset_ne_m: (f64, f64),
    pub(super) start_us: u64,
    pub(super) duration_s: f64,
}

impl Blend {
    /// The offset still applied at `t` (north, east) (m).
    pub(super) fn offset_at(&self, t: u64) -> (f64, f64) {
        let elapsed_s = t.saturating_sub(self.start_us) as f64 * 1e-6;
        let left = (1.0 - elapsed_s / self.duration_s).clamp(0.0, 1.0);
        (self.offset_ne_m.0 * left, self.offset_ne_m.1 * left)
    }
}

/// The dead-reckoned solution after one DVL step.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct NavSolution {
    /// Time of validity of the solution (µs, injected clock).
    pub time_us: u64,
    pub lat_deg: f64,
    pub lon_deg: f64,
    /// Depth (m, positive down) when known.
    pub depth_m: Option<f64>,
    /// Position relative to the current DR origin, NED (m); down = depth.
    pub position_ned_m: [f64; 3],
    pub origin_lat_deg: f64,
    pub origin_lon_deg: f64,
    /// Altitude (m, MSL) of the GPS fix the DR origin was set from
    /// (GPS_RAW_INT `alt`); `None` for an origin set by hand.
    pub origin_alt_m: Option<f64>,
    /// Calibrated velocity over ground, NED (m/s).
    pub velocity_ned_m_s: [f64; 3],
    /// Calibrated velocity over ground in the vehicle's *heading frame*
    /// (m/s): forward and starboard both horizontal, down — the levelled
    /// body frame (`nav::level`), not the tilted body frame. The outputs
    /// labelled body-frame rotate it back by [`Self::level_attitude_deg`]
    /// (`link::outbound::body_frd_m_s`).
    pub velocity_frd_m_s: [f64; 3],
    /// Displacement integrated by this step in the heading frame (m,
    /// horizontal only). After a bridged gap it spans the whole gap.
    pub delta_position_frd_m: [f64; 3],
    /// Time spanned by `delta_position_frd_m` (µs): the time since the
    /// previous valid DVL sample (or the last reset) for a valid step.
    pub delta_time_us: u64,
    /// Change of heading since the previous solution (rad).
    pub delta_yaw_rad: f64,
    /// True heading of the vehicle (deg).
    pub heading_deg: f64,
    pub roll_deg: Option<f64>,
    pub pitch_deg: Option<f64>,
    /// Roll and pitch (deg) that levelled this step's DVL velocity into
    /// the heading frame of `velocity_frd_m_s`; `None` when it was taken as
    /// level (`attitude_source = "level"`, or `"auto"` with no attitude):
    /// `velocity_frd_m_s` is then the body-frame velocity as measured
    /// (calibrated), whatever `roll_deg`/`pitch_deg` say.
    #[serde(default)]
    pub level_attitude_deg: Option<[f64; 2]>,
    /// Honest 1σ horizontal position uncertainty (m), per axis.
    pub horizontal_sigma_m: f64,
    /// 1σ velocity uncertainty (m/s), per axis.
    pub velocity_sigma_m_s: f64,
    /// True when this step's DVL velocity was usable: bottom lock reported,
    /// finite and plausible (≤ `max_speed_m_s`), with a heading at its time
    /// of validity. False otherwise: the velocities are NaN, the position
    /// coasts on the last usable velocity for at most `coast_max_s`, then
    /// holds, and the uncertainty grows. (Carried as `bottom_lock` in the
    /// RECKON_NAV_STATUS message and the replay CSV.)
    pub velocity_valid: bool,
    /// Bumped on every origin reset (wraps at 256).
    pub reset_counter: u8,
    pub surface_state: SurfaceState,
    /// Distance travelled since the last origin reset (m).
    pub distance_since_reset_m: f64,
    /// Calibration in use.
    pub k: f64,
    pub beta_deg: f64,
}

/// What propagating a solution to a later time needs of the navigator: its
/// σ model's parameters, the calibration's uncertainty and the coast limit
/// ([`Navigator::propagation`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Propagation {
    pub ellipsoid: Ellipsoid,
    /// σ_k / k of the calibration in use.
    pub k_rel_sigma: f64,
    /// σ_β of the calibration in use (rad).
    pub beta_sigma_rad: f64,
    /// `nav.unmodelled_error_fraction`.
    pub unmodelled_error_fraction: f64,
    /// `nav.lost_lock_speed_m_s`: σ growth while no velocity moves the position.
    pub lost_lock_speed_m_s: f64,
    /// The position is never advanced over more than this (s): the
    /// `lost_lock_policy`'s coast limit.
    pub coast_limit_s: f64,
}

impl NavSolution {
    /// This solution propagated to `time_us` (≥ its own time; an earlier
    /// time gives it unchanged) over the real elapsed time, by the
    /// navigator's own growth model:
    /// * with a usable velocity, the position advances by the calibrated
    ///   NED velocity over the elapsed time, but over at most
    ///   `coast_limit_s`; σ² grows as a dead-reckoning step of that length
    ///   would grow it (white velocity noise, the k/β uncertainty on the net
    ///   displacement, the unmodelled fraction of the distance), the rest of
    ///   the time at `lost_lock_speed_m_s`;
    /// * without one (`velocity_valid = false`) the position holds and σ
    ///   grows at `lost_lock_speed_m_s`, as [`Navigator::held_solution`]:
    ///   no velocity is made up (the velocities stay NaN).
    ///
    /// σ never shrinks. The step fields (`delta_*`) are zero: nothing was
    /// integrated. Pure: no clock is read.
    pub fn propagated(&self, time_us: u64, p: &Propagation) -> NavSolution {
        let mut s = *self;
        if time_us <= self.time_us {
            return s;
        }
        let dt_s = (time_us - self.time_us) as f64 * 1e-6;
        s.time_us = time_us;
        s.delta_position_frd_m = [0.0; 3];
        s.delta_time_us = 0;
        s.delta_yaw_rad = 0.0;
        let [vn, ve, _] = self.velocity_ned_m_s;
        let grow_lost = |sigma_m: f64, t_s: f64| sigma_m + p.lost_lock_speed_m_s.abs() * t_s;
        if !(self.velocity_valid && vn.is_finite() && ve.is_finite()) {
            s.horizontal_sigma_m = grow_lost(self.horizontal_sigma_m, dt_s);
            return s;
        }
        let adv_s = dt_s.min(p.coast_limit_s.max(0.0));
        let (dn, de) = (vn * adv_s, ve * adv_s);
        let from = GeoPoint::from_degrees(self.lat_deg, self.lon_deg);
        let Ok(to) = p.ellipsoid.offset(from, dn, de) else {
            s.horizontal_sigma_m = grow_lost(self.horizontal_sigma_m, dt_s);
            return s;
        };
        s.lat_deg = to.lat_deg();
        s.lon_deg = to.lon_deg();
        s.position_ned_m[0] += dn;
        s.position_ned_m[1] += de;
        let d_m = dn.hypot(de);
        s.distance_since_reset_m += d_m;
        // The σ model of `DeadReckoner::sigma_m`, one step of `adv_s`: the
        // white part of the velocity σ (the solution's σ less the k/β part
        // on the speed), the k/β uncertainty on the net displacement (an
        // upper bound: as if this step moved straight away from the
        // origin), the unmodelled fraction of the distance.
        let cal_rel2 = p.k_rel_sigma.powi(2) + p.beta_sigma_rad.powi(2);
        let speed = vn.hypot(ve);
        let white2 = (self.velocity_sigma_m_s.powi(2) - speed * speed * cal_rel2).max(0.0);
        let net = self.position_ned_m[0].hypot(self.position_ned_m[1]);
        let net = if net.is_finite() { net } else { 0.0 };
        let dist = self.distance_since_reset_m.max(0.0);
        let f = p.unmodelled_error_fraction;
        let grow2 = white2 * adv_s * adv_s
            + 0.5 * cal_rel2 * ((net + d_m).powi(2) - net * net)
            + f * f * ((dist + d_m).powi(2) - dist * dist);
        let sigma = (self.horizontal_sigma_m.powi(2) + grow2.max(0.0)).sqrt();
        s.horizontal_sigma_m = grow_lost(sigma, dt_s - adv_s);
        s
    }
}

/// What one DVL sample did, handed from `dvl_aid` to the solution assembly.
pub(super) struct DvlStep {
    /// Time of validity (µs).
    pub(super) time_us: u64,
    /// Heading interpolated to the time of validity, if any.
    pub(super) heading: Option<HeadingAt>,
    /// Roll/pitch that levelled the step (None when taken as level or
    /// without attitude).
    pub(super) attitude: Option<crate::nav::level::Attitude>,
    /// The measured DVL velocity, FRD (m/s), usable or not.
    pub(super) velocity_frd_m_s: [f64; 3],
    /// The step's rotated velocity when it was usable.
    pub(super) current: Option<PrevDvl>,
    /// Displacement integrated by this step, (north, east) (m).
    pub(super) step_ne_m: (f64, f64),
    /// Time spanned by `step_ne_m` (s).
    pub(super) step_dt_s: f64,
    /// The part of the move since the previous solution a dead-reckoning
    /// step explains, (north, east) (m): `step_ne_m`, except after a gap,
    /// where only the current velocity over the time since the previous
    /// solution does.
    pub(super) explained_ne_m: (f64, f64),
    /// White velocity noise of this sample (m/s, 1σ): fom or the default.
    pub(super) white_sigma_m_s: f64,
    pub(super) noise: StepNoise,
}

impl Navigator {
    /// The parameters [`NavSolution::propagated`] needs: the σ model's and
    /// the calibration in use.
    pub fn propagation(&self) -> Propagation {
        Propagation {
            ellipsoid: self.ell,
            k_rel_sigma: self.cal.k_sigma / self.cal.k,
            beta_sigma_rad: self.cal.beta_sigma_deg.to_radians(),
            unmodelled_error_fraction: self.cfg.unmodelled_error_fraction,
            lost_lock_speed_m_s: self.cfg.lost_lock_speed_m_s,
            coast_limit_s: self.cfg.lost_lock_policy.coast_limit_s(&self.cfg),
        }
    }

    /// Per-step noise of the σ model with velocity white noise
    /// `velocity_sigma_m_s` and the calibration in use.
    pub(super) fn step_noise(&self, velocity_sigma_m_s: f64) -> StepNoise {
        StepNoise {
            velocity_sigma_m_s,
            k_rel_sigma: self.cal.k_sigma / self.cal.k,
            beta_sigma_rad: self.cal.beta_sigma_deg.to_radians(),
        }
    }

    /// Build the solution after a DVL step (when an origin exists), keep it
    /// and emit it.
    pub(super) fn emit_solution(&mut self, step: &DvlStep, ev: &mut Vec<NavEvent>) {
        let (Some(dr), Some(origin)) = (self.dr.as_ref(), self.origin) else {
            return;
        };
        let heading_rad = step
            .heading
            .map(|h| h.heading_rad)
            .or_else(|| self.headings.latest().map(|(_, h)| h))
            .unwrap_or(0.0);
        let mut sigma_m = dr.sigma_m(step.noise).hypot(0.5 * self.gps_disagreement_m);
        let mut pos = dr.position();
        if let Some(b) = self.blend {
            let (on, oe) = b.offset_at(step.time_us);
            match self.ell.offset(pos, on, oe) {
                Ok(p) if on != 0.0 || oe != 0.0 => {
                    pos = p;
                    sigma_m = sigma_m.hypot(on.hypot(oe));
                }
                _ => self.blend = None,
            }
        }
        let (pn, pe) = self
            .ell
            .local_ne_m(origin, pos)
            .unwrap_or((f64::NAN, f64::NAN));
        let (vel_ne, vel_frd) = self.calibrated_velocities(step, heading_rad);
        let (df, ds) = ne_to_frd(step.step_ne_m.0, step.step_ne_m.1, heading_rad);
        let delta_yaw_rad = match self.last_solution {
            Some(s) => wrap_pi(heading_rad - s.heading_deg.to_radians()),
            None => 0.0,
        };
        let distance_since_reset_m = dr.distance_m();
        self.check_jump(step, pos, sigma_m, ev);
        let sol = NavSolution {
            time_us: step.time_us,
            lat_deg: pos.lat_deg(),
            lon_deg: pos.lon_deg(),
            depth_m: self.depth_m,
            position_ned_m: [pn, pe, self.depth_m.unwrap_or(0.0)],
            origin_lat_deg: origin.lat_deg(),
            origin_lon_deg: origin.lon_deg(),
            origin_alt_m: self.origin_alt_m,
            velocity_ned_m_s: vel_ne,
            velocity_frd_m_s: vel_frd,
            delta_position_frd_m: [df, ds, 0.0],
            delta_time_us: (step.step_dt_s * 1e6).round() as u64,
            delta_yaw_rad,
            heading_deg: wrap_360(heading_rad.to_degrees()),
            roll_deg: step
                .attitude
                .map(|a| a.roll_rad.to_degrees())
                .or(self.roll_pitch_deg.0),
            pitch_deg: step
                .attitude
                .map(|a| a.pitch_rad.to_degrees())
                .or(self.roll_pitch_deg.1),
            level_attitude_deg: step
                .attitude
                .map(|a| [a.roll_rad.to_degrees(), a.pitch_rad.to_degrees()]),
            horizontal_sigma_m: sigma_m,
            velocity_sigma_m_s: self.velocity_sigma_m_s(step),
            velocity_valid: step.current.is_some(),
            reset_counter: self.reset_counter,
            surface_state: self.surf.state(),
            distance_since_reset_m,
            k: self.cal.k,
            beta_deg: self.cal.beta_deg,
        };
        self.last_solution = Some(sol);
        ev.push(NavEvent::Solution(sol));
    }

    /// Every discontinuity bumps the reset counter: when the position moved
    /// since the previous solution by more than the new σ beyond what the
    /// step explains (a bridged gap, the GPS filter pulling the position,
    /// an origin reset not already counted), `reset_counter` is bumped and
    /// the jump announced. An origin reset has bumped it already.
    fn check_jump(
        &mut self,
        step: &DvlStep,
        pos: crate::geo::GeoPoint,
        sigma_m: f64,
        ev: &mut Vec<NavEvent>,
    ) {
        let Some(prev) = self.last_solution else {
            return;
        };
        if prev.reset_counter != self.reset_counter {
            return;
        }
        let from = crate::geo::GeoPoint::from_degrees(prev.lat_deg, prev.lon_deg);
        let Ok((dn, de)) = self.ell.local_ne_m(from, pos) else {
            return;
        };
        let jump_m = (dn - step.explained_ne_m.0).hypot(de - step.explained_ne_m.1);
        if jump_m.is_finite() && jump_m > sigma_m.max(JUMP_FLOOR_M) {
            self.reset_counter = self.reset_counter.wrapping_add(1);
            ev.push(NavEvent::Warning {
                time_us: step.time_us,
                warning: NavWarning::PositionJump {
                    distance_m: jump_m,
                    sigma_m,
                    reset_counter: self.reset_counter,
                },
            });
        }
    }

    /// Calibrated velocity over ground (NED, FRD; m/s), NaN when the step's
    /// velocity was unusable: no velocity is ever made up.
    fn calibrated_velocities(&self, step: &DvlStep, heading_rad: f64) -> ([f64; 3], [f64; 3]) {
        match step.current {
            Some(c) => {
                let (vn, ve) = self.calibrated_ne(c.u_ne, c.lever_ne);
                let (vf, vs) = ne_to_frd(vn, ve, heading_rad);
                // The levelled down velocity (roll/pitch applied), scaled by k.
                let vd = self.cal.k * c.v_level_frd_m_s[2];
                ([vn, ve, vd], [vf, vs, vd])
            }
            None => ([f64::NAN; 3], [f64::NAN; 3]),
        }
    }

    /// 1σ velocity uncertainty: white noise, plus the k and β uncertainty
    /// acting on the calibrated horizontal speed.
    fn velocity_sigma_m_s(&self, step: &DvlStep) -> f64 {
        let v = step.velocity_frd_m_s;
        let speed_cal = self.cal.k * v[0].hypot(v[1]);
        (step.white_sigma_m_s.powi(2)
            + (speed_cal * step.noise.k_rel_sigma).powi(2)
            + (speed_cal * step.noise.beta_sigma_rad).powi(2))
        .sqrt()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::nav::{LostLockPolicy, NavConfig};
    use crate::sample::{DvlSample, HeadingSample, Input};

    /// A navigator with an origin, fed `n` samples of a vehicle heading
    /// east at 1.5 m/s with DVL every `period_us`, k and β uncertain.
    fn moving(cfg: NavConfig, n: u64, period_us: u64) -> (Navigator, Vec<NavSolution>) {
        let mut nav = Navigator::new(cfg).unwrap();
        nav.set_calibration(crate::nav::CalibrationState {
            k: 1.02,
            beta_deg: 1.5,
            k_sigma: 0.004,
            beta_sigma_deg: 0.3,
            baselines: 2,
        });
        nav.set_origin(0, -36.8, 174.7, 1.0);
        let mut sols = Vec::new();
        for i in 0..n {
            let t = 1_000_000 + i * period_us;
            nav.push(&Input::Heading(HeadingSample {
                time_us: t,
                heading_deg: 90.0,
                roll_deg: None,
                pitch_deg: None,
                valid: true,
            }));
            nav.push(&Input::Dvl(DvlSample {
                time_us: t,
                velocity_frd_m_s: [1.5, 0.0, 0.0],
                valid: true,
                fom_m_s: Some(0.02),
                covariance_frd: None,
                altitude_m: Some(8.0),
                device_time_of_validity_us: None,
            }));
            sols.extend(nav.solution().copied().filter(|s| s.time_us == t));
        }
        (nav, sols)
    }

    fn ne_between(a: &NavSolution, b: &NavSolution) -> (f64, f64) {
        Ellipsoid::WGS84
            .local_ne_m(
                GeoPoint::from_degrees(a.lat_deg, a.lon_deg),
                GeoPoint::from_degrees(b.lat_deg, b.lon_deg),
            )
            .unwrap()
    }

    #[test]
    fn propagation_matches_the_navigators_next_step_and_never_shrinks_sigma() {
        let (nav, sols) = moving(NavConfig::default(), 60, 300_000);
        let p = nav.propagation();
        assert!(p.k_rel_sigma > 0.0 && p.beta_sigma_rad > 0.0);
        for w in sols.windows(2).skip(5) {
            let (a, b) = (w[0], w[1]);
            let prop = a.propagated(b.time_us, &p);
            assert_eq!(prop.time_us, b.time_us);
            // The navigator integrated the same constant velocity.
            let (dn, de) = ne_between(&prop, &b);
            assert!(dn.hypot(de) < 1e-6, "{dn} {de}");
            assert!((prop.distance_since_reset_m - b.distance_since_reset_m).abs() < 1e-6);
            // σ: at least the navigator's own, and the same growth within 1 %.
            let (grow_nav, grow_prop) = (
                b.horizontal_sigma_m - a.horizontal_sigma_m,
                prop.horizontal_sigma_m - a.horizontal_sigma_m,
            );
            assert!(grow_nav > 0.0);
            assert!(
                grow_prop >= grow_nav - 1e-12 && grow_prop <= 1.01 * grow_nav + 1e-9,
                "σ growth {grow_prop} vs the navigator's {grow_nav}"
            );
            assert_eq!(prop.velocity_ned_m_s, a.velocity_ned_m_s);
            assert!(prop.velocity_valid);
            assert_eq!(
                (prop.delta_time_us, prop.delta_position_frd_m),
                (0, [0.0; 3])
            );
        }
        // Half-way: half the step, σ in between.
        let (a, b) = (sols[20], sols[21]);
        let half = a.propagated((a.time_us + b.time_us) / 2, &p);
        let (_, de) = ne_between(&a, &half);
        assert!((de - 1.5 * 0.15 * 1.02).abs() < 0.01, "{de}");
        assert!(half.horizontal_sigma_m > a.horizontal_sigma_m);
        assert!(half.horizontal_sigma_m < b.horizontal_sigma_m);
        // Not after the solution: unchanged.
        assert_eq!(a.propagated(a.time_us, &p), a);
        assert_eq!(a.propagated(a.time_us - 1, &p), a);
    }

    #[test]
    fn propagation_never_advances_beyond_the_coast_limit() {
        for (policy, limit_s) in [(LostLockPolicy::Hold, 10.0), (LostLockPolicy::Coast, 60.0)] {
            let cfg = NavConfig {
                lost_lock_policy: policy,
                ..NavConfig::default()
            };
            let (nav, sols) = moving(cfg, 20, 200_000);
            let p = nav.propagation();
            assert_eq!(p.coast_limit_s, limit_s);
            let a = *sols.last().unwrap();
            let speed = a.velocity_ned_m_s[0].hypot(a.velocity_ned_m_s[1]);
            let at_limit = a.propagated(a.time_us + (limit_s * 1e6) as u64, &p);
            for extra_s in [1.0, 50.0, 500.0] {
                let dt_s = limit_s + extra_s;
                let prop = a.propagated(a.time_us + (dt_s * 1e6) as u64, &p);
                let (dn, de) = ne_between(&a, &prop);
                assert!(
                    (dn.hypot(de) - speed * limit_s).abs() < 1e-3,
                    "{policy:?}: moved {} m in {dt_s} s, limit {} m",
                    dn.hypot(de),
                    speed * limit_s
                );
                // Beyond the limit σ grows at lost_lock_speed_m_s (1 m/s).
                let expect = at_limit.horizontal_sigma_m + extra_s;
                assert!((prop.horizontal_sigma_m - expect).abs() < 1e-6);
            }
        }
    }

    #[test]
    fn propagation_without_a_valid_velocity_holds_the_position_and_grows_sigma() {
        let (nav, sols) = moving(NavConfig::default(), 20, 200_000);
        let p = nav.propagation();
        let mut a = *sols.last().unwrap();
        a.velocity_valid = false;
        a.velocity_ned_m_s = [f64::NAN; 3];
        a.velocity_frd_m_s = [f64::NAN; 3];
        for dt_s in [0.1, 0.5, 2.0, 30.0] {
            let prop = a.propagated(a.time_us + (dt_s * 1e6) as u64, &p);
            assert_eq!((prop.lat_deg, prop.lon_deg), (a.lat_deg, a.lon_deg));
            assert_eq!(prop.position_ned_m, a.position_ned_m);
            assert!(!prop.velocity_valid);
            assert!(prop.velocity_ned_m_s.iter().all(|v| v.is_nan()));
            assert!(prop.velocity_frd_m_s.iter().all(|v| v.is_nan()));
            let expect = a.horizontal_sigma_m + 1.0 * dt_s;
            assert!((prop.horizontal_sigma_m - expect).abs() < 1e-9);
        }
        // Flagged valid but NaN: not a velocity either.
        let mut b = *sols.last().unwrap();
        b.velocity_ned_m_s = [f64::NAN; 3];
        let prop = b.propagated(b.time_us + 500_000, &p);
        assert_eq!((prop.lat_deg, prop.lon_deg), (b.lat_deg, b.lon_deg));
        assert!(prop.horizontal_sigma_m > b.horizontal_sigma_m);
    }
}
