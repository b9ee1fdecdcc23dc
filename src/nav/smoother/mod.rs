//! Closure-error smoothing of one dive (issue 13), in the pure core.
//!
//! Between a dive's start fix and its resurfacing fix the real-time dead
//! reckoning used the calibration known *before* the dive. Once the vehicle
//! is back at the surface with a good fix, [`smooth_dive`] does two things,
//! from nothing but what the recorder holds ([`DiveRecord`]):
//!
//! **(a) Re-identification.** The dive's own baseline (start fix → end fix
//! against ∫R(H)·v dt of the dive) is added to the earlier baselines and k, β
//! are identified again ([`calib::identify`]: exact, weighted, Huber-robust).
//! The dive's DVL/heading samples are re-integrated with the new (a1, a2)
//! exactly as the navigator integrates them (heading interpolated to the DVL
//! time of validity, trapezoid between valid velocities, lever arm, gaps up
//! to `bridge_max_s` bridged by `nav::bridge`, longer ones held).
//!
//! **(b) Rauch–Tung–Striebel smoothing** of the dead-reckoning error state
//! distributes the closure that remains. With `U_i` the integral of the
//! measured, heading-rotated DVL velocity from the start (north, east) and
//! `p_i = A·U_i + L_i` the re-integrated position in the tangent plane at
//! the start fix (`A = [[a1, −a2], [a2, a1]]` acting on (N, E)), the true
//! position is `p_i + e_i`. The state is
//!
//! ```text
//! x = [e_N, e_E, δa1, δa2]            (position error, calibration error)
//! x_i = F_i·x_{i−1} + w_i,   F_i = [[I, G_i], [0, I]],
//! G_i = [[ΔU_N, −ΔU_E], [ΔU_E, ΔU_N]]  (δA·ΔU = G_i·δa: a k error scales
//!                                       the displacement, a β error rotates it)
//! Q_i = diag(q_i, q_i, 0, 0),  q_i = (σ_v·Δt)² + q_d·Δd_i (+ gap terms)
//! ```
//!
//! so the position error is a random walk **in distance travelled** (`Δd_i`
//! the step's length) plus the calibration error acting on the displacement
//! actually made, not a straight line in time. `q_d = f²·D` (`f` =
//! `unmodelled_error_fraction`, `D` the dive's length) gives the same
//! end-of-dive budget `(f·D)²` as the navigator's σ; `σ_v` is the DVL figure
//! of merit (or `dvl_velocity_sigma_m_s`); a bridged gap adds
//! `(bridge_sigma_m_s·Δt)²`, an unbridged one `(lost_lock_speed_m_s·Δt)²`.
//! The prior is `e_0 ~ N(0, σ_start²·I)` (the dive starts on the start fix)
//! and `δa ~ N(a_before − a_new, Σ_before)`: the calibration in use during
//! the dive with its σ — the information the earlier baselines carry. (The
//! model is linear, so the posterior does not depend on the linearisation
//! point `a_new`; re-integrating with it keeps the correction small.)
//! The end fix is the one measurement: `z = p_fix − p_N = e_N + v`,
//! `v ~ N(0, σ_end²·I)`. A forward Kalman pass and the RTS backward pass give
//! the smoothed error and covariance at every DVL step; the reported σ is
//! the per-axis RMS `√(tr P_pp / 2)`: small at both ends, largest in between.
//!
//! **Heading-deviation dives.** A dive that ran on a heading-deviation
//! model (`heading_model = "deviation"`, [`DiveRecord::deviation_before`])
//! had its velocity multiplied live by the heading-dependent complex gain
//! g(H) = Σ_j c_j·f_j(H) (`nav::deviation`), so a constant A would not
//! reproduce its real-time track. The trapezoid of g(H)·u over a step is
//! Σ_j c_j·ΔU_j, with ΔU_j the step's DVL increment weighted by f_j(H) ∈
//! {1, cos H, sin H, cos 2H, sin 2H} (the regressors
//! [`Baseline::u_basis_ne_m`] the navigator accumulates), so the
//! re-integration with the model in use is the real-time track.
//! (a) The model is re-identified (`identify_deviation`, the configured
//! `deviation_harmonics` / `deviation_max_sigma_deg`) over the earlier
//! baselines and the dive's own, with its basis regressors, when the dive's
//! baseline is at least `min_baseline_m`, has no break, and the headings
//! covered separate the terms; otherwise the model in use is kept and
//! `recalibrated` is false. (b) The calibration part of the state is the
//! error of every complex coefficient:
//!
//! ```text
//! x = [e_N, e_E, δc0, δc1, δs1 (, δc2, δs2)]   (8 states, or 12 for two harmonics)
//! G_i = [G(ΔU_0), G(ΔU_1), …],  G(ΔU) = [[ΔU_N, −ΔU_E], [ΔU_E, ΔU_N]]
//! ```
//!
//! with the prior `δc ~ N(c_before − c_new, diag(σ_j²/2))` from the model
//! in use (each coefficient's σ, a complex magnitude; the model keeps no
//! correlations, so the prior is diagonal; a model configured without σ
//! takes the constant calibration's σ_k, σ_β). Random walk, end-fix
//! update, χ² gate and RTS pass are the constant model's. The reported k, β
//! are the smoothed constant term c0's; [`SmoothedDive::deviation`] holds
//! the smoothed model. One closure cannot tell which heading's gain was
//! wrong: the correction is shared between the legs by their prior
//! variance. A constant-model dive is smoothed exactly as before (same
//! numbers, bit for bit).
//!
//! **Refusals** ([`SmoothRefusal`]): no end fix, a bad fix, no usable DVL
//! step, or a closure inconsistent with its predicted covariance (the
//! innovation's χ² with 2 degrees of freedom above `closure_gate_chi2`, by
//! default 13.82, p = 0.001: e.g. a GPS glitch at resurfacing), or a
//! magnetic heading (`heading_model = "deviation"`) on a dive that ran
//! without a deviation model (a constant k, β cannot tell on which heading
//! its error arose). A refused dive stays unsmoothed and the refusal says
//! why.
//!
//! [`DiveCollector`] cuts the stream the navigator is fed (inputs and its
//! events) into [`DiveRecord`]s, so the live run, the replay and the
//! simulator all smooth from the same record. The record holds what the
//! smoother asks of the samples, at the DVL's rate: each usable DVL sample
//! resolved at its time of validity (levelled, with the heading there), the
//! heading bridge's nodes and the depths the track shows — not every heading
//! and attitude sample (issue 25: memory set by the DVL's rate and the
//! dive's length). [`DiveSamples::record`] gives the same record from a
//! whole recording. Deterministic, no I/O, no clock.
//!
//! The code: the types, [`smooth_dive`] and the constant model are here;
//! `resolve` answers the smoother's questions at each time of validity,
//! `integrate` re-integrates the record, `rts` holds the forward
//! pass, the closure and the RTS pass (generic in the state's size),
//! `deviation` the heading-deviation dives, `collector` [`DiveCollector`].

