//! Configuration of the link (`[mavlink]`) and of the outputs (`[outputs]`).
//! Every table refuses unknown keys; [`MavlinkConfig::validate`] and
//! [`OutputsConfig::validate`] refuse impossible values naming the key.
//! The signing key (`[mavlink.signing]`) is read in `config/signing.rs`.

use serde::{Deserialize, Serialize};

mod signing;
pub use signing::{read_key_file, SigningToml};

/// A configuration value that cannot work, with the dotted key that holds it.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{key}: {reason}")]
pub struct ConfigValueError {
    pub key: String,
    pub reason: String,
}

pub(crate) fn bad(key: &str, reason: impl Into<String>) -> ConfigValueError {
    ConfigValueError {
        key: key.to_string(),
        reason: reason.into(),
    }
}

/// Where the vehicle's depth comes from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum DepthSource {
    /// `SCALED_PRESSURE2.press_abs` (ArduSub's external water-pressure sensor).
    ScaledPressure2,
    /// `GLOBAL_POSITION_INT.relative_alt` (mm, negative under water).
    RelativeAlt,
    /// No depth from the autopilot.
    None,
}

/// Whether `ATTITUDE.yaw` is used as the heading.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum AttitudeHeading {
    /// Never (a heading sensor is configured).
    Off,
    /// Only while no heading sensor sample arrived in the last second.
    Fallback,
    /// Always (no heading sensor).
    Always,
}

/// `[mavlink]`: the autopilot link.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MavlinkConfig {
    /// `udpin:`, `udpout:`, `tcpin:`, `tcpout:` or `serial:` (see `link::url`).
    pub url: String,
    /// Our system id; `None`: the vehicle's, learned from its HEARTBEAT.
    pub system_id: Option<u8>,
    /// Our component id (191 = MAV_COMP_ID_ONBOARD_COMPUTER, 197 = visual-inertial odometry).
    pub component_id: u8,
    /// Heartbeat rate (Hz).
    pub heartbeat_hz: f64,
    /// Rate requested for each stream reckon reads (Hz), by MAV_CMD_SET_MESSAGE_INTERVAL.
    pub stream_hz: f64,
    /// Capped back-off between reconnection attempts (s).
    pub reconnect_max_s: f64,
    /// Instance of the vehicle's real GPS receiver: 0 reads GPS_RAW_INT, 1 reads GPS2_RAW.
    /// Must differ from `outputs.gps_input.gps_id` (never take our own fix back as truth).
    pub gps_instance: u8,
    pub depth_source: DepthSource,
    /// Absolute pressure at the surface (hPa) for `scaled_pressure2` depth.
    pub surface_pressure_hpa: f64,
    /// Water density (kg/m³): 1025 sea water, 997 fresh water.
    pub water_density_kg_m3: f64,
    pub attitude_heading: AttitudeHeading,
    /// MAVLink 2 signing of everything we send (and verification of what we receive).
    pub signing: Option<SigningToml>,
}

impl Default for MavlinkConfig {
    fn default() -> Self {
        MavlinkConfig {
            url: "udpin:0.0.0.0:14550".into(),
            system_id: None,
            component_id: 191,
            heartbeat_hz: 1.0,
            stream_hz: 5.0,
            reconnect_max_s: 10.0,
            gps_instance: 0,
            depth_source: DepthSource::ScaledPressure2,
            surface_pressure_hpa: 1013.25,
            water_density_kg_m3: 1025.0,
            attitude_heading: AttitudeHeading::Off,
            signing: None,
        }
    }
}

fn positive(key: &str, v: f64) -> Result<(), ConfigValueError> {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        Err(bad(key, format!("must be a positive number, got {v}")))
    }
}

fn within(key: &str, v: f64, lo: f64, hi: f64) -> Result<(), ConfigValueError> {
    if v.is_finite() && (lo..=hi).contains(&v) {
        Ok(())
    } else {
        Err(bad(key, format!("must be between {lo} and {hi}, got {v}")))
    }
}

