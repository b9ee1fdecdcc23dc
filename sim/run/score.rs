//! Scoring a fast run against truth: the truth between steps, the dives
//! found on it, the scored dive and its target point, each navigator's
//! errors on it, the smoothed dive's report, and [`RunResult::report`]
//! putting them together into the Table-1 [`SimReport`].

use super::{heading_model, Fix, RunError, RunResult, Score, SimReport, SmoothedReport};
use crate::geo::{Ellipsoid, GeoPoint};
use crate::nav::smoother::{ClosedBy, DiveFix, SmoothRefusal, SmoothedDive};
use crate::sim::truth::{interpolate, TruthState};
use geographiclib_rs::{Geodesic, InverseGeodesic};

/// The truth at any time (linear interpolation between truth steps).
pub fn truth_at(truth: &[TruthState], time_us: u64) -> TruthState {
    state_at(
        truth,
        truth.partition_point(|s| s.time_us <= time_us),
        time_us,
    )
}

/// The truth at `time_us` from `i`, the number of truth steps at or before it.
fn state_at(truth: &[TruthState], i: usize, time_us: u64) -> TruthState {
    if i == 0 {
        return truth[0];
    }
    if i >= truth.len() {
        return truth[truth.len() - 1];
    }
    interpolate(&truth[i - 1], &truth[i], time_us)
}

/// [`truth_at`] along a track in time order: the index `partition_point`
/// gives, found by stepping on from the previous time's (the truth is in
/// time order, so the same index, the same state bit for bit) instead of a
/// binary search over the whole run per solution; a time before the
/// previous one, or far after it, searches again.
struct TruthCursor<'a> {
    truth: &'a [TruthState],
    i: usize,
    last_us: Option<u64>,
}

impl<'a> TruthCursor<'a> {
    fn new(truth: &'a [TruthState]) -> Self {
        TruthCursor {
            truth,
            i: 0,
            last_us: None,
        }
    }

    fn at(&mut self, time_us: u64) -> TruthState {
        let t = self.truth;
        let mut i = match self.last_us {
            Some(last) if time_us >= last => self.i,
            _ => 0,
        };
        // Every step before `i` is at or before the previous time, so at or
        // before this one: the partition point is at or after `i`.
        let mut steps = 0;
        while i < t.len() && t[i].time_us <= time_us && steps < 16 {
            i += 1;
            steps += 1;
        }
        if steps == 16 {
            i += t[i..].partition_point(|s| s.time_us <= time_us);
        }
        self.i = i;
        self.last_us = Some(time_us);
        state_at(t, i, time_us)
    }
}

/// [`Ellipsoid::distance_m`] on WGS-84 with the geodesic built once for
/// many distances (the same computation, so the same bits).
struct Distance(Geodesic);

impl Distance {
    fn wgs84() -> Distance {
        Distance(Ellipsoid::WGS84.geodesic())
    }

    fn m(&self, p1: GeoPoint, p2: GeoPoint) -> f64 {
        self.0
            .inverse(p1.lat_deg(), p1.lon_deg(), p2.lat_deg(), p2.lon_deg())
    }
}

/// Dives found on the truth: (index of the first submerged state, index of
/// the first state back at the surface, or the last index).
pub fn dives(truth: &[TruthState], surface_depth_m: f64) -> Vec<(usize, usize)> {
    let mut out = Vec::new();
    let mut start = None;
    for (i, s) in truth.iter().enumerate() {
        let under = s.depth_m > surface_depth_m;
        match (under, start) {
            (true, None) => start = Some(i),
            (false, Some(a)) => {
                out.push((a, i));
                start = None;
            }
            _ => {}
        }
    }
    if let Some(a) = start {
        out.push((a, truth.len() - 1));
    }
    out
}