use crate::geo::{Ellipsoid, GeoPoint};
use crate::nav::bridge::BridgeModel;
use crate::nav::calib::{identify, Baseline, BaselineKind, SolveOptions};
use crate::nav::config::{AttitudeSource, HeadingModel};
use crate::nav::deviation::{DeviationModel, DeviationOptions};
use crate::nav::{CalibrationState, NavConfig};
use crate::sample::{AttitudeSample, DepthSample, DvlSample, HeadingSample};
use nalgebra::{Matrix2, Matrix4, SMatrix, Vector2, Vector4};
use serde::{Deserialize, Serialize};

mod collector;
mod deviation;
mod integrate;
mod resolve;
mod rts;
#[cfg(test)]
mod test_dives;

pub use collector::DiveCollector;
use deviation::smooth_deviation;
use integrate::{integrate, Step};
use rts::{smooth_pass, smoothed_dive, track};

/// A position fix that opens or closes a dive.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct DiveFix {
    pub time_us: u64,
    pub lat_deg: f64,
    pub lon_deg: f64,
    /// 1σ per axis (m).
    pub sigma_m: f64,
    /// The navigator's `reset_counter` at this fix (the dive's DR origin).
    #[serde(default)]
    pub reset_counter: u8,
}

impl DiveFix {
    fn is_valid(&self) -> bool {
        self.lat_deg.is_finite()
            && self.lon_deg.is_finite()
            && self.lat_deg.abs() <= 90.0
            && self.sigma_m.is_finite()
            && self.sigma_m >= 0.0
    }
}