impl MavlinkConfig {
    pub fn validate(&self) -> Result<crate::link::url::LinkUrl, ConfigValueError> {
        let url = crate::link::url::LinkUrl::parse(&self.url)
            .map_err(|e| bad("mavlink.url", e.to_string()))?;
        if self.system_id == Some(0) {
            return Err(bad("mavlink.system_id", "0 is the broadcast id"));
        }
        if self.component_id == 0 {
            return Err(bad("mavlink.component_id", "0 is the broadcast id"));
        }
        within("mavlink.heartbeat_hz", self.heartbeat_hz, 0.01, 50.0)?;
        within("mavlink.stream_hz", self.stream_hz, 0.01, 1000.0)?;
        within(
            "mavlink.reconnect_max_s",
            self.reconnect_max_s,
            0.01,
            3600.0,
        )?;
        if self.gps_instance > 1 {
            return Err(bad(
                "mavlink.gps_instance",
                "only 0 (GPS_RAW_INT) and 1 (GPS2_RAW) are readable",
            ));
        }
        if !(800.0..=1200.0).contains(&self.surface_pressure_hpa) {
            return Err(bad(
                "mavlink.surface_pressure_hpa",
                format!(
                    "{} hPa is not an atmospheric pressure (800..1200)",
                    self.surface_pressure_hpa
                ),
            ));
        }
        if !(950.0..=1100.0).contains(&self.water_density_kg_m3) {
            return Err(bad(
                "mavlink.water_density_kg_m3",
                format!(
                    "{} kg/m³ is not water (950..1100)",
                    self.water_density_kg_m3
                ),
            ));
        }
        if let Some(s) = &self.signing {
            s.key()?;
        }
        Ok(url)
    }
}

/// `[outputs.gps_input]`: look like a GPS receiver (ArduSub: GPSn_TYPE=14).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct GpsInputConfig {
    pub enabled: bool,
    /// 0-based GPS instance on the autopilot (1 = GPS2 when GPS1 is a real receiver).
    pub gps_id: u8,
    /// Send rate (Hz), on the outputs' own clock (independent of the DVL rate).
    pub rate_hz: f64,
    /// fix_type 3 while the horizontal σ is at most this (m) ...
    pub fix3_max_sigma_m: f64,
    /// ... 2 while at most this (m), 0 beyond.
    pub fix2_max_sigma_m: f64,
    /// Report at most a 2D fix while bottom lock is lost.
    pub degrade_without_bottom_lock: bool,
    /// Constant reported as satellites_visible while a fix is reported.
    pub satellites_visible: u8,
    /// Fill the yaw field with the heading (used only with EK3_SRC1_YAW=2/3).
    pub send_yaw: bool,
    /// 1σ of the depth (m) reported as vert_accuracy.
    pub vertical_accuracy_m: f64,
    /// With the DVL completely silent (no sample at all): stop sending
    /// (the autopilot times the GPS out) or keep sending the held position
    /// with σ growing at `nav.lost_lock_speed_m_s` and the fix type falling
    /// by `fix3_max_sigma_m` / `fix2_max_sigma_m`.
    pub on_dvl_silent: OnDvlSilent,
    /// The surface handover (docs/link.md "Surface handover"): `"yield"`
    /// reports fix_type 1 (no fix) while the vehicle's own GPS
    /// (`mavlink.gps_instance`) has a 3D fix or better, so ArduPilot's
    /// primary-GPS selection prefers it at once; `"off"` always reports
    /// the fix type by σ with `satellites_visible`.
    pub handover: GpsHandover,
    /// `"yield"`: the vehicle's GPS must have held a 3D fix this long (s)
    /// before reckon yields (no flapping on a fix that comes and goes).
    pub handover_settle_s: f64,
    /// `"yield"`: a vehicle GPS report older than this (s) counts as no fix,
    /// and reckon's fix is reported again at once.
    pub handover_max_age_s: f64,
}

/// `[outputs.gps_input] handover`.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum GpsHandover {
    /// Always report the fix type by σ and `satellites_visible`.
    Off,
    /// Report no fix while the vehicle's own GPS has a 3D fix or better
    /// (the default).
    #[default]
    Yield,
}

