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
use crate::nav::surfacing::{gate_fix, FixGate};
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
        let snap = self.fix_snapshot(t, filtered, sigma_f);
        if before != SurfaceState::SurfacedGoodFix {
            // A new good-fix surfacing: origin reset, and the dive baseline
            // (now, or at the first clean fix).
            self.origin_alt_m = Some(g.alt_m).filter(|a| a.is_finite());
            self.reset_origin_to_fix(g.time_us, filtered, sigma_f, ev);
        } else if let Some(dr) = self.dr.as_mut() {
            dr.slave_to(filtered, sigma_f);
            self.dr_at_gap = None;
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
}
