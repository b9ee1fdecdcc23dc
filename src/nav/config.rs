//! Navigator configuration: the `[nav]` table of the TOML configuration
//! (`NavConfig` with its `calibration` and `surfacing` sub-tables), its
//! defaults, and the validation that refuses impossible values by key.

use crate::geo::EllipsoidName;
use crate::nav::bridge::BridgeModel;
use crate::nav::deviation::DeviationModel;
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
    /// is never made up: outputs see `velocity_valid = false`.
    pub coast_max_s: f64,
    /// A gap in valid DVL velocity up to this long is bridged, when lock
    /// returns, by interpolating between the velocities on either side
    /// (both for the position and for the calibration baselines). Longer
    /// gaps break the baselines that span them (s).
    pub bridge_max_s: f64,
    /// 1σ velocity error assumed across a bridged gap (m/s).
    pub bridge_sigma_m_s: f64,
    /// How a gap is bridged (`nav::bridge`): `heading` (the body-frame
    /// velocity interpolated in time and rotated by the heading measured
    /// through the gap, so a bridge across a turn turns) or `trapezoid`
    /// (the mean of the north–east velocities either side: the chord).
    pub bridge_model: BridgeModel,
    /// What the live position does while bottom lock is lost: `hold`
    /// (coast on the last valid velocity for `coast_max_s`, then hold) or
    /// `coast` (coast on it up to `bridge_max_s`, then hold). σ grows at
    /// `lost_lock_speed_m_s` either way; the gap is bridged when lock returns.
    pub lost_lock_policy: LostLockPolicy,
    /// When lock returns and the bridged gap moves the position away from
    /// where it coasted, the published position moves there linearly over
    /// this long instead of jumping (σ covers the part not yet applied);
    /// the calibration integrals take the bridge at once. 0: jump at once
    /// (announced with a new `reset_counter` when larger than σ) (s).
    pub bridge_blend_s: f64,
    /// After a restart under water, dead reckoning resumes from the
    /// persisted navigation state only if it is at most this old (s, UTC);
    /// its σ grows by `lost_lock_speed_m_s` × the outage. 0 disables resuming.
    pub resume_max_age_s: f64,
    /// Where roll and pitch for levelling the DVL velocity come from
    /// (`src/nav/level.rs`): `auto` (the heading sensor's when its samples
    /// carry roll/pitch, else the autopilot's ATTITUDE, else level with a
    /// warning), `heading_sensor`, `autopilot` or `level` (the paper's 2-D
    /// eq. 5). With an explicit source, a DVL sample without a fresh
    /// attitude (same age rules as heading) is not used.
    pub attitude_source: AttitudeSource,
}

/// `[nav] attitude_source`: where roll and pitch come from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum AttitudeSource {
    /// The freshest of: heading sensor, autopilot, level; every change of
    /// the source in use is announced.
    #[default]
    Auto,
    /// Roll/pitch carried by the heading samples (PASHR, PIXSE ATITUD, …).
    HeadingSensor,
    /// The autopilot's ATTITUDE roll/pitch.
    Autopilot,
    /// Ignore attitude: the vehicle is taken as level (2-D dead reckoning).
    Level,
}

/// The live position while bottom lock is lost (`[nav] lost_lock_policy`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum LostLockPolicy {
    /// Coast on the last valid velocity for `coast_max_s`, then hold.
    Hold,
    /// Coast on the last valid velocity up to `bridge_max_s`, then hold.
    Coast,
}

