//! The navigator: samples in, navigation events out.

use crate::geo::{wrap_360, wrap_pi, Ellipsoid, EllipsoidName, GeoPoint};
use crate::nav::calib::{
    identify, Baseline, BaselineKind, CalibError, RecursiveCalibration, SolveOptions,
};
use crate::nav::dr::{
    frd_to_ne, lever_arm_velocity_frd, ne_to_frd, regressors_u, DeadReckoner, HeadingBuffer,
    StepNoise,
};
use crate::nav::gps_filter::{FixOutcome, GpsFilter};
use crate::nav::surfacing::{gate_fix, FixGate, SurfacingMachine};
use crate::nav::SurfaceState;
use crate::sample::{DepthSample, DvlSample, GpsSample, HeadingSample, Input};
use serde::{Deserialize, Serialize};

/// Navigator configuration (the `[nav]` table of the TOML configuration).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct NavConfig {
    pub ellipsoid: EllipsoidName,
    /// DVL latency: a DVL sample received at host time t is valid at t − latency.
    pub dvl_latency_ms: f64,
    /// Position of the DVL relative to the vehicle reference point, FRD (m).
    pub dvl_lever_arm_frd_m: [f64; 3],
    /// A heading older than this (relative to the DVL time of validity) is not used.
    pub heading_max_age_ms: f64,
    /// A gap between DVL samples longer than this is not integrated across.
    pub dvl_max_gap_ms: f64,
    /// White velocity noise assumed per axis (m/s, 1σ) when the DVL gives no fom.
    pub dvl_velocity_sigma_m_s: f64,
    /// Heading noise (deg, 1σ).
    pub heading_sigma_deg: f64,
    pub calibration: CalibrationConfig,
    pub surfacing: SurfacingConfig,
    /// Fading-memory factor λ of the GPS smoothing filter (paper: 0.94).
    pub gps_forgetting_factor: f64,
    /// A surface fix farther than this from the filter's prediction is a glitch (m).
    pub gps_gate_m: f64,
    /// GPS accuracy (1σ, m) assumed when the receiver reports none.
    pub gps_default_sigma_m: f64,
    /// Unmodelled error kept in the uncertainty, as a fraction of distance
    /// travelled (1σ): heading bias drift, sound-speed changes, …
    pub unmodelled_error_fraction: f64,
    /// While bottom lock is lost, uncertainty grows as if the vehicle moved
    /// at this speed in an unknown direction (m/s).
    pub lost_lock_speed_m_s: f64,
    /// DVL speeds above this are rejected as absurd (m/s).
    pub max_speed_m_s: f64,
    /// While bottom lock is lost, the position coasts on the last valid
    /// velocity for at most this long, then holds (s). The injected velocity
    /// is never made up: outputs see `bottom_lock = false`.
    pub coast_max_s: f64,
    /// A gap in valid DVL velocity up to this long is bridged, when lock
    /// returns, by interpolating between the velocities on either side
    /// (both for the position and for the calibration baselines). Longer
    /// gaps break the baselines that span them (s).
    pub bridge_max_s: f64,
    /// 1σ velocity error assumed across a bridged gap (m/s).
    pub bridge_sigma_m_s: f64,
}

/// How k and β are identified and when new values are adopted.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CalibrationConfig {
    /// Identify k and β while surfaced (false: always use the initial values).
    pub enabled: bool,
    /// Starting (or persisted) scale factor: true speed = k × measured.
    pub k: f64,
    /// Starting (or persisted) misalignment β (deg, positive: gyro forward to the right).
    pub beta_deg: f64,
    /// 1σ of the starting k.
    pub k_sigma: f64,
    /// 1σ of the starting β (deg).
    pub beta_sigma_deg: f64,
    /// Baselines with a net displacement shorter than this are not used (m).
    pub min_baseline_m: f64,
    /// Huber threshold in units of the baseline's σ (IRLS).
    pub huber_threshold: f64,
    /// `batch` (re-solve over all baselines, robust) or `recursive` (RLS
    /// with `forgetting_factor`, for slowly changing k/β).
    pub method: CalibrationMethod,
    /// Forgetting factor of the recursive method (per baseline).
    pub forgetting_factor: f64,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum CalibrationMethod {
    Batch,
    Recursive,
}

/// Gates of the surfacing state machine.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SurfacingConfig {
    /// At or above this depth (m) the vehicle counts as surfaced.
    pub surface_depth_m: f64,
    /// It counts as submerged again only below surface_depth_m + hysteresis_m.
    pub hysteresis_m: f64,
    /// Minimum GPS fix type (3 = 3D).
    pub min_fix_type: u8,
    /// Maximum horizontal accuracy (m) when the receiver reports it.
    pub max_h_acc_m: f64,
    pub max_hdop: f64,
    pub min_satellites: u8,
    /// Good fixes must hold this long before the fix counts (s).
    pub dwell_s: f64,
}

impl Default for NavConfig {
    fn default() -> Self {
        NavConfig {
            ellipsoid: EllipsoidName::Wgs84,
            dvl_latency_ms: 0.0,
            dvl_lever_arm_frd_m: [0.0; 3],
            heading_max_age_ms: 500.0,
            dvl_max_gap_ms: 2000.0,
            dvl_velocity_sigma_m_s: 0.01,
            heading_sigma_deg: 0.1,
            calibration: CalibrationConfig::default(),
            surfacing: SurfacingConfig::default(),
            gps_forgetting_factor: 0.94,
            gps_gate_m: 25.0,
            gps_default_sigma_m: 2.5,
            unmodelled_error_fraction: 0.003,
            lost_lock_speed_m_s: 1.0,
            max_speed_m_s: 10.0,
            coast_max_s: 10.0,
            bridge_max_s: 60.0,
            bridge_sigma_m_s: 0.1,
        }
    }
}

impl Default for CalibrationConfig {
    fn default() -> Self {
        CalibrationConfig {
            enabled: true,
            k: 1.0,
            beta_deg: 0.0,
            k_sigma: 0.05,
            beta_sigma_deg: 5.0,
            min_baseline_m: 50.0,
            huber_threshold: 2.5,
            method: CalibrationMethod::Batch,
            forgetting_factor: 0.9,
        }
    }
}