/// A DVL sample resolved at its time of validity, as the smoother
/// integrates it (or a node of the heading bridge inside a DVL gap): the
/// levelled velocity, the heading there, and what the track shows.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct DvlAt {
    /// Time of validity (µs): the sample's time less `dvl_latency_ms`.
    pub time_us: u64,
    /// Levelled velocity, forward and starboard (m/s) (`nav::level`).
    pub v_level_fr_m_s: [f64; 2],
    /// Heading interpolated to the time of validity (rad) and its rate (rad/s).
    pub heading_rad: f64,
    pub yaw_rate_rad_s: f64,
    /// The DVL's velocity σ (m/s): its figure of merit or the configured
    /// one (0 for a bridge node: the smoother shares the gap's).
    pub sigma_m_s: f64,
    /// The heading sensor's latest heading at this time (deg; NaN: none),
    /// for the track's column.
    pub heading_deg: f64,
}

/// Everything the smoother needs about one dive, at the rate it needs it:
/// one [`DvlAt`] per usable DVL sample, resolved at its time of validity
/// from the heading and attitude samples around it ([`DiveCollector`] while
/// the dive runs, or [`DiveSamples::record`] from the whole recording), so
/// its size is set by the DVL's rate and the dive's length alone (issue 25).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DiveRecord {
    /// The last good fix before the dive (where the dead reckoning started).
    pub start_fix: DiveFix,
    /// The first good fix after resurfacing; `None` if the dive never closed.
    pub end_fix: Option<DiveFix>,
    /// The usable DVL samples (valid, plausible, with a heading and an
    /// attitude) from shortly before the start fix to the end fix, in time
    /// order, each at its time of validity.
    pub dvl: Vec<DvlAt>,
    /// The heading bridge's nodes inside the DVL gaps it bridges, in time order.
    #[serde(default)]
    pub bridge_nodes: Vec<DvlAt>,
    /// The heading sensor's latest heading at the start fix (deg; NaN: none).
    pub start_heading_deg: f64,
    /// The depth samples the track's depth column uses (the latest at or
    /// before each point).
    #[serde(default)]
    pub depth: Vec<DepthSample>,
    /// The calibration in use during the dive.
    pub calibration_before: CalibrationState,
    /// The baselines known before the dive (re-identified with the dive's own).
    pub earlier_baselines: Vec<Baseline>,
    /// The heading-deviation model in use during the dive (`heading_model =
    /// "deviation"` with a model identified or configured), `None` when the
    /// dive ran on the constant k, β.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub deviation_before: Option<DeviationModel>,
}

/// Every sample of one dive as fed to the navigator (what the recorder
/// holds); [`DiveSamples::record`] resolves it into the [`DiveRecord`] the
/// smoother takes, exactly as the [`DiveCollector`] does while the dive runs.
#[derive(Debug, Clone, PartialEq)]
pub struct DiveSamples {
    pub start_fix: DiveFix,
    pub end_fix: Option<DiveFix>,
    /// The DVL samples from the start fix to the end fix (as fed to the navigator).
    pub dvl: Vec<DvlSample>,
    /// The heading samples over the same span.
    pub heading: Vec<HeadingSample>,
    /// The autopilot's roll/pitch samples over the same span.
    pub attitude: Vec<AttitudeSample>,
    /// The depth samples over the same span (for the track's depth column).
    pub depth: Vec<DepthSample>,
    pub calibration_before: CalibrationState,
    pub earlier_baselines: Vec<Baseline>,
    pub deviation_before: Option<DeviationModel>,
}

