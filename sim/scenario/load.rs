//! Reading a scenario: [`Scenario::load`] (a built-in name or a TOML file),
//! [`Scenario::from_toml`] and the range checks of [`Scenario::validate`],
//! each naming the offending key.

use super::{Scenario, ScenarioError, Segment, TurnDirection, BUILT_IN};
use std::path::Path;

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
