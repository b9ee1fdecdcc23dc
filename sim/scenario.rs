//! Scenario files: the mission, the environment and every sensor's error
//! model, as TOML (`deny_unknown_fields` everywhere, so a misspelt key is an
//! error that names it).
//!
//! Built-in scenarios live in `sim/scenarios/*.toml` and are compiled in;
//! [`Scenario::load`] takes a built-in name or a file path.

mod load;

use crate::nav::NavConfig;
use serde::{Deserialize, Serialize};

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
    ("sitl-dive", include_str!("scenarios/sitl-dive.toml")),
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