/// Error of a navigator track against truth along the scored dive:
/// (distance travelled on the dive, error) per solution.
pub fn error_series(
    truth: &[TruthState],
    track: &[Fix],
    t0_us: u64,
    t1_us: u64,
) -> Vec<(u64, f64, f64)> {
    let e = Ellipsoid::WGS84;
    let d0 = truth_at(truth, t0_us).distance_m;
    let a = track.partition_point(|f| f.time_us < t0_us);
    let b = track.partition_point(|f| f.time_us <= t1_us);
    track[a..b]
        .iter()
        .map(|f| {
            let tr = truth_at(truth, f.time_us);
            (
                f.time_us,
                tr.distance_m - d0,
                e.distance_m(f.position(), tr.position()),
            )
        })
        .collect()
}

fn score_track(
    name: &str,
    scenario: &str,
    truth: &[TruthState],
    track: &[Fix],
    t0: u64,
    t1: u64,
    t_target: u64,
) -> Result<Score, RunError> {
    score_track_errors(name, scenario, truth, track, (t0, t1, t_target)).map(|(s, _, _)| s)
}

/// [`score_track`], with the error of every solution of the dive
/// (`track[a..]`) and `a`.
fn score_track_errors(
    name: &str,
    scenario: &str,
    truth: &[TruthState],
    track: &[Fix],
    (t0, t1, t_target): (u64, u64, u64),
) -> Result<(Score, Vec<f64>, usize), RunError> {
    let dist = Distance::wgs84();
    let not = |reason: String| RunError::NotScorable {
        scenario: scenario.to_string(),
        reason,
    };
    let d0 = truth_at(truth, t0).distance_m;
    let a = track.partition_point(|f| f.time_us < t0);
    let b = track.partition_point(|f| f.time_us <= t1);
    if b <= a {
        return Err(not(format!(
            "the {name} navigator produced no solution during the scored dive ({:.0}–{:.0} s)",
            t0 as f64 * 1e-6,
            t1 as f64 * 1e-6
        )));
    }
    let mut cursor = TruthCursor::new(truth);
    let errors: Vec<f64> = track[a..b]
        .iter()
        .map(|f| dist.m(f.position(), cursor.at(f.time_us).position()))
        .collect();
    // (error, distance travelled) of solution i, the error taken from `errors`.
    let err = |i: usize| {
        let f = &track[i];
        let err = match i.checked_sub(a).and_then(|j| errors.get(j)) {
            Some(&e) => e,
            None => dist.m(f.position(), truth_at(truth, f.time_us).position()),
        };
        (err, truth_at(truth, f.time_us).distance_m - d0)
    };
    let (term_err, term_dist) = err(b - 1);
    let bt = track.partition_point(|f| f.time_us <= t_target);
    let (tgt_err, tgt_dist) = err(if bt > a { bt - 1 } else { a });
    let max_error_m = errors.iter().copied().fold(0.0, f64::max);
    let median_error_m = percentile(&errors, 50.0);
    let score = Score {
        terminal_error_m: term_err,
        relative_error: term_err / term_dist.max(1e-9),
        target_error_m: tgt_err,
        target_relative_error: tgt_err / tgt_dist.max(1e-9),
        max_error_m,
        median_error_m,
    };
    Ok((score, errors, a))
}

/// The smoothed dive of the scored dive [t0, t1] (truth times; the
/// navigator's start fix is a few seconds later, when it sees the depth
/// below its hysteresis), or the refusal of the first dive not closed before it.
fn smoothed_for(r: &RunResult, t0: u64, t1: u64) -> Option<&Result<SmoothedDive, SmoothRefusal>> {
    r.smoothed_dives
        .iter()
        .find(|d| match d {
            Ok(s) => s.closed_by.start.time_us <= t1 && s.closed_by.end.time_us >= t1,
            Err(_) => false,
        })
        .or_else(|| {
            let closed_before = r
                .smoothed_dives
                .iter()
                .take_while(|d| matches!(d, Ok(s) if s.closed_by.end.time_us < t0))
                .count();
            r.smoothed_dives.get(closed_before).filter(|d| d.is_err())
        })
}

/// The smoothed points as a scoring track.
pub fn smoothed_track(s: &SmoothedDive) -> Vec<Fix> {
    s.points
        .iter()
        .map(|p| Fix {
            time_us: p.time_us,
            lat_deg: p.lat_deg,
            lon_deg: p.lon_deg,
            k: s.k,
            beta_deg: s.beta_deg,
            sigma_m: p.sigma_m,
        })
        .collect()
}

