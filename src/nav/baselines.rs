//! Calibration baselines and the adoption rule: snapshots of the DVL
//! integral at clean filtered fixes, surface-leg and dive baselines formed
//! between them, re-identification of k and β (batch or recursive, see
//! `calib`) and the rule that adopts a new estimate only when it is better
//! determined than the one in use.

use crate::geo::GeoPoint;
use crate::nav::calib::{identify, Baseline, BaselineKind, CalibError, Estimate, SolveOptions};
use crate::nav::chain::ChainFix;
use crate::nav::config::BaselineWeighting;
use crate::nav::config::HeadingModel;
use crate::nav::deviation::{identify_deviation, DeviationOptions};
use crate::nav::navigator::{NavEvent, Navigator};
use crate::nav::warning::{baseline_kind_text, NavWarning};
use serde::{Deserialize, Serialize};

/// Baselines kept for re-identification (oldest dropped first).
pub const MAX_BASELINES: usize = 64;

/// The identified calibration with its uncertainty.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct CalibrationState {
    pub k: f64,
    pub beta_deg: f64,
    pub k_sigma: f64,
    pub beta_sigma_deg: f64,
    pub baselines: u32,
}

impl CalibrationState {
    /// (σ_k/k)² + σ_β² (β in rad): the spread the adoption rule compares
    /// with [`Estimate::spread`].
    fn spread(&self) -> f64 {
        (self.k_sigma / self.k).powi(2) + self.beta_sigma_deg.to_radians().powi(2)
    }
}

/// Snapshot of the accumulated DVL displacement at a filtered fix.
#[derive(Debug, Clone, Copy)]
pub(super) struct FixSnapshot {
    pub(super) time_us: u64,
    pub(super) position: GeoPoint,
    pub(super) sigma_m: f64,
    pub(super) u_ne_m: [f64; 2],
    /// The deviation model's regressors at this fix (`Navigator::u_basis_total_ne_m`).
    pub(super) u_basis_ne_m: [[f64; 2]; 4],
    pub(super) lever_ne_m: [f64; 2],
    /// Unbridgeable DVL gaps so far: a baseline is only valid between
    /// snapshots with the same count.
    pub(super) breaks: u32,
    /// The DVL integral was complete at this fix (no lock gap open, DVL not
    /// silent). Baselines only start and end at clean snapshots: a gap still
    /// open at a fix would be bridged later, on the wrong side of it.
    pub(super) clean: bool,
}

impl Navigator {
    /// Leaving the surface: close the surface leg, remember the dive start.
    pub(super) fn on_dive(&mut self, time_us: u64, ev: &mut Vec<NavEvent>) {
        if let (Some(start), Some(end)) = (self.leg_start.take(), self.last_clean_fix) {
            if end.time_us > start.time_us && end.breaks == start.breaks {
                let b = self.baseline(BaselineKind::SurfaceLeg, &start, &end);
                // With surface segments, the rest of the phase since the last
                // segment is used only when long enough (no warning for it).
                let segments = self.cfg.calibration.surface_segment_m > 0.0;
                if !segments || b.net_m() >= self.cfg.calibration.min_baseline_m {
                    self.add_baseline_and_identify(time_us, b, (&start, &end), ev);
                }
            }
        }
        self.pending_dive = None;
        self.dive_start = self.last_clean_fix;
        self.gps.reset();
        self.gps_disagreement_m = 0.0;
    }

    /// A clean good fix while surfaced: close the pending dive baseline,
    /// open the surface leg if none is open, remember the fix.
    pub(super) fn on_clean_fix(&mut self, time_us: u64, snap: FixSnapshot, ev: &mut Vec<NavEvent>) {
        if let Some(start) = self.pending_dive.take() {
            if start.breaks == snap.breaks {
                let b = self.baseline(BaselineKind::Dive, &start, &snap);
                self.add_baseline_and_identify(time_us, b, (&start, &snap), ev);
            } else {
                ev.push(NavEvent::Warning {
                    time_us,
                    warning: NavWarning::DiveBaselineDiscarded {
                        bridge_max_s: self.cfg.bridge_max_s,
                    },
                });
            }
        }
        if self.leg_start.is_none() {
            self.leg_start = Some(snap);
        }
        self.close_surface_segment(time_us, &snap, ev);
        self.last_clean_fix = Some(snap);
    }

