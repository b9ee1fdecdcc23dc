//! The fast run: the simulator owns time, sensor bytes go through the
//! decoders, the samples feed two navigators (uncalibrated: k = 1, β = 0,
//! calibration off; calibrated: calibration on), and the result is scored
//! against truth out of sample. When the calibrated navigator uses the
//! heading-deviation model (`heading_model = "deviation"`, the default for
//! a magnetic/AHRS heading class), a third navigator runs the constant
//! k, β model on the same samples, so both are scored on the same runs.
//!
//! When the truth vehicle pitches and rolls
//! (`[attitude] model` not `level`), a third navigator, calibrated with
//! `attitude_source = "level"`, gets the same samples: the 2-D result
//! (attitude ignored) beside the levelled one.
//!
//! Scoring: the scored dive is the last dive (or `scoring.dive`). The
//! calibration in use when it starts was learnt only on earlier surface legs
//! and dives. Errors are geodesic distances between a navigator's solution
//! and the truth at the solution's time of validity, taken at the end of the
//! dive (the last solution before the truth resurfaces) and at the dive's
//! farthest point from its start (the paper's "target point"). Relative
//! error = error / distance travelled over ground on the dive up to that point.

use super::decode::PortDecoder;
use super::scenario::Scenario;
use super::simulator::{Output, Port, Simulator};
use super::truth::{interpolate, TruthState};
use crate::geo::{Ellipsoid, GeoPoint};
use crate::nav::deviation::DeviationModel;
use crate::nav::smoother::{
    smooth_dive, ClosedBy, DiveCollector, DiveFix, SmoothRefusal, SmoothedDive, SmootherConfig,
};
use crate::nav::{
    CalibrationState, HeadingModel, NavConfig, NavConfigError, NavEvent, NavWarning, Navigator,
};
use crate::sample::Input;
use serde::{Deserialize, Serialize};

/// Why a run could not be scored.
#[derive(Debug, thiserror::Error)]
pub enum RunError {
    #[error(transparent)]
    NavConfig(#[from] NavConfigError),
    #[error(transparent)]
    Scenario(#[from] super::scenario::ScenarioError),
    #[error("scenario {scenario}: {reason}")]
    NotScorable { scenario: String, reason: String },
}

/// One navigator solution, reduced to what scoring and plots need.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Fix {
    pub time_us: u64,
    pub lat_deg: f64,
    pub lon_deg: f64,
    pub k: f64,
    pub beta_deg: f64,
    /// The navigator's 1σ horizontal uncertainty per axis (m).
    #[serde(default)]
    pub sigma_m: f64,
}

impl Fix {
    pub fn position(&self) -> GeoPoint {
        GeoPoint::from_degrees(self.lat_deg, self.lon_deg)
    }
}

/// A calibration event of the calibrated navigator.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CalibrationRecord {
    pub time_us: u64,
    pub estimate: CalibrationState,
    pub adopted: bool,
    pub reason: String,
}

/// Everything a fast run produced.
#[derive(Debug, Clone)]
pub struct RunResult {
    pub scenario: Scenario,
    pub seed: u64,
    /// Truth at every truth step.
    pub truth: Vec<TruthState>,
    pub uncalibrated: Vec<Fix>,
    pub calibrated: Vec<Fix>,
    /// The calibrated navigator with attitude ignored (2-D eq. 5), on the
    /// same samples; empty for a level truth vehicle.
    pub calibrated_2d: Vec<Fix>,
    pub calibration_events: Vec<CalibrationRecord>,
    /// The calibrated navigator's calibration in use, after each change.
    pub calibration_in_use: Vec<(u64, CalibrationState)>,
    pub origin_resets: u32,
    pub counts: SampleCounts,
    /// Every dive of the calibrated navigator, smoothed after it closed
    /// (`nav::smoother`, from the samples and fixes the recorder would hold),
    /// or why not; the last one may be a dive that never closed.
    pub smoothed_dives: Vec<Result<SmoothedDive, SmoothRefusal>>,
    /// With the deviation model: the constant-model navigator's solutions
    /// on the same samples (empty otherwise).
    pub constant_model: Vec<Fix>,
    /// The calibrated navigator's deviation model in use, after each change.
    pub deviation_in_use: Vec<(u64, Option<DeviationModel>)>,
    /// The deviation model's warnings (adopted / refused), as sent.
    pub deviation_messages: Vec<(u64, String)>,
}