impl LostLockPolicy {
    /// How long (s) the position coasts on the last valid velocity.
    pub fn coast_limit_s(self, cfg: &NavConfig) -> f64 {
        match self {
            LostLockPolicy::Hold => cfg.coast_max_s,
            LostLockPolicy::Coast => cfg.bridge_max_s.max(cfg.coast_max_s),
        }
    }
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
    /// While surfaced, close a surface baseline each time the DVL's net
    /// displacement since the last one reaches this (m), so a surface phase
    /// gives one baseline per stretch and calibration is ready before the
    /// dive (or on a vehicle that never dives). 0: one baseline per surface
    /// phase, closed at the dive (the old rule).
    pub surface_segment_m: f64,
    /// Correlation time of the GPS fixes' error (s), for the joint weighting
    /// of baselines that share fixes (`nav::chain`): fix errors correlate as
    /// exp(−Δt/τ). 0: fixes independent (only a shared fix correlates).
    /// Default 60 s: standalone GNSS errors wander over minutes (docs/sim.md).
    pub gps_error_correlation_s: f64,
    /// `joint` (baselines sharing fixes decorrelated, `nav::chain`) or
    /// `independent` (each weighted as its own two-fix baseline, the rule
    /// before issue 16.5's follow-up; kept so logs recorded under it replay
    /// bit for bit).
    pub baseline_weighting: BaselineWeighting,
    /// Huber threshold in units of the baseline's σ (IRLS).
    pub huber_threshold: f64,
    /// `batch` (re-solve over all baselines, robust) or `recursive` (RLS
    /// with `forgetting_factor`, for slowly changing k/β).
    pub method: CalibrationMethod,
    /// Forgetting factor of the recursive method (per baseline).
    pub forgetting_factor: f64,
    /// `constant` (one k, β) or `deviation` (a heading-dependent complex
    /// gain for magnetic headings, `nav::deviation`). Absent: chosen from
    /// the heading source by the application (`deviation` when the heading
    /// is the autopilot's compass yaw, `mavlink.attitude_heading =
    /// "always"`; `constant` otherwise) — the navigator alone reads absent
    /// as `constant`.
    pub heading_model: Option<HeadingModel>,
    /// Starting (or identified) deviation model, used with
    /// `heading_model = "deviation"`: `{ c0 = [re, im], c1 = [re, im],
    /// s1 = [re, im], c2 = [re, im], s2 = [re, im] }` (c2, s2 optional).
    pub deviation: Option<DeviationModel>,
    /// Highest harmonic of the deviation model identified (1 or 2).
    pub deviation_harmonics: u8,
    /// The deviation model is refused (the constant model kept) while the
    /// 1σ of any harmonic coefficient exceeds this (deg, as an angle).
    pub deviation_max_sigma_deg: f64,
}

/// `[nav.calibration] heading_model`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum HeadingModel {
    /// One scale factor k and misalignment β (FOG-class headings).
    Constant,
    /// g(H) = c0 + c1 cos H + s1 sin H (+ c2 cos 2H + s2 sin 2H): magnetic headings.
    Deviation,
}

/// `[nav.calibration] baseline_weighting`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum BaselineWeighting {
    Joint,
    Independent,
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
            bridge_model: BridgeModel::Heading,
            lost_lock_policy: LostLockPolicy::Coast,
            bridge_blend_s: 10.0,
            resume_max_age_s: 120.0,
            attitude_source: AttitudeSource::Auto,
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
            surface_segment_m: 100.0,
            gps_error_correlation_s: 60.0,
            baseline_weighting: BaselineWeighting::Joint,
            huber_threshold: 2.5,
            method: CalibrationMethod::Batch,
            forgetting_factor: 0.9,
            heading_model: None,
            deviation: None,
            deviation_harmonics: 2,
            deviation_max_sigma_deg: 1.0,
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

/// A configuration value the navigator cannot work with.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("nav.{key}: {reason}")]
pub struct NavConfigError {
    /// Dotted key below `[nav]`, e.g. `calibration.k`.
    pub key: String,
    pub reason: String,
}

fn err(key: &str, reason: impl Into<String>) -> Result<(), NavConfigError> {
    Err(NavConfigError {
        key: key.to_string(),
        reason: reason.into(),
    })
}

fn finite_nonneg(x: f64) -> bool {
    x.is_finite() && x >= 0.0
}

impl NavConfig {
    /// Refuse impossible values, naming the key (top-level keys first, then
    /// `calibration.*`, then `surfacing.*`).
    pub fn validate(&self) -> Result<(), NavConfigError> {
        self.validate_sensors()?;
        self.validate_gps_and_uncertainty()?;
        self.validate_lock_loss()?;
        self.calibration.validate()?;
        self.surfacing.validate()
    }

    fn validate_sensors(&self) -> Result<(), NavConfigError> {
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
        Ok(())
    }

    fn validate_gps_and_uncertainty(&self) -> Result<(), NavConfigError> {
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
        if !(finite_nonneg(self.resume_max_age_s) && self.resume_max_age_s <= 86_400.0) {
            return err("resume_max_age_s", "must be in [0, 86400] s");
        }
        if !(finite_nonneg(self.lost_lock_speed_m_s) && self.lost_lock_speed_m_s < 20.0) {
            return err("lost_lock_speed_m_s", "must be in [0, 20) m/s");
        }
        Ok(())
    }