    /// While surfaced: once the DVL's net displacement since the open
    /// segment's first fix reaches `surface_segment_m`, the segment becomes
    /// a baseline and the next one starts at this fix. Consecutive segments
    /// share a fix, so their GPS errors are correlated (and GPS error is
    /// correlated over minutes): they are weighted jointly, see `chain`.
    fn close_surface_segment(&mut self, time_us: u64, snap: &FixSnapshot, ev: &mut Vec<NavEvent>) {
        let seg_m = self.cfg.calibration.surface_segment_m;
        let Some(start) = self.leg_start else {
            return;
        };
        if seg_m <= 0.0 || snap.time_us <= start.time_us {
            return;
        }
        if start.breaks != snap.breaks {
            self.leg_start = Some(*snap);
            return;
        }
        let du = (snap.u_ne_m[0] - start.u_ne_m[0]).hypot(snap.u_ne_m[1] - start.u_ne_m[1]);
        if du >= seg_m {
            let b = self.baseline(BaselineKind::SurfaceLeg, &start, snap);
            self.add_baseline_and_identify(time_us, b, (&start, snap), ev);
            self.leg_start = Some(*snap);
        }
    }

    fn baseline(&self, kind: BaselineKind, a: &FixSnapshot, b: &FixSnapshot) -> Baseline {
        let gps = self
            .ell
            .local_ne_m(a.position, b.position)
            .unwrap_or((f64::NAN, f64::NAN));
        Baseline {
            kind,
            start_time_us: a.time_us,
            end_time_us: b.time_us,
            u_ne_m: [b.u_ne_m[0] - a.u_ne_m[0], b.u_ne_m[1] - a.u_ne_m[1]],
            u_basis_ne_m: std::array::from_fn(|j| {
                [
                    b.u_basis_ne_m[j][0] - a.u_basis_ne_m[j][0],
                    b.u_basis_ne_m[j][1] - a.u_basis_ne_m[j][1],
                ]
            }),
            lever_ne_m: [
                b.lever_ne_m[0] - a.lever_ne_m[0],
                b.lever_ne_m[1] - a.lever_ne_m[1],
            ],
            gps_ne_m: [gps.0, gps.1],
            sigma_m: a.sigma_m.hypot(b.sigma_m),
        }
    }

    /// Keep a usable baseline, re-identify k and β and apply the adoption
    /// rule. The baseline (between the fixes `ends`) joins the chain of
    /// baselines sharing fixes and is kept in its decorrelated form.
    fn add_baseline_and_identify(
        &mut self,
        time_us: u64,
        b: Baseline,
        ends: (&FixSnapshot, &FixSnapshot),
        ev: &mut Vec<NavEvent>,
    ) {
        if !self.cfg.calibration.enabled || !b.gps_ne_m.iter().all(|x| x.is_finite()) {
            return;
        }
        if b.net_m() < self.cfg.calibration.min_baseline_m {
            ev.push(NavEvent::Warning {
                time_us,
                warning: NavWarning::BaselineTooShort {
                    kind: b.kind,
                    net_m: b.net_m(),
                    min_m: self.cfg.calibration.min_baseline_m,
                },
            });
            return;
        }
        let chain_fix = |s: &FixSnapshot| ChainFix {
            time_us: s.time_us,
            sigma_m: s.sigma_m,
        };
        let b = match self.cfg.calibration.baseline_weighting {
            BaselineWeighting::Joint => self.chain.whiten(&b, chain_fix(ends.0), chain_fix(ends.1)),
            BaselineWeighting::Independent => b,
        };
        if self.baselines.len() == MAX_BASELINES {
            self.baselines.remove(0);
        }
        self.baselines.push(b);
        match self.identify_from_baselines(&b) {
            Ok(estimate) => self.offer_calibration(time_us, b.kind, estimate, ev),
            Err(error) => ev.push(NavEvent::Warning {
                time_us,
                warning: NavWarning::NotReidentified {
                    kind: b.kind,
                    error,
                },
            }),
        }
        if self.cfg.calibration.resolved_heading_model() == HeadingModel::Deviation {
            self.identify_deviation_model(time_us, ev);
        }
    }