impl DiveSamples {
    /// The record the smoother takes, with the re-integration settings of
    /// `cfg` (smooth it with the same).
    pub fn record(&self, cfg: &SmootherConfig) -> DiveRecord {
        let mut r = resolve::Resolver::new(cfg);
        self.dvl.iter().for_each(|d| r.push_dvl(d));
        self.heading.iter().for_each(|h| r.push_heading(h));
        self.attitude.iter().for_each(|a| r.push_attitude(a));
        self.depth.iter().for_each(|d| r.push_depth(d));
        r.ask_start(self.start_fix.time_us);
        let out = r.finish();
        DiveRecord {
            start_fix: self.start_fix,
            end_fix: self.end_fix,
            dvl: out.dvl,
            bridge_nodes: out.bridge_nodes,
            start_heading_deg: out.start_heading_deg,
            depth: out.depth,
            calibration_before: self.calibration_before,
            earlier_baselines: self.earlier_baselines.clone(),
            deviation_before: self.deviation_before,
        }
    }
}

/// Smoother settings; [`SmootherConfig::from_nav`] takes them from `[nav]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SmootherConfig {
    pub ellipsoid: Ellipsoid,
    pub dvl_latency_ms: f64,
    pub dvl_lever_arm_frd_m: [f64; 3],
    pub heading_max_age_ms: f64,
    pub dvl_max_gap_ms: f64,
    pub dvl_velocity_sigma_m_s: f64,
    pub max_speed_m_s: f64,
    pub bridge_max_s: f64,
    pub bridge_sigma_m_s: f64,
    pub lost_lock_speed_m_s: f64,
    pub unmodelled_error_fraction: f64,
    pub min_baseline_m: f64,
    pub huber_threshold: f64,
    /// Refuse when the closure's χ² (2 dof) under the error model exceeds this.
    pub closure_gate_chi2: f64,
    /// `[nav] attitude_source`: the DVL velocity is levelled as live.
    #[serde(default)]
    pub attitude_source: AttitudeSource,
    /// `[nav] bridge_model`: gaps are bridged as live.
    #[serde(default)]
    pub bridge_model: BridgeModel,
    /// `[nav.calibration] heading_model` as resolved: with `deviation`, a
    /// dive that ran without a deviation model is refused.
    #[serde(default = "constant_heading_model")]
    pub heading_model: HeadingModel,
    /// `[nav.calibration] deviation_harmonics`: re-identifying a deviation dive.
    #[serde(default = "default_deviation_harmonics")]
    pub deviation_harmonics: u8,
    /// `[nav.calibration] deviation_max_sigma_deg`: re-identifying a deviation dive.
    #[serde(default = "default_deviation_max_sigma_deg")]
    pub deviation_max_sigma_deg: f64,
}

fn constant_heading_model() -> HeadingModel {
    HeadingModel::Constant
}

fn default_deviation_harmonics() -> u8 {
    DeviationOptions::default().harmonics
}

fn default_deviation_max_sigma_deg() -> f64 {
    DeviationOptions::default().max_sigma_deg
}