/// `[outputs.gps_input] on_dvl_silent`.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum OnDvlSilent {
    #[default]
    Stop,
    Degrade,
}

impl Default for GpsInputConfig {
    fn default() -> Self {
        GpsInputConfig {
            enabled: false,
            gps_id: 1,
            rate_hz: 5.0,
            fix3_max_sigma_m: 5.0,
            fix2_max_sigma_m: 25.0,
            degrade_without_bottom_lock: true,
            satellites_visible: 10,
            send_yaw: true,
            vertical_accuracy_m: 0.3,
            on_dvl_silent: OnDvlSilent::Stop,
            handover: GpsHandover::Yield,
            handover_settle_s: 2.0,
            handover_max_age_s: 1.0,
        }
    }
}

/// Default send rate of every output (Hz).
pub const DEFAULT_OUTPUT_RATE_HZ: f64 = 5.0;

/// An output with only an on/off switch and its send rate.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Toggle {
    pub enabled: bool,
    /// Send rate (Hz), on the outputs' own clock.
    pub rate_hz: f64,
}

impl Default for Toggle {
    fn default() -> Self {
        Toggle {
            enabled: false,
            rate_hz: DEFAULT_OUTPUT_RATE_HZ,
        }
    }
}

impl Toggle {
    /// Enabled, at the default rate.
    pub fn on() -> Toggle {
        Toggle {
            enabled: true,
            ..Toggle::default()
        }
    }
}

/// Which heading the outputs give as the vehicle's yaw (`[outputs] yaw_reference`).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum YawReference {
    /// The heading sensor's heading as reported (β not applied): the hull
    /// is the heading sensor's frame.
    #[default]
    HeadingSensor,
    /// Heading + β: the DVL's forward axis, the course frame the navigator
    /// integrates in: the hull is the DVL's frame.
    Dvl,
}

/// `[outputs.vision_position_delta]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct VisionDeltaConfig {
    pub enabled: bool,
    /// The autopilot's VIS_VERR_MIN / VIS_VERR_MAX (m/s): confidence is mapped through them.
    pub verr_min_m_s: f64,
    pub verr_max_m_s: f64,
    /// Send rate (Hz), on the outputs' own clock.
    pub rate_hz: f64,
}

impl Default for VisionDeltaConfig {
    fn default() -> Self {
        VisionDeltaConfig {
            enabled: false,
            verr_min_m_s: 0.1,
            verr_max_m_s: 0.9,
            rate_hz: DEFAULT_OUTPUT_RATE_HZ,
        }
    }
}

/// Which autopilot reads ODOMETRY.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum OdometryFlavour {
    /// frame_id MAV_FRAME_LOCAL_FRD, child BODY_FRD (anything else is silently dropped).
    Ardupilot,
    /// frame_id MAV_FRAME_LOCAL_NED, child BODY_FRD.
    Px4,
}

/// `[outputs.odometry]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct OdometryConfig {
    pub enabled: bool,
    pub flavour: OdometryFlavour,
    /// Send rate (Hz), on the outputs' own clock.
    pub rate_hz: f64,
    /// The PX4 surface handover (docs/link.md "Body-frame outputs"):
    /// `"yield"` sends the velocity as unknown (zero, σ 100 m/s; the
    /// position as always) while the vehicle's own GPS is good (the rules
    /// and times of `[outputs.gps_input]`'s handover) and no calibration has
    /// been identified yet; `"off"` always sends the velocity. PX4 flavour only.
    pub handover: GpsHandover,
}

impl Default for OdometryConfig {
    fn default() -> Self {
        OdometryConfig {
            enabled: false,
            flavour: OdometryFlavour::Px4,
            rate_hz: DEFAULT_OUTPUT_RATE_HZ,
            handover: GpsHandover::Yield,
        }
    }
}

