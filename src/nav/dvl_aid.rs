//! DVL integration: each DVL sample, at its time of validity (receive time
//! − `dvl_latency_ms`) and with the heading and the attitude (roll/pitch,
//! from `attitude_source`) interpolated to that time, is checked (bottom
//! lock, plausibility, heading, attitude), levelled (`nav::level`), then
//! integrated by the
//! trapezoid from the previous valid velocity. While the velocity is
//! unusable the position coasts on the last valid velocity — by default
//! along the heading measured meanwhile, `nav::bridge` — (for
//! `coast_max_s` or `bridge_max_s`, by `lost_lock_policy`), then holds,
//! with σ growing at `lost_lock_speed_m_s`. When it returns within
//! `bridge_max_s` the coasting is undone and the gap is bridged by
//! interpolating between the velocities either side (position and
//! calibration integrals; by default along the heading measured through
//! the gap, `nav::bridge`); the published position then moves to the
//! bridged one over `bridge_blend_s` ([`Blend`]) instead of jumping. A
//! longer gap breaks the baselines across it.

use crate::geo::GeoPoint;
use crate::nav::bridge::{bridge_nodes, BridgeModel, BridgeNode};
use crate::nav::config::AttitudeSource;
use crate::nav::deviation::harmonic_basis;
use crate::nav::dr::{frd_to_ne, lever_arm_velocity_frd, regressors_u, HeadingAt, StepNoise};
use crate::nav::level::{level_frd, Attitude, AttitudeUsed};
use crate::nav::navigator::{NavEvent, Navigator};
use crate::nav::solution::{Blend, DvlStep, JUMP_FLOOR_M};
use crate::nav::warning::NavWarning;
use crate::sample::DvlSample;

/// The previous valid DVL step, kept for trapezoidal integration.
#[derive(Debug, Clone, Copy)]
pub(super) struct PrevDvl {
    /// Time of validity (µs).
    pub(super) time_us: u64,
    /// Measured velocity rotated by the gyro heading, (north, east).
    pub(super) u_ne: (f64, f64),
    /// −R(H)(ω × r), (north, east).
    pub(super) lever_ne: (f64, f64),
    /// cos H, sin H, cos 2H, sin 2H of the measured heading at the time of
    /// validity: the deviation model's gain and regressors' weights.
    pub(super) basis: [f64; 4],
    /// Measured velocity levelled by roll and pitch (FRD, m/s).
    pub(super) v_level_frd_m_s: [f64; 3],
}

impl Navigator {
    pub(super) fn on_dvl(&mut self, d: &DvlSample, ev: &mut Vec<NavEvent>) {
        // Time of validity: the sample carries its receive time.
        let t = d
            .time_us
            .saturating_sub((self.cfg.dvl_latency_ms * 1000.0) as u64);
        if self.last_dvl_us.is_some_and(|last| t <= last) {
            self.rejected_dvl += 1;
            return; // duplicate or out of order
        }
        let heading = self.headings.at(t);
        let attitude = self.attitude_at(t);
        let usable = self.check_dvl(d, t, heading.is_some(), attitude, ev);
        let sigma_v = d
            .fom_m_s
            .filter(|f| f.is_finite() && *f > 0.0 && *f < 1.0)
            .unwrap_or(self.cfg.dvl_velocity_sigma_m_s);
        let noise = self.step_noise(sigma_v);
        let current = heading
            .zip(attitude)
            .filter(|_| usable)
            .map(|(h, (a, _))| self.measured_step(t, d.velocity_frd_m_s, h, a));
        let dt_any_s = self
            .last_dvl_us
            .map(|l| (t - l) as f64 * 1e-6)
            .unwrap_or(0.0);
        self.last_dvl_us = Some(t);
        // A step after a gap (bridged or not) moves the position by more
        // than the time since the last solution explains: only the current
        // velocity over that time counts as explained (for the jump check).
        let after_gap = self.dr_at_gap.is_some()
            || self
                .prev
                .is_some_and(|p| (t - p.time_us) as f64 * 1e-3 > self.cfg.dvl_max_gap_ms);
        let (step_ne_m, step_dt_s) = match (self.prev, current) {
            (Some(p), Some(c)) => self
                .integrate_valid(p, c, noise, ev)
                .unwrap_or(((0.0, 0.0), dt_any_s)),
            (Some(p), None) => (self.coast(p, t, dt_any_s, noise), dt_any_s),
            (None, c) => {
                self.prev = c;
                ((0.0, 0.0), dt_any_s)
            }
        };
        let explained_ne_m = match current {
            Some(c) if after_gap => {
                let (vn, ve) = self.calibrated_at(&c);
                (vn * dt_any_s, ve * dt_any_s)
            }
            _ => step_ne_m,
        };
        self.emit_solution(
            &DvlStep {
                time_us: t,
                explained_ne_m,
                heading,
                attitude: attitude
                    .filter(|(_, used)| *used != AttitudeUsed::Level)
                    .map(|(a, _)| a),
                velocity_frd_m_s: d.velocity_frd_m_s,
                current,
                step_ne_m,
                step_dt_s,
                white_sigma_m_s: sigma_v,
                noise,
            },
            ev,
        );
    }