fn smoothed_report(r: &RunResult, realtime: &Score, t0: u64, t1: u64, tt: u64) -> SmoothedReport {
    let refused = |reason: String| SmoothedReport {
        smoothed: false,
        reason: Some(reason),
        score: None,
        closure_m: None,
        max_correction_m: None,
        k: None,
        beta_deg: None,
        sigma_coverage_95: None,
        sigma_coverage_1sigma_north: None,
        terminal_error_ratio: None,
        max_error_ratio: None,
        median_error_ratio: None,
        two_fix_floor_m: None,
    };
    let s = match smoothed_for(r, t0, t1) {
        None => return refused("no dive record spans the scored dive".into()),
        Some(Err(e)) => return refused(e.to_string()),
        Some(Ok(s)) => s,
    };
    let track = smoothed_track(s);
    let window = (t0, t1, tt);
    let (score, errors, first) =
        match score_track_errors("smoothed", &r.scenario.name, &r.truth, &track, window) {
            Ok(sc) => sc,
            Err(e) => return refused(e.to_string()),
        };
    let e = Ellipsoid::WGS84;
    let dist = Distance::wgs84();
    // Points in time order: those of the window are the scored ones, whose
    // errors are known already.
    let sorted = s.points.windows(2).all(|w| w[0].time_us <= w[1].time_us);
    let (mut in95, mut in1, mut n) = (0usize, 0usize, 0usize);
    let origin = GeoPoint::from_degrees(s.closed_by.start.lat_deg, s.closed_by.start.lon_deg);
    let mut cursor = TruthCursor::new(&r.truth);
    for (i, p) in s
        .points
        .iter()
        .enumerate()
        .filter(|(_, p)| p.time_us >= t0 && p.time_us <= t1)
    {
        let tr = cursor.at(p.time_us);
        n += 1;
        let known = i.checked_sub(first).and_then(|j| errors.get(j));
        let error_m = match known {
            Some(&d) if sorted => d,
            _ => dist.m(GeoPoint::from_degrees(p.lat_deg, p.lon_deg), tr.position()),
        };
        if error_m <= 2.45 * p.sigma_m {
            in95 += 1;
        }
        if let Ok((tn, _)) = e.local_ne_m(origin, tr.position()) {
            if (p.north_m - tn).abs() <= p.sigma_m {
                in1 += 1;
            }
        }
    }
    let frac = |k: usize| (n > 0).then(|| k as f64 / n as f64);
    SmoothedReport {
        smoothed: true,
        reason: None,
        closure_m: Some(s.closure_m),
        max_correction_m: Some(s.max_correction_m),
        k: Some(s.k),
        beta_deg: Some(s.beta_deg),
        sigma_coverage_95: frac(in95),
        sigma_coverage_1sigma_north: frac(in1),
        terminal_error_ratio: Some(score.terminal_error_m / realtime.terminal_error_m),
        max_error_ratio: Some(score.max_error_m / realtime.max_error_m),
        median_error_ratio: Some(score.median_error_m / realtime.median_error_m),
        two_fix_floor_m: two_fix_floor_m(r, &s.closed_by),
        score: Some(score),
    }
}

/// |e_start + e_end| / 2 of the fixes that closed a dive (see
/// [`SmoothedReport::two_fix_floor_m`]).
fn two_fix_floor_m(r: &RunResult, by: &ClosedBy) -> Option<f64> {
    let e = Ellipsoid::WGS84;
    let err = |f: &DiveFix| {
        let fix = GeoPoint::from_degrees(f.lat_deg, f.lon_deg);
        e.local_ne_m(truth_at(&r.truth, f.time_us).position(), fix)
            .ok()
    };
    let (a, b) = (err(&by.start)?, err(&by.end)?);
    Some(0.5 * (a.0 + b.0).hypot(a.1 + b.1))
}