#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct SampleCounts {
    pub dvl: u64,
    pub dvl_invalid: u64,
    pub heading: u64,
    pub gps: u64,
    pub depth: u64,
    pub utc: u64,
    /// Autopilot roll/pitch samples.
    #[serde(default)]
    pub attitude: u64,
    pub rejected_lines: u64,
    pub warnings: u64,
}

/// Errors of one navigator on the scored dive.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Score {
    /// At the end of the scored dive (m).
    pub terminal_error_m: f64,
    /// terminal_error_m / distance travelled on the dive (fraction).
    pub relative_error: f64,
    /// At the dive's farthest point from its start (m).
    pub target_error_m: f64,
    /// target_error_m / distance travelled up to the target point (fraction).
    pub target_relative_error: f64,
    /// Largest error during the dive (m).
    pub max_error_m: f64,
    /// Median error over the dive's solutions (m).
    pub median_error_m: f64,
}

/// The smoothed track of the scored dive against the real-time (calibrated) one.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SmoothedReport {
    /// False when the smoother refused the scored dive (`reason` says why).
    pub smoothed: bool,
    pub reason: Option<String>,
    /// Scored like the others, on the same window (None when refused).
    pub score: Option<Score>,
    /// Real-time dead reckoning's closure at the resurfacing fix (m).
    pub closure_m: Option<f64>,
    /// Largest distance between the smoothed and the real-time track (m).
    pub max_correction_m: Option<f64>,
    /// k, β after re-identification with the dive's baseline and smoothing.
    pub k: Option<f64>,
    pub beta_deg: Option<f64>,
    /// Fraction of smoothed points whose error lies within 2.45 σ (the 95 %
    /// circle of the per-axis σ), and within 1 σ per axis (north).
    pub sigma_coverage_95: Option<f64>,
    pub sigma_coverage_1sigma_north: Option<f64>,
    /// smoothed / real-time: terminal, largest and median error.
    pub terminal_error_ratio: Option<f64>,
    pub max_error_ratio: Option<f64>,
    pub median_error_ratio: Option<f64>,
    /// The two-fix floor of this dive (m): |e_start + e_end| / 2, the
    /// fixes' errors against truth. A smoother whose dead reckoning were
    /// perfect, closed by these two fixes weighted equally, would be off
    /// by this much everywhere on the dive.
    #[serde(default)]
    pub two_fix_floor_m: Option<f64>,
}