    /// Roll and pitch at time of validity `t` from `attitude_source`, and
    /// which source gave them; `None` when the configured source has no
    /// fresh attitude (never bridged: the heading's age rules). `auto`
    /// takes the heading sensor's, else the autopilot's, else level.
    fn attitude_at(&self, t: u64) -> Option<(Attitude, AttitudeUsed)> {
        crate::nav::level::select(
            self.cfg.attitude_source,
            &self.att_sensor,
            &self.att_autopilot,
            t,
        )
    }

    /// Is the sample's velocity usable (valid, plausible, with heading and
    /// an attitude within ±`MAX_PITCH_DEG`)? Counts the unusable ones and
    /// warns on every change, and on every change of the attitude source —
    /// from the first usable sample on: before it, the samples are waiting
    /// for the heading and attitude of a normal start, and nothing is
    /// warned (the start is not a loss, the first usable sample not a
    /// recovery).
    fn check_dvl(
        &mut self,
        d: &DvlSample,
        t: u64,
        has_heading: bool,
        attitude: Option<(Attitude, AttitudeUsed)>,
        ev: &mut Vec<NavEvent>,
    ) -> bool {
        let v = d.velocity_frd_m_s;
        let speed = v[0].hypot(v[1]);
        let plausible = v.iter().all(|x| x.is_finite()) && speed <= self.cfg.max_speed_m_s;
        let attitude_in_range = attitude.is_some_and(|(a, _)| a.is_usable());
        if !has_heading && self.heading_ok && self.dvl_started {
            ev.push(NavEvent::Warning {
                time_us: t,
                warning: NavWarning::NoHeadingAtDvlTime,
            });
        }
        self.heading_ok = has_heading;
        let usable = d.valid && plausible && has_heading && attitude_in_range;
        if !usable {
            self.rejected_dvl += 1;
        }
        if let Some((_, used)) = attitude.filter(|_| usable) {
            if self.attitude_used != Some(used) && self.cfg.attitude_source != AttitudeSource::Level
            {
                ev.push(NavEvent::Warning {
                    time_us: t,
                    warning: NavWarning::AttitudeSource { source: used },
                });
            }
            self.attitude_used = Some(used);
        }
        if usable && !self.dvl_started {
            self.dvl_started = true;
            self.velocity_valid = true;
        }
        if usable != self.velocity_valid {
            let warning = if usable {
                NavWarning::DvlVelocityValidAgain
            } else if !d.valid {
                NavWarning::BottomLockLost
            } else if !plausible {
                NavWarning::DvlVelocityAbsurd
            } else if !has_heading {
                NavWarning::DvlVelocityWithoutHeading
            } else if let Some((a, _)) = attitude {
                NavWarning::AttitudeOutOfRange {
                    pitch_deg: a.pitch_rad.to_degrees(),
                }
            } else {
                NavWarning::DvlVelocityWithoutAttitude
            };
            ev.push(NavEvent::Warning {
                time_us: t,
                warning,
            });
            self.velocity_valid = usable;
        }
        usable
    }

