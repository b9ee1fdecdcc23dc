//! Scenario files: the mission, the environment and every sensor's error
//! model, as TOML (`deny_unknown_fields` everywhere, so a misspelt key is an
//! error that names it).
//!
//! Built-in scenarios live in `sim/scenarios/*.toml` and are compiled in;
//! [`Scenario::load`] takes a built-in name or a file path.

use crate::nav::NavConfig;
use serde::{Deserialize, Serialize};
use std::path::Path;

/// Why a scenario could not be used.
#[derive(Debug, thiserror::Error)]
pub enum ScenarioError {
    #[error("scenario {source_name}: {message}")]
    Parse {
        source_name: String,
        message: String,
    },
    #[error("scenario {source_name}: `{key}`: {reason}")]
    Invalid {
        source_name: String,
        key: String,
        reason: String,
    },
    #[error("cannot read scenario file {path}: {err}")]
    Io { path: String, err: std::io::Error },
    #[error("unknown scenario `{0}` (built-in: {built_in}); give a name or a .toml path", built_in = BUILT_IN.iter().map(|(n, _)| *n).collect::<Vec<_>>().join(", "))]
    Unknown(String),
}

/// The compiled-in scenarios: (name, TOML text).
pub const BUILT_IN: &[(&str, &str)] = &[
    ("lake", include_str!("scenarios/lake.toml")),
    ("lake-5km", include_str!("scenarios/lake-5km.toml")),
    ("lake-2800m", include_str!("scenarios/lake-2800m.toml")),
    ("lawnmower", include_str!("scenarios/lawnmower.toml")),
    ("ahrs", include_str!("scenarios/ahrs.toml")),
    ("lake-ideal", include_str!("scenarios/lake-ideal.toml")),
    ("straight", include_str!("scenarios/straight.toml")),
    ("lake-bursts", include_str!("scenarios/lake-bursts.toml")),
    ("magnetic", include_str!("scenarios/magnetic.toml")),
    ("auv", include_str!("scenarios/auv.toml")),
    ("auv-level", include_str!("scenarios/auv-level.toml")),
];

/// The default scenario of `reckon sim`.
pub const DEFAULT_SCENARIO: &str = "lake";

/// A whole simulated mission.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scenario {
    pub name: String,
    #[serde(default)]
    pub description: String,
    /// Default seed (overridden by `--seed`).
    #[serde(default = "one")]
    pub seed: u64,
    pub start: StartConfig,
    #[serde(default)]
    pub vehicle: VehicleConfig,
    /// Vehicle attitude (roll, pitch): level unless configured.
    #[serde(default)]
    pub attitude: AttitudeConfig,
    #[serde(default)]
    pub environment: EnvironmentConfig,
    #[serde(default)]
    pub dvl: DvlConfig,
    #[serde(default)]
    pub heading: HeadingConfig,
    #[serde(default)]
    pub gps: GpsConfig,
    #[serde(default)]
    pub depth: DepthConfig,
    #[serde(default)]
    pub scoring: ScoringConfig,
    /// The navigator's configuration as an operator would write it
    /// (the `[nav]` table of reckon's configuration).
    #[serde(default)]
    pub nav: NavConfig,
    /// The mission, executed in order.
    pub mission: Vec<Segment>,
}