/// `[outputs.set_gps_global_origin]`: set the EKF origin once per autopilot boot.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SetOriginConfig {
    pub enabled: bool,
    /// Fixed origin; when absent, the navigator's first DR origin (a surface fix).
    pub lat_deg: Option<f64>,
    pub lon_deg: Option<f64>,
    /// Origin altitude (m, MSL); when absent, the altitude (GPS_RAW_INT
    /// `alt`, MSL) of the fix the DR origin was set from.
    pub alt_m: Option<f64>,
}

/// `[outputs.ekf_origin]`: the autopilot's EKF origin, when it cannot be learned
/// from GPS_GLOBAL_ORIGIN. Needed by the VISION_POSITION_ESTIMATE family.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EkfOriginConfig {
    pub lat_deg: f64,
    pub lon_deg: f64,
    #[serde(default)]
    pub alt_m: f64,
}

/// `[outputs.announce]`: STATUSTEXT / NAMED_VALUE_FLOAT to the ground station.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct AnnounceConfig {
    pub statustext: bool,
    pub named_value_float: bool,
    /// Send reckon's own RECKON_NAV_STATUS at 1 Hz (for the tlog / a GCS with the dialect).
    pub reckon_messages: bool,
    /// A loss of an input (bottom lock, a usable DVL velocity, a sensor
    /// port's valid samples) shorter than this (s) is a short gap: nothing
    /// is announced and GPS_INPUT keeps its fix type (the σ grows as the
    /// gap implies). A longer one is an episode: one STATUSTEXT when it
    /// reaches this length, one when it ends (docs/link.md "Episodes").
    /// The default, 2 s, is chosen from the `lake` model's dropouts: its
    /// single dropped pings make gaps of 0.125–0.375 s, its bursts last
    /// 5–30 s.
    pub short_gap_s: f64,
    /// The one rate limit on everything sent as STATUSTEXT (navigator
    /// warnings and reckon's own texts; a navigator warning of the same
    /// kind at most every 10 s as well): this many a minute on average ...
    pub statustext_per_minute: f64,
    /// ... and at most this many at once (a token bucket, full at start).
    /// What it holds back is logged, counted, and shown on the status page.
    pub statustext_burst: u32,
}

/// Default of `[outputs.announce] short_gap_s`.
pub const DEFAULT_SHORT_GAP_S: f64 = 2.0;

impl Default for AnnounceConfig {
    fn default() -> Self {
        AnnounceConfig {
            statustext: true,
            named_value_float: true,
            reckon_messages: true,
            short_gap_s: DEFAULT_SHORT_GAP_S,
            statustext_per_minute: 10.0,
            statustext_burst: 12,
        }
    }
}

/// Default of `[outputs] propagate_max_ms`.
pub const DEFAULT_PROPAGATE_MAX_MS: f64 = 1000.0;

/// `[outputs]`: every encoder is selectable, several at once.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct OutputsConfig {
    /// Which heading is the vehicle's yaw in GPS_INPUT, VISION_*_ESTIMATE
    /// and ODOMETRY (and the body frame of their velocities).
    pub yaw_reference: YawReference,
    /// The latest solution is propagated to each send time for at most this
    /// long (ms); an older solution is not sent (the DVL-silence rules,
    /// `on_dvl_silent`, take over).
    pub propagate_max_ms: f64,
    pub gps_input: GpsInputConfig,
    pub vision_position_delta: VisionDeltaConfig,
    pub vision_speed_estimate: Toggle,
    pub vision_position_estimate: Toggle,
    pub global_vision_position_estimate: Toggle,
    pub odometry: OdometryConfig,
    pub set_gps_global_origin: SetOriginConfig,
    pub ekf_origin: Option<EkfOriginConfig>,
    pub announce: AnnounceConfig,
}

impl Default for OutputsConfig {
    fn default() -> Self {
        OutputsConfig {
            yaw_reference: YawReference::default(),
            propagate_max_ms: DEFAULT_PROPAGATE_MAX_MS,
            gps_input: GpsInputConfig::default(),
            vision_position_delta: VisionDeltaConfig::default(),
            vision_speed_estimate: Toggle::default(),
            vision_position_estimate: Toggle::default(),
            global_vision_position_estimate: Toggle::default(),
            odometry: OdometryConfig::default(),
            set_gps_global_origin: SetOriginConfig::default(),
            ekf_origin: None,
            announce: AnnounceConfig::default(),
        }
    }
}

