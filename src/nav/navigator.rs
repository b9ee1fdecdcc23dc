//! The navigator: samples in, navigation events out.

use crate::geo::EllipsoidName;
use crate::nav::SurfaceState;
use crate::sample::Input;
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
    /// Displacement since the previous solution, body FRD (m) — for VISION_POSITION_DELTA.
    pub delta_position_frd_m: [f64; 3],
    /// Time since the previous solution (µs).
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

/// The pure navigator. Feed it every sample in time order with [`Navigator::push`].
pub struct Navigator {
    cfg: NavConfig,
}

impl Navigator {
    pub fn new(cfg: NavConfig) -> Result<Self, NavConfigError> {
        Ok(Navigator { cfg })
    }
    pub fn config(&self) -> &NavConfig {
        &self.cfg
    }
    /// Feed one sample; returns what happened because of it.
    pub fn push(&mut self, _input: &Input) -> Vec<NavEvent> {
        Vec::new()
    }
    /// The latest solution, if an origin exists and a DVL step was made.
    pub fn solution(&self) -> Option<&NavSolution> {
        None
    }
    /// The calibration in use.
    pub fn calibration(&self) -> CalibrationState {
        CalibrationState {
            k: self.cfg.calibration.k,
            beta_deg: self.cfg.calibration.beta_deg,
            k_sigma: self.cfg.calibration.k_sigma,
            beta_sigma_deg: self.cfg.calibration.beta_sigma_deg,
            baselines: 0,
        }
    }
    /// Install a calibration (e.g. persisted from an earlier run).
    pub fn set_calibration(&mut self, _cal: CalibrationState) {}
    /// Set the DR origin by hand (vehicles that start submerged).
    pub fn set_origin(&mut self, _time_us: u64, _lat_deg: f64, _lon_deg: f64) {}
    pub fn surface_state(&self) -> SurfaceState {
        SurfaceState::Unknown
    }
}