    /// The measured velocity levelled by roll and pitch and rotated by the
    /// gyro heading, and the lever-arm part, at time of validity `t`.
    fn measured_step(&self, t: u64, v_frd_m_s: [f64; 3], h: HeadingAt, att: Attitude) -> PrevDvl {
        self.levelled_step(t, level_frd(v_frd_m_s, att), h)
    }

    /// [`Self::measured_step`] from an already levelled velocity (also a
    /// bridge node's).
    fn levelled_step(&self, t: u64, v_lev: [f64; 3], h: HeadingAt) -> PrevDvl {
        let (u1, u2) = regressors_u(v_lev, h.heading_rad);
        let lever_frd = lever_arm_velocity_frd(self.cfg.dvl_lever_arm_frd_m, h.yaw_rate_rad_s);
        let (ln, le) = frd_to_ne(lever_frd, h.heading_rad);
        PrevDvl {
            time_us: t,
            u_ne: (u2, u1),
            lever_ne: (-ln, -le),
            basis: harmonic_basis(h.heading_rad),
            v_level_frd_m_s: v_lev,
        }
    }

    /// Calibrated NE velocity (eq. 5) from the measured-rotated `u` and the
    /// lever-arm part `l`, with the calibration in use.
    pub(super) fn calibrated_ne(&self, u: (f64, f64), l: (f64, f64)) -> (f64, f64) {
        let (a1, a2) = (
            self.cal.k * self.cal.beta_deg.to_radians().cos(),
            self.cal.k * self.cal.beta_deg.to_radians().sin(),
        );
        let (un, ue) = u;
        (a1 * un - a2 * ue + l.0, a1 * ue + a2 * un + l.1)
    }

    /// Calibrated NE velocity of one step: the deviation model's gain at
    /// its heading when one is in use, else the constant k, β.
    pub(super) fn calibrated_at(&self, p: &PrevDvl) -> (f64, f64) {
        match self.deviation {
            Some(m) => {
                let (vn, ve) = m.apply_basis(p.u_ne, p.basis);
                (vn + p.lever_ne.0, ve + p.lever_ne.1)
            }
            None => self.calibrated_ne(p.u_ne, p.lever_ne),
        }
    }

    /// The deviation model's regressors: the trapezoid of f_j(H)·u between
    /// `p` and `c` (cos H, sin H, cos 2H, sin 2H).
    fn accumulate_basis(&mut self, p: &PrevDvl, c: &PrevDvl, gap_s: f64) {
        let (fp, fc) = (p.basis, c.basis);
        for (j, acc) in self.u_basis_total_ne_m.iter_mut().enumerate() {
            acc[0] += 0.5 * (fp[j] * p.u_ne.0 + fc[j] * c.u_ne.0) * gap_s;
            acc[1] += 0.5 * (fp[j] * p.u_ne.1 + fc[j] * c.u_ne.1) * gap_s;
        }
    }

    /// A bridge from `p` to `c` through its `nodes`: one trapezoid per
    /// segment into the calibration integrals; the mean calibrated velocity
    /// over the `gap_s` (north, east).
    fn through_nodes(
        &mut self,
        p: PrevDvl,
        nodes: &[BridgeNode],
        c: PrevDvl,
        gap_s: f64,
    ) -> (f64, f64) {
        let mut path = Vec::with_capacity(nodes.len() + 2);
        path.push(p);
        path.extend(
            nodes
                .iter()
                .map(|n| self.levelled_step(n.time_us, n.v_level_frd_m_s, n.heading)),
        );
        path.push(c);
        let (mut dn, mut de) = (0.0, 0.0);
        for w in path.windows(2) {
            let dt = (w[1].time_us - w[0].time_us) as f64 * 1e-6;
            let (vn, ve) = self.trapezoid_segment(&w[0], &w[1], dt);
            dn += vn * dt;
            de += ve * dt;
        }
        (dn / gap_s, de / gap_s)
    }