    /// `heading_model = "deviation"`: re-solve the deviation model over the
    /// kept baselines; the newest accepted solve (it uses every kept
    /// baseline) replaces the model in use. A refusal keeps the model in use
    /// (or the constant k, β) and says why and what to do.
    fn identify_deviation_model(&mut self, time_us: u64, ev: &mut Vec<NavEvent>) {
        let c = &self.cfg.calibration;
        let opts = DeviationOptions {
            min_baseline_m: c.min_baseline_m,
            huber_threshold: c.huber_threshold,
            max_iterations: 20,
            harmonics: c.deviation_harmonics,
            max_sigma_deg: c.deviation_max_sigma_deg,
        };
        let warning = match identify_deviation(&self.baselines, opts) {
            Ok(model) => {
                let (max_departure_deg, _) = model.departure_deg();
                self.deviation = Some(model);
                NavWarning::DeviationAdopted {
                    harmonics: model.harmonics(),
                    baselines: model.baselines,
                    max_departure_deg,
                }
            }
            Err(error) => NavWarning::DeviationRefused {
                error,
                kept_model: self.deviation.is_some(),
            },
        };
        ev.push(NavEvent::Warning { time_us, warning });
    }

    /// Batch re-solve over the kept baselines, or one recursive update with
    /// the newest baseline `b` (already kept).
    fn identify_from_baselines(&mut self, b: &Baseline) -> Result<Estimate, CalibError> {
        match self.recursive.as_mut() {
            Some(rec) => {
                rec.add(b);
                rec.estimate().ok_or(CalibError::Singular)
            }
            None => identify(
                &self.baselines,
                SolveOptions {
                    min_baseline_m: self.cfg.calibration.min_baseline_m,
                    huber_threshold: self.cfg.calibration.huber_threshold,
                    max_iterations: 20,
                },
            ),
        }
    }

    /// The adoption rule: a new estimate replaces the calibration in use
    /// only when its spread is smaller.
    fn offer_calibration(
        &mut self,
        time_us: u64,
        kind: BaselineKind,
        e: Estimate,
        ev: &mut Vec<NavEvent>,
    ) {
        let estimate = CalibrationState {
            k: e.k,
            beta_deg: e.beta_rad.to_degrees(),
            k_sigma: e.k_sigma,
            beta_sigma_deg: e.beta_sigma_rad.to_degrees(),
            baselines: e.used as u32,
        };
        let kind = baseline_kind_text(kind);
        let adopted = e.spread() < self.cal.spread();
        let reason = if adopted {
            format!("{kind}: better determined than the calibration in use")
        } else {
            format!("{kind}: not better determined than the calibration in use; kept")
        };
        if adopted {
            self.cal = estimate;
        }
        ev.push(NavEvent::Calibration {
            time_us,
            estimate,
            adopted,
            reason,
        });
    }
}

#[cfg(test)]
mod tests {
    use crate::geo::GeoPoint;
    use crate::nav::test_world::*;
    use crate::nav::{NavConfig, NavEvent, Navigator};
    use crate::sample::Input;