/// The Table-1 report of one run (also the `--json` output).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SimReport {
    pub scenario: String,
    pub seed: u64,
    /// Distance travelled over ground on the scored dive (m).
    pub distance_m: f64,
    /// Distance travelled up to the target point (m).
    pub target_distance_m: f64,
    /// Net displacement from the dive start to the target point (m).
    pub target_net_m: f64,
    pub uncalibrated: Score,
    pub calibrated: Score,
    /// After calibration with attitude ignored (2-D), same samples; only
    /// for a truth vehicle that pitches and rolls.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub calibrated_2d: Option<Score>,
    pub k_true: f64,
    pub k_est: f64,
    pub k_sigma: f64,
    pub beta_true_deg: f64,
    pub beta_est_deg: f64,
    pub beta_sigma_deg: f64,
    /// Baselines the calibration in use was learnt from.
    pub calibration_baselines: u32,
    /// True when every calibrated solution of the scored dive used the
    /// calibration in use at its start (out-of-sample scoring held).
    pub calibration_fixed_during_dive: bool,
    /// 1-based index of the scored dive, and the number of dives.
    pub scored_dive: usize,
    pub dives: usize,
    pub dive_start_s: f64,
    pub dive_end_s: f64,
    /// Net displacement of the longest dive before the scored one (m).
    pub calibration_dive_net_m: f64,
    /// Constant heading bias of the sensor (deg): the identified β absorbs −bias.
    pub heading_bias_deg: f64,
    pub counts: SampleCounts,
    /// The smoothed track of the scored dive (closure-error smoother).
    pub smoothed: SmoothedReport,
    /// The heading model of the calibrated navigator.
    #[serde(default = "constant_model")]
    pub heading_model: HeadingModel,
    /// With the deviation model: the deviation model in use for the scored
    /// dive (None: refused, the constant k, β was used) and the constant
    /// model's score on the same samples.
    #[serde(default)]
    pub deviation: Option<DeviationModel>,
    #[serde(default)]
    pub constant_model: Option<Score>,
    /// The deviation model's last message before the scored dive (why a
    /// harmonic was refused, or what was adopted).
    #[serde(default)]
    pub deviation_message: Option<String>,
}

fn constant_model() -> HeadingModel {
    HeadingModel::Constant
}

/// The 2-D comparison navigator's configuration, when the truth vehicle
/// is not level: the calibrated one with `attitude_source = "level"`.
fn nav_config_2d(s: &Scenario) -> Option<NavConfig> {
    use super::scenario::AttitudeModel;
    if s.attitude.model == AttitudeModel::Level
        || s.nav.attitude_source == crate::nav::AttitudeSource::Level
    {
        return None;
    }
    let mut c = s.nav.clone();
    c.calibration.enabled = true;
    c.attitude_source = crate::nav::AttitudeSource::Level;
    Some(c)
}

fn nav_configs(s: &Scenario) -> (NavConfig, NavConfig) {
    let mut cal = s.nav.clone();
    cal.calibration.enabled = true;
    cal.calibration.heading_model = Some(heading_model(s));
    let mut unc = s.nav.clone();
    unc.calibration.enabled = false;
    unc.calibration.k = 1.0;
    unc.calibration.beta_deg = 0.0;
    (unc, cal)
}

/// The calibrated navigator's heading model: `[nav.calibration]
/// heading_model` when the scenario sets it, else by heading class
/// (`fog`: constant; `ahrs`, `magnetic`: deviation).
pub fn heading_model(s: &Scenario) -> HeadingModel {
    s.nav
        .calibration
        .heading_model
        .unwrap_or(s.heading.class.default_heading_model())
}