impl SmootherConfig {
    /// The navigator's settings (so the re-integration matches the live one),
    /// with the default closure gate.
    pub fn from_nav(n: &NavConfig) -> Self {
        SmootherConfig {
            ellipsoid: n.ellipsoid.ellipsoid(),
            dvl_latency_ms: n.dvl_latency_ms,
            dvl_lever_arm_frd_m: n.dvl_lever_arm_frd_m,
            heading_max_age_ms: n.heading_max_age_ms,
            dvl_max_gap_ms: n.dvl_max_gap_ms,
            dvl_velocity_sigma_m_s: n.dvl_velocity_sigma_m_s,
            max_speed_m_s: n.max_speed_m_s,
            bridge_max_s: n.bridge_max_s,
            bridge_sigma_m_s: n.bridge_sigma_m_s,
            lost_lock_speed_m_s: n.lost_lock_speed_m_s,
            unmodelled_error_fraction: n.unmodelled_error_fraction,
            min_baseline_m: n.calibration.min_baseline_m,
            huber_threshold: n.calibration.huber_threshold,
            closure_gate_chi2: DEFAULT_CLOSURE_GATE_CHI2,
            attitude_source: n.attitude_source,
            bridge_model: n.bridge_model,
            heading_model: n.calibration.resolved_heading_model(),
            deviation_harmonics: n.calibration.deviation_harmonics,
            deviation_max_sigma_deg: n.calibration.deviation_max_sigma_deg,
        }
    }
}

impl Default for SmootherConfig {
    fn default() -> Self {
        SmootherConfig::from_nav(&NavConfig::default())
    }
}

/// χ²(2 dof) at p = 0.001.
pub const DEFAULT_CLOSURE_GATE_CHI2: f64 = 13.82;

/// Why a dive was left unsmoothed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SmoothRefusal {
    #[error("the dive ended without a good fix: nothing closes it")]
    NoEndFix,
    #[error("the {which} fix is not usable (non-finite position or σ)")]
    BadFix { which: &'static str },
    #[error("the end fix is not after the start fix")]
    EndBeforeStart,
    #[error("no usable DVL step (valid velocity with heading) between the fixes")]
    NoDvlSteps,
    #[error("closure {closure_m:.1} m is inconsistent with its predicted σ {sigma_m:.1} m (χ² {chi2:.1} > {gate:.1}): a GPS glitch at resurfacing or an unmodelled fault")]
    InconsistentClosure {
        closure_m: f64,
        sigma_m: f64,
        chi2: f64,
        gate: f64,
    },
    #[error("the heading is magnetic (heading_model = \"deviation\") but no deviation model was in use during the dive: a constant k, β cannot tell where its heading-dependent error arose (do a compass swing)")]
    NoDeviationModel,
    #[error("smoother numerics failed: {0}")]
    Numerical(String),
}

/// One point of the smoothed track (at a DVL sample's time of validity).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct SmoothedPoint {
    pub time_us: u64,
    pub lat_deg: f64,
    pub lon_deg: f64,
    /// Position relative to the start fix, local tangent plane (m).
    pub north_m: f64,
    pub east_m: f64,
    /// Smoothed 1σ per axis (m).
    pub sigma_m: f64,
    /// Distance from the real-time dead reckoning (calibration before the dive) (m).
    pub correction_m: f64,
    /// 1σ per axis of the re-integrated dead reckoning before the closing
    /// fix (the forward pass) (m): what the dive knew without its end.
    #[serde(default)]
    pub forward_sigma_m: f64,
    /// Velocity of the smoothed track over the step ending here, (north, east) (m/s).
    #[serde(default)]
    pub velocity_ne_m_s: [f64; 2],
    /// The heading sensor's latest heading at this time (deg).
    #[serde(default)]
    pub heading_deg: f64,
    /// The latest depth at this time (m), when recorded.
    #[serde(default)]
    pub depth_m: Option<f64>,
    /// The DVL measured here (false: a node inside a bridged gap, or the
    /// end of a gap too long to bridge, held).
    #[serde(default)]
    pub bottom_lock: bool,
    /// Distance along the smoothed track from the start fix (m).
    #[serde(default)]
    pub distance_m: f64,
}

/// Which fixes closed the dive.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ClosedBy {
    pub start: DiveFix,
    pub end: DiveFix,
}

