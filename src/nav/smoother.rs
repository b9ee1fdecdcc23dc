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
//! default 13.82, p = 0.001: e.g. a GPS glitch at resurfacing). A refused
//! dive stays unsmoothed and the refusal says why.
//!
//! [`DiveCollector`] cuts the stream the navigator is fed (inputs and its
//! events) into [`DiveRecord`]s, so the live run, the replay and the
//! simulator all smooth from the same record. Deterministic, no I/O, no clock.

use crate::geo::{Ellipsoid, GeoPoint};
use crate::nav::bridge::{bridge_nodes, BridgeModel};
use crate::nav::calib::{identify, Baseline, BaselineKind, SolveOptions};
use crate::nav::config::{AttitudeSource, HeadingModel};
use crate::nav::deviation::{harmonic_basis, identify_deviation, DeviationModel, DeviationOptions};
use crate::nav::dr::{frd_to_ne, lever_arm_velocity_frd, regressors_u, HeadingAt, HeadingBuffer};
use crate::nav::level::{level_frd, Attitude, AttitudeBuffer};
use crate::nav::SurfaceState;
use crate::nav::{CalibrationState, NavConfig, NavEvent};
use crate::sample::{AttitudeSample, DepthSample, DvlSample, HeadingSample, Input};
use nalgebra::{Matrix2, Matrix4, SMatrix, SVector, Vector2, Vector4};
use serde::{Deserialize, Serialize};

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

/// Everything the smoother needs about one dive — only what the recorder holds.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DiveRecord {
    /// The last good fix before the dive (where the dead reckoning started).
    pub start_fix: DiveFix,
    /// The first good fix after resurfacing; `None` if the dive never closed.
    pub end_fix: Option<DiveFix>,
    /// The DVL samples from the start fix to the end fix (as fed to the navigator).
    pub dvl: Vec<DvlSample>,
    /// The heading samples over the same span.
    pub heading: Vec<HeadingSample>,
    /// The autopilot's roll/pitch samples over the same span.
    #[serde(default)]
    pub attitude: Vec<AttitudeSample>,
    /// The depth samples over the same span (for the track's depth column).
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

/// The latest sample at or before `t` of a time-sorted series.
fn latest_at<T: Copy>(v: &[T], t: u64, time: impl Fn(&T) -> u64) -> Option<T> {
    let i = v.partition_point(|x| time(x) <= t);
    i.checked_sub(1).map(|i| v[i])
}

/// One integrated step of the dive (between consecutive valid DVL samples).
#[derive(Debug, Clone, Copy)]
struct Step {
    time_us: u64,
    /// Σ measured heading-rotated DVL displacement since the start (N, E).
    u_ne: [f64; 2],
    /// This step's increment of `u_ne`.
    du_ne: [f64; 2],
    /// Σ of the deviation model's regressors since the start: the DVL
    /// displacement weighted by cos H, sin H, cos 2H, sin 2H (N, E).
    u_basis_ne: [[f64; 2]; 4],
    /// This step's increment of `u_basis_ne`.
    du_basis_ne: [[f64; 2]; 4],
    /// Σ lever-arm displacement since the start (N, E).
    lever_ne: [f64; 2],
    /// Process variance per axis of this step, without the distance term (m²).
    q_fixed_m2: f64,
    /// Break: a gap too long to bridge (no displacement integrated).
    held: bool,
    /// Ends at a bridge node (inside a gap, no DVL measurement here).
    bridged: bool,
}

#[derive(Debug, Clone, Copy)]
struct ValidDvl {
    time_us: u64,
    u_ne: [f64; 2],
    lever_ne: [f64; 2],
    sigma_v: f64,
    v_level_frd_m_s: [f64; 3],
    /// cos H, sin H, cos 2H, sin 2H of the heading at the time of validity.
    basis: [f64; 4],
}

impl ValidDvl {
    /// A levelled velocity at time `t` with the heading there: the
    /// regressors, lever-arm part and deviation basis, as the navigator
    /// forms them (for a measured sample and for a bridge node alike).
    fn at(t: u64, v_lev: [f64; 3], h: HeadingAt, sigma_v: f64, cfg: &SmootherConfig) -> Self {
        let (u1, u2) = regressors_u(v_lev, h.heading_rad);
        let (ln, le) = frd_to_ne(
            lever_arm_velocity_frd(cfg.dvl_lever_arm_frd_m, h.yaw_rate_rad_s),
            h.heading_rad,
        );
        ValidDvl {
            time_us: t,
            u_ne: [u2, u1],
            lever_ne: [-ln, -le],
            sigma_v,
            v_level_frd_m_s: v_lev,
            basis: harmonic_basis(h.heading_rad),
        }
    }
}

/// Re-integrate the dive's samples: steps ending in (t_start, t_end].
/// The dive's headings and roll/pitch (heading sensor's, autopilot's)
/// as the navigator buffers them, with its staleness limit.
fn buffers(rec: &DiveRecord, max_age_us: u64) -> (HeadingBuffer, AttitudeBuffer, AttitudeBuffer) {
    let mut headings = HeadingBuffer::new(rec.heading.len() + 2, max_age_us);
    for h in &rec.heading {
        if h.valid && h.heading_deg.is_finite() {
            headings.push(h.time_us, h.heading_deg.to_radians());
        }
    }
    let mut att_sensor = AttitudeBuffer::new(rec.heading.len() + 2, max_age_us);
    for h in &rec.heading {
        if let (true, true, Some(r), Some(p)) =
            (h.valid, h.heading_deg.is_finite(), h.roll_deg, h.pitch_deg)
        {
            att_sensor.push(h.time_us, r, p);
        }
    }
    let mut att_autopilot = AttitudeBuffer::new(rec.attitude.len() + 2, max_age_us);
    for a in &rec.attitude {
        att_autopilot.push(a.time_us, a.roll_deg, a.pitch_deg);
    }
    (headings, att_sensor, att_autopilot)
}

/// A usable DVL sample at its time of validity `t`, with the heading and
/// attitude there: levelled, rotated, with its lever-arm part and σ, as the
/// navigator's measured step.
fn valid_dvl(d: &DvlSample, t: u64, h: HeadingAt, att: Attitude, cfg: &SmootherConfig) -> ValidDvl {
    let sigma_v = d
        .fom_m_s
        .filter(|f| f.is_finite() && *f > 0.0 && *f < 1.0)
        .unwrap_or(cfg.dvl_velocity_sigma_m_s);
    ValidDvl::at(t, level_frd(d.velocity_frd_m_s, att), h, sigma_v, cfg)
}

fn integrate(rec: &DiveRecord, end: &DiveFix, cfg: &SmootherConfig) -> Vec<Step> {
    let max_age_us = (cfg.heading_max_age_ms.max(0.0) * 1000.0) as u64;
    let (headings, att_sensor, att_autopilot) = buffers(rec, max_age_us);
    let latency_us = (cfg.dvl_latency_ms.max(0.0) * 1000.0) as u64;
    let t0 = rec.start_fix.time_us;
    let mut steps = Vec::new();
    let mut prev: Option<ValidDvl> = None;
    let mut last_us: Option<u64> = None;
    for d in &rec.dvl {
        let t = d.time_us.saturating_sub(latency_us);
        if last_us.is_some_and(|x| t <= x) {
            continue;
        }
        last_us = Some(t);
        if t > end.time_us {
            break;
        }
        let v = d.velocity_frd_m_s;
        let plausible = v.iter().all(|x| x.is_finite()) && v[0].hypot(v[1]) <= cfg.max_speed_m_s;
        let Some(h) = headings.at(t).filter(|_| d.valid && plausible) else {
            continue;
        };
        // Levelled as the live navigator did (same source rule, same refusals).
        let Some((att, _)) =
            crate::nav::level::select(cfg.attitude_source, &att_sensor, &att_autopilot, t)
                .filter(|(a, _)| a.is_usable())
        else {
            continue;
        };
        let c = valid_dvl(d, t, h, att, cfg);
        if let Some(p) = prev.filter(|_| t > t0) {
            push_steps(&mut steps, &headings, p, c, cfg);
        }
        prev = Some(c);
    }
    steps
}

