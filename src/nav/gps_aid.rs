//! GPS aiding while surfaced: the surfacing machine's view of each fix,
//! the dead-reckoning gate that guards the first fixes of a surfacing,
//! the fading-memory GPS filter (`gps_filter`) and its glitch gate, and
//! what a good filtered fix does — an origin reset on a new good-fix
//! surfacing, slaving the dead reckoner otherwise, and a snapshot for the
//! calibration baselines (`baselines`).

use crate::geo::GeoPoint;
use crate::nav::baselines::FixSnapshot;
use crate::nav::dr::DeadReckoner;
use crate::nav::gps_filter::FixOutcome;
use crate::nav::navigator::{NavEvent, Navigator};
use crate::nav::surfacing::{gate_fix, FixGate, MAX_FIX_GAP_US};
use crate::nav::warning::NavWarning;
use crate::nav::SurfaceState;
use crate::sample::GpsSample;

/// Consecutive, mutually consistent fixes that override the DR glitch gate.
pub(super) const DR_GATE_OVERRIDE_FIXES: usize = 5;

impl Navigator {
    pub(super) fn on_gps(&mut self, g: &GpsSample, ev: &mut Vec<NavEvent>) {
        let gated_good =
            self.surf.state().is_surfaced() && gate_fix(&self.cfg.surfacing, g) == FixGate::Good;
        let before = self.surf.state();
        let (changed, good) = self.surf.on_fix(g);
        if let Some(state) = changed {
            ev.push(NavEvent::SurfaceState {
                time_us: g.time_us,
                state,
            });
        }
        if !gated_good {
            return;
        }
        // After a dropout (no usable fix for longer than the surfacing
        // machine tolerates) the filter's extrapolation at the old velocity
        // is no reference: start it again, so the returning fixes are gated
        // against the dead reckoning with its own σ (which grew meanwhile).
        if self
            .last_gated_fix_us
            .is_some_and(|t| g.time_us.saturating_sub(t) > MAX_FIX_GAP_US)
            && !self.gps.is_empty()
        {
            self.gps.reset();
            self.gps_disagreement_m = 0.0;
        }
        self.last_gated_fix_us = Some(g.time_us);
        let sigma = g.h_acc_m.unwrap_or(self.cfg.gps_default_sigma_m).max(0.1);
        let p = GeoPoint::from_degrees(g.lat_deg, g.lon_deg);
        // Until the filter's own gate is armed, check the first fixes of a
        // surfacing against the dead-reckoned position and its honest σ.
        if !self.gps.settled() && self.dr_gate_refuses(g.time_us, p, sigma, ev) {
            return;
        }
        let outcome = self.gps.push(g.time_us, p, sigma);
        self.gps_disagreement_m = self.gps.disagreement_m();
        if outcome == FixOutcome::Rejected {
            ev.push(NavEvent::Warning {
                time_us: g.time_us,
                warning: NavWarning::GpsFixGlitch {
                    lat_deg: g.lat_deg,
                    lon_deg: g.lon_deg,
                },
            });
            return;
        }
        if !good {
            return;
        }
        let Some((t, filtered, sigma_f)) = self.gps.position() else {
            return;
        };
        if self.dr.is_none() {
            // No trusted position yet: nothing to gate the first fixes
            // against but each other. Start from the filter's run of
            // mutually consistent fixes once it has held for the dwell,
            // whatever was refused before it.
            let dwell_us = (self.cfg.surfacing.dwell_s.max(0.0) * 1e6) as u64;
            if self.gps.consistent_run_us(g.time_us) < dwell_us {
                return;
            }
        }
        let snap = self.fix_snapshot(t, filtered, sigma_f);
        if before != SurfaceState::SurfacedGoodFix || self.dr.is_none() {
            // A new good-fix surfacing: origin reset, and the dive baseline
            // (now, or at the first clean fix).
            self.origin_alt_m = Some(g.alt_m).filter(|a| a.is_finite());
            self.reset_origin_to_fix(g.time_us, filtered, sigma_f, ev);
        } else if let Some(dr) = self.dr.as_mut() {
            dr.slave_to(filtered, sigma_f);
            self.dr_at_gap = None;
            self.blend = None;
            self.last_reset_us = g.time_us;
        }
        if snap.clean {
            self.on_clean_fix(g.time_us, snap, ev);
        }
    }