    fn validate_lock_loss(&self) -> Result<(), NavConfigError> {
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
        if !(finite_nonneg(self.bridge_blend_s) && self.bridge_blend_s <= 600.0) {
            return err("bridge_blend_s", "must be in [0, 600] s");
        }
        Ok(())
    }
}

impl CalibrationConfig {
    /// Refuse impossible `calibration.*` values, naming the key.
    pub fn validate(&self) -> Result<(), NavConfigError> {
        let c = self;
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
        if !(finite_nonneg(c.surface_segment_m)
            && (c.surface_segment_m == 0.0 || c.surface_segment_m >= c.min_baseline_m))
        {
            return err(
                "calibration.surface_segment_m",
                "must be 0 (off) or at least calibration.min_baseline_m",
            );
        }
        if !(finite_nonneg(c.gps_error_correlation_s) && c.gps_error_correlation_s <= 86_400.0) {
            return err(
                "calibration.gps_error_correlation_s",
                "must be between 0 (fixes independent) and 86400 s",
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
        self.validate_heading_model()
    }

    /// The model in use: `heading_model`, absent read as `constant`.
    pub fn resolved_heading_model(&self) -> HeadingModel {
        self.heading_model.unwrap_or(HeadingModel::Constant)
    }

    fn validate_heading_model(&self) -> Result<(), NavConfigError> {
        let c = self;
        let deviation = c.resolved_heading_model() == HeadingModel::Deviation;
        if deviation && c.method == CalibrationMethod::Recursive {
            return err(
                "calibration.heading_model",
                "\"deviation\" is identified by the batch method only (calibration.method = \"batch\")",
            );
        }
        if !(1..=2).contains(&c.deviation_harmonics) {
            return err("calibration.deviation_harmonics", "must be 1 or 2");
        }
        if !(c.deviation_max_sigma_deg > 0.0 && c.deviation_max_sigma_deg <= 10.0) {
            return err("calibration.deviation_max_sigma_deg", "must be in (0, 10]°");
        }
        if let Some(m) = &c.deviation {
            if !deviation {
                return err(
                    "calibration.deviation",
                    "is used only with heading_model = \"deviation\"",
                );
            }
            if let Err(reason) = m.validate() {
                return err("calibration.deviation", reason);
            }
        }
        Ok(())
    }
}

impl SurfacingConfig {
    /// Refuse impossible `surfacing.*` values, naming the key.
    pub fn validate(&self) -> Result<(), NavConfigError> {
        let s = self;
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

#[cfg(test)]
mod tests {
    use crate::nav::{NavConfig, Navigator};

    #[test]
    fn heading_model_key_is_exact_and_unknown_values_are_refused() {
        use crate::nav::config::{CalibrationConfig, HeadingModel};
        let c: CalibrationConfig = toml::from_str("heading_model = \"deviation\"").unwrap();
        assert_eq!(c.heading_model, Some(HeadingModel::Deviation));
        let c: CalibrationConfig = toml::from_str("heading_model = \"constant\"").unwrap();
        assert_eq!(c.resolved_heading_model(), HeadingModel::Constant);
        assert_eq!(
            CalibrationConfig::default().resolved_heading_model(),
            HeadingModel::Constant
        );
        let e = toml::from_str::<CalibrationConfig>("heading_model = \"harmonic\"")
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("harmonic") && e.contains("constant") && e.contains("deviation"),
            "{e}"
        );
        // A configured model with the constant model, or with the
        // recursive method, is refused by key.
        let mut cfg = NavConfig::default();
        cfg.calibration.deviation =
            Some(toml::from_str("c0 = [1.0, 0.0]\ns1 = [0.0, 0.05]").unwrap());
        assert_eq!(
            Navigator::new(cfg.clone()).err().unwrap().key,
            "calibration.deviation"
        );
        cfg.calibration.heading_model = Some(HeadingModel::Deviation);
        assert!(Navigator::new(cfg.clone()).is_ok());
        cfg.calibration.method = crate::nav::CalibrationMethod::Recursive;
        assert_eq!(
            Navigator::new(cfg).err().unwrap().key,
            "calibration.heading_model"
        );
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
}