/// The steps from valid sample `p` to valid `c`: one trapezoid; across a
/// gap longer than `dvl_max_gap_ms`, the trapezoids through the bridge's
/// nodes (`nav::bridge`, the navigator's rule), the gap's variance shared
/// among them by duration; past `bridge_max_s`, one held step.
fn push_steps(
    steps: &mut Vec<Step>,
    headings: &HeadingBuffer,
    p: ValidDvl,
    c: ValidDvl,
    cfg: &SmootherConfig,
) {
    let (u0, ub0, l0) = steps
        .last()
        .map_or(([0.0; 2], [[0.0; 2]; 4], [0.0; 2]), |s| {
            (s.u_ne, s.u_basis_ne, s.lever_ne)
        });
    let dt = (c.time_us - p.time_us) as f64 * 1e-6;
    if dt > cfg.bridge_max_s {
        steps.push(Step {
            time_us: c.time_us,
            u_ne: u0,
            du_ne: [0.0; 2],
            u_basis_ne: ub0,
            du_basis_ne: [[0.0; 2]; 4],
            lever_ne: l0,
            q_fixed_m2: (cfg.lost_lock_speed_m_s * dt).powi(2),
            held: true,
            bridged: false,
        });
        return;
    }
    let gap = dt * 1000.0 > cfg.dvl_max_gap_ms;
    let sv = 0.5 * (p.sigma_v + c.sigma_v);
    let mut q_gap = (sv * dt).powi(2);
    let nodes = if gap {
        q_gap += (cfg.bridge_sigma_m_s * dt).powi(2);
        bridge_nodes(
            cfg.bridge_model,
            headings,
            p.time_us,
            p.v_level_frd_m_s,
            c.time_us,
            c.v_level_frd_m_s,
        )
    } else {
        Vec::new()
    };
    let n_nodes = nodes.len();
    let path = nodes
        .into_iter()
        .map(|n| ValidDvl::at(n.time_us, n.v_level_frd_m_s, n.heading, sv, cfg))
        .chain(std::iter::once(c));
    let (mut a, mut u, mut ub, mut l) = (p, u0, ub0, l0);
    for (i, b) in path.enumerate() {
        let dts = (b.time_us - a.time_us) as f64 * 1e-6;
        let du = [
            0.5 * (a.u_ne[0] + b.u_ne[0]) * dts,
            0.5 * (a.u_ne[1] + b.u_ne[1]) * dts,
        ];
        u = [u[0] + du[0], u[1] + du[1]];
        let dub = basis_trapezoid(&a, &b, dts);
        for (acc, d) in ub.iter_mut().zip(&dub) {
            acc[0] += d[0];
            acc[1] += d[1];
        }
        l[0] += 0.5 * (a.lever_ne[0] + b.lever_ne[0]) * dts;
        l[1] += 0.5 * (a.lever_ne[1] + b.lever_ne[1]) * dts;
        steps.push(Step {
            time_us: b.time_us,
            u_ne: u,
            du_ne: du,
            u_basis_ne: ub,
            du_basis_ne: dub,
            lever_ne: l,
            q_fixed_m2: q_gap * dts / dt,
            held: false,
            bridged: i < n_nodes,
        });
        a = b;
    }
}