fn lat_lon(key: &str, lat: f64, lon: f64) -> Result<(), ConfigValueError> {
    if !(lat.is_finite() && (-90.0..=90.0).contains(&lat)) {
        return Err(bad(
            &format!("{key}.lat_deg"),
            format!("{lat} is not a latitude"),
        ));
    }
    if !(lon.is_finite() && (-180.0..=180.0).contains(&lon)) {
        return Err(bad(
            &format!("{key}.lon_deg"),
            format!("{lon} is not a longitude"),
        ));
    }
    Ok(())
}

impl OutputsConfig {
    pub fn any_enabled(&self) -> bool {
        self.gps_input.enabled
            || self.vision_position_delta.enabled
            || self.vision_speed_estimate.enabled
            || self.vision_position_estimate.enabled
            || self.global_vision_position_estimate.enabled
            || self.odometry.enabled
    }

    /// Refuse impossible `[outputs]` values, naming the key.
    /// Long by design: one check per key, in the order of the table.
    pub fn validate(&self, mavlink: &MavlinkConfig) -> Result<(), ConfigValueError> {
        within(
            "outputs.propagate_max_ms",
            self.propagate_max_ms,
            1.0,
            2000.0,
        )?;
        for (key, enabled, rate_hz) in [
            (
                "outputs.vision_position_delta.rate_hz",
                self.vision_position_delta.enabled,
                self.vision_position_delta.rate_hz,
            ),
            (
                "outputs.vision_speed_estimate.rate_hz",
                self.vision_speed_estimate.enabled,
                self.vision_speed_estimate.rate_hz,
            ),
            (
                "outputs.vision_position_estimate.rate_hz",
                self.vision_position_estimate.enabled,
                self.vision_position_estimate.rate_hz,
            ),
            (
                "outputs.global_vision_position_estimate.rate_hz",
                self.global_vision_position_estimate.enabled,
                self.global_vision_position_estimate.rate_hz,
            ),
            (
                "outputs.odometry.rate_hz",
                self.odometry.enabled,
                self.odometry.rate_hz,
            ),
        ] {
            if enabled {
                within(key, rate_hz, 0.1, 100.0)?;
            }
        }
        let g = &self.gps_input;
        if g.enabled {
            if g.gps_id > 1 {
                return Err(bad(
                    "outputs.gps_input.gps_id",
                    "ArduPilot has GPS instances 0 and 1",
                ));
            }
            if g.gps_id == mavlink.gps_instance {
                return Err(bad(
                    "outputs.gps_input.gps_id",
                    format!(
                        "equals mavlink.gps_instance ({}): reckon would read its own injected fix back as truth",
                        mavlink.gps_instance
                    ),
                ));
            }
            within("outputs.gps_input.rate_hz", g.rate_hz, 0.1, 100.0)?;
            positive("outputs.gps_input.fix3_max_sigma_m", g.fix3_max_sigma_m)?;
            positive(
                "outputs.gps_input.vertical_accuracy_m",
                g.vertical_accuracy_m,
            )?;
            within(
                "outputs.gps_input.handover_settle_s",
                g.handover_settle_s,
                0.0,
                60.0,
            )?;
            within(
                "outputs.gps_input.handover_max_age_s",
                g.handover_max_age_s,
                0.1,
                10.0,
            )?;
            if !(g.fix2_max_sigma_m.is_finite() && g.fix2_max_sigma_m >= g.fix3_max_sigma_m) {
                return Err(bad(
                    "outputs.gps_input.fix2_max_sigma_m",
                    "must be at least outputs.gps_input.fix3_max_sigma_m",
                ));
            }
        }
        let v = &self.vision_position_delta;
        if !(v.verr_min_m_s.is_finite() && v.verr_min_m_s >= 0.0) {
            return Err(bad(
                "outputs.vision_position_delta.verr_min_m_s",
                "must be ≥ 0",
            ));
        }
        if !(v.verr_max_m_s.is_finite() && v.verr_max_m_s > v.verr_min_m_s) {
            return Err(bad(
                "outputs.vision_position_delta.verr_max_m_s",
                "must be greater than verr_min_m_s",
            ));
        }
        let o = &self.set_gps_global_origin;
        match (o.lat_deg, o.lon_deg) {
            (Some(lat), Some(lon)) => lat_lon("outputs.set_gps_global_origin", lat, lon)?,
            (None, None) => {}
            _ => {
                return Err(bad(
                    "outputs.set_gps_global_origin",
                    "give both lat_deg and lon_deg, or neither",
                ))
            }
        }
        if o.alt_m.is_some_and(|a| !a.is_finite() || a.abs() > 1.0e6) {
            return Err(bad("outputs.set_gps_global_origin.alt_m", "not a number"));
        }
        if let Some(e) = &self.ekf_origin {
            lat_lon("outputs.ekf_origin", e.lat_deg, e.lon_deg)?;
        }
        let a = &self.announce;
        within("outputs.announce.short_gap_s", a.short_gap_s, 0.0, 600.0)?;
        within(
            "outputs.announce.statustext_per_minute",
            a.statustext_per_minute,
            0.1,
            600.0,
        )?;
        if !(1..=100).contains(&a.statustext_burst) {
            return Err(bad(
                "outputs.announce.statustext_burst",
                format!("must be between 1 and 100, got {}", a.statustext_burst),
            ));
        }
        Ok(())
    }
}