/// The smoothed track of one dive.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SmoothedDive {
    pub points: Vec<SmoothedPoint>,
    /// Distance between the real-time dead reckoning's end and the end fix (m).
    pub closure_m: f64,
    /// The same after re-identification, before the RTS correction (m).
    pub residual_closure_m: f64,
    /// χ² (2 dof) of the closure under the error model.
    pub closure_chi2: f64,
    pub max_correction_m: f64,
    /// Smoothed calibration (re-identified, then refined by the smoother) with its σ.
    pub k: f64,
    pub beta_deg: f64,
    pub k_sigma: f64,
    pub beta_sigma_deg: f64,
    /// True when the dive's own baseline entered the re-identification.
    pub recalibrated: bool,
    /// Distance travelled over the dive (m).
    pub distance_m: f64,
    pub closed_by: ClosedBy,
    /// A dive that ran on a heading-deviation model: the model the dive was
    /// re-integrated with (re-identified, or the one in use), scaled and
    /// rotated by the smoother's common correction; `k`, `beta_deg` are
    /// then its constant term's. `None` for a constant-model dive.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub deviation: Option<DeviationModel>,
}

/// Header of [`SmoothedDive::to_csv_rows`]: the `--track` columns
/// (`replay::output::CSV_HEADER`, for the smoothed track) plus the smoothed
/// σ and the correction from the real-time track.
pub const SMOOTHED_CSV_HEADER: &str = "time_us,lat_deg,lon_deg,depth_m,north_m,east_m,velocity_north_m_s,velocity_east_m_s,heading_deg,horizontal_sigma_m,bottom_lock,surface_state,reset_counter,distance_since_reset_m,k,beta_deg,smoothed_sigma_m,correction_m";

impl SmoothedDive {
    /// CSV rows (no header; see [`SMOOTHED_CSV_HEADER`]), one per point, in
    /// the `--track` columns: north/east from the dive's start fix (its DR
    /// origin), `horizontal_sigma_m` the re-integrated dead reckoning's σ
    /// without the closing fix, `surface_state` `surfaced_good_fix` at the
    /// two fixes and `submerged` between, `reset_counter` the start fix's,
    /// `k`/`beta_deg` the smoothed calibration; then `smoothed_sigma_m` and
    /// `correction_m`.
    pub fn to_csv_rows(&self) -> Vec<String> {
        let last = self.points.len().saturating_sub(1);
        self.points
            .iter()
            .enumerate()
            .map(|(i, p)| {
                let surface = if i == 0 || i == last {
                    "surfaced_good_fix"
                } else {
                    "submerged"
                };
                format!(
                    "{},{:.9},{:.9},{},{:.4},{:.4},{:.4},{:.4},{:.3},{:.3},{},{},{},{:.3},{:.6},{:.4},{:.3},{:.3}",
                    p.time_us,
                    p.lat_deg,
                    p.lon_deg,
                    p.depth_m.map(|d| format!("{d:.3}")).unwrap_or_default(),
                    p.north_m,
                    p.east_m,
                    p.velocity_ne_m_s[0],
                    p.velocity_ne_m_s[1],
                    p.heading_deg,
                    p.forward_sigma_m,
                    p.bottom_lock as u8,
                    surface,
                    self.closed_by.start.reset_counter,
                    p.distance_m,
                    self.k,
                    self.beta_deg,
                    p.sigma_m,
                    p.correction_m,
                )
            })
            .collect()
    }
}

fn a_of(k: f64, beta_rad: f64) -> Vector2<f64> {
    Vector2::new(k * beta_rad.cos(), k * beta_rad.sin())
}

/// Position (N, E) from the rotated DVL integral: A·U + L.
fn position(a: &Vector2<f64>, u: [f64; 2], l: [f64; 2]) -> Vector2<f64> {
    Vector2::new(
        a[0] * u[0] - a[1] * u[1] + l[0],
        a[0] * u[1] + a[1] * u[0] + l[1],
    )
}

fn g_matrix(du: [f64; 2]) -> Matrix2<f64> {
    Matrix2::new(du[0], -du[1], du[1], du[0])
}