    /// One trapezoid from `p` to `q`, `dt` apart, into the calibration
    /// integrals; returns its mean calibrated velocity (north, east).
    fn trapezoid_segment(&mut self, p: &PrevDvl, q: &PrevDvl, dt: f64) -> (f64, f64) {
        let u = (0.5 * (p.u_ne.0 + q.u_ne.0), 0.5 * (p.u_ne.1 + q.u_ne.1));
        let l = (
            0.5 * (p.lever_ne.0 + q.lever_ne.0),
            0.5 * (p.lever_ne.1 + q.lever_ne.1),
        );
        self.u_total_ne_m[0] += u.0 * dt;
        self.u_total_ne_m[1] += u.1 * dt;
        self.lever_total_ne_m[0] += l.0 * dt;
        self.lever_total_ne_m[1] += l.1 * dt;
        self.accumulate_basis(p, q, dt);
        match self.deviation {
            // The gain at each end's heading, then the trapezoid.
            Some(m) => {
                let (a, b) = (
                    m.apply_basis(p.u_ne, p.basis),
                    m.apply_basis(q.u_ne, q.basis),
                );
                (0.5 * (a.0 + b.0) + l.0, 0.5 * (a.1 + b.1) + l.1)
            }
            None => self.calibrated_ne(u, l),
        }
    }

    /// A valid velocity after a valid one: one normal step, the bridge across
    /// a gap, or — past `bridge_max_s` — a break of the baselines. Returns
    /// the displacement (north, east, m) and its duration (s) when a step
    /// was integrated.
    fn integrate_valid(
        &mut self,
        p: PrevDvl,
        c: PrevDvl,
        noise: StepNoise,
        ev: &mut Vec<NavEvent>,
    ) -> Option<((f64, f64), f64)> {
        let gap_s = (c.time_us - p.time_us) as f64 * 1e-6;
        let normal = gap_s * 1000.0 <= self.cfg.dvl_max_gap_ms && self.dr_at_gap.is_none();
        let step = if normal || gap_s <= self.cfg.bridge_max_s {
            self.trapezoid(p, c, gap_s, normal, noise, ev)
        } else {
            // Too long to bridge: keep the coasted/held position and
            // break the calibration baselines spanning the gap.
            self.dr_at_gap = None;
            self.breaks += 1;
            ev.push(NavEvent::Warning {
                time_us: c.time_us,
                warning: NavWarning::DvlGapNotBridged { gap_s },
            });
            None
        };
        self.prev = Some(c);
        self.lock_gap_open = false;
        step
    }

    /// Trapezoid between the two valid velocities `p` and `c`, `gap_s` apart
    /// — across a gap through the bridge's nodes (`[nav] bridge_model`) —
    /// into the calibration integrals and the dead reckoner (undoing any
    /// coasting first). A bridged (not `normal`) step also grows σ at
    /// `bridge_sigma_m_s`.
    fn trapezoid(
        &mut self,
        p: PrevDvl,
        c: PrevDvl,
        gap_s: f64,
        normal: bool,
        noise: StepNoise,
        ev: &mut Vec<NavEvent>,
    ) -> Option<((f64, f64), f64)> {
        let t = c.time_us;
        // A gap longer than `dvl_max_gap_ms` is bridged node to node
        // (`nav::bridge`, the same test as the smoother's); anything else is
        // one trapezoid (no allocation on the normal path). The mean
        // calibrated velocity over the whole step.
        let nodes = if gap_s * 1000.0 <= self.cfg.dvl_max_gap_ms {
            Vec::new()
        } else {
            bridge_nodes(
                self.cfg.bridge_model,
                &self.headings,
                p.time_us,
                p.v_level_frd_m_s,
                c.time_us,
                c.v_level_frd_m_s,
            )
        };
        let (vn, ve) = if nodes.is_empty() {
            self.trapezoid_segment(&p, &c, gap_s)
        } else {
            self.through_nodes(p, &nodes, c, gap_s)
        };
        // Undo the coasting and apply the bridged displacement,
        // from the last valid sample or the last reset if later.
        let since_s = if p.time_us >= self.last_reset_us {
            gap_s
        } else {
            (t.saturating_sub(self.last_reset_us)) as f64 * 1e-6
        };
        let coasted = self
            .dr_at_gap
            .is_some()
            .then(|| self.dr.as_ref().map(|d| d.position()))
            .flatten();
        if let Some(saved) = self.dr_at_gap.take() {
            self.dr = Some(saved);
        }
        let dr = self.dr.as_mut()?;
        let step = match dr.step(vn, ve, since_s, noise) {
            Ok(()) => Some(((vn * since_s, ve * since_s), since_s)),
            Err(e) => {
                ev.push(NavEvent::Warning {
                    time_us: t,
                    warning: NavWarning::DeadReckoningStepRefused {
                        reason: e.to_string(),
                    },
                });
                None
            }
        };
        if !normal {
            dr.grow_unmeasured_sigma(since_s, self.cfg.bridge_sigma_m_s);
        }
        if let Some(from) = coasted {
            let to = dr.position();
            self.start_blend(t, from, to);
        }
        step
    }