impl Default for SurfacingConfig {
    fn default() -> Self {
        SurfacingConfig {
            surface_depth_m: 0.5,
            hysteresis_m: 0.3,
            min_fix_type: 3,
            max_h_acc_m: 5.0,
            max_hdop: 2.5,
            min_satellites: 6,
            dwell_s: 5.0,
        }
    }
}

/// The dead-reckoned solution after one DVL step.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct NavSolution {
    /// Time of validity of the solution (µs, injected clock).
    pub time_us: u64,
    pub lat_deg: f64,
    pub lon_deg: f64,
    /// Depth (m, positive down) when known.
    pub depth_m: Option<f64>,
    /// Position relative to the current DR origin, NED (m); down = depth.
    pub position_ned_m: [f64; 3],
    pub origin_lat_deg: f64,
    pub origin_lon_deg: f64,
    /// Calibrated velocity over ground, NED (m/s).
    pub velocity_ned_m_s: [f64; 3],
    /// Calibrated velocity over ground, body FRD (m/s).
    pub velocity_frd_m_s: [f64; 3],
    /// Displacement integrated by this step, body FRD (m) — for
    /// VISION_POSITION_DELTA. After a bridged gap it spans the whole gap.
    pub delta_position_frd_m: [f64; 3],
    /// Time spanned by `delta_position_frd_m` (µs): the time since the
    /// previous valid DVL sample (or the last reset) for a valid step.
    pub delta_time_us: u64,
    /// Change of heading since the previous solution (rad).
    pub delta_yaw_rad: f64,
    /// True heading of the vehicle (deg).
    pub heading_deg: f64,
    pub roll_deg: Option<f64>,
    pub pitch_deg: Option<f64>,
    /// Honest 1σ horizontal position uncertainty (m), per axis.
    pub horizontal_sigma_m: f64,
    /// 1σ velocity uncertainty (m/s), per axis.
    pub velocity_sigma_m_s: f64,
    /// True when this step integrated a valid DVL velocity. False while bottom
    /// lock is lost: position is held (not extrapolated) and uncertainty grows.
    pub bottom_lock: bool,
    /// Bumped on every origin reset (wraps at 256).
    pub reset_counter: u8,
    pub surface_state: SurfaceState,
    /// Distance travelled since the last origin reset (m).
    pub distance_since_reset_m: f64,
    /// Calibration in use.
    pub k: f64,
    pub beta_deg: f64,
}

/// The identified calibration with its uncertainty.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct CalibrationState {
    pub k: f64,
    pub beta_deg: f64,
    pub k_sigma: f64,
    pub beta_sigma_deg: f64,
    pub baselines: u32,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum NavEvent {
    /// A new solution (one per integrated DVL sample).
    Solution(NavSolution),
    /// The surfacing state changed.
    SurfaceState { time_us: u64, state: SurfaceState },
    /// The DR origin was reset to the filtered GPS position.
    OriginReset {
        time_us: u64,
        lat_deg: f64,
        lon_deg: f64,
        reset_counter: u8,
        /// Distance between the DR position just before the reset and the fix (m);
        /// `None` for the first origin.
        dr_error_m: Option<f64>,
        /// Distance travelled since the previous reset (m).
        distance_m: f64,
    },
    /// k and β were re-identified.
    Calibration {
        time_us: u64,
        estimate: CalibrationState,
        /// Whether the estimate replaced the one in use.
        adopted: bool,
        /// Why (adopted, or why not).
        reason: String,
    },
    /// A human-readable warning (bad sample, near pole, …).
    Warning { time_us: u64, text: String },
}

/// A configuration value the navigator cannot work with.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("nav.{key}: {reason}")]
pub struct NavConfigError {
    /// Dotted key below `[nav]`, e.g. `calibration.k`.
    pub key: String,
    pub reason: String,
}