/// The dive's end fix and the calibration before it, if both fixes and the
/// calibration can be used.
fn check_dive(rec: &DiveRecord) -> Result<(DiveFix, CalibrationState), SmoothRefusal> {
    let end = rec.end_fix.ok_or(SmoothRefusal::NoEndFix)?;
    if !rec.start_fix.is_valid() {
        return Err(SmoothRefusal::BadFix { which: "start" });
    }
    if !end.is_valid() {
        return Err(SmoothRefusal::BadFix { which: "end" });
    }
    if end.time_us <= rec.start_fix.time_us {
        return Err(SmoothRefusal::EndBeforeStart);
    }
    let cal = rec.calibration_before;
    if !(cal.k.is_finite()
        && cal.k > 0.0
        && cal.beta_deg.is_finite()
        && cal.k_sigma.is_finite()
        && cal.beta_sigma_deg.is_finite())
    {
        return Err(SmoothRefusal::Numerical(
            "the calibration before the dive is not finite".into(),
        ));
    }
    Ok((end, cal))
}

/// (a) Re-identify with the dive's own baseline (from the start fix to the
/// end fix `gps_ne_m`, σ `sigma_m`): the rotation A to smooth about, and
/// whether the dive's baseline was long enough to recalibrate. A dive with
/// a break (a held step) keeps `a_before`.
fn recalibrate(
    rec: &DiveRecord,
    end: &DiveFix,
    steps: &[Step],
    gps_ne_m: [f64; 2],
    sigma_m: f64,
    a_before: Vector2<f64>,
    cfg: &SmootherConfig,
) -> (Vector2<f64>, bool) {
    if steps.iter().any(|s| s.held) {
        return (a_before, false);
    }
    let last = steps.last().expect("not empty");
    let dive_baseline = Baseline {
        kind: BaselineKind::Dive,
        start_time_us: rec.start_fix.time_us,
        end_time_us: end.time_us,
        u_ne_m: last.u_ne,
        u_basis_ne_m: [[0.0; 2]; 4],
        lever_ne_m: last.lever_ne,
        gps_ne_m,
        sigma_m,
    };
    let mut baselines = rec.earlier_baselines.clone();
    baselines.push(dive_baseline);
    let opts = SolveOptions {
        min_baseline_m: cfg.min_baseline_m,
        huber_threshold: cfg.huber_threshold,
        max_iterations: 20,
    };
    match identify(&baselines, opts) {
        Ok(e) => (
            a_of(e.k, e.beta_rad),
            dive_baseline.net_m() >= cfg.min_baseline_m,
        ),
        Err(_) => (a_before, false),
    }
}

/// The state at the start fix: position error ~ the fix's σ, and the
/// calibration error relative to `a_new` with the prior of the calibration
/// in use during the dive, `cal` (Jacobian of (k, β) → (a1, a2)).
fn prior(
    cal: &CalibrationState,
    a_before: Vector2<f64>,
    a_new: Vector2<f64>,
    sigma_start: f64,
) -> (Vector4<f64>, Matrix4<f64>) {
    let (sb, cb) = cal.beta_deg.to_radians().sin_cos();
    let j = Matrix2::new(cb, -cal.k * sb, sb, cal.k * cb);
    let k_sig = cal.k_sigma.max(1e-6);
    let b_sig = cal.beta_sigma_deg.to_radians().max(1e-6);
    let cov_a = j * Matrix2::new(k_sig * k_sig, 0.0, 0.0, b_sig * b_sig) * j.transpose();
    let x0 = Vector4::new(0.0, 0.0, a_before[0] - a_new[0], a_before[1] - a_new[1]);
    let mut p0 = Matrix4::zeros();
    p0[(0, 0)] = sigma_start * sigma_start;
    p0[(1, 1)] = sigma_start * sigma_start;
    p0.fixed_view_mut::<2, 2>(2, 2).copy_from(&cov_a);
    (x0, p0)
}