/// Run a scenario in-process, as fast as the CPU allows.
pub fn run(scenario: &Scenario, seed: u64) -> Result<RunResult, RunError> {
    let (unc_cfg, cal_cfg) = nav_configs(scenario);
    let mut constant = if cal_cfg.calibration.resolved_heading_model() == HeadingModel::Deviation {
        let mut c = cal_cfg.clone();
        c.calibration.heading_model = Some(HeadingModel::Constant);
        c.calibration.deviation = None;
        Some(Navigator::new(c)?)
    } else {
        None
    };
    let mut unc = Navigator::new(unc_cfg)?;
    let smoother_cfg = SmootherConfig::from_nav(&cal_cfg);
    let mut cal = Navigator::new(cal_cfg)?;
    let mut cal_2d = nav_config_2d(scenario).map(Navigator::new).transpose()?;
    let mut collector = DiveCollector::new();
    let mut sim = Simulator::new(scenario, seed)?;
    sim.record_truth();
    let mut decoders =
        [Port::Dvl, Port::Heading, Port::Gnss].map(|p| PortDecoder::new(scenario, p));
    let mut res = RunResult {
        scenario: scenario.clone(),
        seed,
        truth: Vec::new(),
        uncalibrated: Vec::new(),
        calibrated: Vec::new(),
        calibrated_2d: Vec::new(),
        calibration_events: Vec::new(),
        calibration_in_use: vec![(0, cal.calibration())],
        origin_resets: 0,
        counts: SampleCounts::default(),
        smoothed_dives: Vec::new(),
        constant_model: Vec::new(),
        deviation_in_use: vec![(0, cal.deviation().copied())],
        deviation_messages: Vec::new(),
    };
    let mut inputs: Vec<Input> = Vec::new();
    let mut t_us = 0u64;
    while !sim.is_finished() {
        t_us += 10_000_000;
        let step = sim.step_until(t_us);
        for e in step.emissions {
            match e.output {
                Output::Serial { port, bytes } => {
                    let d = decoders
                        .iter_mut()
                        .find(|d| d.port() == port)
                        .expect("a decoder per port");
                    inputs.extend(d.push(&bytes, e.time_us));
                }
                Output::Autopilot(i) => inputs.push(i),
            }
            for input in inputs.drain(..) {
                count(&mut res.counts, &input);
                for ev in unc.push(&input) {
                    match ev {
                        NavEvent::Solution(s) => res.uncalibrated.push(fix(&s)),
                        NavEvent::Warning { .. } => res.counts.warnings += 1,
                        _ => {}
                    }
                }
                if let Some(c) = constant.as_mut() {
                    for ev in c.push(&input) {
                        if let NavEvent::Solution(s) = ev {
                            res.constant_model.push(fix(&s));
                        }
                    }
                }
                if let Some(n2) = cal_2d.as_mut() {
                    for ev in n2.push(&input) {
                        if let NavEvent::Solution(s) = ev {
                            res.calibrated_2d.push(fix(&s));
                        }
                    }
                }
                let mut changed = false;
                collector.push_input(&input);
                for ev in cal.push(&input) {
                    if let Some(rec) = collector.push_event(
                        &ev,
                        cal.calibration(),
                        cal.baselines(),
                        cal.deviation(),
                    ) {
                        res.smoothed_dives.push(smooth_dive(&rec, &smoother_cfg));
                    }
                    match ev {
                        NavEvent::Solution(s) => res.calibrated.push(fix(&s)),
                        NavEvent::Calibration {
                            time_us,
                            estimate,
                            adopted,
                            reason,
                        } => {
                            changed = true;
                            res.calibration_events.push(CalibrationRecord {
                                time_us,
                                estimate,
                                adopted,
                                reason,
                            });
                        }
                        NavEvent::OriginReset { .. } => res.origin_resets += 1,
                        NavEvent::Warning { time_us, warning } => {
                            res.counts.warnings += 1;
                            if matches!(
                                warning,
                                NavWarning::DeviationAdopted { .. }
                                    | NavWarning::DeviationRefused { .. }
                            ) {
                                changed = true;
                                res.deviation_messages.push((time_us, warning.to_string()));
                            }
                        }
                        NavEvent::SurfaceState { .. } => changed = true,
                    }
                }
                if changed {
                    let c = cal.calibration();
                    if res
                        .calibration_in_use
                        .last()
                        .map(|(_, l)| *l != c)
                        .unwrap_or(true)
                    {
                        res.calibration_in_use.push((input.time_us(), c));
                    }
                    let d = cal.deviation().copied();
                    if res
                        .deviation_in_use
                        .last()
                        .map(|(_, l)| *l != d)
                        .unwrap_or(true)
                    {
                        res.deviation_in_use.push((input.time_us(), d));
                    }
                }
            }
        }
    }
    if let Some(rec) = collector.finish() {
        res.smoothed_dives.push(smooth_dive(&rec, &smoother_cfg));
    }
    res.counts.rejected_lines = decoders.iter().map(|d| d.rejected()).sum();
    res.truth = sim.truth_history().to_vec();
    Ok(res)
}

fn fix(s: &crate::nav::NavSolution) -> Fix {
    Fix {
        time_us: s.time_us,
        lat_deg: s.lat_deg,
        lon_deg: s.lon_deg,
        k: s.k,
        beta_deg: s.beta_deg,
        sigma_m: s.horizontal_sigma_m,
    }
}