impl NavConfig {
    /// Refuse impossible values, naming the key.
    pub fn validate(&self) -> Result<(), NavConfigError> {
        fn err(key: &str, reason: impl Into<String>) -> Result<(), NavConfigError> {
            Err(NavConfigError {
                key: key.to_string(),
                reason: reason.into(),
            })
        }
        let finite_nonneg = |x: f64| x.is_finite() && x >= 0.0;
        if !finite_nonneg(self.dvl_latency_ms) || self.dvl_latency_ms > 5000.0 {
            return err("dvl_latency_ms", "must be between 0 and 5000 ms");
        }
        if self
            .dvl_lever_arm_frd_m
            .iter()
            .any(|x| !x.is_finite() || x.abs() > 50.0)
        {
            return err(
                "dvl_lever_arm_frd_m",
                "each component must be finite and within ±50 m",
            );
        }
        if !(self.heading_max_age_ms > 0.0 && self.heading_max_age_ms <= 10_000.0) {
            return err("heading_max_age_ms", "must be in (0, 10000] ms");
        }
        if !(self.dvl_max_gap_ms > 0.0 && self.dvl_max_gap_ms <= 60_000.0) {
            return err("dvl_max_gap_ms", "must be in (0, 60000] ms");
        }
        if !(self.dvl_velocity_sigma_m_s > 0.0 && self.dvl_velocity_sigma_m_s < 1.0) {
            return err("dvl_velocity_sigma_m_s", "must be in (0, 1) m/s");
        }
        if !(self.heading_sigma_deg > 0.0 && self.heading_sigma_deg < 30.0) {
            return err("heading_sigma_deg", "must be in (0, 30) degrees");
        }
        if !(self.gps_forgetting_factor > 0.0 && self.gps_forgetting_factor <= 1.0) {
            return err("gps_forgetting_factor", "λ must be in (0, 1]");
        }
        if !(self.gps_gate_m > 0.0 && self.gps_gate_m.is_finite()) {
            return err("gps_gate_m", "must be a positive distance");
        }
        if !(self.gps_default_sigma_m > 0.0 && self.gps_default_sigma_m < 100.0) {
            return err("gps_default_sigma_m", "must be in (0, 100) m");
        }
        if !(finite_nonneg(self.unmodelled_error_fraction) && self.unmodelled_error_fraction < 0.5)
        {
            return err("unmodelled_error_fraction", "must be in [0, 0.5)");
        }
        if !(finite_nonneg(self.lost_lock_speed_m_s) && self.lost_lock_speed_m_s < 20.0) {
            return err("lost_lock_speed_m_s", "must be in [0, 20) m/s");
        }
        if !(self.max_speed_m_s > 0.0 && self.max_speed_m_s <= 50.0) {
            return err("max_speed_m_s", "must be in (0, 50] m/s");
        }
        if !(finite_nonneg(self.coast_max_s) && self.coast_max_s <= 600.0) {
            return err("coast_max_s", "must be in [0, 600] s");
        }
        if !(finite_nonneg(self.bridge_max_s) && self.bridge_max_s <= 600.0) {
            return err("bridge_max_s", "must be in [0, 600] s");
        }
        if !(finite_nonneg(self.bridge_sigma_m_s) && self.bridge_sigma_m_s < 5.0) {
            return err("bridge_sigma_m_s", "must be in [0, 5) m/s");
        }
        let c = &self.calibration;
        if !(c.k.is_finite() && (0.5..=1.5).contains(&c.k)) {
            return err("calibration.k", "scale factor must be within 0.5–1.5");
        }
        if !(c.beta_deg.is_finite() && c.beta_deg.abs() <= 45.0) {
            return err("calibration.beta_deg", "misalignment must be within ±45°");
        }
        if !(c.k_sigma > 0.0 && c.k_sigma.is_finite()) {
            return err("calibration.k_sigma", "must be positive");
        }
        if !(c.beta_sigma_deg > 0.0 && c.beta_sigma_deg.is_finite()) {
            return err("calibration.beta_sigma_deg", "must be positive");
        }
        if !(finite_nonneg(c.min_baseline_m)) {
            return err(
                "calibration.min_baseline_m",
                "must be a non-negative distance",
            );
        }
        if !(c.huber_threshold > 0.0) {
            return err(
                "calibration.huber_threshold",
                "must be positive (use a large value to disable)",
            );
        }
        if !(c.forgetting_factor > 0.0 && c.forgetting_factor <= 1.0) {
            return err("calibration.forgetting_factor", "must be in (0, 1]");
        }
        let s = &self.surfacing;
        if !(s.surface_depth_m.is_finite() && s.surface_depth_m > -5.0 && s.surface_depth_m < 20.0)
        {
            return err("surfacing.surface_depth_m", "must be in (-5, 20) m");
        }
        if !(finite_nonneg(s.hysteresis_m) && s.hysteresis_m < 10.0) {
            return err("surfacing.hysteresis_m", "must be in [0, 10) m");
        }
        if s.min_fix_type > 6 {
            return err("surfacing.min_fix_type", "GPS fix types go from 0 to 6");
        }
        if !(s.max_h_acc_m > 0.0) {
            return err("surfacing.max_h_acc_m", "must be positive");
        }
        if !(s.max_hdop > 0.0) {
            return err("surfacing.max_hdop", "must be positive");
        }
        if !(finite_nonneg(s.dwell_s) && s.dwell_s <= 600.0) {
            return err("surfacing.dwell_s", "must be in [0, 600] s");
        }
        Ok(())
    }
}

/// Baselines kept for re-identification (oldest dropped first).
pub const MAX_BASELINES: usize = 64;

/// Consecutive, mutually consistent fixes that override the DR glitch gate.
const DR_GATE_OVERRIDE_FIXES: usize = 5;

/// Heading samples kept for interpolation.
const HEADING_BUFFER: usize = 256;

/// Snapshot of the accumulated DVL displacement at a filtered fix.
#[derive(Debug, Clone, Copy)]
struct FixSnapshot {
    time_us: u64,
    position: GeoPoint,
    sigma_m: f64,
    u_ne_m: [f64; 2],
    lever_ne_m: [f64; 2],
    /// Unbridgeable DVL gaps so far: a baseline is only valid between
    /// snapshots with the same count.
    breaks: u32,
    /// The DVL integral was complete at this fix (no lock gap open, DVL not
    /// silent). Baselines only start and end at clean snapshots: a gap still
    /// open at a fix would be bridged later, on the wrong side of it.
    clean: bool,
}

/// The previous DVL step, kept for trapezoidal integration.
#[derive(Debug, Clone, Copy)]
struct PrevDvl {
    time_us: u64,
    /// Measured velocity rotated by the gyro heading, (north, east).
    u_ne: (f64, f64),
    /// −R(H)(ω × r), (north, east).
    lever_ne: (f64, f64),
}

/// The pure navigator. Feed it every sample in time order with [`Navigator::push`].
pub struct Navigator {
    cfg: NavConfig,
    ell: Ellipsoid,
    surf: SurfacingMachine,
    headings: HeadingBuffer,
    roll_pitch_deg: (Option<f64>, Option<f64>),
    gps: GpsFilter,
    dr: Option<DeadReckoner>,
    origin: Option<GeoPoint>,
    reset_counter: u8,
    depth_m: Option<f64>,
    /// The last valid DVL step.
    prev: Option<PrevDvl>,
    /// Time of the last DVL sample, valid or not.
    last_dvl_us: Option<u64>,
    /// The dead reckoner as it was at the last valid sample, while coasting.
    dr_at_gap: Option<DeadReckoner>,
    /// Time of the last origin reset or slave to GPS.
    last_reset_us: u64,
    breaks: u32,
    last_solution: Option<NavSolution>,
    cal: CalibrationState,
    baselines: Vec<Baseline>,
    recursive: Option<RecursiveCalibration>,
    /// ∫ R(H)·v_measured dt and the lever-arm part since start, (north, east).
    u_total_ne_m: [f64; 2],
    lever_total_ne_m: [f64; 2],
    last_clean_fix: Option<FixSnapshot>,
    leg_start: Option<FixSnapshot>,
    dive_start: Option<FixSnapshot>,
    /// Dive start waiting for a clean fix after resurfacing.
    pending_dive: Option<FixSnapshot>,
    lock_gap_open: bool,
    /// Recent fixes refused by the DR glitch gate (bounded).
    dr_gate_rejects: Vec<(u64, GeoPoint)>,
    /// While surface fixes are refused: their distance from our position (m).
    /// Reported uncertainty covers it, whichever side is right.
    gps_disagreement_m: f64,
    bottom_lock: bool,
    heading_ok: bool,
    rejected_dvl: u64,
}