    /// The dead-reckoning gate: true when fix `p` (1σ `sigma_m`) is refused
    /// as a glitch because it is farther from the dead-reckoned position than
    /// both errors allow — unless [`DR_GATE_OVERRIDE_FIXES`] consistent fixes
    /// say the dead reckoning drifted.
    fn dr_gate_refuses(
        &mut self,
        time_us: u64,
        p: GeoPoint,
        sigma_m: f64,
        ev: &mut Vec<NavEvent>,
    ) -> bool {
        let Some(dr) = self.dr.as_ref() else {
            return false;
        };
        let sigma_dr = dr.sigma_m(self.step_noise(self.cfg.dvl_velocity_sigma_m_s));
        let limit = self.cfg.gps_gate_m.max(4.0 * sigma_dr.hypot(sigma_m));
        let d = self.ell.distance_m(dr.position(), p);
        let far = d > limit; // a NaN distance is not refused here
        if !far {
            self.dr_gate_rejects.clear();
            return false;
        }
        // A run of mutually consistent fixes means the dead reckoning
        // drifted, not the GPS: believe the GPS.
        let consistent = self
            .dr_gate_rejects
            .last()
            .is_none_or(|(_, q)| self.ell.distance_m(*q, p) <= self.cfg.gps_gate_m);
        if !consistent {
            self.dr_gate_rejects.clear();
        }
        self.dr_gate_rejects.push((time_us, p));
        self.gps_disagreement_m = d;
        if self.dr_gate_rejects.len() < DR_GATE_OVERRIDE_FIXES {
            ev.push(NavEvent::Warning {
                time_us,
                warning: NavWarning::GpsFixFarFromDeadReckoning {
                    distance_m: d,
                    limit_m: limit,
                },
            });
            return true;
        }
        if self.dr_gate_rejects.len() == DR_GATE_OVERRIDE_FIXES {
            ev.push(NavEvent::Warning {
                time_us,
                warning: NavWarning::DeadReckoningDrifted {
                    fixes: DR_GATE_OVERRIDE_FIXES,
                    distance_m: d,
                },
            });
        }
        // Bounded: keep only the latest fix once latched.
        let keep = self.dr_gate_rejects.len() - DR_GATE_OVERRIDE_FIXES;
        self.dr_gate_rejects.drain(..keep);
        false
    }

    /// The DVL integral at filtered fix time `t`.
    fn fix_snapshot(&self, t: u64, filtered: GeoPoint, sigma_m: f64) -> FixSnapshot {
        FixSnapshot {
            time_us: t,
            position: filtered,
            sigma_m,
            u_ne_m: self.u_total_ne_m,
            u_basis_ne_m: self.u_basis_total_ne_m,
            lever_ne_m: self.lever_total_ne_m,
            breaks: self.breaks,
            clean: !self.lock_gap_open
                && self.prev.is_some_and(|p| {
                    (t.saturating_sub(p.time_us) as f64) * 1e-3 <= self.cfg.dvl_max_gap_ms
                }),
        }
    }

