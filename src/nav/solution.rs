//! Solution assembly: the σ model's per-step noise (velocity white noise,
//! k and β uncertainty) and the [`NavSolution`] built after each DVL
//! sample — position, calibrated velocities (NaN when the step's velocity
//! was unusable), the step's FRD displacement for VISION_POSITION_DELTA,
//! and the honest 1σ position and velocity uncertainty.

use crate::geo::{wrap_360, wrap_pi};
use crate::nav::dr::{ne_to_frd, HeadingAt, StepNoise};
use crate::nav::dvl_aid::PrevDvl;
use crate::nav::navigator::{NavEvent, Navigator};
use crate::nav::warning::NavWarning;
use crate::nav::SurfaceState;
use serde::{Deserialize, Serialize};

/// A move below this is never a jump, whatever σ says (m): GPS-slaved
/// solutions at the surface have σ near the receiver's accuracy.
pub(super) const JUMP_FLOOR_M: f64 = 0.5;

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
    /// Calibrated velocity over ground, body FRD (m/s).
    pub velocity_frd_m_s: [f64; 3],
    /// Displacement integrated by this step, body FRD (m) — for
    /// VISION_POSITION_DELTA. After a bridged gap it spans the whole gap.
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
        let pos = dr.position();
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
        let sigma_m = dr.sigma_m(step.noise).hypot(0.5 * self.gps_disagreement_m);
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
                let vd = self.cal.k * c.down_m_s;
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
