//! The TOML configuration of `reckon run`.
//!
//! Every table refuses unknown keys (`deny_unknown_fields`); values that
//! cannot work are refused by [`Config::validate`]. Either way the user gets
//! ONE message naming the file and the dotted key, e.g.
//! `reckon.toml: outputs.gps_input.gps_id: equals mavlink.gps_instance (0): …`.
//!
//! ```toml
//! state_file = "/var/lib/reckon/state.json"
//! [mavlink]            # link::config::MavlinkConfig
//! [nav]                # nav::NavConfig
//! [dvl]                # sensors::serial::SerialConfig (path, baud, protocol, mounting, …)
//! [dvl_tcp]            # or sensors::tcp::TcpConfig (address, protocol = "wl-json", …)
//! [heading]            # same, optional when mavlink.attitude_heading = "always"
//! [outputs.gps_input]  # link::config::OutputsConfig …
//! [recorder]           # record::RecorderConfig (enabled, dir, rotation, disk budget)
//! [web]                # web::WebConfig (listen, max_connections, max_connections_per_address): the status page
//! ```

use crate::link::config::{AttitudeHeading, MavlinkConfig, OutputsConfig};
use crate::link::url::LinkUrl;
use crate::nav::{CalibrationMethod, HeadingModel, NavConfig};
use crate::sensors::serial::SerialConfig;
use crate::sensors::tcp::TcpConfig;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// `[recorder]`: the flight recorder (`record::RecorderConfig`; on by default).
pub use crate::record::RecorderConfig;

/// The whole configuration file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Config {
    /// Where the calibration (k, β, σ) is persisted across restarts (JSON,
    /// written atomically). Relative paths are relative to the config file.
    #[serde(default)]
    pub state_file: Option<PathBuf>,
    pub mavlink: MavlinkConfig,
    #[serde(default)]
    pub nav: NavConfig,
    /// The DVL's serial port (or use `[dvl_tcp]`).
    #[serde(default)]
    pub dvl: Option<SerialConfig>,
    /// The DVL over TCP (Water Linked JSON on port 16171 by default).
    #[serde(default)]
    pub dvl_tcp: Option<TcpConfig>,
    /// The heading sensor's serial port (optional with `mavlink.attitude_heading = "always"`).
    #[serde(default)]
    pub heading: Option<SerialConfig>,
    #[serde(default)]
    pub outputs: OutputsConfig,
    #[serde(default)]
    pub recorder: RecorderConfig,
    /// `[web]`: the read-only status page (off unless `listen` is set).
    #[serde(default)]
    pub web: crate::web::WebConfig,
}

/// A configuration that cannot be used: one message naming the key.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    #[error("{file}: cannot read: {source}")]
    Read {
        file: String,
        #[source]
        source: std::io::Error,
    },
    #[error("{file}: {key}: {reason}")]
    Invalid {
        file: String,
        key: String,
        reason: String,
    },
}

/// The dotted key at a byte offset of a TOML document: the enclosing
/// `[table]` header plus the key on that line.
fn key_at(text: &str, offset: usize) -> String {
    let before = &text[..offset.min(text.len())];
    let table = before
        .lines()
        .rev()
        .map(str::trim)
        .find(|l| l.starts_with('['))
        .map(|l| l.trim_matches(|c| c == '[' || c == ']').trim().to_string());
    let line_start = before.rfind('\n').map_or(0, |i| i + 1);
    let line = text[line_start..].lines().next().unwrap_or("").trim();
    let key = if line.starts_with('[') {
        None
    } else {
        line.split('=')
            .next()
            .map(|k| k.trim().to_string())
            .filter(|k| !k.is_empty())
    };
    match (table, key) {
        (Some(t), Some(k)) => format!("{t}.{k}"),
        (Some(t), None) => t,
        (None, Some(k)) => k,
        (None, None) => "(top level)".into(),
    }
}

