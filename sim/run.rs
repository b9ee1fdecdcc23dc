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

mod score;
mod table;

use super::decode::PortDecoder;
use super::scenario::Scenario;
use super::simulator::{Output, Port, Simulator};
use super::truth::TruthState;
use crate::geo::GeoPoint;
use crate::nav::deviation::DeviationModel;
use crate::nav::smoother::{
    smooth_dive, DiveCollector, SmoothRefusal, SmoothedDive, SmootherConfig,
};
use crate::nav::{
    CalibrationState, HeadingModel, NavConfig, NavConfigError, NavEvent, NavWarning, Navigator,
};
use crate::sample::Input;
use serde::{Deserialize, Serialize};

pub use score::{dives, error_series, percentile, scored_dive, smoothed_track, truth_at};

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
    let mut collector = DiveCollector::new(&smoother_cfg);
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
    // Each navigator's events of one input, in one buffer reused throughout.
    let mut evs = Vec::new();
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
                    d.push_into(&bytes, e.time_us, &mut inputs);
                }
                Output::Autopilot(i) => inputs.push(i),
            }
            for input in inputs.drain(..) {
                count(&mut res.counts, &input);
                unc.push_into(&input, &mut evs);
                for ev in evs.drain(..) {
                    match ev {
                        NavEvent::Solution(s) => res.uncalibrated.push(fix(&s)),
                        NavEvent::Warning { .. } => res.counts.warnings += 1,
                        _ => {}
                    }
                }
                if let Some(c) = constant.as_mut() {
                    c.push_into(&input, &mut evs);
                    for ev in evs.drain(..) {
                        if let NavEvent::Solution(s) = ev {
                            res.constant_model.push(fix(&s));
                        }
                    }
                }
                if let Some(n2) = cal_2d.as_mut() {
                    n2.push_into(&input, &mut evs);
                    for ev in evs.drain(..) {
                        if let NavEvent::Solution(s) = ev {
                            res.calibrated_2d.push(fix(&s));
                        }
                    }
                }
                let mut changed = false;
                collector.push_input(&input);
                cal.push_into(&input, &mut evs);
                for ev in evs.drain(..) {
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
    res.truth = sim.take_truth_history();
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