impl Navigator {
    pub fn new(cfg: NavConfig) -> Result<Self, NavConfigError> {
        cfg.validate()?;
        let recursive = match cfg.calibration.method {
            CalibrationMethod::Recursive => Some(
                RecursiveCalibration::new(
                    cfg.calibration.forgetting_factor,
                    cfg.calibration.min_baseline_m,
                )
                .map_err(|e| NavConfigError {
                    key: "calibration.forgetting_factor".into(),
                    reason: e.to_string(),
                })?,
            ),
            CalibrationMethod::Batch => None,
        };
        let ell = cfg.ellipsoid.ellipsoid();
        Ok(Navigator {
            ell,
            surf: SurfacingMachine::new(cfg.surfacing.clone()),
            headings: HeadingBuffer::new(HEADING_BUFFER, (cfg.heading_max_age_ms * 1000.0) as u64),
            roll_pitch_deg: (None, None),
            gps: GpsFilter::new(ell, cfg.gps_forgetting_factor, cfg.gps_gate_m),
            dr: None,
            origin: None,
            reset_counter: 0,
            depth_m: None,
            prev: None,
            last_dvl_us: None,
            dr_at_gap: None,
            last_reset_us: 0,
            breaks: 0,
            last_solution: None,
            cal: CalibrationState {
                k: cfg.calibration.k,
                beta_deg: cfg.calibration.beta_deg,
                k_sigma: cfg.calibration.k_sigma,
                beta_sigma_deg: cfg.calibration.beta_sigma_deg,
                baselines: 0,
            },
            baselines: Vec::new(),
            recursive,
            u_total_ne_m: [0.0; 2],
            lever_total_ne_m: [0.0; 2],
            last_clean_fix: None,
            leg_start: None,
            dive_start: None,
            pending_dive: None,
            lock_gap_open: false,
            dr_gate_rejects: Vec::with_capacity(DR_GATE_OVERRIDE_FIXES),
            gps_disagreement_m: 0.0,
            bottom_lock: false,
            heading_ok: true,
            rejected_dvl: 0,
            cfg,
        })
    }

    pub fn config(&self) -> &NavConfig {
        &self.cfg
    }

    /// The latest solution, if an origin exists and a DVL step was made.
    pub fn solution(&self) -> Option<&NavSolution> {
        self.last_solution.as_ref()
    }

    /// The calibration in use.
    pub fn calibration(&self) -> CalibrationState {
        self.cal
    }

    /// Baselines collected so far (for offline identification).
    pub fn baselines(&self) -> &[Baseline] {
        &self.baselines
    }

    /// DVL samples rejected as invalid, absurd or without heading.
    pub fn rejected_dvl(&self) -> u64 {
        self.rejected_dvl
    }

    /// Install a calibration (e.g. persisted from an earlier run).
    pub fn set_calibration(&mut self, cal: CalibrationState) {
        if cal.k.is_finite() && (0.5..=1.5).contains(&cal.k) && cal.beta_deg.is_finite() {
            self.cal = cal;
        }
    }

    /// Set the DR origin by hand (vehicles that start submerged), with its 1σ (m).
    pub fn set_origin(&mut self, time_us: u64, lat_deg: f64, lon_deg: f64, sigma_m: f64) -> bool {
        let p = GeoPoint::from_degrees(lat_deg, lon_deg);
        if !p.is_finite() || lat_deg.abs() > 90.0 || !(sigma_m.is_finite() && sigma_m >= 0.0) {
            return false;
        }
        self.origin = Some(p);
        self.dr = Some(DeadReckoner::new(
            self.ell,
            p,
            sigma_m,
            self.cfg.unmodelled_error_fraction,
        ));
        self.dr_at_gap = None;
        self.last_reset_us = time_us;
        self.reset_counter = self.reset_counter.wrapping_add(1);
        true
    }

    pub fn surface_state(&self) -> SurfaceState {
        self.surf.state()
    }

    /// Feed one sample; returns what happened because of it.
    pub fn push(&mut self, input: &Input) -> Vec<NavEvent> {
        let mut ev = Vec::new();
        match input {
            Input::Heading(h) => self.on_heading(h),
            Input::Depth(d) => self.on_depth(d, &mut ev),
            Input::Gps(g) => self.on_gps(g, &mut ev),
            Input::Dvl(d) => self.on_dvl(d, &mut ev),
            Input::Utc(_) => {}
        }
        ev
    }

    fn on_heading(&mut self, h: &HeadingSample) {
        if h.valid && h.heading_deg.is_finite() {
            self.headings.push(h.time_us, h.heading_deg.to_radians());
            self.roll_pitch_deg = (h.roll_deg, h.pitch_deg);
        }
    }

    fn on_depth(&mut self, d: &DepthSample, ev: &mut Vec<NavEvent>) {
        if !d.depth_m.is_finite() {
            return;
        }
        self.depth_m = Some(d.depth_m);
        let before = self.surf.state();
        if let Some(state) = self.surf.on_depth(d.time_us, d.depth_m) {
            ev.push(NavEvent::SurfaceState {
                time_us: d.time_us,
                state,
            });
            if state == SurfaceState::Submerged && before.is_surfaced() {
                self.on_dive(d.time_us, ev);
            }
        }
    }