/// One dive ready to smooth: its checked fixes, the calibration in use
/// and the re-integrated steps, in the tangent plane at the start fix.
struct Dive<'a> {
    rec: &'a DiveRecord,
    end: DiveFix,
    cal: CalibrationState,
    steps: Vec<Step>,
    origin: GeoPoint,
    /// The end fix (N, E) from the start fix (m).
    z_ne: [f64; 2],
    sigma_start: f64,
    sigma_end: f64,
}

/// Smooth one dive. See the module documentation for the model: check the
/// dive, re-integrate it, (a) re-identify the calibration with its own
/// baseline, (b) run the forward pass, close it with the end fix and smooth
/// backwards, and express the smoothed track and calibration. A dive that
/// ran on a heading-deviation model (`deviation_before`) is re-integrated
/// and smoothed with g(H) (see the module documentation).
pub fn smooth_dive(rec: &DiveRecord, cfg: &SmootherConfig) -> Result<SmoothedDive, SmoothRefusal> {
    let (end, cal) = check_dive(rec)?;
    let steps = integrate(rec, &end, cfg);
    if steps.is_empty() {
        return Err(SmoothRefusal::NoDvlSteps);
    }
    let origin = GeoPoint::from_degrees(rec.start_fix.lat_deg, rec.start_fix.lon_deg);
    let end_p = GeoPoint::from_degrees(end.lat_deg, end.lon_deg);
    let (zn, ze) = cfg
        .ellipsoid
        .local_ne_m(origin, end_p)
        .map_err(|e| SmoothRefusal::Numerical(e.to_string()))?;
    let d = Dive {
        rec,
        end,
        cal,
        steps,
        origin,
        z_ne: [zn, ze],
        sigma_start: rec.start_fix.sigma_m.max(0.01),
        sigma_end: end.sigma_m.max(0.01),
    };
    match rec.deviation_before {
        Some(model) => {
            model.validate().map_err(|reason| {
                SmoothRefusal::Numerical(format!(
                    "the deviation model before the dive is not usable: {reason}"
                ))
            })?;
            smooth_deviation(&d, cfg, &model)
        }
        None if cfg.heading_model == HeadingModel::Deviation => {
            Err(SmoothRefusal::NoDeviationModel)
        }
        None => smooth_constant(&d, cfg),
    }
}

/// The paper's constant heading model: re-identify k, β and smooth about
/// the constant rotation A.
fn smooth_constant(d: &Dive, cfg: &SmootherConfig) -> Result<SmoothedDive, SmoothRefusal> {
    let a_before = a_of(d.cal.k, d.cal.beta_deg.to_radians());
    let (a_new, recalibrated) = recalibrate(
        d.rec,
        &d.end,
        &d.steps,
        d.z_ne,
        d.sigma_start.hypot(d.sigma_end),
        a_before,
        cfg,
    );
    let g_rows: Vec<SMatrix<f64, 2, 4>> = d
        .steps
        .iter()
        .map(|s| {
            let mut r = SMatrix::<f64, 2, 4>::zeros();
            r.fixed_view_mut::<2, 2>(0, 2).copy_from(&g_matrix(s.du_ne));
            r
        })
        .collect();
    // Distance of each step.
    let step_len: Vec<f64> = d
        .steps
        .iter()
        .map(|s| {
            let p = position(&a_new, s.du_ne, [0.0; 2]);
            p[0].hypot(p[1])
        })
        .collect();
    let dr = track(&d.steps, |s| position(&a_new, s.u_ne, s.lever_ne));
    let rt = track(&d.steps, |s| position(&a_before, s.u_ne, s.lever_ne));
    let prior0 = prior(&d.cal, a_before, a_new, d.sigma_start);
    let pass = smooth_pass(d, cfg, (&g_rows, &step_len), prior0, (&dr, &rt))?;
    let a_s = Vector2::new(a_new[0] + pass.x0_s[2], a_new[1] + pass.x0_s[3]);
    let cov_s = pass.p0_s.fixed_view::<2, 2>(2, 2).into_owned();
    smoothed_dive(d, pass, a_s, cov_s, recalibrated, None)
}

#[cfg(test)]
mod tests;