fn one() -> u64 {
    1
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StartConfig {
    pub lat_deg: f64,
    pub lon_deg: f64,
    #[serde(default)]
    pub heading_deg: f64,
    /// UTC at simulated time 0 (Unix seconds).
    #[serde(default = "default_unix")]
    pub unix_time_s: f64,
}

fn default_unix() -> f64 {
    1_767_225_600.0 // 2026-01-01T00:00:00Z
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct VehicleConfig {
    pub cruise_speed_m_s: f64,
    /// Maximum turn rate (deg/s).
    pub turn_rate_deg_s: f64,
    /// Dive/ascent rate (m/s).
    pub vertical_rate_m_s: f64,
    /// Speed change rate (m/s²).
    pub acceleration_m_s2: f64,
    /// Truth integration step (ms): one geodesic direct step per truth step.
    pub truth_step_ms: f64,
}

impl Default for VehicleConfig {
    fn default() -> Self {
        VehicleConfig {
            cruise_speed_m_s: 1.5,
            turn_rate_deg_s: 8.0,
            vertical_rate_m_s: 0.3,
            acceleration_m_s2: 0.2,
            truth_step_ms: 100.0,
        }
    }
}

/// How the truth vehicle's roll and pitch behave (`[attitude]`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum AttitudeModel {
    /// Always level (roll = pitch = 0): every scenario before issue 11.
    Level,
    /// A torpedo AUV: pitches to dive and climb, holds a trim under water,
    /// rolls and pitches in the waves at the surface.
    PitchToDive,
}

/// Truth attitude model. Pitch: θ* = atan(−w/u) while changing depth, the
/// trim while holding depth under water, 0 at the surface; within
/// ±`max_pitch_deg`, smoothed with `pitch_time_constant_s`; waves at the
/// surface: roll/pitch amplitudes (deg) at `wave_period_s`, fading out
/// with depth over `wave_depth_m`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct AttitudeConfig {
    pub model: AttitudeModel,
    /// Pitch trim under water (deg, negative nose down).
    pub trim_deg: f64,
    /// The trim applies deeper than this (m).
    pub trim_below_m: f64,
    pub max_pitch_deg: f64,
    pub pitch_time_constant_s: f64,
    pub wave_roll_deg: f64,
    pub wave_pitch_deg: f64,
    pub wave_period_s: f64,
    pub wave_depth_m: f64,
    /// White noise on the roll/pitch the heading sensor reports (deg, 1σ).
    pub sensor_sigma_deg: f64,
}