/// The scored dive: (start time, resurfacing time, target-point time, index, count).
pub fn scored_dive(r: &RunResult) -> Result<(u64, u64, u64, usize, usize), RunError> {
    let not = |reason: String| RunError::NotScorable {
        scenario: r.scenario.name.clone(),
        reason,
    };
    let ds = dives(&r.truth, r.scenario.scoring.surface_depth_m);
    if ds.is_empty() {
        return Err(not("the mission has no dive".into()));
    }
    let idx = r.scenario.scoring.dive.unwrap_or(ds.len());
    if idx > ds.len() {
        return Err(not(format!(
            "scoring.dive = {idx} but the mission has {} dives",
            ds.len()
        )));
    }
    let (a, b) = ds[idx - 1];
    let dist = Distance::wgs84();
    let p0 = r.truth[a].position();
    // The last of the farthest (as `max_by`), each distance computed once.
    let far = (a..=b)
        .step_by(10)
        .chain(std::iter::once(b))
        .map(|i| (dist.m(p0, r.truth[i].position()), i))
        .max_by(|x, y| x.0.total_cmp(&y.0))
        .map_or(b, |(_, i)| i);
    Ok((
        r.truth[a].time_us,
        r.truth[b].time_us,
        r.truth[far].time_us,
        idx,
        ds.len(),
    ))
}

impl RunResult {
    /// Score the run (Table 1).
    pub fn report(&self) -> Result<SimReport, RunError> {
        let (t0, t1, tt, idx, n) = scored_dive(self)?;
        let name = &self.scenario.name;
        let unc = score_track(
            "uncalibrated",
            name,
            &self.truth,
            &self.uncalibrated,
            t0,
            t1,
            tt,
        )?;
        let calib = score_track(
            "calibrated",
            name,
            &self.truth,
            &self.calibrated,
            t0,
            t1,
            tt,
        )?;
        // The navigator leaves the surface (and closes a surface-leg
        // baseline) only below surface_depth_m + hysteresis_m: the
        // calibration in use for the dive is the one in effect then.
        let surf = &self.scenario.nav.surfacing;
        let t_nav_dive = self
            .truth
            .iter()
            .find(|s| s.time_us >= t0 && s.depth_m > surf.surface_depth_m + surf.hysteresis_m)
            .map(|s| s.time_us + 2_000_000)
            .unwrap_or(t0)
            .min(t1);
        let in_use = self
            .calibration_in_use
            .iter()
            .rev()
            .find(|(t, _)| *t <= t_nav_dive)
            .map(|(_, c)| *c)
            .unwrap_or(self.calibration_in_use[0].1);
        let e = Ellipsoid::WGS84;
        let d0 = truth_at(&self.truth, t0);
        let ds = dives(&self.truth, self.scenario.scoring.surface_depth_m);
        let calibration_dive_net_m = ds[..idx - 1]
            .iter()
            .map(|&(a, b)| e.distance_m(self.truth[a].position(), self.truth[b].position()))
            .fold(0.0, f64::max);
        let tgt = truth_at(&self.truth, tt);
        let a = self.calibrated.partition_point(|f| f.time_us < t0);
        let b = self.calibrated.partition_point(|f| f.time_us <= t1);
        let a = a.max(self.calibrated.partition_point(|f| f.time_us < t_nav_dive));
        let calibration_fixed_during_dive = self.calibrated[a..b.max(a)]
            .iter()
            .all(|f| f.k == in_use.k && f.beta_deg == in_use.beta_deg);
        let smoothed = smoothed_report(self, &calib, t0, t1, tt);
        let deviation = self
            .deviation_in_use
            .iter()
            .rev()
            .find(|(t, _)| *t <= t_nav_dive)
            .and_then(|(_, d)| *d);
        let constant_model = if self.constant_model.is_empty() {
            None
        } else {
            Some(score_track(
                "constant-model",
                name,
                &self.truth,
                &self.constant_model,
                t0,
                t1,
                tt,
            )?)
        };
        let calibrated_2d = if self.calibrated_2d.is_empty() {
            None
        } else {
            Some(score_track(
                "calibrated 2-D",
                name,
                &self.truth,
                &self.calibrated_2d,
                t0,
                t1,
                tt,
            )?)
        };
        Ok(SimReport {
            scenario: name.clone(),
            seed: self.seed,
            distance_m: truth_at(&self.truth, t1).distance_m - d0.distance_m,
            target_distance_m: tgt.distance_m - d0.distance_m,
            target_net_m: e.distance_m(d0.position(), tgt.position()),
            uncalibrated: unc,
            calibrated: calib,
            calibrated_2d,
            k_true: self.scenario.dvl.k,
            k_est: in_use.k,
            k_sigma: in_use.k_sigma,
            beta_true_deg: self.scenario.dvl.beta_deg,
            beta_est_deg: in_use.beta_deg,
            beta_sigma_deg: in_use.beta_sigma_deg,
            calibration_baselines: in_use.baselines,
            calibration_fixed_during_dive,
            scored_dive: idx,
            dives: n,
            dive_start_s: t0 as f64 * 1e-6,
            dive_end_s: t1 as f64 * 1e-6,
            calibration_dive_net_m,
            heading_bias_deg: self.scenario.heading.errors().bias_deg,
            counts: self.counts,
            smoothed,
            heading_model: heading_model(&self.scenario),
            deviation,
            constant_model,
            deviation_message: self
                .deviation_messages
                .iter()
                .rev()
                .find(|(t, _)| *t <= t_nav_dive)
                .map(|(_, m)| m.clone()),
        })
    }
}