/// Parse TOML text into `T`, naming the dotted key and line of any error.
fn parse_toml<T: serde::de::DeserializeOwned>(text: &str, file: &str) -> Result<T, ConfigError> {
    toml::from_str::<T>(text).map_err(|e| {
        let key = e
            .span()
            .map_or_else(|| "(top level)".to_string(), |s| key_at(text, s.start));
        let line = e
            .span()
            .map(|s| text[..s.start.min(text.len())].lines().count().max(1));
        let reason = match line {
            Some(l) => format!("{} (line {l})", e.message()),
            None => e.message().to_string(),
        };
        ConfigError::Invalid {
            file: file.to_string(),
            key,
            reason,
        }
    })
}

/// The tables of a configuration file that the bridge uses, for a replay:
/// `[nav]`, `[mavlink]`, `[outputs]`, each optional (defaults), each as
/// strict as for `reckon run`; other tables are not the replay's business.
#[derive(Debug, Deserialize)]
struct BridgeTables {
    #[serde(default)]
    mavlink: MavlinkConfig,
    #[serde(default)]
    nav: NavConfig,
    #[serde(default)]
    outputs: OutputsConfig,
}

/// Read the bridge's tables of a configuration file (see [`BridgeTables`]).
pub fn load_bridge_config(path: &Path) -> Result<crate::app::bridge::BridgeConfig, ConfigError> {
    let file = path.display().to_string();
    let text = std::fs::read_to_string(path).map_err(|source| ConfigError::Read {
        file: file.clone(),
        source,
    })?;
    let t: BridgeTables = parse_toml(&text, &file)?;
    Ok(crate::app::bridge::BridgeConfig {
        nav: t.nav,
        mavlink: t.mavlink,
        outputs: t.outputs,
    })
}

/// The heading model the navigator uses: `[nav.calibration] heading_model`
/// when set; absent, `deviation` when the heading is the autopilot's
/// compass-fused yaw (`mavlink.attitude_heading = "always"`, a magnetic
/// source) with the batch method, else `constant` (a serial heading sensor
/// is taken as FOG-class: set `heading_model = "deviation"` for a serial
/// magnetic compass or AHRS).
pub fn resolve_heading_model(nav: &NavConfig, mavlink: &MavlinkConfig) -> HeadingModel {
    nav.calibration.heading_model.unwrap_or(
        if mavlink.attitude_heading == AttitudeHeading::Always
            && nav.calibration.method == CalibrationMethod::Batch
        {
            HeadingModel::Deviation
        } else {
            HeadingModel::Constant
        },
    )
}

impl Config {
    /// Parse TOML text (`file` is only used in messages).
    pub fn from_toml(text: &str, file: &str) -> Result<Config, ConfigError> {
        parse_toml(text, file)
    }

    /// Read, parse and validate a configuration file. Relative paths in it
    /// (`state_file`, `recorder.dir`) are made relative to the file.
    pub fn load(path: &Path) -> Result<Config, ConfigError> {
        Self::load_with(path, true)
    }