    #[test]
    fn identifies_k_and_beta_and_resets_origin() {
        // The single-leg rule (one surface baseline, closed at the dive);
        // surface segments are tested below.
        let mut cfg = NavConfig::default();
        cfg.calibration.surface_segment_m = 0.0;
        let (events, nav, w) = run_mission(cfg);
        let resets: Vec<_> = events
            .iter()
            .filter_map(|e| match e {
                NavEvent::OriginReset { dr_error_m, .. } => Some(*dr_error_m),
                _ => None,
            })
            .collect();
        assert_eq!(resets.len(), 2, "first origin and the resurfacing");
        assert_eq!(resets[0], None);
        let cals: Vec<_> = events
            .iter()
            .filter_map(|e| match e {
                NavEvent::Calibration {
                    estimate, adopted, ..
                } => Some((*estimate, *adopted)),
                _ => None,
            })
            .collect();
        assert_eq!(cals.len(), 2, "surface leg then dive: {events:?}");
        let (first, adopted) = cals[0];
        assert!(adopted);
        assert!((first.k - K_TRUE).abs() < 0.003, "k {}", first.k);
        assert!(
            (first.beta_deg - BETA_TRUE_DEG).abs() < 0.2,
            "β {}",
            first.beta_deg
        );
        // After the dive, with the surface-leg calibration in use, the DR
        // error at resurfacing is small against a 1.5 km dive.
        let err = resets[1].unwrap();
        assert!(err < 3.0, "calibrated dive error {err} m");
        let cal = nav.calibration();
        assert!((cal.k - K_TRUE).abs() < 0.002 && (cal.beta_deg - BETA_TRUE_DEG).abs() < 0.1);
        assert_eq!(cal.baselines, 2);
        // The solution follows the truth at the end.
        let sol = nav.solution().unwrap();
        let d = w
            .ell
            .distance_m(GeoPoint::from_degrees(sol.lat_deg, sol.lon_deg), w.pos);
        assert!(d < 3.0, "final {d}");
        assert_eq!(sol.reset_counter, 2);
    }

    #[test]
    fn uncalibrated_dive_error_is_the_installation_error() {
        let mut cfg = NavConfig::default();
        cfg.calibration.enabled = false;
        let (events, _, _) = run_mission(cfg);
        let err = events
            .iter()
            .filter_map(|e| match e {
                NavEvent::OriginReset {
                    dr_error_m: Some(x),
                    distance_m,
                    ..
                } => Some((*x, *distance_m)),
                _ => None,
            })
            .next()
            .unwrap();
        // k = 1.035, β = 2.5°: about 5.5 % of distance travelled (net is
        // less than travelled on a turning track, so allow a wide band).
        let rel = err.0 / err.1;
        assert!(
            rel > 0.02 && rel < 0.07,
            "uncalibrated relative error {rel}"
        );
        assert!(!events
            .iter()
            .any(|e| matches!(e, NavEvent::Calibration { .. })));
    }

    #[test]
    fn a_lock_gap_across_the_dive_start_does_not_bias_k() {
        let mut w = World::new();
        w.run(400.0, 1.5, 0.0, true);
        let gap_start = w.t_us - 20_000_000;
        w.depth_m = 10.0;
        w.run(600.0, 1.5, 0.1, false);
        w.depth_m = 0.0;
        w.run(30.0, 0.5, 0.0, true);
        let gap_end = gap_start + 50_000_000;
        for i in w.inputs.iter_mut() {
            if let Input::Dvl(d) = i {
                if (gap_start..gap_end).contains(&d.time_us) {
                    d.valid = false;
                    d.velocity_frd_m_s = [0.0; 3];
                }
            }
        }
        let mut nav = Navigator::new(NavConfig::default()).unwrap();
        let mut cals = Vec::new();
        for i in &w.inputs {
            for e in nav.push(i) {
                if let NavEvent::Calibration { estimate, .. } = e {
                    cals.push(estimate);
                }
            }
        }
        assert!(!cals.is_empty());
        for c in &cals {
            assert!((c.k - K_TRUE).abs() < 0.004, "biased k {c:?}");
        }
    }