    /// The bridge moved the position from where it coasted (`from`) to
    /// `to`: publish the move over `bridge_blend_s` rather than as a jump
    /// (`Blend`; a blend still running is carried into the new one).
    fn start_blend(&mut self, t: u64, from: GeoPoint, to: GeoPoint) {
        if self.cfg.bridge_blend_s <= 0.0 {
            self.blend = None;
            return;
        }
        let Ok((dn, de)) = self.ell.local_ne_m(to, from) else {
            return;
        };
        let (rn, re) = self.blend.map(|b| b.offset_at(t)).unwrap_or((0.0, 0.0));
        let offset_ne_m = (dn + rn, de + re);
        self.blend = (offset_ne_m.0.hypot(offset_ne_m.1) > JUMP_FLOOR_M).then_some(Blend {
            offset_ne_m,
            start_us: t,
            duration_s: self.cfg.bridge_blend_s,
        });
    }

    /// The velocity to coast on at `t`: the last valid body-frame velocity
    /// along the heading measured now (`bridge_model = "heading"`, as the
    /// bridge will integrate it), else — the chord model, or no fresh
    /// heading — the last valid north–east velocity.
    fn coast_velocity(&self, p: &PrevDvl, t: u64) -> (f64, f64) {
        let along_heading = (self.cfg.bridge_model == BridgeModel::Heading)
            .then(|| self.headings.at(t))
            .flatten()
            .map(|h| self.levelled_step(t, p.v_level_frd_m_s, h));
        self.calibrated_at(along_heading.as_ref().unwrap_or(p))
    }

    /// Velocity unusable after valid `p`: save the dead reckoner at the gap
    /// (for a later bridge), coast on `p` for at most `coast_max_s`
    /// (`lost_lock_policy = "hold"`) or `bridge_max_s` (`"coast"`), then
    /// hold; σ grows at `lost_lock_speed_m_s` either way. Returns the
    /// coasted displacement (north, east, m).
    fn coast(&mut self, p: PrevDvl, t: u64, dt_any_s: f64, noise: StepNoise) -> (f64, f64) {
        self.lock_gap_open = true;
        if self.dr_at_gap.is_none() {
            self.dr_at_gap = self.dr.clone();
        }
        let since_valid_s = (t - p.time_us) as f64 * 1e-6;
        let (vn, ve) = self.coast_velocity(&p, t);
        let coast_limit_s = self.cfg.lost_lock_policy.coast_limit_s(&self.cfg);
        let mut step_ne = (0.0, 0.0);
        if let Some(dr) = self.dr.as_mut() {
            if since_valid_s <= coast_limit_s && dr.step(vn, ve, dt_any_s, noise).is_ok() {
                step_ne = (vn * dt_any_s, ve * dt_any_s);
            }
            dr.grow_unmeasured_sigma(dt_any_s, self.cfg.lost_lock_speed_m_s);
        }
        step_ne
    }
}

#[cfg(test)]
mod tests;