/// The deviation model's regressors of one step, as the navigator
/// accumulates them: the trapezoid of f_j(H)·u between `p` and `c`.
fn basis_trapezoid(p: &ValidDvl, c: &ValidDvl, dt: f64) -> [[f64; 2]; 4] {
    let mut d = [[0.0; 2]; 4];
    for (j, dj) in d.iter_mut().enumerate() {
        for (x, dx) in dj.iter_mut().enumerate() {
            *dx = 0.5 * (p.basis[j] * p.u_ne[x] + c.basis[j] * c.u_ne[x]) * dt;
        }
    }
    d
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

/// (b) The forward pass's predictions: point 0 is the start fix (`x0`,
/// `p0`), point i ≥ 1 ends step i−1; with each step's transition F.
/// `N` is the state's size: 2 position errors and the calibration errors.
struct Forward<const N: usize> {
    x_pred: Vec<SVector<f64, N>>,
    p_pred: Vec<SMatrix<f64, N, N>>,
    fs: Vec<SMatrix<f64, N, N>>,
}

/// Predict through every step; the random walk adds `q_d` per metre of
/// `step_len` on top of each step's fixed variance. `g_rows` are each
/// step's first two rows of F − I: how the calibration errors move the
/// position error (G_i in the columns after the position's).
fn forward_pass<const N: usize>(
    steps: &[Step],
    g_rows: &[SMatrix<f64, 2, N>],
    step_len: &[f64],
    q_d: f64,
    x0: SVector<f64, N>,
    p0: SMatrix<f64, N, N>,
) -> Forward<N> {
    let n = steps.len() + 1;
    let mut fw = Forward {
        x_pred: Vec::with_capacity(n),
        p_pred: Vec::with_capacity(n),
        fs: Vec::with_capacity(steps.len()),
    };
    let (mut x, mut p) = (x0, p0);
    fw.x_pred.push(x);
    fw.p_pred.push(p);
    for ((s, g), len) in steps.iter().zip(g_rows).zip(step_len) {
        let mut f = SMatrix::<f64, N, N>::identity();
        let mut top = f.fixed_view_mut::<2, N>(0, 0);
        top += g;
        let q = s.q_fixed_m2 + q_d * len;
        x = f * x;
        p = f * p * f.transpose();
        p[(0, 0)] += q;
        p[(1, 1)] += q;
        fw.fs.push(f);
        fw.x_pred.push(x);
        fw.p_pred.push(p);
    }
    fw
}

/// The end fix as a measurement of the last point's position error.
struct Closure<const N: usize> {
    x_upd: SVector<f64, N>,
    p_upd: SMatrix<f64, N, N>,
    chi2: f64,
    residual_closure_m: f64,
    closure_m: f64,
}

/// Update the last prediction with the end fix: z = e_N + v, `z` the fix
/// minus the dead reckoning about `a_new`; gated by χ² (`closure_m`, the
/// real-time track's closure, is reported with a refusal).
fn close<const N: usize>(
    fw: &Forward<N>,
    z: Vector2<f64>,
    sigma_end: f64,
    closure_m: f64,
    cfg: &SmootherConfig,
) -> Result<Closure<N>, SmoothRefusal> {
    let n = fw.x_pred.len();
    let p_end = fw.p_pred[n - 1];
    let s_mat =
        p_end.fixed_view::<2, 2>(0, 0).into_owned() + Matrix2::identity() * (sigma_end * sigma_end);
    let s_inv = s_mat
        .try_inverse()
        .ok_or_else(|| SmoothRefusal::Numerical("singular closure covariance".into()))?;
    let nu = z - fw.x_pred[n - 1].fixed_rows::<2>(0).into_owned();
    let chi2 = (nu.transpose() * s_inv * nu)[(0, 0)];
    if !chi2.is_finite() {
        return Err(SmoothRefusal::Numerical("closure χ² not finite".into()));
    }
    if chi2 > cfg.closure_gate_chi2 {
        return Err(SmoothRefusal::InconsistentClosure {
            closure_m,
            sigma_m: (0.5 * s_mat.trace()).sqrt(),
            chi2,
            gate: cfg.closure_gate_chi2,
        });
    }
    let h_t = p_end.fixed_view::<N, 2>(0, 0).into_owned(); // P·Hᵀ
    let gain = h_t * s_inv;
    Ok(Closure {
        x_upd: fw.x_pred[n - 1] + gain * nu,
        p_upd: p_end - gain * h_t.transpose(),
        chi2,
        residual_closure_m: z.norm(),
        closure_m,
    })
}

/// The smoothed states and covariances, one per point.
type SmoothedStates<const N: usize> = (Vec<SVector<f64, N>>, Vec<SMatrix<f64, N, N>>);

/// Backward (RTS) pass from the updated last point. Filtered = predicted
/// before the end.
fn rts_backward<const N: usize>(
    fw: &Forward<N>,
    c: &Closure<N>,
) -> Result<SmoothedStates<N>, SmoothRefusal> {
    let n = fw.x_pred.len();
    let mut xs = vec![SVector::<f64, N>::zeros(); n];
    let mut ps = vec![SMatrix::<f64, N, N>::zeros(); n];
    xs[n - 1] = c.x_upd;
    ps[n - 1] = c.p_upd;
    for i in (0..n - 1).rev() {
        let f = &fw.fs[i];
        let pp_inv = fw.p_pred[i + 1]
            .try_inverse()
            .ok_or_else(|| SmoothRefusal::Numerical("singular predicted covariance".into()))?;
        let g = fw.p_pred[i] * f.transpose() * pp_inv;
        xs[i] = fw.x_pred[i] + g * (xs[i + 1] - fw.x_pred[i + 1]);
        ps[i] = fw.p_pred[i] + g * (ps[i + 1] - fw.p_pred[i + 1]) * g.transpose();
    }
    Ok((xs, ps))
}

/// The dead reckoning at every point (the start fix, then each step's
/// end), (N, E) from the start fix, with the calibration `at(step)` gives.
fn track(steps: &[Step], at: impl Fn(&Step) -> Vector2<f64>) -> Vec<Vector2<f64>> {
    std::iter::once(Vector2::zeros())
        .chain(steps.iter().map(at))
        .collect()
}

/// The smoothed track: each point's re-integrated dead reckoning `dr`
/// corrected by the smoothed error, on the ellipsoid from `origin`, with
/// its correction from the real-time track `rt` (the calibration in use
/// during the dive); and the largest correction.
#[allow(clippy::too_many_arguments)] // the pieces of one dive, named
fn smoothed_points<const N: usize>(
    rec: &DiveRecord,
    steps: &[Step],
    xs: &[SVector<f64, N>],
    ps: &[SMatrix<f64, N, N>],
    p_pred: &[SMatrix<f64, N, N>],
    dr: &[Vector2<f64>],
    rt: &[Vector2<f64>],
    origin: GeoPoint,
    ell: Ellipsoid,
) -> Result<(Vec<SmoothedPoint>, f64), SmoothRefusal> {
    let n = xs.len();
    let mut points: Vec<SmoothedPoint> = Vec::with_capacity(n);
    let mut max_correction_m: f64 = 0.0;
    for i in 0..n {
        let t = if i == 0 {
            rec.start_fix.time_us
        } else {
            steps[i - 1].time_us
        };
        let sm = Vector2::new(dr[i][0] + xs[i][0], dr[i][1] + xs[i][1]);
        let correction_m = (sm - rt[i]).norm();
        let sigma_m = (0.5 * (ps[i][(0, 0)] + ps[i][(1, 1)])).max(0.0).sqrt();
        let geo = ell
            .offset(origin, sm[0], sm[1])
            .map_err(|e| SmoothRefusal::Numerical(e.to_string()))?;
        if !(sm.iter().all(|v| v.is_finite()) && sigma_m.is_finite()) {
            return Err(SmoothRefusal::Numerical("smoothed track not finite".into()));
        }
        max_correction_m = max_correction_m.max(correction_m);
        let forward_sigma_m = (0.5 * (p_pred[i][(0, 0)] + p_pred[i][(1, 1)]))
            .max(0.0)
            .sqrt();
        let (velocity_ne_m_s, step_m) = match points.last() {
            Some(prev) if t > prev.time_us => {
                let (dn, de) = (sm[0] - prev.north_m, sm[1] - prev.east_m);
                let dt_s = (t - prev.time_us) as f64 * 1e-6;
                ([dn / dt_s, de / dt_s], dn.hypot(de))
            }
            _ => ([0.0; 2], 0.0),
        };
        points.push(SmoothedPoint {
            time_us: t,
            lat_deg: geo.lat_deg(),
            lon_deg: geo.lon_deg(),
            north_m: sm[0],
            east_m: sm[1],
            sigma_m,
            correction_m,
            forward_sigma_m,
            velocity_ne_m_s,
            heading_deg: latest_at(&rec.heading, t, |h| h.time_us)
                .map(|h| h.heading_deg)
                .unwrap_or(f64::NAN),
            depth_m: latest_at(&rec.depth, t, |d| d.time_us).map(|d| d.depth_m),
            bottom_lock: i == 0 || !(steps[i - 1].held || steps[i - 1].bridged),
            distance_m: points.last().map_or(0.0, |p| p.distance_m) + step_m,
        });
    }
    if let [first, second, ..] = points.as_mut_slice() {
        first.velocity_ne_m_s = second.velocity_ne_m_s;
    }
    Ok((points, max_correction_m))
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

/// The forward pass closed by the end fix and smoothed backwards.
struct Pass<const N: usize> {
    closure: Closure<N>,
    xs: Vec<SVector<f64, N>>,
    ps: Vec<SMatrix<f64, N, N>>,
    points: Vec<SmoothedPoint>,
    max_correction_m: f64,
    distance_m: f64,
}

/// (b) for either heading model: the random walk from each step's length
/// (`step_len`; `g_rows` how the calibration errors act on the step), the
/// forward pass from the prior, the closure against the re-integrated
/// track `dr`, the RTS pass and the smoothed points (`rt` the real-time
/// track).
fn smooth_pass<const N: usize>(
    d: &Dive,
    cfg: &SmootherConfig,
    (g_rows, step_len): (&[SMatrix<f64, 2, N>], &[f64]),
    (x0, p0): (SVector<f64, N>, SMatrix<f64, N, N>),
    (dr, rt): (&[Vector2<f64>], &[Vector2<f64>]),
) -> Result<Pass<N>, SmoothRefusal> {
    // The random-walk density q_d = f²·D.
    let distance_m: f64 = step_len.iter().sum();
    let q_d = cfg.unmodelled_error_fraction.powi(2) * distance_m;
    let fw = forward_pass(&d.steps, g_rows, step_len, q_d, x0, p0);
    let (dr_end, rt_end) = (dr[dr.len() - 1], rt[rt.len() - 1]);
    let [zn, ze] = d.z_ne;
    let z = Vector2::new(zn - dr_end[0], ze - dr_end[1]);
    let closure_m = (zn - rt_end[0]).hypot(ze - rt_end[1]);
    let closure = close(&fw, z, d.sigma_end, closure_m, cfg)?;
    let (xs, ps) = rts_backward(&fw, &closure)?;
    let (points, max_correction_m) = smoothed_points(
        d.rec,
        &d.steps,
        &xs,
        &ps,
        &fw.p_pred,
        dr,
        rt,
        d.origin,
        cfg.ellipsoid,
    )?;
    Ok(Pass {
        closure,
        xs,
        ps,
        points,
        max_correction_m,
        distance_m,
    })
}

/// The result from a pass and the smoothed calibration `a_s` (the
/// constant term for a deviation model) with its covariance.
fn smoothed_dive<const N: usize>(
    d: &Dive,
    pass: Pass<N>,
    a_s: Vector2<f64>,
    cov_s: Matrix2<f64>,
    recalibrated: bool,
    deviation: Option<DeviationModel>,
) -> Result<SmoothedDive, SmoothRefusal> {
    let (k, beta_rad, k_sigma, beta_sigma_rad) =
        crate::nav::calib::to_k_beta(a_s, cov_s, crate::nav::calib::Interpretation::Exact)
            .ok_or_else(|| SmoothRefusal::Numerical("smoothed calibration not finite".into()))?;
    Ok(SmoothedDive {
        points: pass.points,
        closure_m: pass.closure.closure_m,
        residual_closure_m: pass.closure.residual_closure_m,
        closure_chi2: pass.closure.chi2,
        max_correction_m: pass.max_correction_m,
        k,
        beta_deg: beta_rad.to_degrees(),
        k_sigma,
        beta_sigma_deg: beta_sigma_rad.to_degrees(),
        recalibrated,
        distance_m: pass.distance_m,
        closed_by: ClosedBy {
            start: d.rec.start_fix,
            end: d.end,
        },
        deviation,
    })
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
    let a_s = Vector2::new(a_new[0] + pass.xs[0][2], a_new[1] + pass.xs[0][3]);
    let cov_s = pass.ps[0].fixed_view::<2, 2>(2, 2).into_owned();
    smoothed_dive(d, pass, a_s, cov_s, recalibrated, None)
}

/// A dive that ran on a heading-deviation model: re-integrate it with
/// g(H) as the navigator did live, re-identify the model with the dive's
/// baseline where the coverage allows (else keep the model in use), and
/// smooth the remaining closure with the errors of the model's complex
/// coefficients as the calibration state: 8 states for one harmonic, 12
/// for two.
fn smooth_deviation(
    d: &Dive,
    cfg: &SmootherConfig,
    before: &DeviationModel,
) -> Result<SmoothedDive, SmoothRefusal> {
    let (new, recalibrated) = recalibrate_deviation(d, cfg, before);
    if before.harmonics().max(new.harmonics()) == 2 {
        smooth_deviation_n::<12>(d, cfg, before, new, recalibrated)
    } else {
        smooth_deviation_n::<8>(d, cfg, before, new, recalibrated)
    }
}

/// [`smooth_deviation`] with `(N − 2) / 2` complex coefficients in the
/// state: x = [e_N, e_E, δc0, δc1, δs1(, δc2, δs2)], each δc_j acting on
/// the step's basis-weighted increment ΔU_j (G_i = [G(ΔU_0) … G(ΔU_j)]),
/// so g(H)'s error is the model's own linear form; `new` is the model the
/// dive is re-integrated about.
fn smooth_deviation_n<const N: usize>(
    d: &Dive,
    cfg: &SmootherConfig,
    before: &DeviationModel,
    new: DeviationModel,
    recalibrated: bool,
) -> Result<SmoothedDive, SmoothRefusal> {
    let terms = (N - 2) / 2;
    let g_rows: Vec<SMatrix<f64, 2, N>> = d
        .steps
        .iter()
        .map(|s| {
            let mut r = SMatrix::<f64, 2, N>::zeros();
            let du = std::iter::once(&s.du_ne).chain(&s.du_basis_ne);
            for (j, du) in du.take(terms).enumerate() {
                r.fixed_view_mut::<2, 2>(0, 2 + 2 * j)
                    .copy_from(&g_matrix(*du));
            }
            r
        })
        .collect();
    let step_len: Vec<f64> = d
        .steps
        .iter()
        .map(|s| {
            let w = new.displacement(s.du_ne, &s.du_basis_ne);
            w[0].hypot(w[1])
        })
        .collect();
    let at = |m: DeviationModel| {
        move |s: &Step| {
            let w = m.displacement(s.u_ne, &s.u_basis_ne);
            Vector2::new(w[0] + s.lever_ne[0], w[1] + s.lever_ne[1])
        }
    };
    let dr = track(&d.steps, at(new));
    let rt = track(&d.steps, at(*before));
    let prior0 = deviation_prior::<N>(d, before, &new);
    let pass = smooth_pass(d, cfg, (&g_rows, &step_len), prior0, (&dr, &rt))?;
    let (x, p) = (&pass.xs[0], &pass.ps[0]);
    let mut c = new.coefficients();
    let mut sigma = [0.0; 5];
    for j in 0..terms {
        c[j][0] += x[2 + 2 * j];
        c[j][1] += x[3 + 2 * j];
        sigma[j] = (p[(2 + 2 * j, 2 + 2 * j)] + p[(3 + 2 * j, 3 + 2 * j)])
            .max(0.0)
            .sqrt();
    }
    let smoothed = DeviationModel {
        c0: c[0],
        c1: c[1],
        s1: c[2],
        c2: c[3],
        s2: c[4],
        sigma: Some(sigma),
        baselines: new.baselines,
    };
    let cov_s = p.fixed_view::<2, 2>(2, 2).into_owned();
    let a_s = Vector2::new(c[0][0], c[0][1]);
    smoothed_dive(d, pass, a_s, cov_s, recalibrated, Some(smoothed))
}

/// (a) for a deviation dive: the model re-identified over the earlier
/// baselines and the dive's own (with its basis-weighted regressors), when
/// the dive's baseline is long enough, has no break (no held step) and the
/// heading coverage separates the terms; otherwise the model in use, and
/// `false`.
fn recalibrate_deviation(
    d: &Dive,
    cfg: &SmootherConfig,
    before: &DeviationModel,
) -> (DeviationModel, bool) {
    if d.steps.iter().any(|s| s.held) {
        return (*before, false);
    }
    let last = d.steps.last().expect("not empty");
    let dive_baseline = Baseline {
        kind: BaselineKind::Dive,
        start_time_us: d.rec.start_fix.time_us,
        end_time_us: d.end.time_us,
        u_ne_m: last.u_ne,
        u_basis_ne_m: last.u_basis_ne,
        lever_ne_m: last.lever_ne,
        gps_ne_m: d.z_ne,
        sigma_m: d.sigma_start.hypot(d.sigma_end),
    };
    if dive_baseline.net_m() < cfg.min_baseline_m {
        return (*before, false);
    }
    let mut baselines = d.rec.earlier_baselines.clone();
    baselines.push(dive_baseline);
    let opts = DeviationOptions {
        min_baseline_m: cfg.min_baseline_m,
        huber_threshold: cfg.huber_threshold,
        max_iterations: 20,
        harmonics: cfg.deviation_harmonics,
        max_sigma_deg: cfg.deviation_max_sigma_deg,
    };
    match identify_deviation(&baselines, opts) {
        Ok(m) => (m, true),
        Err(_) => (*before, false),
    }
}

/// The state at the start fix of a deviation dive: position error ~ the
/// fix's σ, and the coefficients' errors relative to `new` (the model
/// re-integrated about) with the prior of the model in use, `before`: mean
/// c_before − c_new (zero when the model was kept), per-axis variance
/// σ_j² / 2 from its coefficients' σ (complex magnitudes; their
/// correlations are not kept, so the prior is diagonal). A term `before`
/// does not carry takes `new`'s σ; a model configured without σ takes the
/// constant calibration's σ_k, σ_β for c0 and the same per-axis variance
/// for each harmonic term.
fn deviation_prior<const N: usize>(
    d: &Dive,
    before: &DeviationModel,
    new: &DeviationModel,
) -> (SVector<f64, N>, SMatrix<f64, N, N>) {
    let terms = (N - 2) / 2;
    let (cb, cn) = (before.coefficients(), new.coefficients());
    let mut x0 = SVector::<f64, N>::zeros();
    let mut p0 = SMatrix::<f64, N, N>::zeros();
    let ss = d.sigma_start * d.sigma_start;
    (p0[(0, 0)], p0[(1, 1)]) = (ss, ss);
    // The constant calibration's covariance of (a1, a2), as for the
    // constant model.
    let cal = &d.cal;
    let (sb, cbeta) = cal.beta_deg.to_radians().sin_cos();
    let jac = Matrix2::new(cbeta, -cal.k * sb, sb, cal.k * cbeta);
    let k_sig = cal.k_sigma.max(1e-6);
    let b_sig = cal.beta_sigma_deg.to_radians().max(1e-6);
    let cov_cal = jac * Matrix2::new(k_sig * k_sig, 0.0, 0.0, b_sig * b_sig) * jac.transpose();
    for j in 0..terms {
        let (r, i) = (2 + 2 * j, 3 + 2 * j);
        x0[r] = cb[j][0] - cn[j][0];
        x0[i] = cb[j][1] - cn[j][1];
        let carried = j == 0 || usize::from(before.harmonics()) * 2 >= j;
        let sigma = match (before.sigma, new.sigma) {
            (Some(s), _) if carried => Some(s[j]),
            (_, Some(s)) if !carried => Some(s[j]),
            _ => None,
        };
        match sigma {
            Some(s) => {
                let v = (0.5 * s * s).max(1e-12);
                (p0[(r, r)], p0[(i, i)]) = (v, v);
            }
            None if j == 0 => p0.fixed_view_mut::<2, 2>(2, 2).copy_from(&cov_cal),
            None => {
                let v = (0.5 * cov_cal.trace()).max(1e-12);
                (p0[(r, r)], p0[(i, i)]) = (v, v);
            }
        }
    }
    (x0, p0)
}

/// Cuts the navigator's input stream and events into [`DiveRecord`]s.
///
/// Feed every input with [`DiveCollector::push_input`] *before* giving it to
/// the navigator, then each event the navigator returned with
/// [`DiveCollector::push_event`] (with the navigator's calibration and
/// baselines at that moment). A dive opens when the navigator leaves the
/// surface after a good fix (its start fix is the last good-fix solution)
/// and closes at the first good-fix solution after resurfacing. While no
/// dive is open only the last couple of seconds of samples are kept.
#[derive(Debug, Clone, Default)]
pub struct DiveCollector {
    /// The latest good-fix solution while surfaced.
    candidate: Option<DiveFix>,
    /// Calibration, baselines and deviation model when the dive opened.
    open: Option<(
        DiveFix,
        CalibrationState,
        Vec<Baseline>,
        Option<DeviationModel>,
    )>,
    dvl: Vec<DvlSample>,
    heading: Vec<HeadingSample>,
    attitude: Vec<AttitudeSample>,
    depth: Vec<DepthSample>,
    state: Option<SurfaceState>,
}

/// Samples kept before a candidate start fix (µs): enough for the first
/// trapezoid step and heading interpolation.
const KEEP_BEFORE_START_US: u64 = 3_000_000;

impl DiveCollector {
    pub fn new() -> Self {
        Self::default()
    }

    /// Whether a dive is open (started, not yet closed).
    pub fn dive_open(&self) -> bool {
        self.open.is_some()
    }

    pub fn push_input(&mut self, input: &Input) {
        match input {
            Input::Dvl(d) => self.dvl.push(*d),
            Input::Heading(h) => self.heading.push(*h),
            Input::Attitude(a) => self.attitude.push(*a),
            Input::Depth(d) => self.depth.push(*d),
            _ => return,
        }
        // Nothing to keep a long history for before the first good fix.
        if self.open.is_none() && self.candidate.is_none() {
            let keep_from = input.time_us().saturating_sub(KEEP_BEFORE_START_US);
            if self.dvl.len() + self.heading.len() + self.attitude.len() + self.depth.len() > 1024 {
                self.dvl.retain(|d| d.time_us >= keep_from);
                self.heading.retain(|h| h.time_us >= keep_from);
                self.attitude.retain(|a| a.time_us >= keep_from);
                self.depth.retain(|d| d.time_us >= keep_from);
            }
        }
    }

    /// Returns the record of a dive that just closed. `deviation` is the
    /// navigator's heading-deviation model in use (`Navigator::deviation`).
    pub fn push_event(
        &mut self,
        ev: &NavEvent,
        calibration: CalibrationState,
        baselines: &[Baseline],
        deviation: Option<&DeviationModel>,
    ) -> Option<DiveRecord> {
        match ev {
            NavEvent::SurfaceState { state, .. } => {
                let was_surfaced = self.state.is_some_and(|s| s.is_surfaced());
                self.state = Some(*state);
                if *state == SurfaceState::Submerged && was_surfaced && self.open.is_none() {
                    if let Some(start) = self.candidate.take() {
                        self.open =
                            Some((start, calibration, baselines.to_vec(), deviation.copied()));
                    }
                }
                None
            }
            NavEvent::Solution(s) if s.surface_state == SurfaceState::SurfacedGoodFix => {
                let fix = DiveFix {
                    time_us: s.time_us,
                    lat_deg: s.lat_deg,
                    lon_deg: s.lon_deg,
                    sigma_m: s.horizontal_sigma_m,
                    reset_counter: s.reset_counter,
                };
                let out = self.open.take().map(|(start, cal, base, dev)| DiveRecord {
                    start_fix: start,
                    end_fix: Some(fix),
                    dvl: std::mem::take(&mut self.dvl),
                    heading: std::mem::take(&mut self.heading),
                    attitude: std::mem::take(&mut self.attitude),
                    depth: std::mem::take(&mut self.depth),
                    calibration_before: cal,
                    earlier_baselines: base,
                    deviation_before: dev,
                });
                self.candidate = Some(fix);
                let keep_from = fix.time_us.saturating_sub(KEEP_BEFORE_START_US);
                self.dvl.retain(|d| d.time_us >= keep_from);
                self.heading.retain(|h| h.time_us >= keep_from);
                self.attitude.retain(|a| a.time_us >= keep_from);
                self.depth.retain(|d| d.time_us >= keep_from);
                out
            }
            _ => None,
        }
    }

    /// The dive still open at the end of the log (never closed), if any.
    pub fn finish(self) -> Option<DiveRecord> {
        self.open.map(|(start, cal, base, dev)| DiveRecord {
            start_fix: start,
            end_fix: None,
            dvl: self.dvl,
            heading: self.heading,
            attitude: self.attitude,
            depth: self.depth,
            calibration_before: cal,
            earlier_baselines: base,
            deviation_before: dev,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::nav::calib::identify;
    use crate::nav::dr::calibrated_frd_m_s;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;
    use rand_distr::{Distribution, Normal};

    const K_TRUE: f64 = 0.97;
    const BETA_TRUE_DEG: f64 = 1.8;
    const GPS_SIGMA_M: f64 = 2.0;

    /// A generated dive with its truth (N, E relative to the start fix) per DVL time.
    struct Generated {
        rec: DiveRecord,
        truth: Vec<(u64, [f64; 2])>,
    }

    fn gauss(rng: &mut ChaCha8Rng, s: f64) -> f64 {
        Normal::new(0.0, s).unwrap().sample(rng)
    }

    /// Three legs with turns, 1 m/s, DVL 5 Hz (σ 1 cm/s), heading 10 Hz with a
    /// slow random-walk bias, unmodelled random-walk drift, GPS fixes with σ 2 m at both ends. The
    /// calibration before the dive is `cal_before`.
    ///
    /// Long by design: one mission written out in time order (truth, DVL,
    /// heading, fixes share the random stream, so their order is the seed's).
    fn generate(seed: u64, cal_before: CalibrationState) -> Generated {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let ell = Ellipsoid::WGS84;
        let t0_us = 1_000_000_000u64;
        let origin = GeoPoint::from_degrees(45.0, 10.0);
        // The start fix is the truth plus GPS noise: truth starts at −noise.
        let mut p = [gauss(&mut rng, GPS_SIGMA_M), gauss(&mut rng, GPS_SIGMA_M)];
        let start_fix = DiveFix {
            time_us: t0_us,
            lat_deg: origin.lat_deg(),
            lon_deg: origin.lon_deg(),
            sigma_m: GPS_SIGMA_M,
            reset_counter: 1,
        };
        let legs = [(30.0f64, 700.0), (100.0, 500.0), (60.0, 600.0)];
        let mut heading_deg: f64 = legs[0].0;
        let mut bias_rad = 0.0;
        let mut dvl = Vec::new();
        let mut heading = Vec::new();
        let mut truth = vec![(t0_us, p)];
        let dt_us = 100_000u64; // 10 Hz truth/heading, DVL every other step
        let mut t = t0_us - 2 * dt_us;
        let mut leg = 0;
        let mut leg_t = 0.0;
        let end_us = t0_us + 1_800_000_000;
        // Samples from slightly before the fix (the first trapezoid).
        while t <= end_us {
            let target = legs[leg].0;
            let diff = crate::geo::wrap_180(target - heading_deg);
            heading_deg += diff.clamp(-0.3, 0.3); // 3°/s turns
            let h = heading_deg.to_radians();
            let v_frd = [1.0, 0.05, 0.0];
            if t > t0_us {
                let (vn, ve) = frd_to_ne(v_frd, h);
                // Unmodelled error as the model has it: a random walk in
                // distance with q_d = f²·D (f = 0.3 %, D = 1800 m).
                let rw = (0.003f64.powi(2) * 1800.0 * 0.1).sqrt();
                p[0] += vn * dt_us as f64 * 1e-6 + gauss(&mut rng, rw);
                p[1] += ve * dt_us as f64 * 1e-6 + gauss(&mut rng, rw);
                truth.push((t, p));
                bias_rad += gauss(&mut rng, 5e-5 * (dt_us as f64 * 1e-6).sqrt());
                leg_t += dt_us as f64 * 1e-6;
                if leg_t > legs[leg].1 && leg + 1 < legs.len() {
                    leg += 1;
                    leg_t = 0.0;
                }
            }
            heading.push(HeadingSample {
                time_us: t,
                heading_deg: crate::geo::wrap_360((h + bias_rad).to_degrees()),
                roll_deg: None,
                pitch_deg: None,
                valid: true,
            });
            if (t / dt_us).is_multiple_of(2) {
                // The DVL measures R(−β)·v/k (eq. 5 inverted), plus noise.
                let m = calibrated_frd_m_s(v_frd, 1.0 / K_TRUE, -BETA_TRUE_DEG.to_radians());
                dvl.push(DvlSample {
                    time_us: t,
                    velocity_frd_m_s: [
                        m[0] + gauss(&mut rng, 0.01),
                        m[1] + gauss(&mut rng, 0.01),
                        0.0,
                    ],
                    valid: true,
                    fom_m_s: None,
                    covariance_frd: None,
                    altitude_m: Some(10.0),
                    device_time_of_validity_us: None,
                });
            }
            t += dt_us;
        }
        let end_true = truth.last().unwrap().1;
        let end_geo = ell
            .offset(
                origin,
                end_true[0] + gauss(&mut rng, GPS_SIGMA_M),
                end_true[1] + gauss(&mut rng, GPS_SIGMA_M),
            )
            .unwrap();
        let end_fix = DiveFix {
            time_us: truth.last().unwrap().0,
            lat_deg: end_geo.lat_deg(),
            lon_deg: end_geo.lon_deg(),
            sigma_m: GPS_SIGMA_M,
            reset_counter: 2,
        };
        Generated {
            rec: DiveRecord {
                start_fix,
                end_fix: Some(end_fix),
                dvl,
                heading,
                attitude: Vec::new(),
                depth: Vec::new(),
                calibration_before: cal_before,
                earlier_baselines: Vec::new(),
                deviation_before: None,
            },
            truth,
        }
    }

    /// An honest calibration before the dive: identified on two earlier
    /// baselines with GPS noise; returns it with the baselines.
    fn earlier_calibration(rng: &mut ChaCha8Rng) -> (CalibrationState, Vec<Baseline>) {
        let a = a_of(K_TRUE, BETA_TRUE_DEG.to_radians());
        let bs: Vec<Baseline> = [[900.0, 300.0], [-200.0, 700.0]]
            .iter()
            .map(|u: &[f64; 2]| {
                let d = position(&a, *u, [0.0; 2]);
                let s = GPS_SIGMA_M * std::f64::consts::SQRT_2;
                Baseline {
                    kind: BaselineKind::Dive,
                    start_time_us: 0,
                    end_time_us: 1,
                    u_ne_m: *u,
                    u_basis_ne_m: [[0.0; 2]; 4],
                    lever_ne_m: [0.0; 2],
                    gps_ne_m: [d[0] + gauss(rng, s), d[1] + gauss(rng, s)],
                    sigma_m: s,
                }
            })
            .collect();
        let e = identify(&bs, SolveOptions::default()).unwrap();
        (
            CalibrationState {
                k: e.k,
                beta_deg: e.beta_rad.to_degrees(),
                k_sigma: e.k_sigma,
                beta_sigma_deg: e.beta_sigma_rad.to_degrees(),
                baselines: 2,
            },
            bs,
        )
    }

    fn errors(g: &Generated, s: &SmoothedDive) -> Vec<(f64, f64, f64)> {
        // (radial error, σ, |north error|) at each smoothed point.
        s.points
            .iter()
            .map(|p| {
                let i = g.truth.partition_point(|(t, _)| *t < p.time_us);
                let tr = g.truth[i.min(g.truth.len() - 1)].1;
                let (en, ee) = (p.north_m - tr[0], p.east_m - tr[1]);
                (en.hypot(ee), p.sigma_m, en.abs())
            })
            .collect()
    }

    #[test]
    fn known_calibration_error_is_removed_to_within_the_noise() {
        // The calibration in use during the dive is 1 % off in k and 1° off in
        // β (and says so through its σ): the real-time track ends ~30 m off.
        let cal = CalibrationState {
            k: K_TRUE * 1.01,
            beta_deg: BETA_TRUE_DEG + 1.0,
            k_sigma: 0.01,
            beta_sigma_deg: 1.0,
            baselines: 1,
        };
        let g = generate(3, cal);
        let s = smooth_dive(&g.rec, &SmootherConfig::default()).unwrap();
        assert!(s.closure_m > 20.0, "closure {}", s.closure_m);
        assert!(s.recalibrated);
        // Re-identified to within its (now much smaller) σ.
        assert!(s.k_sigma < 0.5 * 0.01, "σ_k {}", s.k_sigma);
        assert!(
            (s.k - K_TRUE).abs() < 3.0 * s.k_sigma,
            "k {} ± {}",
            s.k,
            s.k_sigma
        );
        assert!(s.beta_sigma_deg < 0.5, "σ_β {}", s.beta_sigma_deg);
        assert!(
            (s.beta_deg - BETA_TRUE_DEG).abs() < 3.0 * s.beta_sigma_deg,
            "β {} ± {}",
            s.beta_deg,
            s.beta_sigma_deg
        );
        let e = errors(&g, &s);
        let max = e.iter().map(|x| x.0).fold(0.0, f64::max);
        // Within the noise: the GPS fixes are 2 m per axis.
        assert!(max < 8.0, "largest smoothed error {max} m");
        let rms = (e.iter().map(|x| x.0 * x.0).sum::<f64>() / e.len() as f64).sqrt();
        assert!(rms < 4.0, "rms smoothed error {rms} m");
        assert!(s.max_correction_m > 20.0, "{}", s.max_correction_m);
        // σ small at both ends, largest in between.
        let sig: Vec<f64> = s.points.iter().map(|p| p.sigma_m).collect();
        let mid = sig.iter().cloned().fold(0.0, f64::max);
        assert!((sig[0] - GPS_SIGMA_M).abs() < 0.3, "start σ {}", sig[0]);
        assert!(
            *sig.last().unwrap() < GPS_SIGMA_M,
            "end σ {}",
            sig.last().unwrap()
        );
        assert!(
            mid > 1.2 * sig[0] && mid > 1.2 * sig.last().unwrap(),
            "mid σ {mid}"
        );
        let imax = sig.iter().position(|&x| x == mid).unwrap();
        assert!(imax > sig.len() / 10 && imax < sig.len() * 9 / 10);
        // Which fixes closed it.
        assert_eq!(s.closed_by.start, g.rec.start_fix);
        assert_eq!(Some(s.closed_by.end), g.rec.end_fix);
        assert!((s.distance_m - 1800.0).abs() < 20.0, "{}", s.distance_m);
    }

    #[test]
    fn a_gap_across_a_turn_is_bridged_along_the_heading_as_live() {
        // Given: an honestly calibrated dive, and the same dive with the DVL
        // losing lock for the 50 s around its first turn (30° → 100° at
        // 3°/s, at ~700 s).
        let mut rng = ChaCha8Rng::seed_from_u64(11);
        let (cal, bs) = earlier_calibration(&mut rng);
        let mut g = generate(11, cal);
        g.rec.earlier_baselines = bs;
        let full = smooth_dive(&g.rec, &SmootherConfig::default()).unwrap();
        let t0 = g.rec.start_fix.time_us;
        let gap = (t0 + 690_000_000)..(t0 + 740_000_000);
        for d in g.rec.dvl.iter_mut().filter(|d| gap.contains(&d.time_us)) {
            d.valid = false;
        }
        // When: the gapped dive is smoothed with the heading bridge (the
        // default) and with the chord (`trapezoid`).
        let smooth = |bridge_model| {
            let cfg = SmootherConfig {
                bridge_model,
                ..SmootherConfig::default()
            };
            smooth_dive(&g.rec, &cfg).unwrap()
        };
        let heading = smooth(BridgeModel::Heading);
        let chord = smooth(BridgeModel::Trapezoid);
        // Then: the heading bridge follows the turn, so the re-integrated
        // dive closes as it does without the gap (50 m of track, 70° of turn);
        // the chord cuts the turn and leaves metres more closure.
        let closure_shift_m = |s: &SmoothedDive| (s.closure_m - full.closure_m).abs();
        assert!(
            closure_shift_m(&heading) < 0.5,
            "{}",
            closure_shift_m(&heading)
        );
        assert!(closure_shift_m(&chord) > 2.0, "{}", closure_shift_m(&chord));
        // And the bridged points say so.
        let in_gap: Vec<&SmoothedPoint> = heading
            .points
            .iter()
            .filter(|p| gap.contains(&p.time_us))
            .collect();
        assert!(in_gap.len() > 400, "{} nodes", in_gap.len());
        assert!(in_gap.iter().all(|p| !p.bottom_lock));
    }

    #[test]
    fn sigma_covers_the_actual_error_on_at_least_90_percent_of_points() {
        let mut rng = ChaCha8Rng::seed_from_u64(99);
        let (mut inside95, mut inside1, mut total) = (0usize, 0usize, 0usize);
        for seed in 0..60 {
            let (cal, bs) = earlier_calibration(&mut rng);
            let mut g = generate(100 + seed, cal);
            g.rec.earlier_baselines = bs;
            let s = smooth_dive(&g.rec, &SmootherConfig::default()).unwrap();
            for (r, sig, en) in errors(&g, &s).into_iter().step_by(25) {
                total += 1;
                // 2.45 σ is the 95 % circle of a per-axis σ.
                if r <= 2.45 * sig {
                    inside95 += 1;
                }
                if en <= sig {
                    inside1 += 1;
                }
            }
        }
        let f95 = inside95 as f64 / total as f64;
        let f1 = inside1 as f64 / total as f64;
        assert!(f95 >= 0.90, "2.45σ circle covers {f95:.3}");
        // Honest, not merely huge: the per-axis 1σ covers about 68 %.
        eprintln!("coverage: 2.45σ circle {f95:.3}, per-axis 1σ {f1:.3}");
        assert!((0.55..=0.85).contains(&f1), "per-axis 1σ covers {f1:.3}");
    }

    #[test]
    fn a_dive_without_a_closing_fix_is_refused() {
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        let (cal, _) = earlier_calibration(&mut rng);
        let mut g = generate(7, cal);
        g.rec.end_fix = None;
        let e = smooth_dive(&g.rec, &SmootherConfig::default()).unwrap_err();
        assert_eq!(e, SmoothRefusal::NoEndFix);
        assert!(e.to_string().contains("without a good fix"), "{e}");
    }

    #[test]
    fn a_glitched_resurfacing_fix_is_refused_with_the_reason() {
        let mut rng = ChaCha8Rng::seed_from_u64(6);
        let (cal, bs) = earlier_calibration(&mut rng);
        let mut g = generate(8, cal);
        g.rec.earlier_baselines = bs;
        assert!(smooth_dive(&g.rec, &SmootherConfig::default()).is_ok());
        let mut end = g.rec.end_fix.unwrap();
        let p = Ellipsoid::WGS84
            .offset(
                GeoPoint::from_degrees(end.lat_deg, end.lon_deg),
                60.0,
                -40.0,
            )
            .unwrap();
        (end.lat_deg, end.lon_deg) = (p.lat_deg(), p.lon_deg());
        g.rec.end_fix = Some(end);
        match smooth_dive(&g.rec, &SmootherConfig::default()) {
            Err(SmoothRefusal::InconsistentClosure {
                closure_m, chi2, ..
            }) => {
                assert!(closure_m > 60.0 && chi2 > DEFAULT_CLOSURE_GATE_CHI2);
            }
            other => panic!("expected a refusal, got {other:?}"),
        }
    }

    #[test]
    fn bad_input_is_refused_or_skipped_never_a_panic() {
        let mut rng = ChaCha8Rng::seed_from_u64(9);
        let (cal, _) = earlier_calibration(&mut rng);
        let g = generate(10, cal);
        let cfg = SmootherConfig::default();
        // No samples at all.
        let mut r = g.rec.clone();
        r.dvl.clear();
        assert_eq!(smooth_dive(&r, &cfg), Err(SmoothRefusal::NoDvlSteps));
        let mut r = g.rec.clone();
        r.heading.clear();
        assert_eq!(smooth_dive(&r, &cfg), Err(SmoothRefusal::NoDvlSteps));
        // Non-finite fixes.
        let mut r = g.rec.clone();
        r.start_fix.lat_deg = f64::NAN;
        assert_eq!(
            smooth_dive(&r, &cfg),
            Err(SmoothRefusal::BadFix { which: "start" })
        );
        let mut r = g.rec.clone();
        r.end_fix.as_mut().unwrap().sigma_m = f64::INFINITY;
        assert_eq!(
            smooth_dive(&r, &cfg),
            Err(SmoothRefusal::BadFix { which: "end" })
        );
        let mut r = g.rec.clone();
        r.end_fix.as_mut().unwrap().time_us = r.start_fix.time_us;
        assert_eq!(smooth_dive(&r, &cfg), Err(SmoothRefusal::EndBeforeStart));
        // NaN and absurd samples are skipped; the result stays finite and
        // matches the clean record closely.
        let clean = smooth_dive(&g.rec, &cfg).unwrap();
        let mut r = g.rec.clone();
        for (i, d) in r.dvl.iter_mut().enumerate() {
            if i % 97 == 5 {
                d.velocity_frd_m_s[0] = f64::NAN;
            } else if i % 97 == 50 {
                d.velocity_frd_m_s[1] = 1e6;
            }
        }
        for (i, h) in r.heading.iter_mut().enumerate() {
            if i % 89 == 3 {
                h.heading_deg = f64::NAN;
            }
        }
        let dirty = smooth_dive(&r, &cfg).unwrap();
        assert!(dirty
            .points
            .iter()
            .all(|p| p.north_m.is_finite() && p.lat_deg.is_finite() && p.sigma_m.is_finite()));
        let a = clean.points.last().unwrap();
        let b = dirty.points.last().unwrap();
        assert!((a.north_m - b.north_m).hypot(a.east_m - b.east_m) < 1.0);
        // A non-finite calibration is refused, not used.
        let mut r = g.rec.clone();
        r.calibration_before.k = f64::NAN;
        assert!(matches!(
            smooth_dive(&r, &cfg),
            Err(SmoothRefusal::Numerical(_))
        ));
    }

    #[test]
    fn deterministic_and_csv_rows_match_the_points() {
        let mut rng = ChaCha8Rng::seed_from_u64(11);
        let (cal, bs) = earlier_calibration(&mut rng);
        let mut g = generate(12, cal);
        g.rec.earlier_baselines = bs;
        let cfg = SmootherConfig::default();
        let a = smooth_dive(&g.rec, &cfg).unwrap();
        let b = smooth_dive(&g.rec, &cfg).unwrap();
        assert_eq!(a, b);
        let rows = a.to_csv_rows();
        assert_eq!(rows.len(), a.points.len());
        let header: Vec<&str> = SMOOTHED_CSV_HEADER.split(',').collect();
        let col = |name: &str| header.iter().position(|h| *h == name).unwrap();
        let num = |f: &[&str], name: &str| f[col(name)].parse::<f64>().unwrap();
        let mut last_distance_m = 0.0;
        for (i, (row, p)) in rows.iter().zip(&a.points).enumerate() {
            let f: Vec<&str> = row.split(',').collect();
            assert_eq!(f.len(), header.len());
            assert_eq!(f[0].parse::<u64>().unwrap(), p.time_us);
            assert!((num(&f, "smoothed_sigma_m") - p.sigma_m).abs() < 1e-3);
            assert!((num(&f, "north_m") - p.north_m).abs() < 1e-3);
            // The track columns hold the smoothed track's own values.
            let d = num(&f, "distance_since_reset_m");
            assert!(d >= last_distance_m - 1e-3, "distance runs forward");
            last_distance_m = d;
            let speed = num(&f, "velocity_north_m_s").hypot(num(&f, "velocity_east_m_s"));
            assert!(speed > 0.5 && speed < 3.0, "row {i}: speed {speed}");
            assert!(num(&f, "heading_deg").is_finite());
            assert_eq!(f[col("bottom_lock")], "1");
            let surface = f[col("surface_state")];
            let at_a_fix = i == 0 || i + 1 == rows.len();
            assert_eq!(
                surface == "surfaced_good_fix",
                at_a_fix,
                "row {i}: {surface}"
            );
            assert_eq!(f[col("reset_counter")], "1");
            // Without its closing fix the forward σ grows; smoothing only shrinks it.
            assert!(num(&f, "horizontal_sigma_m") >= p.sigma_m - 1e-3, "row {i}");
        }
        assert!((last_distance_m - a.distance_m).abs() < 0.02 * a.distance_m);
        // Without earlier baselines, identification still includes the dive.
        let mut r = g.rec.clone();
        r.earlier_baselines.clear();
        assert!(smooth_dive(&r, &cfg).unwrap().recalibrated);
    }

    /// The magnetic deviation of `nav::deviation`'s tests: k = 0.97,
    /// β = 1.8°, 3° first and 1° second harmonic, as a complex gain.
    fn deviation_truth() -> DeviationModel {
        let b = BETA_TRUE_DEG.to_radians();
        let g0 = [K_TRUE * b.cos(), K_TRUE * b.sin()];
        let i_times = |a_deg: f64| {
            let a = a_deg.to_radians();
            [-g0[1] * a, g0[0] * a]
        };
        DeviationModel {
            c0: g0,
            c1: i_times(2.0),
            s1: i_times(-2.2),
            c2: i_times(0.7),
            s2: i_times(0.6),
            sigma: None,
            baselines: 0,
        }
    }

    /// Surface legs with GPS (σ 2 m per fix) as the navigator forms them: a
    /// compass swing (twelve 100 m legs around the compass) and a survey at
    /// five headings (600 m legs), with the regressors of the true gain.
    fn swing_baselines(truth: &DeviationModel, rng: &mut ChaCha8Rng) -> Vec<Baseline> {
        let legs = (0..12)
            .map(|i| (30.0 * i as f64, 100.0))
            .chain([10.0, 80.0, 150.0, 220.0, 290.0].map(|h| (h, 600.0)));
        legs.map(|(heading_deg, length_m): (f64, f64)| {
            let (dt, speed) = (0.25, 1.5);
            let (mut u, mut ub) = ([0.0; 2], [[0.0; 2]; 4]);
            for i in 0..(length_m / speed / dt) as usize {
                let h = (heading_deg + 3.0 * (i as f64 * 0.02).sin()).to_radians();
                let un = [speed * h.cos() * dt, speed * h.sin() * dt];
                u = [u[0] + un[0], u[1] + un[1]];
                for (acc, f) in ub.iter_mut().zip(harmonic_basis(h)) {
                    acc[0] += f * un[0];
                    acc[1] += f * un[1];
                }
            }
            let d = truth.displacement(u, &ub);
            let s = GPS_SIGMA_M * std::f64::consts::SQRT_2;
            Baseline {
                kind: BaselineKind::SurfaceLeg,
                start_time_us: 0,
                end_time_us: 1,
                u_ne_m: u,
                u_basis_ne_m: ub,
                lever_ne_m: [0.0; 2],
                gps_ne_m: [d[0] + gauss(rng, s), d[1] + gauss(rng, s)],
                sigma_m: s,
            }
        })
        .collect()
    }

    /// A 2000 s dive at 1 m/s on five legs 90° and 45° apart (20°, 110°,
    /// 200°, 290°, 65°), heading 10 Hz, DVL 5 Hz (σ 1 cm/s), unmodelled
    /// random-walk drift, GPS fixes σ 2 m at both ends. The truth moves by
    /// g(H)·R(H)·v_measured (the deviation model is the truth); the
    /// deviation model in use is identified from a compass swing and a
    /// survey (the earlier baselines), the constant calibration from the
    /// same baselines.
    ///
    /// Long by design: one mission written out in time order, like
    /// `generate`.
    fn generate_deviation(seed: u64) -> Generated {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let truth_model = deviation_truth();
        let earlier = swing_baselines(&truth_model, &mut rng);
        let before = identify_deviation(&earlier, DeviationOptions::default()).unwrap();
        let e = identify(&earlier, SolveOptions::default()).unwrap();
        let cal = CalibrationState {
            k: e.k,
            beta_deg: e.beta_rad.to_degrees(),
            k_sigma: e.k_sigma,
            beta_sigma_deg: e.beta_sigma_rad.to_degrees(),
            baselines: earlier.len() as u32,
        };
        let t0_us = 1_000_000_000u64;
        let origin = GeoPoint::from_degrees(45.0, 10.0);
        let mut p = [gauss(&mut rng, GPS_SIGMA_M), gauss(&mut rng, GPS_SIGMA_M)];
        let legs = [20.0f64, 110.0, 200.0, 290.0, 65.0];
        let (mut heading_deg, mut dvl, mut heading) = (legs[0], Vec::new(), Vec::new());
        let mut truth = vec![(t0_us, p)];
        let dt_us = 100_000u64;
        let end_us = t0_us + 2_000_000_000;
        let v_frd = [1.0, 0.05, 0.0];
        let mut t = t0_us - 2 * dt_us;
        while t <= end_us {
            let leg = (t.saturating_sub(t0_us) / 400_000_000).min(4) as usize;
            let diff = crate::geo::wrap_180(legs[leg] - heading_deg);
            heading_deg += diff.clamp(-0.3, 0.3);
            let h = heading_deg.to_radians();
            if t > t0_us {
                let (un, ue) = frd_to_ne(v_frd, h);
                let (vn, ve) = truth_model.apply((un, ue), h);
                let rw = (0.003f64.powi(2) * 2000.0 * 0.1).sqrt();
                p[0] += vn * 0.1 + gauss(&mut rng, rw);
                p[1] += ve * 0.1 + gauss(&mut rng, rw);
                truth.push((t, p));
            }
            heading.push(HeadingSample {
                time_us: t,
                heading_deg: crate::geo::wrap_360(heading_deg),
                roll_deg: None,
                pitch_deg: None,
                valid: true,
            });
            if (t / dt_us).is_multiple_of(2) {
                dvl.push(DvlSample {
                    time_us: t,
                    velocity_frd_m_s: [
                        v_frd[0] + gauss(&mut rng, 0.01),
                        v_frd[1] + gauss(&mut rng, 0.01),
                        0.0,
                    ],
                    valid: true,
                    fom_m_s: None,
                    covariance_frd: None,
                    altitude_m: Some(10.0),
                    device_time_of_validity_us: None,
                });
            }
            t += dt_us;
        }
        let (end_t, end_true) = *truth.last().unwrap();
        let end_geo = Ellipsoid::WGS84
            .offset(
                origin,
                end_true[0] + gauss(&mut rng, GPS_SIGMA_M),
                end_true[1] + gauss(&mut rng, GPS_SIGMA_M),
            )
            .unwrap();
        let fix = |time_us, lat_deg, lon_deg, reset_counter| DiveFix {
            time_us,
            lat_deg,
            lon_deg,
            sigma_m: GPS_SIGMA_M,
            reset_counter,
        };
        Generated {
            rec: DiveRecord {
                start_fix: fix(t0_us, origin.lat_deg(), origin.lon_deg(), 1),
                end_fix: Some(fix(end_t, end_geo.lat_deg(), end_geo.lon_deg(), 2)),
                dvl,
                heading,
                attitude: Vec::new(),
                depth: Vec::new(),
                calibration_before: cal,
                earlier_baselines: earlier,
                deviation_before: Some(before),
            },
            truth,
        }
    }

    #[test]
    fn a_deviation_dive_is_smoothed_with_g_of_h_to_within_the_noise() {
        // Given a dive at five headings flown with a known 3°/1° deviation,
        // and the deviation model (identified from a compass swing) in use.
        let g = generate_deviation(21);
        let before = g.rec.deviation_before.unwrap();
        assert_eq!(before.harmonics(), 2);
        // When it is smoothed.
        let s = smooth_dive(&g.rec, &SmootherConfig::default()).unwrap();
        // Then it was re-integrated with g(H): the real-time closure is the
        // model's few metres, not the constant model's tens.
        eprintln!(
            "closure {:.2} m, χ² {:.2}, max correction {:.2} m",
            s.closure_m, s.closure_chi2, s.max_correction_m
        );
        assert!(s.closure_m < 15.0, "closure {}", s.closure_m);
        assert!(s.closure_chi2 < DEFAULT_CLOSURE_GATE_CHI2);
        // Re-identified with the dive's baseline, and the model says so.
        assert!(s.recalibrated);
        let m = s.deviation.expect("smoothed with the deviation model");
        assert_eq!(m.harmonics(), 2);
        let (k0, b0) = (m.c0[0].hypot(m.c0[1]), m.c0[1].atan2(m.c0[0]));
        assert!((s.k - k0).abs() < 1e-12 && (s.beta_deg.to_radians() - b0).abs() < 1e-12);
        assert!(
            (s.k - K_TRUE).abs() < 3.0 * s.k_sigma,
            "k {} ± {}",
            s.k,
            s.k_sigma
        );
        // The smoothed curve is the truth's within a few tenths of a degree.
        for d in (0..360).step_by(30) {
            let h = f64::from(d).to_radians();
            let (b, bt) = (m.k_beta(h).1, deviation_truth().k_beta(h).1);
            assert!((b - bt).to_degrees().abs() < 0.6, "β at {d}°");
        }
        // Within the noise everywhere (GPS fixes 2 m per axis).
        let e = errors(&g, &s);
        let max = e.iter().map(|x| x.0).fold(0.0, f64::max);
        let rms = (e.iter().map(|x| x.0 * x.0).sum::<f64>() / e.len() as f64).sqrt();
        eprintln!("smoothed: largest {max:.2} m, rms {rms:.2} m");
        assert!(max < 8.0, "largest smoothed error {max} m");
        assert!(rms < 4.0, "rms smoothed error {rms} m");
        // 2000 s at |g(H)·u| ≈ 0.97 m/s.
        let expected_m = K_TRUE * 1.0f64.hypot(0.05) * 2000.0;
        assert!((s.distance_m - expected_m).abs() < 20.0, "{}", s.distance_m);
    }

    #[test]
    fn deviation_dive_sigma_covers_the_actual_error_on_at_least_90_percent_of_points() {
        let (mut inside95, mut inside1, mut total) = (0usize, 0usize, 0usize);
        for seed in 0..16 {
            let g = generate_deviation(300 + seed);
            let s = smooth_dive(&g.rec, &SmootherConfig::default()).unwrap();
            assert!(s.deviation.is_some());
            for (r, sig, en) in errors(&g, &s).into_iter().step_by(25) {
                total += 1;
                inside95 += usize::from(r <= 2.45 * sig);
                inside1 += usize::from(en <= sig);
            }
        }
        let f95 = inside95 as f64 / total as f64;
        let f1 = inside1 as f64 / total as f64;
        eprintln!("deviation coverage: 2.45σ circle {f95:.3}, per-axis 1σ {f1:.3}");
        assert!(f95 >= 0.90, "2.45σ circle covers {f95:.3}");
        assert!((0.55..=0.95).contains(&f1), "per-axis 1σ covers {f1:.3}");
    }

    #[test]
    fn the_same_dive_smoothed_as_a_constant_model_dive_is_refused() {
        // Given the deviation dive, but recorded as if it had run on the
        // constant k, β (identified from the same earlier baselines): the
        // constant β cannot absorb the deviation at five headings.
        for seed in 0..6 {
            let g = generate_deviation(400 + seed);
            let dev = smooth_dive(&g.rec, &SmootherConfig::default()).unwrap();
            let mut r = g.rec.clone();
            r.deviation_before = None;
            // When it is smoothed as a constant-model dive, then the closure
            // (the constant model's real-time track) is inconsistent with
            // its σ and the dive is refused (measured: 6 of 6 seeds).
            match smooth_dive(&r, &SmootherConfig::default()) {
                Err(SmoothRefusal::InconsistentClosure {
                    closure_m, chi2, ..
                }) => {
                    eprintln!(
                        "seed {seed}: constant refused, closure {closure_m:.1} m, χ² {chi2:.0} (deviation {:.1} m, χ² {:.1})",
                        dev.closure_m, dev.closure_chi2
                    );
                    assert!(closure_m > dev.closure_m);
                    assert!(dev.closure_chi2 < DEFAULT_CLOSURE_GATE_CHI2);
                }
                other => panic!("seed {seed}: expected a refusal, got {other:?}"),
            }
        }
    }

    #[test]
    fn a_deviation_dive_that_cannot_be_reidentified_keeps_the_model_in_use() {
        // Given a deviation dive with no earlier baselines kept (one baseline
        // cannot separate the harmonic terms).
        let g = generate_deviation(22);
        let full = smooth_dive(&g.rec, &SmootherConfig::default()).unwrap();
        let mut r = g.rec.clone();
        r.earlier_baselines.clear();
        let before = r.deviation_before.unwrap();
        // When it is smoothed.
        let s = smooth_dive(&r, &SmootherConfig::default()).unwrap();
        // Then it says it was not recalibrated and smooths about the model
        // in use; the model is linear, so the smoothed track is the one
        // smoothed about the re-identified model (the prior is the model in
        // use either way).
        assert!(full.recalibrated && !s.recalibrated);
        let m = s.deviation.unwrap();
        assert_eq!(m.harmonics(), before.harmonics());
        let far = s
            .points
            .iter()
            .zip(&full.points)
            .map(|(a, b)| (a.north_m - b.north_m).hypot(a.east_m - b.east_m))
            .fold(0.0, f64::max);
        let dsig = s
            .points
            .iter()
            .zip(&full.points)
            .map(|(a, b)| (a.sigma_m - b.sigma_m).abs())
            .fold(0.0, f64::max);
        eprintln!("kept vs re-identified: {far:.3} m apart, σ within {dsig:.3} m");
        assert!(far < 0.5 && dsig < 0.2, "{far} m, σ {dsig} m");
        // The closure is the same real-time track's either way.
        assert!((s.closure_m - full.closure_m).abs() < 1e-9);
        // A held step (a gap too long to bridge) also keeps the model.
        let mut r = g.rec.clone();
        r.dvl
            .retain(|d| !(1_500_000_000..1_590_000_000).contains(&d.time_us));
        let s = smooth_dive(&r, &SmootherConfig::default()).unwrap();
        assert!(!s.recalibrated && s.points.iter().any(|p| !p.bottom_lock));
        assert!(s.deviation.is_some());
        // An implausible model is refused, not used.
        let mut r = g.rec.clone();
        r.deviation_before.as_mut().unwrap().c1 = [0.8, 0.0];
        assert!(matches!(
            smooth_dive(&r, &SmootherConfig::default()),
            Err(SmoothRefusal::Numerical(why)) if why.contains("deviation model")
        ));
    }

    /// Long by design: one scripted stream (surface with a fix, dive,
    /// resurface to a good fix, dive again and leave it open), asserting on
    /// the collector after each phase.
    #[test]
    fn collector_cuts_dives_from_the_navigator_stream() {
        use crate::nav::NavSolution;
        let cal = CalibrationState {
            k: 1.0,
            beta_deg: 0.0,
            k_sigma: 0.05,
            beta_sigma_deg: 5.0,
            baselines: 0,
        };
        let sol = |t: u64, state: SurfaceState| {
            NavEvent::Solution(NavSolution {
                time_us: t,
                lat_deg: 45.0,
                lon_deg: 10.0 + t as f64 * 1e-12,
                depth_m: None,
                position_ned_m: [0.0; 3],
                origin_lat_deg: 45.0,
                origin_lon_deg: 10.0,
                origin_alt_m: None,
                velocity_ned_m_s: [0.0; 3],
                velocity_frd_m_s: [0.0; 3],
                delta_position_frd_m: [0.0; 3],
                delta_time_us: 0,
                delta_yaw_rad: 0.0,
                heading_deg: 0.0,
                roll_deg: None,
                pitch_deg: None,
                horizontal_sigma_m: 2.0,
                velocity_sigma_m_s: 0.01,
                velocity_valid: true,
                reset_counter: 1,
                surface_state: state,
                distance_since_reset_m: 0.0,
                k: 1.0,
                beta_deg: 0.0,
            })
        };
        let dvl = |t: u64| {
            Input::Dvl(DvlSample {
                time_us: t,
                velocity_frd_m_s: [1.0, 0.0, 0.0],
                valid: true,
                fom_m_s: None,
                covariance_frd: None,
                altitude_m: None,
                device_time_of_validity_us: None,
            })
        };
        let mut c = DiveCollector::new();
        let st = |s| NavEvent::SurfaceState {
            time_us: 0,
            state: s,
        };
        assert!(c
            .push_event(&st(SurfaceState::Surfaced), cal, &[], None)
            .is_none());
        assert!(c
            .push_event(&st(SurfaceState::SurfacedGoodFix), cal, &[], None)
            .is_none());
        let mut t = 0;
        for _ in 0..100 {
            t += 200_000;
            c.push_input(&dvl(t));
            assert!(c
                .push_event(&sol(t, SurfaceState::SurfacedGoodFix), cal, &[], None)
                .is_none());
        }
        let start_t = t;
        assert!(!c.dive_open());
        c.push_event(&st(SurfaceState::Submerged), cal, &[], None);
        assert!(c.dive_open());
        for _ in 0..1000 {
            t += 200_000;
            c.push_input(&dvl(t));
            assert!(c
                .push_event(&sol(t, SurfaceState::Submerged), cal, &[], None)
                .is_none());
        }
        c.push_event(&st(SurfaceState::Surfaced), cal, &[], None);
        t += 200_000;
        c.push_input(&dvl(t));
        assert!(c
            .push_event(&sol(t, SurfaceState::Surfaced), cal, &[], None)
            .is_none());
        c.push_event(&st(SurfaceState::SurfacedGoodFix), cal, &[], None);
        t += 200_000;
        c.push_input(&dvl(t));
        let rec = c
            .push_event(&sol(t, SurfaceState::SurfacedGoodFix), cal, &[], None)
            .expect("the dive closes at the first good fix");
        assert_eq!(rec.start_fix.time_us, start_t);
        assert_eq!(rec.end_fix.unwrap().time_us, t);
        // Samples from shortly before the start fix to the end fix only.
        assert!(rec.dvl.first().unwrap().time_us >= start_t - KEEP_BEFORE_START_US);
        assert!(rec.dvl.first().unwrap().time_us <= start_t);
        assert_eq!(rec.dvl.last().unwrap().time_us, t);
        assert!(!c.dive_open());
        // A dive still open at the end of the log has no end fix.
        c.push_event(&st(SurfaceState::Submerged), cal, &[], None);
        t += 200_000;
        c.push_input(&dvl(t));
        let open = c.finish().unwrap();
        assert!(open.end_fix.is_none());
    }
}