    fn adopted_before(events: &[NavEvent], t_us: u64) -> Vec<crate::nav::CalibrationState> {
        events
            .iter()
            .filter_map(|e| match e {
                NavEvent::Calibration {
                    time_us,
                    estimate,
                    adopted: true,
                    ..
                } if *time_us < t_us => Some(*estimate),
                _ => None,
            })
            .collect()
    }

    /// A compass swing at the surface: a 150 m box (net ≈ 0), then a dive.
    fn box_swing_then_dive(cfg: NavConfig) -> (Vec<NavEvent>, u64) {
        let mut w = World::new();
        w.run(10.0, 0.0, 0.0, true);
        for _ in 0..4 {
            w.run(100.0, 1.5, 0.0, true);
            w.run(6.0, 1.5, 15.0, true);
        }
        let dive_us = w.t_us;
        w.depth_m = 10.0;
        w.run(900.0, 1.5, 0.1, false);
        w.depth_m = 0.0;
        w.run(30.0, 0.5, 0.0, true);
        let mut nav = Navigator::new(cfg).unwrap();
        let mut events = Vec::new();
        for i in &w.inputs {
            events.extend(nav.push(i));
        }
        (events, dive_us)
    }

    fn dive_error_fraction(events: &[NavEvent]) -> f64 {
        events
            .iter()
            .find_map(|e| match e {
                NavEvent::OriginReset {
                    dr_error_m: Some(x),
                    distance_m,
                    ..
                } => Some(x / distance_m),
                _ => None,
            })
            .unwrap()
    }

    #[test]
    fn a_box_swing_before_the_first_dive_calibrates_before_the_dive() {
        let (events, dive_us) = box_swing_then_dive(NavConfig::default());
        let before = adopted_before(&events, dive_us);
        assert!(!before.is_empty(), "no calibration before the dive");
        let c = before.last().unwrap();
        // Within 3σ (σ ≈ 1 % and 0.6° from ~2 segments of 100 m each).
        assert!((c.k - K_TRUE).abs() < 3.0 * c.k_sigma, "k {c:?}");
        assert!(
            (c.beta_deg - BETA_TRUE_DEG).abs() < 3.0 * c.beta_sigma_deg,
            "β {c:?}"
        );
        assert!(c.baselines >= 2, "segments of the box: {c:?}");
        let calibrated = dive_error_fraction(&events);
        eprintln!("box swing, then dive: error {calibrated}");
        assert!(calibrated < 0.015, "dive error {calibrated}");
        // The single-leg rule learns nothing from the box (net ≈ 0) and the
        // dive runs uncalibrated.
        let mut old = NavConfig::default();
        old.calibration.surface_segment_m = 0.0;
        let (events, dive_us) = box_swing_then_dive(old);
        assert!(adopted_before(&events, dive_us).is_empty());
        let uncalibrated = dive_error_fraction(&events);
        eprintln!("single-leg rule: error {uncalibrated}");
        assert!(uncalibrated > 0.02, "dive error {uncalibrated}");
    }

    #[test]
    fn a_vehicle_that_never_dives_calibrates() {
        let mut w = World::new();
        w.run(10.0, 0.0, 0.0, true);
        w.run(1200.0, 1.5, 0.05, true); // a long surface transit, slowly turning
        let mut nav = Navigator::new(NavConfig::default()).unwrap();
        let mut events = Vec::new();
        for i in &w.inputs {
            events.extend(nav.push(i));
        }
        assert!(!adopted_before(&events, u64::MAX).is_empty());
        let c = nav.calibration();
        assert!((c.k - K_TRUE).abs() < 0.005, "k {c:?}");
        assert!((c.beta_deg - BETA_TRUE_DEG).abs() < 0.3, "β {c:?}");
        // σ honest: the truth within 3σ.
        assert!((c.k - K_TRUE).abs() < 3.0 * c.k_sigma, "{c:?}");
        assert!(
            (c.beta_deg - BETA_TRUE_DEG).abs() < 3.0 * c.beta_sigma_deg,
            "{c:?}"
        );
    }
}