impl Default for AttitudeConfig {
    fn default() -> Self {
        AttitudeConfig {
            model: AttitudeModel::Level,
            trim_deg: 0.0,
            trim_below_m: 1.0,
            max_pitch_deg: 20.0,
            pitch_time_constant_s: 3.0,
            wave_roll_deg: 0.0,
            wave_pitch_deg: 0.0,
            wave_period_s: 7.0,
            wave_depth_m: 2.0,
            sensor_sigma_deg: 0.02,
        }
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct EnvironmentConfig {
    /// Water current over ground, north and east (m/s): the vehicle drifts with it.
    pub current_north_m_s: f64,
    pub current_east_m_s: f64,
    /// Water depth (m); altitude = water depth − vehicle depth.
    pub water_depth_m: f64,
}

impl Default for EnvironmentConfig {
    fn default() -> Self {
        EnvironmentConfig {
            current_north_m_s: 0.0,
            current_east_m_s: 0.0,
            water_depth_m: 30.0,
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum DvlFormat {
    /// Water Linked `wrz` (serial protocol ≥ 2.3).
    Wrz,
    /// Teledyne RDI PD6.
    Pd6,
}

/// DVL error model. Measured velocity_frd = R(−β)·(v_true_frd / k) + noise,
/// so that eq. 5 of the paper applied with the true k and β recovers the truth.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DvlConfig {
    pub format: DvlFormat,
    pub rate_hz: f64,
    /// Scale factor: true speed = k × measured speed.
    pub k: f64,
    /// Misalignment (deg) in the sense of eq. 5: true course = gyro heading + β + DVL course.
    pub beta_deg: f64,
    /// White noise per axis (m/s, 1σ).
    pub noise_sigma_m_s: f64,
    /// Time from validity to transmission (ms).
    pub latency_ms: f64,
    /// Probability that a single ping has no bottom lock.
    pub ping_dropout_probability: f64,
    /// Mean number of dropout bursts per hour.
    pub burst_rate_per_hour: f64,
    pub burst_min_s: f64,
    pub burst_max_s: f64,
    /// Bottom lock is lost above this altitude (m).
    pub max_altitude_m: f64,
    /// Probability that a ping is an undetected outlier (flagged valid).
    pub outlier_probability: f64,
    /// 1σ of an outlier's velocity error per axis (m/s).
    pub outlier_sigma_m_s: f64,
    /// Scripted losses of bottom lock: `[start_s, end_s]` windows of
    /// simulated time (for reproducible test cases).
    pub dropout_windows_s: Vec<[f64; 2]>,
}

impl Default for DvlConfig {
    fn default() -> Self {
        DvlConfig {
            format: DvlFormat::Wrz,
            rate_hz: 8.0,
            k: 1.0,
            beta_deg: 0.0,
            noise_sigma_m_s: 0.01,
            latency_ms: 0.0,
            ping_dropout_probability: 0.0,
            burst_rate_per_hour: 0.0,
            burst_min_s: 5.0,
            burst_max_s: 60.0,
            max_altitude_m: 50.0,
            outlier_probability: 0.0,
            outlier_sigma_m_s: 0.5,
            dropout_windows_s: Vec::new(),
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum HeadingClass {
    /// Fibre-optic gyro: ≈0.05° white, a few hundredths of a degree bias, slow random walk.
    Fog,
    /// Magnetic AHRS: ≈0.5° white, 1° bias, heading-dependent deviation.
    Ahrs,
    /// Magnetic compass (a ROV's compass-fused yaw): ≈0.3° white, 0.5°
    /// bias, and a realistic uncompensated deviation of 3° first and 1°
    /// second harmonic (hard and soft iron, thruster currents).
    Magnetic,
}

impl HeadingClass {
    /// The calibrated navigator's heading model when the scenario sets
    /// none: constant for a FOG, deviation for a magnetic/AHRS heading.
    pub fn default_heading_model(self) -> crate::nav::HeadingModel {
        match self {
            HeadingClass::Fog => crate::nav::HeadingModel::Constant,
            HeadingClass::Ahrs | HeadingClass::Magnetic => crate::nav::HeadingModel::Deviation,
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum HeadingFormat {
    Hdt,
    Ths,
    /// `$PASHR` (heading, roll, pitch): an INS/AHRS that reports attitude.
    Pashr,
}

/// Heading sensor. Reported heading = true heading + bias + random walk
/// plus the deviation A1·sin(ψ+φ1) + A2·sin(2ψ+φ2) plus white noise. Any
/// field left out takes the class's value.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct HeadingConfig {
    pub class: HeadingClass,
    pub format: HeadingFormat,
    pub talker: String,
    pub rate_hz: f64,
    pub white_sigma_deg: Option<f64>,
    pub bias_deg: Option<f64>,
    pub random_walk_deg_per_sqrt_h: Option<f64>,
    pub deviation_a1_deg: Option<f64>,
    pub deviation_phi1_deg: Option<f64>,
    pub deviation_a2_deg: Option<f64>,
    pub deviation_phi2_deg: Option<f64>,
}

impl Default for HeadingConfig {
    fn default() -> Self {
        HeadingConfig {
            class: HeadingClass::Fog,
            format: HeadingFormat::Ths,
            talker: "HE".to_string(),
            rate_hz: 10.0,
            white_sigma_deg: None,
            bias_deg: None,
            random_walk_deg_per_sqrt_h: None,
            deviation_a1_deg: None,
            deviation_phi1_deg: None,
            deviation_a2_deg: None,
            deviation_phi2_deg: None,
        }
    }
}

/// The resolved heading error parameters.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct HeadingErrors {
    pub white_sigma_deg: f64,
    pub bias_deg: f64,
    pub random_walk_deg_per_sqrt_h: f64,
    pub a1_deg: f64,
    pub phi1_deg: f64,
    pub a2_deg: f64,
    pub phi2_deg: f64,
}

impl HeadingConfig {
    pub fn errors(&self) -> HeadingErrors {
        let base = match self.class {
            HeadingClass::Fog => HeadingErrors {
                white_sigma_deg: 0.05,
                bias_deg: 0.03,
                random_walk_deg_per_sqrt_h: 0.01,
                a1_deg: 0.0,
                phi1_deg: 0.0,
                a2_deg: 0.0,
                phi2_deg: 0.0,
            },
            HeadingClass::Ahrs => HeadingErrors {
                white_sigma_deg: 0.5,
                bias_deg: 1.0,
                random_walk_deg_per_sqrt_h: 0.1,
                a1_deg: 1.5,
                phi1_deg: 30.0,
                a2_deg: 0.5,
                phi2_deg: -60.0,
            },
            HeadingClass::Magnetic => HeadingErrors {
                white_sigma_deg: 0.3,
                bias_deg: 0.5,
                random_walk_deg_per_sqrt_h: 0.1,
                a1_deg: 3.0,
                phi1_deg: 40.0,
                a2_deg: 1.0,
                phi2_deg: -30.0,
            },
        };
        HeadingErrors {
            white_sigma_deg: self.white_sigma_deg.unwrap_or(base.white_sigma_deg),
            bias_deg: self.bias_deg.unwrap_or(base.bias_deg),
            random_walk_deg_per_sqrt_h: self
                .random_walk_deg_per_sqrt_h
                .unwrap_or(base.random_walk_deg_per_sqrt_h),
            a1_deg: self.deviation_a1_deg.unwrap_or(base.a1_deg),
            phi1_deg: self.deviation_phi1_deg.unwrap_or(base.phi1_deg),
            a2_deg: self.deviation_a2_deg.unwrap_or(base.a2_deg),
            phi2_deg: self.deviation_phi2_deg.unwrap_or(base.phi2_deg),
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum GpsOutput {
    /// The autopilot's receiver: fixes reach the navigator as samples
    /// (over MAVLink in a live run).
    Mavlink,
    /// A serial NMEA receiver: `$GNGGA` bytes on the `gnss` port.
    Nmea,
}

/// GPS (surface only). Error = first-order Gauss–Markov per axis
/// (σ, τ) + white noise, plus rare multipath jumps; fixes are lost while
/// submerged, for `time_to_fix_s` after surfacing and during random outages.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct GpsConfig {
    pub output: GpsOutput,
    pub rate_hz: f64,
    /// Gauss–Markov σ per axis (m).
    pub sigma_m: f64,
    /// Gauss–Markov correlation time (s).
    pub tau_s: f64,
    /// Extra white noise per axis (m).
    pub white_sigma_m: f64,
    /// The antenna is out of the water at depths shallower than this (m).
    pub antenna_depth_m: f64,
    /// Time to the first fix after surfacing (s).
    pub time_to_fix_s: f64,
    /// Mean number of fix outages per hour at the surface.
    pub outage_rate_per_hour: f64,
    pub outage_min_s: f64,
    pub outage_max_s: f64,
    /// Probability per fix that a multipath jump starts.
    pub multipath_probability: f64,
    pub multipath_jump_m: f64,
    pub multipath_duration_s: f64,
    pub fix_type: u8,
    pub satellites: u8,
    pub hdop: f64,
}

impl Default for GpsConfig {
    fn default() -> Self {
        GpsConfig {
            output: GpsOutput::Mavlink,
            rate_hz: 1.0,
            sigma_m: 2.0,
            tau_s: 180.0,
            white_sigma_m: 0.3,
            antenna_depth_m: 0.2,
            time_to_fix_s: 8.0,
            outage_rate_per_hour: 0.0,
            outage_min_s: 5.0,
            outage_max_s: 30.0,
            multipath_probability: 0.0,
            multipath_jump_m: 15.0,
            multipath_duration_s: 5.0,
            fix_type: 3,
            satellites: 11,
            hdop: 0.9,
        }
    }
}

/// Pressure depth sensor (reaches the navigator as samples; over MAVLink live).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DepthConfig {
    pub rate_hz: f64,
    pub noise_sigma_m: f64,
    pub bias_m: f64,
    /// UTC (SYSTEM_TIME) rate (Hz).
    pub utc_rate_hz: f64,
}

impl Default for DepthConfig {
    fn default() -> Self {
        DepthConfig {
            rate_hz: 5.0,
            noise_sigma_m: 0.02,
            bias_m: 0.0,
            utc_rate_hz: 1.0,
        }
    }
}

/// Which dive is scored and how surfaced is decided on the truth.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ScoringConfig {
    /// 1-based index of the scored dive; default the last one.
    pub dive: Option<usize>,
    /// Truth deeper than this (m) counts as a dive.
    pub surface_depth_m: f64,
}

impl Default for ScoringConfig {
    fn default() -> Self {
        ScoringConfig {
            dive: None,
            surface_depth_m: 0.5,
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum TurnDirection {
    #[default]
    Shortest,
    Left,
    Right,
}

/// One mission segment.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "type", rename_all = "kebab-case", deny_unknown_fields)]
pub enum Segment {
    /// Ascend to the surface and stay there `duration_s` (from reaching it),
    /// transiting at `speed_m_s` (0: drift with the current).
    Surface {
        duration_s: f64,
        #[serde(default)]
        speed_m_s: f64,
        heading_deg: Option<f64>,
    },
    /// Descend to `depth_m` at the vertical rate, holding heading and speed.
    Dive {
        depth_m: f64,
        speed_m_s: Option<f64>,
    },
    /// Turn (finite rate) to `heading_deg`, then run until `distance_m`
    /// over ground have been covered in this segment.
    Straight {
        heading_deg: f64,
        distance_m: f64,
        speed_m_s: Option<f64>,
        #[serde(default)]
        turn: TurnDirection,
    },
    /// Turn to a heading at the current speed.
    Turn {
        heading_deg: f64,
        #[serde(default)]
        direction: TurnDirection,
    },
    /// A lawnmower survey: `lines` lines of `line_length_m` along
    /// `heading_deg`, `spacing_m` apart, alternating direction.
    Lawnmower {
        heading_deg: f64,
        lines: u32,
        line_length_m: f64,
        spacing_m: f64,
        #[serde(default = "right")]
        first_turn: TurnDirection,
        speed_m_s: Option<f64>,
    },
}

fn right() -> TurnDirection {
    TurnDirection::Right
}

impl Scenario {
    /// Parse TOML text; `source_name` names it in errors.
    pub fn from_toml(text: &str, source_name: &str) -> Result<Scenario, ScenarioError> {
        let s: Scenario = toml::from_str(text).map_err(|e| ScenarioError::Parse {
            source_name: source_name.to_string(),
            message: e.to_string().trim_end().to_string(),
        })?;
        s.validate()
            .map_err(|(key, reason)| ScenarioError::Invalid {
                source_name: source_name.to_string(),
                key,
                reason,
            })?;
        Ok(s)
    }

    /// A built-in scenario by name, or a TOML file by path.
    pub fn load(name_or_path: &str) -> Result<Scenario, ScenarioError> {
        if let Some((_, text)) = BUILT_IN.iter().find(|(n, _)| *n == name_or_path) {
            return Scenario::from_toml(text, name_or_path);
        }
        let p = Path::new(name_or_path);
        if p.extension().is_some_and(|e| e == "toml") || p.exists() {
            let text = std::fs::read_to_string(p).map_err(|err| ScenarioError::Io {
                path: name_or_path.to_string(),
                err,
            })?;
            return Scenario::from_toml(&text, name_or_path);
        }
        Err(ScenarioError::Unknown(name_or_path.to_string()))
    }

    /// Range checks, naming the offending key.
    pub fn validate(&self) -> Result<(), (String, String)> {
        fn pos(key: &str, v: f64) -> Result<(), (String, String)> {
            if v.is_finite() && v > 0.0 {
                Ok(())
            } else {
                Err((
                    key.to_string(),
                    format!("must be a positive number, got {v}"),
                ))
            }
        }
        fn nonneg(key: &str, v: f64) -> Result<(), (String, String)> {
            if v.is_finite() && v >= 0.0 {
                Ok(())
            } else {
                Err((key.to_string(), format!("must be ≥ 0, got {v}")))
            }
        }
        fn prob(key: &str, v: f64) -> Result<(), (String, String)> {
            if (0.0..=1.0).contains(&v) {
                Ok(())
            } else {
                Err((
                    key.to_string(),
                    format!("must be a probability in [0, 1], got {v}"),
                ))
            }
        }
        fn finite(key: &str, v: f64) -> Result<(), (String, String)> {
            if v.is_finite() {
                Ok(())
            } else {
                Err((key.to_string(), format!("must be finite, got {v}")))
            }
        }
        if !(self.start.lat_deg.abs() < 85.0) {
            return Err((
                "start.lat_deg".into(),
                format!("must be within ±85°, got {}", self.start.lat_deg),
            ));
        }
        finite("start.lon_deg", self.start.lon_deg)?;
        finite("start.heading_deg", self.start.heading_deg)?;
        nonneg("start.unix_time_s", self.start.unix_time_s)?;
        let v = &self.vehicle;
        pos("vehicle.cruise_speed_m_s", v.cruise_speed_m_s)?;
        pos("vehicle.turn_rate_deg_s", v.turn_rate_deg_s)?;
        pos("vehicle.vertical_rate_m_s", v.vertical_rate_m_s)?;
        pos("vehicle.acceleration_m_s2", v.acceleration_m_s2)?;
        pos("vehicle.truth_step_ms", v.truth_step_ms)?;
        if v.truth_step_ms > 1000.0 {
            return Err(("vehicle.truth_step_ms".into(), "must be ≤ 1000".into()));
        }
        let a = &self.attitude;
        finite("attitude.trim_deg", a.trim_deg)?;
        if a.trim_deg.abs() > 45.0 {
            return Err(("attitude.trim_deg".into(), "must be within ±45°".into()));
        }
        nonneg("attitude.trim_below_m", a.trim_below_m)?;
        pos("attitude.max_pitch_deg", a.max_pitch_deg)?;
        if a.max_pitch_deg > 80.0 {
            return Err(("attitude.max_pitch_deg".into(), "must be ≤ 80°".into()));
        }
        pos("attitude.pitch_time_constant_s", a.pitch_time_constant_s)?;
        nonneg("attitude.wave_roll_deg", a.wave_roll_deg)?;
        nonneg("attitude.wave_pitch_deg", a.wave_pitch_deg)?;
        if a.wave_roll_deg > 45.0 || a.wave_pitch_deg > 30.0 {
            return Err((
                "attitude.wave_roll_deg".into(),
                "waves of at most 45° roll and 30° pitch".into(),
            ));
        }
        pos("attitude.wave_period_s", a.wave_period_s)?;
        pos("attitude.wave_depth_m", a.wave_depth_m)?;
        nonneg("attitude.sensor_sigma_deg", a.sensor_sigma_deg)?;
        let e = &self.environment;
        finite("environment.current_north_m_s", e.current_north_m_s)?;
        finite("environment.current_east_m_s", e.current_east_m_s)?;
        pos("environment.water_depth_m", e.water_depth_m)?;
        let d = &self.dvl;
        pos("dvl.rate_hz", d.rate_hz)?;
        if d.rate_hz > 100.0 {
            return Err(("dvl.rate_hz".into(), "must be ≤ 100".into()));
        }
        pos("dvl.k", d.k)?;
        if d.beta_deg.abs() >= 45.0 || !d.beta_deg.is_finite() {
            return Err(("dvl.beta_deg".into(), "must be within ±45°".into()));
        }
        nonneg("dvl.noise_sigma_m_s", d.noise_sigma_m_s)?;
        nonneg("dvl.latency_ms", d.latency_ms)?;
        prob("dvl.ping_dropout_probability", d.ping_dropout_probability)?;
        nonneg("dvl.burst_rate_per_hour", d.burst_rate_per_hour)?;
        nonneg("dvl.burst_min_s", d.burst_min_s)?;
        if !(d.burst_max_s >= d.burst_min_s) {
            return Err(("dvl.burst_max_s".into(), "must be ≥ dvl.burst_min_s".into()));
        }
        pos("dvl.max_altitude_m", d.max_altitude_m)?;
        prob("dvl.outlier_probability", d.outlier_probability)?;
        nonneg("dvl.outlier_sigma_m_s", d.outlier_sigma_m_s)?;
        for (i, w) in d.dropout_windows_s.iter().enumerate() {
            let key = format!("dvl.dropout_windows_s[{i}]");
            nonneg(&key, w[0])?;
            if !(w[1].is_finite() && w[1] >= w[0]) {
                return Err((key, format!("needs start ≤ end, got {w:?}")));
            }
        }
        let h = &self.heading;
        pos("heading.rate_hz", h.rate_hz)?;
        if h.talker.len() != 2 || !h.talker.chars().all(|c| c.is_ascii_uppercase()) {
            return Err((
                "heading.talker".into(),
                "must be two upper-case letters".into(),
            ));
        }
        let he = h.errors();
        nonneg("heading.white_sigma_deg", he.white_sigma_deg)?;
        finite("heading.bias_deg", he.bias_deg)?;
        nonneg(
            "heading.random_walk_deg_per_sqrt_h",
            he.random_walk_deg_per_sqrt_h,
        )?;
        finite("heading.deviation_a1_deg", he.a1_deg)?;
        finite("heading.deviation_a2_deg", he.a2_deg)?;
        let g = &self.gps;
        pos("gps.rate_hz", g.rate_hz)?;
        nonneg("gps.sigma_m", g.sigma_m)?;
        pos("gps.tau_s", g.tau_s)?;
        nonneg("gps.white_sigma_m", g.white_sigma_m)?;
        nonneg("gps.antenna_depth_m", g.antenna_depth_m)?;
        nonneg("gps.time_to_fix_s", g.time_to_fix_s)?;
        nonneg("gps.outage_rate_per_hour", g.outage_rate_per_hour)?;
        nonneg("gps.outage_min_s", g.outage_min_s)?;
        if !(g.outage_max_s >= g.outage_min_s) {
            return Err((
                "gps.outage_max_s".into(),
                "must be ≥ gps.outage_min_s".into(),
            ));
        }
        prob("gps.multipath_probability", g.multipath_probability)?;
        nonneg("gps.multipath_jump_m", g.multipath_jump_m)?;
        nonneg("gps.multipath_duration_s", g.multipath_duration_s)?;
        pos("gps.hdop", g.hdop)?;
        let dp = &self.depth;
        pos("depth.rate_hz", dp.rate_hz)?;
        pos("depth.utc_rate_hz", dp.utc_rate_hz)?;
        nonneg("depth.noise_sigma_m", dp.noise_sigma_m)?;
        finite("depth.bias_m", dp.bias_m)?;
        nonneg("scoring.surface_depth_m", self.scoring.surface_depth_m)?;
        if self.scoring.dive == Some(0) {
            return Err(("scoring.dive".into(), "is 1-based".into()));
        }
        if self.mission.is_empty() {
            return Err(("mission".into(), "needs at least one segment".into()));
        }
        for (i, seg) in self.mission.iter().enumerate() {
            let k = |f: &str| format!("mission[{i}].{f}");
            match seg {
                Segment::Surface {
                    duration_s,
                    speed_m_s,
                    heading_deg,
                } => {
                    nonneg(&k("duration_s"), *duration_s)?;
                    nonneg(&k("speed_m_s"), *speed_m_s)?;
                    if let Some(h) = heading_deg {
                        finite(&k("heading_deg"), *h)?;
                    }
                }
                Segment::Dive { depth_m, speed_m_s } => {
                    pos(&k("depth_m"), *depth_m)?;
                    if *depth_m >= e.water_depth_m {
                        return Err((
                            k("depth_m"),
                            "must be shallower than environment.water_depth_m".into(),
                        ));
                    }
                    if let Some(s) = speed_m_s {
                        nonneg(&k("speed_m_s"), *s)?;
                    }
                }
                Segment::Straight {
                    heading_deg,
                    distance_m,
                    speed_m_s,
                    ..
                } => {
                    finite(&k("heading_deg"), *heading_deg)?;
                    pos(&k("distance_m"), *distance_m)?;
                    if let Some(s) = speed_m_s {
                        pos(&k("speed_m_s"), *s)?;
                    }
                }
                Segment::Turn { heading_deg, .. } => finite(&k("heading_deg"), *heading_deg)?,
                Segment::Lawnmower {
                    heading_deg,
                    lines,
                    line_length_m,
                    spacing_m,
                    first_turn,
                    speed_m_s,
                } => {
                    finite(&k("heading_deg"), *heading_deg)?;
                    if *lines == 0 {
                        return Err((k("lines"), "must be ≥ 1".into()));
                    }
                    pos(&k("line_length_m"), *line_length_m)?;
                    pos(&k("spacing_m"), *spacing_m)?;
                    if *first_turn == TurnDirection::Shortest {
                        return Err((k("first_turn"), "must be `left` or `right`".into()));
                    }
                    if let Some(s) = speed_m_s {
                        pos(&k("speed_m_s"), *s)?;
                    }
                }
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_built_in_scenario_parses() {
        for (name, _) in BUILT_IN {
            Scenario::load(name).unwrap_or_else(|e| panic!("{e}"));
        }
    }

    #[test]
    fn unknown_key_is_named() {
        let text = BUILT_IN[0].1.replace("[dvl]", "[dvl]\nscale = 2.0");
        let e = Scenario::from_toml(&text, "x").unwrap_err().to_string();
        assert!(e.contains("scale"), "{e}");
    }

    #[test]
    fn unknown_key_in_a_segment_is_named() {
        let text = format!(
            "{}\n[[mission]]\ntype = \"dive\"\ndepth_m = 3\ndepht = 4\n",
            BUILT_IN[0].1
        );
        let e = Scenario::from_toml(&text, "x").unwrap_err().to_string();
        assert!(e.contains("depht"), "{e}");
    }

    #[test]
    fn bad_value_is_named() {
        let mut s = Scenario::load("lake").unwrap();
        s.dvl.k = -1.0;
        assert_eq!(s.validate().unwrap_err().0, "dvl.k");
        let mut s = Scenario::load("lake").unwrap();
        s.gps.tau_s = 0.0;
        assert_eq!(s.validate().unwrap_err().0, "gps.tau_s");
    }

    #[test]
    fn unknown_name_lists_built_ins() {
        let e = Scenario::load("no-such").unwrap_err().to_string();
        assert!(e.contains("lake-5km"), "{e}");
    }
}