    /// Restart the dead reckoning at the filtered fix and report how far off
    /// it was; the dive baseline now waits for a clean fix.
    fn reset_origin_to_fix(
        &mut self,
        time_us: u64,
        filtered: GeoPoint,
        sigma_m: f64,
        ev: &mut Vec<NavEvent>,
    ) {
        self.pending_dive = self.dive_start.take();
        let dr_error_m = self
            .dr
            .as_ref()
            .map(|d| self.ell.distance_m(d.position(), filtered));
        let distance_m = self.dr.as_ref().map(|d| d.distance_m()).unwrap_or(0.0);
        self.origin = Some(filtered);
        self.dr = Some(DeadReckoner::new(
            self.ell,
            filtered,
            sigma_m,
            self.cfg.unmodelled_error_fraction,
        ));
        self.reset_counter = self.reset_counter.wrapping_add(1);
        self.dr_at_gap = None;
        self.blend = None;
        self.last_reset_us = time_us;
        self.leg_start = None;
        ev.push(NavEvent::OriginReset {
            time_us,
            lat_deg: filtered.lat_deg(),
            lon_deg: filtered.lon_deg(),
            reset_counter: self.reset_counter,
            dr_error_m,
            distance_m,
        });
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::nav::test_world::*;
    use crate::nav::{CalibrationState, NavConfig, NavEvent, NavSolution, Navigator, SurfaceState};

    #[test]
    fn consistent_fixes_override_a_drifted_dead_reckoning() {
        // A wrong calibration claimed as well determined: the DR is far off
        // at resurfacing, beyond its own 4σ gate. The GPS must win.
        let mut w = World::new();
        w.run(100.0, 1.5, 0.0, true);
        w.depth_m = 10.0;
        w.run(1200.0, 1.5, 0.0, false);
        w.depth_m = 0.0;
        w.run(40.0, 0.5, 0.0, true);
        let mut cfg = NavConfig::default();
        cfg.calibration.enabled = false;
        let mut nav = Navigator::new(cfg).unwrap();
        nav.set_calibration(CalibrationState {
            k: 1.15,
            beta_deg: 0.0,
            k_sigma: 0.001,
            beta_sigma_deg: 0.05,
            baselines: 3,
        });
        let mut events = Vec::new();
        for i in &w.inputs {
            events.extend(nav.push(i));
        }
        let rejected = events
            .iter()
            .filter(|e| matches!(e, NavEvent::Warning { warning, .. } if warning.to_string().contains("rejected as a glitch")))
            .count();
        assert!(
            (1..DR_GATE_OVERRIDE_FIXES).contains(&rejected),
            "{rejected} rejected"
        );
        let resets = events
            .iter()
            .filter(|e| {
                matches!(
                    e,
                    NavEvent::OriginReset {
                        dr_error_m: Some(_),
                        ..
                    }
                )
            })
            .count();
        assert_eq!(resets, 1);
        let sol = nav.solution().unwrap();
        let d = w
            .ell
            .distance_m(GeoPoint::from_degrees(sol.lat_deg, sol.lon_deg), w.pos);
        assert!(d < 3.0, "{d}");
    }

    #[test]
    fn a_50_m_gps_jump_is_rejected_while_surfaced() {
        let (events, nav, w) = glitch_world(Some((59.5, 60.5)), None);
        assert!(events
            .iter()
            .any(|e| matches!(e, NavEvent::Warning { warning, .. } if warning.to_string().contains("glitch"))));
        let sol = nav.solution().unwrap();
        let d = w
            .ell
            .distance_m(GeoPoint::from_degrees(sol.lat_deg, sol.lon_deg), w.pos);
        assert!(d < 3.0, "solution {d} m from truth after the glitch");
        // The jump never moved the solution by tens of metres.
        let mut prev: Option<NavSolution> = None;
        for e in &events {
            if let NavEvent::Solution(s) = e {
                if let Some(p) = prev {
                    let step = w.ell.distance_m(
                        GeoPoint::from_degrees(p.lat_deg, p.lon_deg),
                        GeoPoint::from_degrees(s.lat_deg, s.lon_deg),
                    );
                    assert!(step < 5.0, "solution jumped {step} m");
                }
                prev = Some(*s);
            }
        }
    }

    #[test]
    fn a_persistent_jump_is_refused_for_30_s_with_an_honest_sigma() {
        // 50 m off for 20 s: refused throughout, and while it lasts the
        // reported σ covers the disagreement.
        let (events, nav, w) = glitch_world(Some((40.0, 60.0)), None);
        let mut max_sigma: f64 = 0.0;
        for e in &events {
            if let NavEvent::Solution(s) = e {
                max_sigma = max_sigma.max(s.horizontal_sigma_m);
            }
        }
        assert!(max_sigma >= 24.0, "σ during the disagreement {max_sigma}");
        let sol = nav.solution().unwrap();
        let d = w
            .ell
            .distance_m(GeoPoint::from_degrees(sol.lat_deg, sol.lon_deg), w.pos);
        assert!(
            d < 3.0 && sol.horizontal_sigma_m < 5.0,
            "{d} {}",
            sol.horizontal_sigma_m
        );
    }

    #[test]
    fn fix_lost_mid_surfacing_degrades_then_recovers() {
        let (events, nav, _) = glitch_world(None, Some((50.0, 80.0)));
        let states: Vec<SurfaceState> = events
            .iter()
            .filter_map(|e| match e {
                NavEvent::SurfaceState { state, .. } => Some(*state),
                _ => None,
            })
            .collect();
        let good_entries = states
            .iter()
            .filter(|s| **s == SurfaceState::SurfacedGoodFix)
            .count();
        assert_eq!(good_entries, 2, "{states:?}");
        assert!(states.contains(&SurfaceState::Surfaced));
        // The second good-fix entry is an origin reset that found the DR in place.
        let errs: Vec<f64> = events
            .iter()
            .filter_map(|e| match e {
                NavEvent::OriginReset {
                    dr_error_m: Some(x),
                    ..
                } => Some(*x),
                _ => None,
            })
            .collect();
        assert_eq!(errs.len(), 1);
        assert!(errs[0] < 5.0, "{errs:?}");
        assert_eq!(nav.solution().unwrap().reset_counter, 2);
    }

    /// A surface world at 1 Hz GPS: `mangle(t_s, fix)` sees every fix with
    /// its time since the start of the run and may move it (true) or drop
    /// it (false). Returns the events with the truth at each solution time.
    fn surface_world(
        secs: f64,
        rate_deg_s: impl Fn(f64) -> f64,
        mangle: impl Fn(f64, &mut crate::sample::GpsSample) -> bool,
    ) -> (Vec<NavEvent>, Vec<(u64, GeoPoint)>, World) {
        let mut w = World::new();
        let t0 = w.t_us;
        let mut truth = Vec::new();
        for i in 0..(secs as usize) {
            let n = w.inputs.len();
            w.run(1.0, 1.5, rate_deg_s(i as f64), true);
            truth.push((w.t_us, w.pos));
            let mut keep = Vec::new();
            for mut inp in w.inputs.drain(n..) {
                if let crate::sample::Input::Gps(g) = &mut inp {
                    let t_s = g.time_us.saturating_sub(t0) as f64 * 1e-6;
                    if !mangle(t_s, g) {
                        continue;
                    }
                }
                keep.push(inp);
            }
            w.inputs.extend(keep);
        }
        let mut nav = Navigator::new(NavConfig::default()).unwrap();
        let mut events = Vec::new();
        for i in &w.inputs {
            events.extend(nav.push(i));
        }
        (events, truth, w)
    }

    fn moved(ell: crate::geo::Ellipsoid, g: &mut crate::sample::GpsSample, north_m: f64) {
        let p = ell
            .offset(GeoPoint::from_degrees(g.lat_deg, g.lon_deg), north_m, 0.0)
            .unwrap();
        g.lat_deg = p.lat_deg();
        g.lon_deg = p.lon_deg();
    }

    fn truth_at(truth: &[(u64, GeoPoint)], t_us: u64) -> GeoPoint {
        truth
            .iter()
            .min_by_key(|(t, _)| t.abs_diff(t_us))
            .map(|(_, p)| *p)
            .unwrap()
    }

    #[test]
    fn an_early_glitch_inside_the_first_dwell_still_gives_an_origin_from_the_true_fixes() {
        // Issue 15.4: a 60 m jump from 4 to 12 s after start, inside the
        // first dwell; then true fixes. No trusted position exists yet.
        let ell = crate::geo::Ellipsoid::WGS84;
        let (events, truth, _) = surface_world(
            60.0,
            |_| 0.0,
            |t, g| {
                if (4.0..12.0).contains(&t) {
                    moved(ell, g, 60.0);
                }
                true
            },
        );
        let t0 = 1_000_000u64;
        let resets: Vec<(u64, f64, f64)> = events
            .iter()
            .filter_map(|e| match e {
                NavEvent::OriginReset {
                    time_us,
                    lat_deg,
                    lon_deg,
                    ..
                } => Some((*time_us, *lat_deg, *lon_deg)),
                _ => None,
            })
            .collect();
        assert!(!resets.is_empty(), "no origin at all");
        let (t, lat, lon) = resets[0];
        let since_return_s = (t - t0) as f64 * 1e-6 - 12.0;
        assert!(
            (0.0..=5.0 + 5.0).contains(&since_return_s),
            "origin {since_return_s} s after the true fixes returned"
        );
        let d = ell.distance_m(GeoPoint::from_degrees(lat, lon), truth_at(&truth, t));
        assert!(d < 3.0, "origin {d} m from truth");
        // Every solution from then on is near the truth.
        let sols: Vec<&NavSolution> = events
            .iter()
            .filter_map(|e| match e {
                NavEvent::Solution(s) => Some(s),
                _ => None,
            })
            .collect();
        assert!(sols.len() > 100, "{} solutions", sols.len());
        for s in sols {
            let d = ell.distance_m(
                GeoPoint::from_degrees(s.lat_deg, s.lon_deg),
                truth_at(&truth, s.time_us),
            );
            assert!(d < 3.0, "solution {d} m from truth at {}", s.time_us);
        }
    }

    /// A surface leg with a 20 s dropout (fixes lost from 120 to 140 s)
    /// while the vehicle turns through 180°, so the GPS filter's
    /// extrapolation at the old velocity is far off when the fixes return;
    /// `glitch` moves the first 4 returning fixes 60 m.
    fn dropout_world(glitch: bool) -> (Vec<NavEvent>, Vec<(u64, GeoPoint)>) {
        let ell = crate::geo::Ellipsoid::WGS84;
        let (events, truth, _) = surface_world(
            200.0,
            |t| {
                if (120.0..140.0).contains(&t) {
                    9.0
                } else {
                    0.0
                }
            },
            move |t, g| {
                if (120.0..140.0).contains(&t) {
                    return false;
                }
                if glitch && (140.0..144.0).contains(&t) {
                    moved(ell, g, 60.0);
                }
                true
            },
        );
        (events, truth)
    }

    #[test]
    fn returning_fixes_after_a_surface_dropout_are_taken_within_one_dwell() {
        // Issue 16.4.
        let ell = crate::geo::Ellipsoid::WGS84;
        let (events, truth) = dropout_world(false);
        let t0 = 1_000_000u64;
        let good_again = events.iter().find_map(|e| match e {
            NavEvent::SurfaceState {
                time_us,
                state: SurfaceState::SurfacedGoodFix,
            } if *time_us > t0 + 140_000_000 => Some(*time_us),
            _ => None,
        });
        let good_again = good_again.expect("never a good fix again");
        let reset = events.iter().find_map(|e| match e {
            NavEvent::OriginReset {
                time_us,
                dr_error_m: Some(err),
                ..
            } if *time_us > t0 + 140_000_000 => Some((*time_us, *err)),
            _ => None,
        });
        let (t_reset, err) = reset.expect("the returning fixes were never taken");
        let after_s = (t_reset - t0) as f64 * 1e-6 - 140.0;
        assert!(after_s <= 5.0 + 1.0, "taken {after_s} s after the return");
        assert!(t_reset >= good_again);
        assert!(err < 5.0, "DR error at the return {err} m");
        assert!(!events.iter().any(|e| matches!(
            e,
            NavEvent::Warning { time_us, warning: NavWarning::GpsFixGlitch { .. } } if *time_us > t0 + 140_000_000
        )), "a true returning fix was refused as a glitch");
        let last = events
            .iter()
            .rev()
            .find_map(|e| match e {
                NavEvent::Solution(s) => Some(*s),
                _ => None,
            })
            .unwrap();
        let d = ell.distance_m(
            GeoPoint::from_degrees(last.lat_deg, last.lon_deg),
            truth_at(&truth, last.time_us),
        );
        assert!(d < 3.0, "{d}");
    }

    #[test]
    fn a_60_m_glitch_returning_from_a_surface_dropout_is_refused() {
        let ell = crate::geo::Ellipsoid::WGS84;
        let (events, truth) = dropout_world(true);
        let t0 = 1_000_000u64;
        assert!(events.iter().any(|e| matches!(
            e,
            NavEvent::Warning {
                warning: NavWarning::GpsFixFarFromDeadReckoning { .. },
                ..
            }
        )));
        for e in &events {
            if let NavEvent::Solution(s) = e {
                let d = ell.distance_m(
                    GeoPoint::from_degrees(s.lat_deg, s.lon_deg),
                    truth_at(&truth, s.time_us),
                );
                assert!(
                    d < 5.0,
                    "solution {d} m from truth at {} s",
                    (s.time_us - t0) as f64 * 1e-6
                );
            }
            if let NavEvent::OriginReset {
                time_us,
                lat_deg,
                lon_deg,
                ..
            } = e
            {
                let d = ell.distance_m(
                    GeoPoint::from_degrees(*lat_deg, *lon_deg),
                    truth_at(&truth, *time_us),
                );
                assert!(d < 3.0, "origin {d} m from truth");
            }
        }
        // The true fixes after the glitch are taken.
        assert!(events.iter().any(|e| matches!(
            e,
            NavEvent::OriginReset { time_us, .. } if *time_us > t0 + 144_000_000 && *time_us < t0 + 151_000_000
        )));
    }
}