    /// Leaving the surface: close the surface leg, remember the dive start.
    fn on_dive(&mut self, time_us: u64, ev: &mut Vec<NavEvent>) {
        if let (Some(start), Some(end)) = (self.leg_start.take(), self.last_clean_fix) {
            if end.time_us > start.time_us && end.breaks == start.breaks {
                let b = self.baseline(BaselineKind::SurfaceLeg, &start, &end);
                self.add_baseline_and_identify(time_us, b, ev);
            }
        }
        self.pending_dive = None;
        self.dive_start = self.last_clean_fix;
        self.gps.reset();
        self.gps_disagreement_m = 0.0;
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
            lever_ne_m: [
                b.lever_ne_m[0] - a.lever_ne_m[0],
                b.lever_ne_m[1] - a.lever_ne_m[1],
            ],
            gps_ne_m: [gps.0, gps.1],
            sigma_m: a.sigma_m.hypot(b.sigma_m),
        }
    }

    fn add_baseline_and_identify(&mut self, time_us: u64, b: Baseline, ev: &mut Vec<NavEvent>) {
        if !self.cfg.calibration.enabled || !b.gps_ne_m.iter().all(|x| x.is_finite()) {
            return;
        }
        let kind = match b.kind {
            BaselineKind::SurfaceLeg => "surface leg",
            BaselineKind::Dive => "dive",
        };
        if b.net_m() < self.cfg.calibration.min_baseline_m {
            ev.push(NavEvent::Warning {
                time_us,
                text: format!(
                    "{kind} baseline too short ({:.0} m net, need {:.0} m): k, β not re-identified",
                    b.net_m(),
                    self.cfg.calibration.min_baseline_m
                ),
            });
            return;
        }
        if self.baselines.len() == MAX_BASELINES {
            self.baselines.remove(0);
        }
        self.baselines.push(b);
        let result = match self.recursive.as_mut() {
            Some(rec) => {
                rec.add(&b);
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
        };
        match result {
            Ok(e) => {
                let estimate = CalibrationState {
                    k: e.k,
                    beta_deg: e.beta_rad.to_degrees(),
                    k_sigma: e.k_sigma,
                    beta_sigma_deg: e.beta_sigma_rad.to_degrees(),
                    baselines: e.used as u32,
                };
                let current = (self.cal.k_sigma / self.cal.k).powi(2)
                    + self.cal.beta_sigma_deg.to_radians().powi(2);
                let adopted = e.spread() < current;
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
            Err(e) => ev.push(NavEvent::Warning {
                time_us,
                text: format!("{kind}: k, β not re-identified: {e}"),
            }),
        }
    }

    fn on_gps(&mut self, g: &GpsSample, ev: &mut Vec<NavEvent>) {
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
        if !self.gps.settled() {
            if let Some(dr) = self.dr.as_ref() {
                let sigma_dr = dr.sigma_m(self.step_noise(self.cfg.dvl_velocity_sigma_m_s));
                let limit = self.cfg.gps_gate_m.max(4.0 * sigma_dr.hypot(sigma));
                let d = self.ell.distance_m(dr.position(), p);
                if d > limit {
                    // A run of mutually consistent fixes means the dead
                    // reckoning drifted, not the GPS: believe the GPS.
                    let consistent = self
                        .dr_gate_rejects
                        .last()
                        .is_none_or(|(_, q)| self.ell.distance_m(*q, p) <= self.cfg.gps_gate_m);
                    if !consistent {
                        self.dr_gate_rejects.clear();
                    }
                    self.dr_gate_rejects.push((g.time_us, p));
                    self.gps_disagreement_m = d;
                    if self.dr_gate_rejects.len() < DR_GATE_OVERRIDE_FIXES {
                        ev.push(NavEvent::Warning {
                            time_us: g.time_us,
                            text: format!(
                                "GPS fix {d:.0} m from the dead-reckoned position (limit {limit:.0} m): rejected as a glitch"
                            ),
                        });
                        return;
                    }
                    if self.dr_gate_rejects.len() == DR_GATE_OVERRIDE_FIXES {
                        ev.push(NavEvent::Warning {
                            time_us: g.time_us,
                            text: format!(
                                "{DR_GATE_OVERRIDE_FIXES} consistent GPS fixes {d:.0} m from the dead-reckoned position: the dead reckoning drifted, accepting GPS"
                            ),
                        });
                    }
                    // Bounded: keep only the latest fix once latched.
                    let keep = self.dr_gate_rejects.len() - DR_GATE_OVERRIDE_FIXES;
                    self.dr_gate_rejects.drain(..keep);
                } else {
                    self.dr_gate_rejects.clear();
                }
            }
        }
        let outcome = self.gps.push(g.time_us, p, sigma);
        self.gps_disagreement_m = self.gps.disagreement_m();
        if outcome == FixOutcome::Rejected {
            ev.push(NavEvent::Warning {
                time_us: g.time_us,
                text: format!(
                    "GPS fix rejected as a glitch ({:.5}, {:.5})",
                    g.lat_deg, g.lon_deg
                ),
            });
            return;
        }
        if !good {
            return;
        }
        let Some((t, filtered, sigma_f)) = self.gps.position() else {
            return;
        };
        let snap = FixSnapshot {
            time_us: t,
            position: filtered,
            sigma_m: sigma_f,
            u_ne_m: self.u_total_ne_m,
            lever_ne_m: self.lever_total_ne_m,
            breaks: self.breaks,
            clean: !self.lock_gap_open
                && self.prev.is_some_and(|p| {
                    (t.saturating_sub(p.time_us) as f64) * 1e-3 <= self.cfg.dvl_max_gap_ms
                }),
        };
        if before != SurfaceState::SurfacedGoodFix {
            // A new good-fix surfacing: origin reset, and the dive baseline
            // (now, or at the first clean fix).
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
                sigma_f,
                self.cfg.unmodelled_error_fraction,
            ));
            self.reset_counter = self.reset_counter.wrapping_add(1);
            self.dr_at_gap = None;
            self.last_reset_us = g.time_us;
            self.leg_start = None;
            ev.push(NavEvent::OriginReset {
                time_us: g.time_us,
                lat_deg: filtered.lat_deg(),
                lon_deg: filtered.lon_deg(),
                reset_counter: self.reset_counter,
                dr_error_m,
                distance_m,
            });
        } else if let Some(dr) = self.dr.as_mut() {
            dr.slave_to(filtered, sigma_f);
            self.dr_at_gap = None;
            self.last_reset_us = g.time_us;
        }
        if !snap.clean {
            return;
        }
        if let Some(start) = self.pending_dive.take() {
            if start.breaks == snap.breaks {
                let b = self.baseline(BaselineKind::Dive, &start, &snap);
                self.add_baseline_and_identify(g.time_us, b, ev);
            } else {
                ev.push(NavEvent::Warning {
                    time_us: g.time_us,
                    text: format!(
                        "dive baseline discarded: DVL gap longer than {:.0} s during the dive",
                        self.cfg.bridge_max_s
                    ),
                });
            }
        }
        if self.leg_start.is_none() {
            self.leg_start = Some(snap);
        }
        self.last_clean_fix = Some(snap);
    }

    fn step_noise(&self, velocity_sigma_m_s: f64) -> StepNoise {
        StepNoise {
            velocity_sigma_m_s,
            k_rel_sigma: self.cal.k_sigma / self.cal.k,
            beta_sigma_rad: self.cal.beta_sigma_deg.to_radians(),
        }
    }

    fn on_dvl(&mut self, d: &DvlSample, ev: &mut Vec<NavEvent>) {
        let t = d
            .time_us
            .saturating_sub((self.cfg.dvl_latency_ms * 1000.0) as u64);
        if self.last_dvl_us.is_some_and(|last| t <= last) {
            self.rejected_dvl += 1;
            return; // duplicate or out of order
        }
        let v = d.velocity_frd_m_s;
        let speed = v[0].hypot(v[1]);
        let plausible = v.iter().all(|x| x.is_finite()) && speed <= self.cfg.max_speed_m_s;
        let heading = self.headings.at(t);
        if heading.is_none() && self.heading_ok {
            ev.push(NavEvent::Warning {
                time_us: t,
                text: "no heading at the DVL time of validity: not integrating".into(),
            });
        }
        self.heading_ok = heading.is_some();
        let usable = d.valid && plausible && heading.is_some();
        if !usable {
            self.rejected_dvl += 1;
        }
        if usable != self.bottom_lock {
            let text = if usable {
                "DVL velocity valid again"
            } else if !d.valid {
                "DVL bottom lock lost: coasting, then holding position; uncertainty growing"
            } else if !plausible {
                "DVL velocity absurd or not finite: rejected"
            } else {
                "DVL velocity unusable without heading"
            };
            ev.push(NavEvent::Warning {
                time_us: t,
                text: text.into(),
            });
            self.bottom_lock = usable;
        }
        let sigma_v = d
            .fom_m_s
            .filter(|f| f.is_finite() && *f > 0.0 && *f < 1.0)
            .unwrap_or(self.cfg.dvl_velocity_sigma_m_s);
        let noise = self.step_noise(sigma_v);
        let (a1, a2) = (
            self.cal.k * self.cal.beta_deg.to_radians().cos(),
            self.cal.k * self.cal.beta_deg.to_radians().sin(),
        );
        // Calibrated NE velocity from measured-rotated u and the lever-arm part.
        let ne = |u: (f64, f64), l: (f64, f64)| -> (f64, f64) {
            let (un, ue) = u;
            (a1 * un - a2 * ue + l.0, a1 * ue + a2 * un + l.1)
        };
        let current = if usable {
            let h = heading.expect("usable implies heading");
            let (u1, u2) = regressors_u(v, h.heading_rad);
            let lever_frd = lever_arm_velocity_frd(self.cfg.dvl_lever_arm_frd_m, h.yaw_rate_rad_s);
            let (ln, le) = frd_to_ne(lever_frd, h.heading_rad);
            Some(PrevDvl {
                time_us: t,
                u_ne: (u2, u1),
                lever_ne: (-ln, -le),
            })
        } else {
            None
        };
        let dt_any_s = self
            .last_dvl_us
            .map(|l| (t - l) as f64 * 1e-6)
            .unwrap_or(0.0);
        self.last_dvl_us = Some(t);
        let mut step_ne = (0.0, 0.0);
        let mut step_dt_s = dt_any_s;
        match (self.prev, current) {
            (Some(p), Some(c)) => {
                let gap_s = (t - p.time_us) as f64 * 1e-6;
                let normal = gap_s * 1000.0 <= self.cfg.dvl_max_gap_ms && self.dr_at_gap.is_none();
                if normal || gap_s <= self.cfg.bridge_max_s {
                    // Trapezoid between the two valid velocities: one normal
                    // step, or the bridge across a gap.
                    let u = (0.5 * (p.u_ne.0 + c.u_ne.0), 0.5 * (p.u_ne.1 + c.u_ne.1));
                    let l = (
                        0.5 * (p.lever_ne.0 + c.lever_ne.0),
                        0.5 * (p.lever_ne.1 + c.lever_ne.1),
                    );
                    self.u_total_ne_m[0] += u.0 * gap_s;
                    self.u_total_ne_m[1] += u.1 * gap_s;
                    self.lever_total_ne_m[0] += l.0 * gap_s;
                    self.lever_total_ne_m[1] += l.1 * gap_s;
                    let (vn, ve) = ne(u, l);
                    // Undo the coasting and apply the bridged displacement,
                    // from the last valid sample or the last reset if later.
                    let since_s = if p.time_us >= self.last_reset_us {
                        gap_s
                    } else {
                        (t.saturating_sub(self.last_reset_us)) as f64 * 1e-6
                    };
                    if let Some(saved) = self.dr_at_gap.take() {
                        self.dr = Some(saved);
                    }
                    if let Some(dr) = self.dr.as_mut() {
                        match dr.step(vn, ve, since_s, noise) {
                            Ok(()) => {
                                step_ne = (vn * since_s, ve * since_s);
                                step_dt_s = since_s;
                            }
                            Err(e) => ev.push(NavEvent::Warning {
                                time_us: t,
                                text: format!("dead-reckoning step refused: {e}"),
                            }),
                        }
                        if !normal {
                            dr.hold(since_s, self.cfg.bridge_sigma_m_s);
                        }
                    }
                } else {
                    // Too long to bridge: keep the coasted/held position and
                    // break the calibration baselines spanning the gap.
                    self.dr_at_gap = None;
                    self.breaks += 1;
                    ev.push(NavEvent::Warning {
                        time_us: t,
                        text: format!(
                            "DVL gap of {gap_s:.0} s not bridged: baselines across it discarded"
                        ),
                    });
                }
                self.prev = Some(c);
                self.lock_gap_open = false;
            }
            (Some(p), None) => {
                self.lock_gap_open = true;
                if self.dr_at_gap.is_none() {
                    self.dr_at_gap = self.dr.clone();
                }
                let since_valid_s = (t - p.time_us) as f64 * 1e-6;
                let (vn, ve) = ne(p.u_ne, p.lever_ne);
                if let Some(dr) = self.dr.as_mut() {
                    if since_valid_s <= self.cfg.coast_max_s
                        && dr.step(vn, ve, dt_any_s, noise).is_ok()
                    {
                        step_ne = (vn * dt_any_s, ve * dt_any_s);
                    }
                    dr.hold(dt_any_s, self.cfg.lost_lock_speed_m_s);
                }
            }
            (None, c) => self.prev = c,
        }
        let (Some(dr), Some(origin)) = (self.dr.as_ref(), self.origin) else {
            return;
        };
        let heading_rad = heading
            .map(|h| h.heading_rad)
            .or_else(|| self.headings.latest().map(|(_, h)| h))
            .unwrap_or(0.0);
        let pos = dr.position();
        let (pn, pe) = self
            .ell
            .local_ne_m(origin, pos)
            .unwrap_or((f64::NAN, f64::NAN));
        let (vel_ne, vel_frd) = match current {
            Some(c) => {
                let (vn, ve) = ne(c.u_ne, c.lever_ne);
                let (vf, vs) = ne_to_frd(vn, ve, heading_rad);
                let vd = self.cal.k * v[2];
                ([vn, ve, vd], [vf, vs, vd])
            }
            None => ([f64::NAN; 3], [f64::NAN; 3]),
        };
        let (df, ds) = ne_to_frd(step_ne.0, step_ne.1, heading_rad);
        let delta_time_us = (step_dt_s * 1e6).round() as u64;
        let delta_yaw_rad = match self.last_solution {
            Some(s) => wrap_pi(heading_rad - s.heading_deg.to_radians()),
            None => 0.0,
        };
        let speed_cal = self.cal.k * speed;
        let velocity_sigma_m_s = (sigma_v.powi(2)
            + (speed_cal * noise.k_rel_sigma).powi(2)
            + (speed_cal * noise.beta_sigma_rad).powi(2))
        .sqrt();
        let sol = NavSolution {
            time_us: t,
            lat_deg: pos.lat_deg(),
            lon_deg: pos.lon_deg(),
            depth_m: self.depth_m,
            position_ned_m: [pn, pe, self.depth_m.unwrap_or(0.0)],
            origin_lat_deg: origin.lat_deg(),
            origin_lon_deg: origin.lon_deg(),
            velocity_ned_m_s: vel_ne,
            velocity_frd_m_s: vel_frd,
            delta_position_frd_m: [df, ds, 0.0],
            delta_time_us,
            delta_yaw_rad,
            heading_deg: wrap_360(heading_rad.to_degrees()),
            roll_deg: self.roll_pitch_deg.0,
            pitch_deg: self.roll_pitch_deg.1,
            horizontal_sigma_m: dr.sigma_m(noise).hypot(0.5 * self.gps_disagreement_m),
            velocity_sigma_m_s,
            bottom_lock: usable,
            reset_counter: self.reset_counter,
            surface_state: self.surf.state(),
            distance_since_reset_m: dr.distance_m(),
            k: self.cal.k,
            beta_deg: self.cal.beta_deg,
        };
        self.last_solution = Some(sol);
        ev.push(NavEvent::Solution(sol));
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const K_TRUE: f64 = 1.035;
    const BETA_TRUE_DEG: f64 = 2.5;

    /// A tiny independent world: truth stepped with geodesic `direct`, the
    /// DVL measuring R(−β)·v/k, a perfect gyro, GPS at the surface.
    struct World {
        ell: Ellipsoid,
        t_us: u64,
        pos: GeoPoint,
        heading_deg: f64,
        depth_m: f64,
        inputs: Vec<Input>,
    }

    impl World {
        fn new() -> Self {
            World {
                ell: Ellipsoid::WGS84,
                t_us: 1_000_000,
                pos: GeoPoint::from_degrees(-36.8, 174.7),
                heading_deg: 0.0,
                depth_m: 0.0,
                inputs: Vec::new(),
            }
        }
        /// Run for `secs` at `speed` with yaw rate `rate_deg_s`, DVL at 5 Hz.
        fn run(&mut self, secs: f64, speed: f64, rate_deg_s: f64, gps: bool) {
            let dt_us = 200_000u64;
            let steps = (secs * 5.0) as usize;
            for i in 0..steps {
                // Truth: 20 sub-steps per DVL period.
                for _ in 0..20 {
                    self.pos = self.ell.direct(self.pos, self.heading_deg, speed * 0.01);
                    self.heading_deg = wrap_360(self.heading_deg + rate_deg_s * 0.01);
                }
                self.t_us += dt_us;
                self.inputs.push(Input::Heading(HeadingSample {
                    time_us: self.t_us,
                    heading_deg: self.heading_deg,
                    roll_deg: None,
                    pitch_deg: None,
                    valid: true,
                }));
                let b = -BETA_TRUE_DEG.to_radians();
                self.inputs.push(Input::Dvl(DvlSample {
                    time_us: self.t_us,
                    velocity_frd_m_s: [b.cos() * speed / K_TRUE, b.sin() * speed / K_TRUE, 0.0],
                    valid: true,
                    fom_m_s: None,
                    covariance_frd: None,
                    altitude_m: Some(10.0),
                    device_time_of_validity_us: None,
                }));
                if i % 5 == 0 {
                    self.inputs.push(Input::Depth(DepthSample {
                        time_us: self.t_us,
                        depth_m: self.depth_m,
                    }));
                    if gps {
                        self.inputs.push(Input::Gps(GpsSample {
                            time_us: self.t_us,
                            lat_deg: self.pos.lat_deg(),
                            lon_deg: self.pos.lon_deg(),
                            alt_m: 0.0,
                            fix_type: 3,
                            h_acc_m: Some(1.0),
                            hdop: Some(0.8),
                            satellites: Some(12),
                        }));
                    }
                }
            }
        }
    }

    fn run_mission(cfg: NavConfig) -> (Vec<NavEvent>, Navigator, World) {
        let mut w = World::new();
        w.run(400.0, 1.5, 0.0, true); // 600 m surface leg north
        w.depth_m = 10.0;
        w.run(600.0, 1.5, 0.15, false); // dive with a slow turn
        w.run(400.0, 1.5, 0.0, false);
        w.depth_m = 0.0;
        w.run(30.0, 0.5, 0.0, true); // resurface, dwell
        let mut nav = Navigator::new(cfg).unwrap();
        let mut events = Vec::new();
        for i in &w.inputs {
            events.extend(nav.push(i));
        }
        (events, nav, w)
    }

    #[test]
    fn identifies_k_and_beta_and_resets_origin() {
        let (events, nav, w) = run_mission(NavConfig::default());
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
    fn bottom_lock_loss_holds_position_and_grows_sigma() {
        let mut nav = Navigator::new(NavConfig::default()).unwrap();
        nav.set_origin(0, 10.0, 10.0, 1.0);
        let head = |t| {
            Input::Heading(HeadingSample {
                time_us: t,
                heading_deg: 90.0,
                roll_deg: None,
                pitch_deg: None,
                valid: true,
            })
        };
        let dvl = |t, valid| {
            Input::Dvl(DvlSample {
                time_us: t,
                velocity_frd_m_s: if valid { [1.0, 0.0, 0.0] } else { [0.0; 3] },
                valid,
                fom_m_s: None,
                covariance_frd: None,
                altitude_m: None,
                device_time_of_validity_us: None,
            })
        };
        let mut last_good = None;
        for i in 0..20u64 {
            let t = i * 200_000;
            nav.push(&head(t));
            nav.push(&dvl(t, true));
            last_good = nav.solution().copied();
        }
        let good = last_good.unwrap();
        assert!(good.bottom_lock && (good.velocity_ned_m_s[1] - 1.0).abs() < 1e-9);
        let mut warned = false;
        for i in 20..80u64 {
            let t = i * 200_000;
            nav.push(&head(t));
            for e in nav.push(&dvl(t, false)) {
                if let NavEvent::Warning { text, .. } = e {
                    warned |= text.contains("bottom lock lost");
                }
            }
        }
        let lost = *nav.solution().unwrap();
        assert!(warned);
        assert!(!lost.bottom_lock);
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
            let t = i * 200_000;
            nav.push(&head(t));
            nav.push(&dvl(t, true));
        }
        let back = *nav.solution().unwrap();
        let (_, de) = ell
            .local_ne_m(
                GeoPoint::from_degrees(good.lat_deg, good.lon_deg),
                GeoPoint::from_degrees(back.lat_deg, back.lon_deg),
            )
            .unwrap();
        assert!((de - 14.0).abs() < 1e-6, "bridged {de}");
        assert!(back.bottom_lock && back.horizontal_sigma_m < lost.horizontal_sigma_m);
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
            .filter(|e| matches!(e, NavEvent::Warning { text, .. } if text.contains("rejected as a glitch")))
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
    fn bad_config_names_the_key() {
        let mut cfg = NavConfig::default();
        cfg.calibration.k = f64::NAN;
        let e = Navigator::new(cfg).err().unwrap();
        assert_eq!(e.key, "calibration.k");
        let cfg = NavConfig {
            gps_forgetting_factor: 1.5,
            ..NavConfig::default()
        };
        assert!(Navigator::new(cfg)
            .err()
            .unwrap()
            .to_string()
            .starts_with("nav.gps_forgetting_factor"));
    }

    #[test]
    fn absurd_and_nan_dvl_are_rejected() {
        let mut nav = Navigator::new(NavConfig::default()).unwrap();
        nav.set_origin(0, 10.0, 10.0, 1.0);
        for (i, v) in [[f64::NAN, 0.0, 0.0], [300.0, 0.0, 0.0]].iter().enumerate() {
            let t = (i as u64 + 1) * 100_000;
            nav.push(&Input::Heading(HeadingSample {
                time_us: t,
                heading_deg: 0.0,
                roll_deg: None,
                pitch_deg: None,
                valid: true,
            }));
            nav.push(&Input::Dvl(DvlSample {
                time_us: t,
                velocity_frd_m_s: *v,
                valid: true,
                fom_m_s: None,
                covariance_frd: None,
                altitude_m: None,
                device_time_of_validity_us: None,
            }));
            let s = nav.solution().unwrap();
            assert!(!s.bottom_lock);
            assert!((s.lat_deg - 10.0).abs() < 1e-12);
        }
        assert_eq!(nav.rejected_dvl(), 2);
    }

    fn glitch_world(
        jump_s: Option<(f64, f64)>,
        lose_fix: Option<(f64, f64)>,
    ) -> (Vec<NavEvent>, Navigator, World) {
        let mut w = World::new();
        w.run(300.0, 1.5, 0.0, true);
        let n0 = w.inputs.len();
        w.run(200.0, 1.5, 0.0, true);
        // Corrupt the second part of the surface leg.
        let t0 = match w.inputs[n0] {
            Input::Heading(h) => h.time_us,
            _ => 0,
        };
        let ell = w.ell;
        w.inputs.retain_mut(|i| {
            if let Input::Gps(g) = i {
                let t_s = (g.time_us.saturating_sub(t0)) as f64 * 1e-6;
                if let Some((a, b)) = lose_fix {
                    if t_s >= a && t_s < b {
                        return false;
                    }
                }
                if let Some((a, b)) = jump_s {
                    if t_s >= a && t_s < b {
                        let p = ell
                            .offset(GeoPoint::from_degrees(g.lat_deg, g.lon_deg), 50.0, 0.0)
                            .unwrap();
                        g.lat_deg = p.lat_deg();
                        g.lon_deg = p.lon_deg();
                    }
                }
            }
            true
        });
        let mut nav = Navigator::new(NavConfig::default()).unwrap();
        let mut events = Vec::new();
        for i in &w.inputs {
            events.extend(nav.push(i));
        }
        (events, nav, w)
    }

    #[test]
    fn a_50_m_gps_jump_is_rejected_while_surfaced() {
        let (events, nav, w) = glitch_world(Some((59.5, 60.5)), None);
        assert!(events
            .iter()
            .any(|e| matches!(e, NavEvent::Warning { text, .. } if text.contains("glitch"))));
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
