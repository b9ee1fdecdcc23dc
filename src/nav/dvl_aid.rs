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
    /// warns on every change, and on every change of the attitude source.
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
        if !has_heading && self.heading_ok {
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
mod tests {
    use crate::geo::{Ellipsoid, GeoPoint};
    use crate::nav::test_world::*;
    use crate::nav::{NavConfig, NavEvent, Navigator};
    use crate::sample::{DvlSample, HeadingSample, Input};

    /// One heading sample and one DVL sample at `t`: `v_frd` with bottom
    /// lock, `None` without (zero velocity, invalid). The DVL's events.
    fn push_heading_dvl(
        nav: &mut Navigator,
        t: u64,
        heading_deg: f64,
        v_frd: Option<[f64; 3]>,
    ) -> Vec<NavEvent> {
        nav.push(&Input::Heading(HeadingSample {
            time_us: t,
            heading_deg,
            roll_deg: None,
            pitch_deg: None,
            valid: true,
        }));
        nav.push(&Input::Dvl(DvlSample {
            time_us: t,
            velocity_frd_m_s: v_frd.unwrap_or([0.0; 3]),
            valid: v_frd.is_some(),
            fom_m_s: None,
            covariance_frd: None,
            altitude_m: None,
            device_time_of_validity_us: None,
        }))
    }

    /// Long by design: one scripted lock loss walked through in order
    /// (lost, coasted, held, bridged), each step asserted where it happens.
    #[test]
    fn bottom_lock_loss_holds_position_and_grows_sigma() {
        // The `hold` policy (coast 10 s, then hold); `coast` is below. The
        // bridge is published at once here (blending is tested below).
        let mut nav = Navigator::new(NavConfig {
            lost_lock_policy: crate::nav::LostLockPolicy::Hold,
            bridge_blend_s: 0.0,
            ..NavConfig::default()
        })
        .unwrap();
        nav.set_origin(0, 10.0, 10.0, 1.0);
        let east = Some([1.0, 0.0, 0.0]);
        let mut last_good = None;
        for i in 0..20u64 {
            push_heading_dvl(&mut nav, i * 200_000, 90.0, east);
            last_good = nav.solution().copied();
        }
        let good = last_good.unwrap();
        assert!(good.velocity_valid && (good.velocity_ned_m_s[1] - 1.0).abs() < 1e-9);
        let mut warned = false;
        for i in 20..80u64 {
            for e in push_heading_dvl(&mut nav, i * 200_000, 90.0, None) {
                if let NavEvent::Warning { warning, .. } = e {
                    warned |= warning.to_string().contains("bottom lock lost");
                }
            }
        }
        let lost = *nav.solution().unwrap();
        assert!(warned);
        assert!(!lost.velocity_valid);
        assert!(
            lost.velocity_ned_m_s.iter().all(|v| v.is_nan()),
            "no made-up velocity"
        );
        // Coasted 10 s east at the last velocity, then held.
        let ell = Ellipsoid::WGS84;
        let (dn, de) = ell
            .local_ne_m(
                GeoPoint::from_degrees(good.lat_deg, good.lon_deg),
                GeoPoint::from_degrees(lost.lat_deg, lost.lon_deg),
            )
            .unwrap();
        assert!(dn.abs() < 1e-6 && (de - 10.0).abs() < 1e-6, "{dn} {de}");
        assert!(lost.horizontal_sigma_m > good.horizontal_sigma_m + 10.0);
        // Lock returns after 12 s at the same velocity: the gap is bridged.
        for i in 80..90u64 {
            push_heading_dvl(&mut nav, i * 200_000, 90.0, east);
        }
        let back = *nav.solution().unwrap();
        let (_, de) = ell
            .local_ne_m(
                GeoPoint::from_degrees(good.lat_deg, good.lon_deg),
                GeoPoint::from_degrees(back.lat_deg, back.lon_deg),
            )
            .unwrap();
        assert!((de - 14.0).abs() < 1e-6, "bridged {de}");
        assert!(back.velocity_valid && back.horizontal_sigma_m < lost.horizontal_sigma_m);
    }

    #[test]
    fn a_gap_across_a_u_turn_is_coasted_and_bridged_along_the_heading() {
        // Given: 1 m/s north, bottom lock lost for the 40 s of a steady 180°
        // turn to starboard (headings at 5 Hz throughout), then 1 m/s south.
        let run = |model: crate::nav::BridgeModel| {
            let mut nav = Navigator::new(NavConfig {
                bridge_model: model,
                bridge_blend_s: 0.0,
                ..NavConfig::default()
            })
            .unwrap();
            nav.set_origin(0, 10.0, 10.0, 1.0);
            let mut mid = None;
            for i in 0..=300u64 {
                let t = i * 200_000;
                let heading_deg = (4.5 * (i.clamp(50, 250) - 50) as f64 / 5.0).min(180.0);
                let valid = !(51..250).contains(&i);
                push_heading_dvl(&mut nav, t, heading_deg, valid.then_some([1.0, 0.0, 0.0]));
                if i == 150 {
                    mid = nav.solution().copied();
                }
            }
            let ne = |s: &crate::nav::NavSolution| {
                Ellipsoid::WGS84
                    .local_ne_m(
                        GeoPoint::from_degrees(10.0, 10.0),
                        GeoPoint::from_degrees(s.lat_deg, s.lon_deg),
                    )
                    .unwrap()
            };
            (ne(&mid.unwrap()), ne(nav.solution().unwrap()))
        };
        // When: coasted and bridged along the heading, and by the chord.
        let (mid_h, (n_h, e_h)) = run(crate::nav::BridgeModel::Heading);
        let (mid_t, (n_t, e_t)) = run(crate::nav::BridgeModel::Trapezoid);
        // Then, half way through the turn (90°, 20 s in): coasting along the
        // heading is on the arc (10 + r north, r east); straight on, north.
        let r = 40.0 / std::f64::consts::PI;
        assert!(
            (mid_h.0 - (10.0 + r)).abs() < 0.2 && (mid_h.1 - r).abs() < 0.2,
            "{mid_h:?}"
        );
        assert!(
            (mid_t.0 - 30.0).abs() < 0.2 && mid_t.1.abs() < 0.01,
            "{mid_t:?}"
        );
        // Then: 10 m north, a semicircle of 40 m (2r = 80/π m east, back to
        // 10 m north), 10 m south: (0, 25.46). The chord bridges the turn
        // as north + south at half speed: no east at all.
        let two_r = 80.0 / std::f64::consts::PI;
        assert!(
            n_h.abs() < 0.05 && (e_h - two_r).abs() < 0.05,
            "{n_h} {e_h}"
        );
        assert!(n_t.abs() < 0.05 && e_t.abs() < 0.05, "{n_t} {e_t}");
    }

    #[test]
    fn coast_policy_keeps_the_last_velocity_up_to_bridge_max_s() {
        let mut nav = Navigator::new(NavConfig {
            bridge_max_s: 30.0,
            ..NavConfig::default()
        })
        .unwrap();
        assert_eq!(
            nav.config().lost_lock_policy,
            crate::nav::LostLockPolicy::Coast
        );
        nav.set_origin(0, 10.0, 10.0, 1.0);
        let push = |nav: &mut Navigator, t: u64, valid: bool| {
            push_heading_dvl(nav, t, 90.0, valid.then_some([1.0, 0.0, 0.0]))
        };
        for i in 0..20u64 {
            push(&mut nav, i * 200_000, true);
        }
        let good = *nav.solution().unwrap();
        let ell = Ellipsoid::WGS84;
        let east_of_good = |s: &crate::nav::NavSolution| {
            ell.local_ne_m(
                GeoPoint::from_degrees(good.lat_deg, good.lon_deg),
                GeoPoint::from_degrees(s.lat_deg, s.lon_deg),
            )
            .unwrap()
            .1
        };
        // 40 s without lock: coasts 30 s (bridge_max_s) at 1 m/s, then holds.
        let mut sigmas = Vec::new();
        for i in 20..220u64 {
            push(&mut nav, i * 200_000, false);
            sigmas.push(nav.solution().unwrap().horizontal_sigma_m);
        }
        let lost = *nav.solution().unwrap();
        assert!(!lost.velocity_valid && lost.velocity_ned_m_s[0].is_nan());
        assert!(
            (east_of_good(&lost) - 30.0).abs() < 1e-6,
            "{}",
            east_of_good(&lost)
        );
        assert!(sigmas.windows(2).all(|w| w[1] >= w[0]), "σ grows");
        assert!(
            lost.horizontal_sigma_m > 30.0,
            "σ {}",
            lost.horizontal_sigma_m
        );
        // Lock back after 40 s > bridge_max_s: not bridged, the coasted
        // position stays (no jump back to where it was held).
        let ev = push(&mut nav, 220 * 200_000, true);
        let back = *nav.solution().unwrap();
        assert!(
            (east_of_good(&back) - 30.0).abs() < 0.5,
            "{}",
            east_of_good(&back)
        );
        assert!(ev.iter().any(|e| matches!(
            e,
            NavEvent::Warning {
                warning: crate::nav::NavWarning::DvlGapNotBridged { .. },
                ..
            }
        )));
    }

    #[test]
    fn single_ping_dropouts_do_not_bias_k() {
        let mut w = World::new();
        w.run(400.0, 1.5, 0.0, true);
        w.depth_m = 10.0;
        w.run(700.0, 1.5, 0.1, false);
        w.depth_m = 0.0;
        w.run(30.0, 0.5, 0.0, true);
        // Every 37th ping invalid (≈ 3 % of pings, 5 % of the time unintegrated
        // without bridging), and one 25 s burst during the dive.
        let mut n = 0;
        for i in w.inputs.iter_mut() {
            if let Input::Dvl(d) = i {
                n += 1;
                let burst = (3000..3125).contains(&n);
                if n % 37 == 0 || burst {
                    d.valid = false;
                    d.velocity_frd_m_s = [0.0; 3];
                }
            }
        }
        let mut nav = Navigator::new(NavConfig::default()).unwrap();
        let mut events = Vec::new();
        for i in &w.inputs {
            events.extend(nav.push(i));
        }
        let cal = nav.calibration();
        assert!(
            (cal.k - K_TRUE).abs() < 0.003,
            "k {} (events {:?})",
            cal.k,
            events.len()
        );
        assert!(
            (cal.beta_deg - BETA_TRUE_DEG).abs() < 0.2,
            "β {}",
            cal.beta_deg
        );
        let err = events
            .iter()
            .filter_map(|e| match e {
                NavEvent::OriginReset {
                    dr_error_m: Some(x),
                    ..
                } => Some(*x),
                _ => None,
            })
            .next()
            .unwrap();
        assert!(err < 5.0, "dive error with dropouts {err}");
    }

    #[test]
    fn absurd_and_nan_dvl_are_rejected() {
        let mut nav = Navigator::new(NavConfig::default()).unwrap();
        nav.set_origin(0, 10.0, 10.0, 1.0);
        for (i, v) in [[f64::NAN, 0.0, 0.0], [300.0, 0.0, 0.0]].iter().enumerate() {
            push_heading_dvl(&mut nav, (i as u64 + 1) * 100_000, 0.0, Some(*v));
            let s = nav.solution().unwrap();
            assert!(!s.velocity_valid);
            assert!((s.lat_deg - 10.0).abs() < 1e-12);
        }
        assert_eq!(nav.rejected_dvl(), 2);
    }

    /// Issue 16.6: with lock back after a gap the vehicle turned in, the
    /// bridged correction reaches the published position over
    /// `bridge_blend_s` with no step larger than σ and no new reset counter,
    /// and afterwards the position is exactly the bridged one.
    #[test]
    fn a_bridged_correction_is_blended_in_without_a_jump() {
        let run = |blend_s: f64| {
            // The chord bridge, coasting straight on: the coasted and the
            // bridged track part by tens of metres (the heading bridge
            // would coast along the turn and leave nothing to blend).
            let mut nav = Navigator::new(NavConfig {
                bridge_blend_s: blend_s,
                bridge_model: crate::nav::BridgeModel::Trapezoid,
                ..NavConfig::default()
            })
            .unwrap();
            nav.set_origin(0, 10.0, 10.0, 1.0);
            let mut sols = Vec::new();
            let mut jumps = 0;
            for i in 0..400u64 {
                let t = i * 200_000;
                // East, then (while lock is lost, 20–45 s) turning to north.
                let heading_deg = if i < 100 { 90.0 } else { 0.0 };
                let valid = !(100..225).contains(&i);
                let ev =
                    push_heading_dvl(&mut nav, t, heading_deg, valid.then_some([1.5, 0.0, 0.0]));
                jumps += ev
                    .iter()
                    .filter(|e| {
                        matches!(e, NavEvent::Warning { warning, .. }
                        if matches!(warning, crate::nav::NavWarning::PositionJump { .. }))
                    })
                    .count();
                sols.push(*nav.solution().unwrap());
            }
            (sols, jumps)
        };
        let ell = Ellipsoid::WGS84;
        let p = |s: &crate::nav::NavSolution| GeoPoint::from_degrees(s.lat_deg, s.lon_deg);
        let (at_once, jumps_at_once) = run(0.0);
        let (blended, jumps_blended) = run(10.0);
        // Lock returns at sample 225: the coasted track went on east, the
        // bridge turns it north — a correction of tens of metres.
        let correction_m = ell.distance_m(p(&at_once[225]), p(&blended[225]));
        assert!(correction_m > 20.0, "{correction_m}");
        assert_eq!(jumps_at_once, 1, "published at once: one announced jump");
        assert_eq!(jumps_blended, 0, "blended: no jump");
        assert_eq!(
            blended.last().unwrap().reset_counter,
            at_once.last().unwrap().reset_counter - 1
        );
        for w in blended.windows(2) {
            let step_m = ell.distance_m(p(&w[0]), p(&w[1]));
            assert!(
                step_m <= w[1].horizontal_sigma_m,
                "{step_m} > σ {}",
                w[1].horizontal_sigma_m
            );
        }
        // σ covers the offset not yet applied.
        for i in 225..275 {
            let off_m = ell.distance_m(p(&at_once[i]), p(&blended[i]));
            assert!(blended[i].horizontal_sigma_m >= off_m, "{i}");
        }
        // 10 s (50 samples) later the published position is the bridged one.
        for i in 276..400 {
            assert!(ell.distance_m(p(&at_once[i]), p(&blended[i])) < 1e-6, "{i}");
        }
    }

    /// The `run_mission` world flown pitched and rolled (heading-sensor
    /// roll/pitch on every heading sample, the DVL measuring in the
    /// tilted body frame): the surface leg rolls ±3° in waves, the dive
    /// pitches −4° trim with ±15° transitions.
    fn pitched_world() -> World {
        use crate::nav::level::{unlevel_to_frd, Attitude};
        let mut w = World::new();
        w.run(400.0, 1.5, 0.0, true);
        w.depth_m = 10.0;
        w.run(600.0, 1.5, 0.15, false);
        w.run(400.0, 1.5, 0.0, false);
        w.depth_m = 0.0;
        w.run(30.0, 0.5, 0.0, true);
        let surface_end_us = 1_000_000 + 400 * 1_000_000;
        let dive_end_us = surface_end_us + 1000 * 1_000_000;
        let attitude_deg = |t_us: u64| -> (f64, f64) {
            let t = t_us as f64 * 1e-6;
            if t_us <= surface_end_us || t_us > dive_end_us {
                (
                    3.0 * (t / 6.0 * std::f64::consts::TAU).sin(),
                    1.5 * (t / 5.0 * std::f64::consts::TAU).cos(),
                )
            } else {
                let into = (t_us - surface_end_us) as f64 * 1e-6;
                let transition = 15.0 * (-into / 30.0).exp();
                (
                    0.5 * (t / 9.0).sin(),
                    -4.0 - transition + 2.0 * (t / 40.0).sin(),
                )
            }
        };
        for i in w.inputs.iter_mut() {
            match i {
                Input::Heading(h) => {
                    let (r, p) = attitude_deg(h.time_us);
                    h.roll_deg = Some(r);
                    h.pitch_deg = Some(p);
                }
                Input::Dvl(d) => {
                    let (r, p) = attitude_deg(d.time_us);
                    d.velocity_frd_m_s =
                        unlevel_to_frd(d.velocity_frd_m_s, Attitude::from_degrees(r, p));
                }
                _ => {}
            }
        }
        w
    }

    fn dive_error(events: &[NavEvent]) -> f64 {
        events
            .iter()
            .filter_map(|e| match e {
                NavEvent::OriginReset {
                    dr_error_m: Some(x),
                    ..
                } => Some(*x),
                _ => None,
            })
            .next()
            .unwrap()
    }

    #[test]
    fn pitched_and_rolled_vehicle_is_levelled_and_calibrates_exactly() {
        let w = pitched_world();
        let run = |source| {
            let mut nav = Navigator::new(NavConfig {
                attitude_source: source,
                ..NavConfig::default()
            })
            .unwrap();
            let mut events = Vec::new();
            for i in &w.inputs {
                events.extend(nav.push(i));
            }
            (events, nav)
        };
        let (ev3, nav3) = run(crate::nav::AttitudeSource::Auto);
        let cal = nav3.calibration();
        assert!((cal.k - K_TRUE).abs() < 0.002, "k {}", cal.k);
        assert!(
            (cal.beta_deg - BETA_TRUE_DEG).abs() < 0.1,
            "β {}",
            cal.beta_deg
        );
        let err3 = dive_error(&ev3);
        assert!(err3 < 3.0, "3-D dive error {err3}");
        assert!(ev3.iter().any(|e| matches!(
            e,
            NavEvent::Warning {
                warning: crate::nav::NavWarning::AttitudeSource {
                    source: crate::nav::level::AttitudeUsed::HeadingSensor
                },
                ..
            }
        )));
        // The same samples, attitude ignored (2-D eq. 5): k absorbs the
        // wrong thing and the dive under-reads its distance.
        let (ev2, _) = run(crate::nav::AttitudeSource::Level);
        let err2 = dive_error(&ev2);
        assert!(err2 > 10.0 * err3 && err2 > 2.0, "2-D {err2} vs 3-D {err3}");
        // The down velocity is the levelled one: ~0 for a vehicle that
        // flies level over ground with its nose down.
        let s = nav3.solution().unwrap();
        assert!(
            s.velocity_ned_m_s[2].abs() < 0.05,
            "{:?}",
            s.velocity_ned_m_s
        );
    }

    fn push_pair(nav: &mut Navigator, t: u64, att: Option<(f64, f64)>) -> Vec<NavEvent> {
        let mut ev = nav.push(&Input::Heading(HeadingSample {
            time_us: t,
            heading_deg: 0.0,
            roll_deg: None,
            pitch_deg: None,
            valid: true,
        }));
        if let Some((r, p)) = att {
            ev.extend(nav.push(&Input::Attitude(crate::sample::AttitudeSample {
                time_us: t,
                roll_deg: r,
                pitch_deg: p,
            })));
        }
        ev.extend(nav.push(&Input::Dvl(DvlSample {
            time_us: t,
            velocity_frd_m_s: [1.0, 0.0, 0.0],
            valid: true,
            fom_m_s: None,
            covariance_frd: None,
            altitude_m: None,
            device_time_of_validity_us: None,
        })));
        ev
    }

    fn has(ev: &[NavEvent], want: crate::nav::NavWarning) -> bool {
        ev.iter()
            .any(|e| matches!(e, NavEvent::Warning { warning, .. } if *warning == want))
    }

    #[test]
    fn autopilot_attitude_levels_and_stale_attitude_is_never_bridged() {
        use crate::nav::NavWarning as W;
        let mut nav = Navigator::new(NavConfig {
            attitude_source: crate::nav::AttitudeSource::Autopilot,
            ..NavConfig::default()
        })
        .unwrap();
        nav.set_origin(0, 10.0, 10.0, 1.0);
        let ev = push_pair(&mut nav, 100_000, Some((0.0, 30.0)));
        assert!(has(
            &ev,
            W::AttitudeSource {
                source: crate::nav::level::AttitudeUsed::Autopilot
            }
        ));
        let s = nav.solution().unwrap();
        assert!(s.velocity_valid);
        assert!((s.velocity_ned_m_s[0] - 30f64.to_radians().cos()).abs() < 1e-9);
        assert!((s.velocity_ned_m_s[2] + 0.5).abs() < 1e-9, "climbing");
        assert!((s.pitch_deg.unwrap() - 30.0).abs() < 1e-9);
        // Attitude stops: within heading_max_age_ms (500 ms) the nearest is
        // used, beyond it the velocity is refused, with a warning.
        push_pair(&mut nav, 400_000, None);
        assert!(nav.solution().unwrap().velocity_valid);
        let before = nav.rejected_dvl();
        let ev = push_pair(&mut nav, 800_000, None);
        assert!(has(&ev, W::DvlVelocityWithoutAttitude), "{ev:?}");
        assert!(!nav.solution().unwrap().velocity_valid);
        assert_eq!(nav.rejected_dvl(), before + 1);
        // Back after a 3 s hole: the hole itself is not interpolated across.
        push_pair(&mut nav, 3_800_000, Some((0.0, 0.0)));
        assert!(nav.att_autopilot.at(2_000_000).is_none());
        assert!(nav.solution().unwrap().velocity_valid);
    }

    #[test]
    fn pitch_beyond_80_deg_is_refused_and_counted() {
        use crate::nav::NavWarning as W;
        let mut nav = Navigator::new(NavConfig::default()).unwrap();
        nav.set_origin(0, 10.0, 10.0, 1.0);
        push_pair(&mut nav, 100_000, Some((0.0, 10.0)));
        assert!(nav.solution().unwrap().velocity_valid);
        let ev = push_pair(&mut nav, 200_000, Some((0.0, 85.0)));
        assert!(ev.iter().any(|e| matches!(
            e,
            NavEvent::Warning { warning: W::AttitudeOutOfRange { pitch_deg }, .. } if (*pitch_deg - 85.0).abs() < 1e-9
        )), "{ev:?}");
        assert!(!nav.solution().unwrap().velocity_valid);
        assert_eq!(nav.rejected_dvl(), 1);
        push_pair(&mut nav, 300_000, Some((0.0, -79.0)));
        assert!(nav.solution().unwrap().velocity_valid);
    }

    #[test]
    fn auto_warns_once_when_level_then_takes_the_autopilot() {
        use crate::nav::NavWarning as W;
        let mut nav = Navigator::new(NavConfig::default()).unwrap();
        nav.set_origin(0, 10.0, 10.0, 1.0);
        let level = W::AttitudeSource {
            source: crate::nav::level::AttitudeUsed::Level,
        };
        let mut n_level = 0;
        for i in 1..20u64 {
            let ev = push_pair(&mut nav, i * 100_000, None);
            n_level += usize::from(has(&ev, level.clone()));
            assert!(nav.solution().unwrap().velocity_valid);
        }
        assert_eq!(n_level, 1, "one warning");
        let ev = push_pair(&mut nav, 2_000_000, Some((2.0, -4.0)));
        assert!(has(
            &ev,
            W::AttitudeSource {
                source: crate::nav::level::AttitudeUsed::Autopilot
            }
        ));
        // Configured level: never a warning about it.
        let mut nav = Navigator::new(NavConfig {
            attitude_source: crate::nav::AttitudeSource::Level,
            ..NavConfig::default()
        })
        .unwrap();
        nav.set_origin(0, 10.0, 10.0, 1.0);
        let ev = push_pair(&mut nav, 100_000, Some((0.0, 30.0)));
        assert!(!ev.iter().any(|e| matches!(
            e,
            NavEvent::Warning {
                warning: W::AttitudeSource { .. },
                ..
            }
        )));
        assert!((nav.solution().unwrap().velocity_ned_m_s[0] - 1.0).abs() < 1e-12);
    }
}