    /// [`Config::load`], optionally without checking that devices exist.
    pub fn load_with(path: &Path, check_devices: bool) -> Result<Config, ConfigError> {
        let file = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|source| ConfigError::Read {
            file: file.clone(),
            source,
        })?;
        let mut cfg = Config::from_toml(&text, &file)?;
        let base = path.parent().unwrap_or(Path::new("."));
        if let Some(s) = &cfg.state_file {
            if s.is_relative() {
                cfg.state_file = Some(base.join(s));
            }
        }
        if cfg.recorder.dir.is_relative() {
            cfg.recorder.dir = base.join(&cfg.recorder.dir);
        }
        if let Some(k) = cfg
            .mavlink
            .signing
            .as_mut()
            .and_then(|s| s.key_file.as_mut())
        {
            if k.is_relative() {
                *k = base.join(&*k);
            }
        }
        cfg.validate(check_devices)
            .map_err(|(key, reason)| ConfigError::Invalid { file, key, reason })?;
        Ok(cfg)
    }

    /// Refuse values that cannot work. `check_devices`: serial ports must exist.
    ///
    /// Long by design: one check per table, in file order, so that the key named is the first bad one.
    pub fn validate(&self, check_devices: bool) -> Result<LinkUrl, (String, String)> {
        let url = self.mavlink.validate().map_err(|e| (e.key, e.reason))?;
        self.outputs
            .validate(&self.mavlink)
            .map_err(|e| (e.key, e.reason))?;
        self.nav
            .validate()
            .map_err(|e| (format!("nav.{}", e.key), e.reason))?;
        match (&self.dvl, &self.dvl_tcp) {
            (None, None) => {
                return Err((
                    "dvl".into(),
                    "no DVL: configure [dvl] (serial) or [dvl_tcp]".into(),
                ))
            }
            (Some(_), Some(_)) => {
                return Err((
                    "dvl_tcp".into(),
                    "configure [dvl] or [dvl_tcp], not both".into(),
                ))
            }
            (None, Some(t)) => {
                let a = t.socket_address();
                let port_ok = a
                    .rsplit_once(':')
                    .is_some_and(|(h, p)| !h.is_empty() && p.parse::<u16>().is_ok_and(|p| p > 0));
                if !port_ok {
                    return Err((
                        "dvl_tcp.address".into(),
                        format!("{a:?} is not HOST or HOST:PORT"),
                    ));
                }
            }
            (Some(_), None) => {}
        }
        let mut ports: Vec<(&str, &SerialConfig)> = self.dvl.iter().map(|d| ("dvl", d)).collect();
        if let Some(h) = &self.heading {
            ports.push(("heading", h));
        }
        for (name, p) in &ports {
            if p.path.trim().is_empty() {
                return Err((format!("{name}.path"), "empty".into()));
            }
            if p.baud == 0 {
                return Err((format!("{name}.baud"), "0 baud".into()));
            }
            if check_devices && !Path::new(&p.path).exists() {
                return Err((format!("{name}.path"), format!("{} does not exist", p.path)));
            }
        }
        if let (Some(h), Some(d)) = (&self.heading, &self.dvl) {
            if h.path == d.path {
                return Err(("heading.path".into(), "same port as dvl.path".into()));
            }
        }
        if self.heading.is_none() && self.mavlink.attitude_heading != AttitudeHeading::Always {
            return Err((
                "heading".into(),
                "no [heading] sensor: configure one, or set mavlink.attitude_heading = \"always\" to use the autopilot's ATTITUDE yaw".into(),
            ));
        }
        if let (LinkUrl::Serial { path, .. }, true) = (&url, check_devices) {
            if !Path::new(path).exists() {
                return Err((
                    "mavlink.url".into(),
                    format!("serial port {path} does not exist"),
                ));
            }
        }
        if let Some(s) = &self.state_file {
            if s.as_os_str().is_empty() {
                return Err(("state_file".into(), "empty path".into()));
            }
            if let Some(dir) = s.parent().filter(|d| !d.as_os_str().is_empty()) {
                if check_devices && !dir.is_dir() {
                    return Err((
                        "state_file".into(),
                        format!("directory {} does not exist", dir.display()),
                    ));
                }
            }
        }
        self.recorder.validate()?;
        self.web.validate()?;
        Ok(url)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const MINIMAL: &str = r#"
[mavlink]
url = "udpout:127.0.0.1:14550"

[dvl]
path = "/dev/null"
protocol = "wl-serial"

[heading]
path = "/dev/zero"
protocol = "nmea"

[outputs.gps_input]
enabled = true
gps_id = 1
"#;

    fn err(text: &str) -> (String, String) {
        match Config::from_toml(text, "t.toml") {
            Err(ConfigError::Invalid { key, reason, .. }) => (key, reason),
            Err(e) => panic!("{e}"),
            Ok(c) => c.validate(true).unwrap_err(),
        }
    }

    #[test]
    fn minimal_config_validates_with_defaults() {
        let c = Config::from_toml(MINIMAL, "t.toml").unwrap();
        c.validate(true).unwrap();
        assert_eq!(c.mavlink.component_id, 191);
        assert_eq!(c.mavlink.heartbeat_hz, 1.0);
        assert!(c.outputs.gps_input.enabled);
        assert!(!c.outputs.odometry.enabled);
    }

    #[test]
    fn unknown_keys_are_refused_naming_the_key() {
        let (k, r) = err(&MINIMAL.replace("[mavlink]\n", "[mavlink]\nheartbeat = 2\n"));
        assert_eq!(k, "mavlink.heartbeat");
        assert!(r.contains("unknown field"), "{r}");
        let (k, _) = err(&MINIMAL.replace("gps_id = 1", "gps_id = 1\nrate = 4"));
        assert_eq!(k, "outputs.gps_input.rate");
        let (k, _) = err(&format!("{MINIMAL}\n[nav.calibration]\nkk = 1.0\n"));
        assert_eq!(k, "nav.calibration.kk");
        let (k, _) = err(&format!("bogus = 1\n{MINIMAL}"));
        assert_eq!(k, "bogus");
    }

    #[test]
    fn bad_values_are_refused_naming_the_key() {
        let cases = [
            (MINIMAL.replace("udpout:127.0.0.1:14550", "udp://1.2.3.4"), "mavlink.url"),
            (MINIMAL.replace("gps_id = 1", "gps_id = 0"), "outputs.gps_input.gps_id"),
            (MINIMAL.replace("/dev/null", "/dev/does-not-exist-reckon"), "dvl.path"),
            (MINIMAL.replace("url =", "heartbeat_hz = 0.0\nurl ="), "mavlink.heartbeat_hz"),
            (MINIMAL.replace("url =", "water_density_kg_m3 = 10.0\nurl ="), "mavlink.water_density_kg_m3"),
            (format!("{MINIMAL}\n[nav]\ndvl_latency_ms = -5.0\n"), "nav.dvl_latency_ms"),
            (
                format!("{MINIMAL}\n[outputs.set_gps_global_origin]\nenabled = true\nlat_deg = 95.0\nlon_deg = 1.0\n"),
                "outputs.set_gps_global_origin.lat_deg",
            ),
            (MINIMAL.replace("[heading]\npath = \"/dev/zero\"\nprotocol = \"nmea\"\n", ""), "heading"),
            (MINIMAL.replace("protocol = \"nmea\"", "protocol = \"nmea\"\nbaud = 0"), "heading.baud"),
        ];
        for (text, key) in cases {
            let (k, r) = err(&text);
            assert_eq!(k, key, "{r}");
            assert!(!r.is_empty());
        }
        // A type error names the key too.
        let (k, _) = err(&MINIMAL.replace("gps_id = 1", "gps_id = \"one\""));
        assert_eq!(k, "outputs.gps_input.gps_id");
    }

    #[test]
    fn heading_model_is_exact_refuses_unknown_values_and_follows_the_source() {
        let (k, r) = err(&format!(
            "{MINIMAL}\n[nav.calibration]\nheading_model = \"harmonic\"\n"
        ));
        assert_eq!(k, "nav.calibration.heading_model");
        assert!(r.contains("constant") && r.contains("deviation"), "{r}");
        let c = Config::from_toml(MINIMAL, "t.toml").unwrap();
        // A serial heading sensor: constant (FOG-class) unless configured.
        assert_eq!(
            resolve_heading_model(&c.nav, &c.mavlink),
            HeadingModel::Constant
        );
        // The autopilot's compass yaw: deviation.
        let mut m = c.mavlink.clone();
        m.attitude_heading = AttitudeHeading::Always;
        assert_eq!(resolve_heading_model(&c.nav, &m), HeadingModel::Deviation);
        // Explicit wins either way.
        let c = Config::from_toml(
            &format!("{MINIMAL}\n[nav.calibration]\nheading_model = \"constant\"\n"),
            "t.toml",
        )
        .unwrap();
        assert_eq!(resolve_heading_model(&c.nav, &m), HeadingModel::Constant);
        let c = Config::from_toml(
            &format!(
                "{MINIMAL}\n[nav.calibration]\nheading_model = \"deviation\"\ndeviation = {{ c0 = [0.97, 0.03], s1 = [-0.002, 0.05] }}\n"
            ),
            "t.toml",
        )
        .unwrap();
        c.validate(true).unwrap();
        assert_eq!(
            resolve_heading_model(&c.nav, &c.mavlink),
            HeadingModel::Deviation
        );
        assert_eq!(c.nav.calibration.deviation.unwrap().s1, [-0.002, 0.05]);
    }

    #[test]
    fn dvl_over_tcp_or_serial_exactly_one() {
        let tcp = MINIMAL.replace(
            "[dvl]\npath = \"/dev/null\"\nprotocol = \"wl-serial\"",
            "[dvl_tcp]\naddress = \"192.168.194.95\"",
        );
        let c = Config::from_toml(&tcp, "t.toml").unwrap();
        c.validate(true).unwrap();
        assert_eq!(c.dvl_tcp.unwrap().socket_address(), "192.168.194.95:16171");
        let both = format!("{MINIMAL}\n[dvl_tcp]\naddress = \"10.0.0.2\"\n");
        assert_eq!(err(&both).0, "dvl_tcp");
        let none = MINIMAL.replace(
            "[dvl]\npath = \"/dev/null\"\nprotocol = \"wl-serial\"\n",
            "",
        );
        assert_eq!(err(&none).0, "dvl");
        assert_eq!(
            err(&tcp.replace("192.168.194.95", "host:notaport")).0,
            "dvl_tcp.address"
        );
    }

    #[test]
    fn every_example_in_config_dir_validates() {
        let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("config");
        let mut n = 0;
        for entry in std::fs::read_dir(&dir).unwrap() {
            let p = entry.unwrap().path();
            if p.extension().is_some_and(|e| e == "toml") {
                let text = std::fs::read_to_string(&p).unwrap();
                let c = Config::from_toml(&text, &p.display().to_string())
                    .unwrap_or_else(|e| panic!("{e}"));
                // Device paths of examples point at real hardware: not checked here.
                c.validate(false)
                    .unwrap_or_else(|(k, r)| panic!("{}: {k}: {r}", p.display()));
                n += 1;
            }
        }
        assert!(
            n >= 3,
            "expected the three example configurations, found {n}"
        );
    }

    #[test]
    fn output_clock_and_yaw_reference_keys_parse_with_defaults_and_refuse_bad_values() {
        use crate::link::config::YawReference;
        let c = Config::from_toml(MINIMAL, "t.toml").unwrap();
        assert_eq!(c.outputs.yaw_reference, YawReference::HeadingSensor);
        assert_eq!(c.outputs.propagate_max_ms, 1000.0);
        assert_eq!(c.outputs.gps_input.rate_hz, 5.0);
        assert_eq!(c.outputs.odometry.rate_hz, 5.0);
        assert_eq!(c.outputs.vision_speed_estimate.rate_hz, 5.0);
        let text = MINIMAL.replace(
            "[outputs.gps_input]",
            "[outputs]\nyaw_reference = \"dvl\"\npropagate_max_ms = 400.0\n[outputs.odometry]\nenabled = true\nrate_hz = 12.5\n[outputs.gps_input]",
        );
        let c = Config::from_toml(&text, "t.toml").unwrap();
        c.validate(true).unwrap();
        assert_eq!(c.outputs.yaw_reference, YawReference::Dvl);
        assert_eq!(c.outputs.propagate_max_ms, 400.0);
        assert_eq!(c.outputs.odometry.rate_hz, 12.5);
        let (k, r) = err(&MINIMAL.replace(
            "[outputs.gps_input]",
            "[outputs]\nyaw_reference = \"compass\"\n[outputs.gps_input]",
        ));
        assert_eq!(k, "outputs.yaw_reference");
        assert!(r.contains("heading_sensor") && r.contains("dvl"), "{r}");
        let (k, _) = err(&MINIMAL.replace(
            "[outputs.gps_input]",
            "[outputs]\npropagate_max_ms = 0.0\n[outputs.gps_input]",
        ));
        assert_eq!(k, "outputs.propagate_max_ms");
        let (k, _) = err(&MINIMAL.replace(
            "[outputs.gps_input]",
            "[outputs.vision_speed_estimate]\nenabled = true\nrate_hz = 0.0\n[outputs.gps_input]",
        ));
        assert_eq!(k, "outputs.vision_speed_estimate.rate_hz");
        let (k, _) = err(&MINIMAL.replace("gps_id = 1", "gps_id = 1\nrate_hz = 500.0"));
        assert_eq!(k, "outputs.gps_input.rate_hz");
    }
}