fn count(c: &mut SampleCounts, i: &Input) {
    match i {
        Input::Dvl(d) => {
            c.dvl += 1;
            if !d.valid {
                c.dvl_invalid += 1;
            }
        }
        Input::Heading(_) => c.heading += 1,
        Input::Gps(_) => c.gps += 1,
        Input::Depth(_) => c.depth += 1,
        Input::Utc(_) => c.utc += 1,
        Input::Attitude(_) => c.attitude += 1,
    }
}

/// The truth at any time (linear interpolation between truth steps).
pub fn truth_at(truth: &[TruthState], time_us: u64) -> TruthState {
    let i = truth.partition_point(|s| s.time_us <= time_us);
    if i == 0 {
        return truth[0];
    }
    if i >= truth.len() {
        return truth[truth.len() - 1];
    }
    interpolate(&truth[i - 1], &truth[i], time_us)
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
    let e = Ellipsoid::WGS84;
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
    let err = |f: &Fix| {
        let tr = truth_at(truth, f.time_us);
        (
            e.distance_m(f.position(), tr.position()),
            tr.distance_m - d0,
        )
    };
    let last = &track[b - 1];
    let (term_err, term_dist) = err(last);
    let bt = track.partition_point(|f| f.time_us <= t_target);
    let tgt = if bt > a { &track[bt - 1] } else { &track[a] };
    let (tgt_err, tgt_dist) = err(tgt);
    let errors: Vec<f64> = track[a..b].iter().map(|f| err(f).0).collect();
    let max_error_m = errors.iter().copied().fold(0.0, f64::max);
    let median_error_m = percentile(&errors, 50.0);
    Ok(Score {
        terminal_error_m: term_err,
        relative_error: term_err / term_dist.max(1e-9),
        target_error_m: tgt_err,
        target_relative_error: tgt_err / tgt_dist.max(1e-9),
        max_error_m,
        median_error_m,
    })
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
    let score = match score_track("smoothed", &r.scenario.name, &r.truth, &track, t0, t1, tt) {
        Ok(sc) => sc,
        Err(e) => return refused(e.to_string()),
    };
    let e = Ellipsoid::WGS84;
    let (mut in95, mut in1, mut n) = (0usize, 0usize, 0usize);
    let origin = GeoPoint::from_degrees(s.closed_by.start.lat_deg, s.closed_by.start.lon_deg);
    for p in s
        .points
        .iter()
        .filter(|p| p.time_us >= t0 && p.time_us <= t1)
    {
        let tr = truth_at(&r.truth, p.time_us);
        n += 1;
        if e.distance_m(GeoPoint::from_degrees(p.lat_deg, p.lon_deg), tr.position())
            <= 2.45 * p.sigma_m
        {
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
    let e = Ellipsoid::WGS84;
    let p0 = r.truth[a].position();
    let far = (a..=b)
        .step_by(10)
        .chain(std::iter::once(b))
        .max_by(|&i, &j| {
            e.distance_m(p0, r.truth[i].position())
                .total_cmp(&e.distance_m(p0, r.truth[j].position()))
        })
        .unwrap_or(b);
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

impl SimReport {
    /// The paper's Table 1, as text.
    pub fn table(&self) -> String {
        let mut s = String::new();
        s.push_str(&format!(
            "reckon sim — scenario `{}`, seed {}\nscored dive {} of {}: {:.0}–{:.0} s, {:.1} m travelled (target point at {:.1} m, {:.1} m from the dive start)\n\n",
            self.scenario,
            self.seed,
            self.scored_dive,
            self.dives,
            self.dive_start_s,
            self.dive_end_s,
            self.distance_m,
            self.target_distance_m,
            self.target_net_m
        ));
        s.push_str("| dead reckoning | end: abs. error | end: rel. | target point: abs. error | target point: rel. |\n");
        s.push_str("|---|---|---|---|---|\n");
        let after = match (self.heading_model, &self.deviation) {
            (HeadingModel::Deviation, Some(_)) => "after calibration (deviation model)",
            (HeadingModel::Deviation, None) => {
                "after calibration (deviation refused: constant k, β)"
            }
            (HeadingModel::Constant, _) => "after calibration",
        };
        let mut rows = vec![
            ("before calibration", &self.uncalibrated),
            (after, &self.calibrated),
        ];
        if let Some(c) = &self.constant_model {
            rows.push(("after calibration, constant k, β (same samples)", c));
        }
        for (name, sc) in rows {
            s.push_str(&format!(
                "| {name} | {:.2} m | {:.2} % | {:.2} m | {:.2} % |\n",
                sc.terminal_error_m,
                100.0 * sc.relative_error,
                sc.target_error_m,
                100.0 * sc.target_relative_error
            ));
        }
        if let Some(sc) = &self.calibrated_2d {
            s.push_str(&format!(
                "| after calibration, attitude ignored (2-D) | {:.2} m | {:.2} % | {:.2} m | {:.2} % |\n",
                sc.terminal_error_m,
                100.0 * sc.relative_error,
                sc.target_error_m,
                100.0 * sc.target_relative_error
            ));
        }
        match &self.smoothed.score {
            Some(sc) => s.push_str(&format!(
                "| smoothed after resurfacing | {:.2} m | {:.2} % | {:.2} m | {:.2} % |\n\nlargest / median error on the dive: real-time {:.2} m / {:.2} m, smoothed {:.2} m / {:.2} m (ratios {:.2} / {:.2}); closure {:.2} m, largest correction {:.2} m; smoothed σ covers {:.1} % of points (2.45 σ)\n",
                sc.terminal_error_m,
                100.0 * sc.relative_error,
                sc.target_error_m,
                100.0 * sc.target_relative_error,
                self.calibrated.max_error_m,
                self.calibrated.median_error_m,
                sc.max_error_m,
                sc.median_error_m,
                self.smoothed.max_error_ratio.unwrap_or(f64::NAN),
                self.smoothed.median_error_ratio.unwrap_or(f64::NAN),
                self.smoothed.closure_m.unwrap_or(f64::NAN),
                self.smoothed.max_correction_m.unwrap_or(f64::NAN),
                100.0 * self.smoothed.sigma_coverage_95.unwrap_or(f64::NAN),
            )),
            None => s.push_str(&format!(
                "\nsmoothed: not smoothed ({})\n",
                self.smoothed.reason.as_deref().unwrap_or("unknown")
            )),
        }
        s.push_str(&format!(
            "\nk: true {:.4}, identified {:.4} ± {:.4}\nβ: true {:.3}°, identified {:.3}° ± {:.3}° (heading bias {:+.3}° is absorbed as −bias)\ncalibration learnt before the dive from {} baseline(s){}; longest earlier dive {:.0} m net\n",
            self.k_true,
            self.k_est,
            self.k_sigma,
            self.beta_true_deg,
            self.beta_est_deg,
            self.beta_sigma_deg,
            self.heading_bias_deg,
            self.calibration_baselines,
            if self.calibration_fixed_during_dive {
                ", unchanged during it"
            } else {
                ", CHANGED during it (not out of sample)"
            },
            self.calibration_dive_net_m
        ));
        if let Some(m) = &self.deviation_message {
            s.push_str(&format!("last deviation message before the dive: {m}\n"));
        }
        if let Some(d) = &self.deviation {
            let (max, mean) = d.departure_deg();
            s.push_str(&format!(
                "heading deviation model: {} harmonic(s) from {} baselines; β(H) departs from a constant by up to {max:.2}° (mean {mean:.2}°)\n",
                d.harmonics(),
                d.baselines
            ));
        } else if self.heading_model == HeadingModel::Deviation {
            s.push_str("heading deviation model: refused before the scored dive (the constant k, β was used)\n");
        }
        s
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