/// Percentile p ∈ [0, 100] (the lead's `nav::metrics::quantile`: linear
/// interpolation between order statistics; NaN when empty).
pub fn percentile(values: &[f64], p: f64) -> f64 {
    crate::nav::metrics::quantile(values, (p / 100.0).clamp(0.0, 1.0)).unwrap_or(f64::NAN)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::nav::CalibrationState;
    use crate::sim::run::SampleCounts;
    use crate::sim::scenario::Scenario;
    use crate::sim::simulator::Simulator;

    #[test]
    fn percentiles() {
        let v = [5.0, 1.0, 3.0, 2.0, 4.0];
        assert_eq!(percentile(&v, 50.0), 3.0);
        assert_eq!(percentile(&v, 0.0), 1.0);
        assert_eq!(percentile(&v, 100.0), 5.0);
        assert!((percentile(&v, 95.0) - 4.8).abs() < 1e-12);
    }

    /// Scoring checked against tracks made from the truth with a known error.
    #[test]
    fn scoring_measures_known_errors() {
        let s = Scenario::load("lake").unwrap();
        let mut sim = Simulator::new(&s, 1).unwrap();
        sim.record_truth();
        sim.run_to_end();
        let truth = sim.truth_history().to_vec();
        let e = Ellipsoid::WGS84;
        // A constant 10 m offset north, and an error growing as 1 % of the
        // distance travelled on the dive (pointing east).
        let (a, b) = *dives(&truth, 0.5).last().unwrap();
        let d0 = truth[a].distance_m;
        let mk = |f: &dyn Fn(&TruthState) -> GeoPoint| -> Vec<Fix> {
            truth
                .iter()
                .step_by(2)
                .map(|t| {
                    let p = f(t);
                    Fix {
                        time_us: t.time_us,
                        lat_deg: p.lat_deg(),
                        lon_deg: p.lon_deg(),
                        k: 1.0,
                        beta_deg: 0.0,
                        sigma_m: 1.0,
                    }
                })
                .collect()
        };
        let offset = mk(&|t| e.direct(t.position(), 0.0, 10.0));
        let growing = mk(&|t| e.direct(t.position(), 90.0, 0.01 * (t.distance_m - d0).max(0.0)));
        let r = RunResult {
            scenario: s.clone(),
            seed: 1,
            truth: truth.clone(),
            uncalibrated: offset,
            calibrated: growing,
            calibrated_2d: Vec::new(),
            calibration_events: Vec::new(),
            calibration_in_use: vec![(
                0,
                CalibrationState {
                    k: 1.0,
                    beta_deg: 0.0,
                    k_sigma: 0.1,
                    beta_sigma_deg: 1.0,
                    baselines: 0,
                },
            )],
            origin_resets: 0,
            counts: SampleCounts::default(),
            smoothed_dives: Vec::new(),
            constant_model: Vec::new(),
            deviation_in_use: vec![(0, None)],
            deviation_messages: Vec::new(),
        };
        let rep = r.report().unwrap();
        assert!(!rep.smoothed.smoothed && rep.smoothed.reason.is_some());
        assert_eq!(rep.scored_dive, 2);
        let dist = truth[b].distance_m - d0;
        assert!((rep.distance_m - dist).abs() < 0.5);
        assert!(
            (rep.uncalibrated.terminal_error_m - 10.0).abs() < 1e-3,
            "{:?}",
            rep.uncalibrated
        );
        assert!((rep.uncalibrated.target_error_m - 10.0).abs() < 1e-3);
        assert!((rep.uncalibrated.relative_error - 10.0 / rep.distance_m).abs() < 1e-5);
        assert!(
            (rep.calibrated.relative_error - 0.01).abs() < 1e-4,
            "{:?}",
            rep.calibrated
        );
        assert!((rep.calibrated.target_relative_error - 0.01).abs() < 1e-4);
        assert!((rep.calibrated.max_error_m - 0.01 * dist).abs() < 0.2);
        assert!(rep.calibration_fixed_during_dive);
    }

    /// Each distance is computed once and reused (the smoothed coverage,
    /// the terminal error, the target point): the results are those of
    /// `Ellipsoid::distance_m` point by point, bit for bit.
    #[test]
    fn reused_errors_are_the_point_by_point_ones() {
        let s = Scenario::load("lake").unwrap();
        let r = crate::sim::run::run(&s, 2).unwrap();
        let (t0, t1, tt, ..) = scored_dive(&r).unwrap();
        let e = Ellipsoid::WGS84;
        let err = |lat, lon, t| {
            e.distance_m(
                GeoPoint::from_degrees(lat, lon),
                truth_at(&r.truth, t).position(),
            )
        };
        let (score, errors, a) =
            score_track_errors("calibrated", "lake", &r.truth, &r.calibrated, (t0, t1, tt))
                .unwrap();
        assert!(errors.len() > 1000);
        for (f, got) in r.calibrated[a..].iter().zip(&errors) {
            assert_eq!(
                got.to_bits(),
                err(f.lat_deg, f.lon_deg, f.time_us).to_bits()
            );
        }
        assert_eq!(score.terminal_error_m, *errors.last().unwrap());
        // The target point: the last farthest truth state, every 10th.
        let (da, db) = *dives(&r.truth, s.scoring.surface_depth_m).last().unwrap();
        let p0 = r.truth[da].position();
        let far = (da..=db)
            .step_by(10)
            .chain(std::iter::once(db))
            .max_by(|&i, &j| {
                e.distance_m(p0, r.truth[i].position())
                    .total_cmp(&e.distance_m(p0, r.truth[j].position()))
            })
            .unwrap();
        assert_eq!(tt, r.truth[far].time_us);
        // The smoothed report's coverage, counted the slow way.
        let rep = r.report().unwrap();
        let Some(Ok(sm)) = smoothed_for(&r, t0, t1) else {
            panic!("the lake dive is smoothed")
        };
        let window: Vec<_> = sm
            .points
            .iter()
            .filter(|p| p.time_us >= t0 && p.time_us <= t1)
            .collect();
        let in95 = window
            .iter()
            .filter(|p| err(p.lat_deg, p.lon_deg, p.time_us) <= 2.45 * p.sigma_m)
            .count();
        assert!(in95 > 0, "{in95} of {}", window.len());
        assert_eq!(
            rep.smoothed.sigma_coverage_95,
            Some(in95 as f64 / window.len() as f64)
        );
    }

    #[test]
    fn dives_are_found_on_the_truth() {
        let s = Scenario::load("lake").unwrap();
        let mut sim = Simulator::new(&s, 1).unwrap();
        sim.record_truth();
        sim.run_to_end();
        let ds = dives(sim.truth_history(), 0.5);
        assert_eq!(ds.len(), 2);
        let h = sim.truth_history();
        let (a, b) = ds[1];
        let d = h[b].distance_m - h[a].distance_m;
        assert!((d - 2400.0).abs() < 60.0, "{d}");
    }
}