impl OutputsConfig {
    /// The autopilot parameters each enabled output needs (for `reckon check` and the docs).
    pub fn required_parameters(&self) -> Vec<(&'static str, String)> {
        let mut v = Vec::new();
        if self.gps_input.enabled {
            let n = self.gps_input.gps_id + 1;
            v.push((
                "gps_input",
                format!(
                    "ArduSub: GPS{n}_TYPE=14 (before 4.7: {}=14), EK3_SRC1_POSXY=3, EK3_SRC1_VELXY=3{}",
                    if n == 1 { "GPS_TYPE" } else { "GPS_TYPE2" },
                    if n == 2 { ", GPS_AUTO_SWITCH=1 to use GPS2 when GPS1 has no fix" } else { "" }
                ),
            ));
        }
        if self.vision_position_delta.enabled {
            v.push((
                "vision_position_delta",
                format!(
                    "ArduSub: VISO_TYPE=1, EK3_SRC1_VELXY=6, VIS_VERR_MIN={} VIS_VERR_MAX={} (as configured here), VISO_POS_*, VISO_DELAY_MS",
                    self.vision_position_delta.verr_min_m_s, self.vision_position_delta.verr_max_m_s
                ),
            ));
        }
        if self.vision_speed_estimate.enabled {
            v.push((
                "vision_speed_estimate",
                "ArduSub: VISO_TYPE=1, EK3_SRC1_VELXY=6, VISO_VEL_M_NSE".into(),
            ));
        }
        if self.vision_position_estimate.enabled || self.global_vision_position_estimate.enabled {
            v.push((
                "vision_position_estimate",
                "ArduSub: VISO_TYPE=1, EK3_SRC1_POSXY=6, VISO_POS_M_NSE; PX4 (local only): EKF2_EV_CTRL bit 0; needs the EKF origin".into(),
            ));
        }
        if self.odometry.enabled {
            v.push((
                "odometry",
                match self.odometry.flavour {
                    OdometryFlavour::Px4 => "PX4: EKF2_EV_CTRL (bit 0 horizontal position, 2 velocity, 3 yaw), EKF2_EV_DELAY, EKF2_EV_QMIN, EKF2_EV_POS_X/Y/Z".into(),
                    OdometryFlavour::Ardupilot => "ArduPilot: VISO_TYPE=1, EK3_SRC1_POSXY=6, EK3_SRC1_VELXY=6".into(),
                },
            ));
        }
        if self.set_gps_global_origin.enabled {
            v.push((
                "set_gps_global_origin",
                "none (sent once per autopilot boot)".into(),
            ));
        }
        v
    }
}
