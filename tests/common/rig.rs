//! [`Rig`]: the one set-up of the process tests that run the real binary
//! against the simulated autopilot (`reckon::sim::autopilot`) — the
//! autopilot on an ephemeral port serving a truth, a temporary directory,
//! the sensors' pseudo-terminals and reckon's configuration file in it:
//!
//! ```ignore
//! let mut rig = Rig::builder()
//!     .autopilot(SimAutopilotConfig { flavour: Flavour::Px4, ..Default::default() })
//!     .truth(move |t| mission.truth(t))
//!     .dvl_pty()
//!     .heading_pty()
//!     .config("[mavlink]\nurl = \"{url}\"\n[dvl]\npath = \"{dvl}\"\n...")
//!     .start()
//!     .await;
//! let mut reckon = rig.reckon();
//! ```
//!
//! A configuration is a template: `{url}` (the autopilot's `[mavlink] url`),
//! `{dvl}` and `{hdg}` (the devices' paths), `{dir}` (the temporary
//! directory) and every [`RigBuilder::var`] are replaced in it.

use super::process::Reckon;
use super::pty::PtyDevice;
use reckon::sim::autopilot::{SimAutopilot, SimAutopilotConfig, TruthState};
use std::path::PathBuf;
use std::time::Instant;

/// The truth the autopilot serves, given seconds on the rig's clock.
type TruthFn = Box<dyn FnMut(f64) -> TruthState + Send>;

/// A started rig. Its parts are public: a test that keeps them elsewhere
/// (a harness of its own) takes them apart.
pub struct Rig {
    /// The rig's clock, read just before the autopilot started: the truth
    /// is given seconds on it; pace the sensors from it.
    pub t0: Instant,
    pub sim: SimAutopilot,
    pub dir: tempfile::TempDir,
    pub dvl: Option<PtyDevice>,
    pub hdg: Option<PtyDevice>,
    /// The configuration written at the start (`reckon.toml` unless named).
    pub config: PathBuf,
    vars: Vec<(String, String)>,
}

/// What [`Rig::builder`] sets up; [`RigBuilder::start`] starts it.
pub struct RigBuilder {
    autopilot: SimAutopilotConfig,
    truth: Option<TruthFn>,
    dvl: bool,
    hdg: bool,
    linked: bool,
    params: Vec<(String, f32)>,
    config: Option<(String, String)>,
    vars: Vec<(String, String)>,
}

impl Rig {
    pub fn builder() -> RigBuilder {
        RigBuilder {
            autopilot: SimAutopilotConfig::default(),
            truth: None,
            dvl: false,
            hdg: false,
            linked: false,
            params: Vec::new(),
            config: None,
            vars: Vec::new(),
        }
    }

    /// `name` in the rig's directory.
    pub fn path(&self, name: &str) -> PathBuf {
        self.dir.path().join(name)
    }

    /// Write `template` (placeholders replaced) as `name` in the rig's
    /// directory; returns its path.
    pub fn write_config(&self, name: &str, template: &str) -> PathBuf {
        let path = self.path(name);
        std::fs::write(&path, self.fill(template)).expect("write the configuration");
        path
    }

    /// `reckon --log info,reckon=debug run --config <config>`, logging to
    /// `reckon.log` in the rig's directory.
    pub fn reckon(&self) -> Reckon {
        self.reckon_logging_to("reckon.log")
    }

    /// [`Rig::reckon`], logging to `log_name`.
    pub fn reckon_logging_to(&self, log_name: &str) -> Reckon {
        Reckon::run(&self.config, self.path(log_name))
    }

    /// The two sensor devices (both asked for).
    pub fn take_ptys(&mut self) -> (PtyDevice, PtyDevice) {
        (
            self.dvl.take().expect("a DVL pty (RigBuilder::dvl_pty)"),
            self.hdg
                .take()
                .expect("a heading pty (RigBuilder::heading_pty)"),
        )
    }

    fn fill(&self, template: &str) -> String {
        let mut text = template.to_string();
        for (k, v) in &self.vars {
            text = text.replace(&format!("{{{k}}}"), v);
        }
        text
    }
}

impl RigBuilder {
    /// The simulated autopilot's configuration (default: ArduSub over UDP).
    pub fn autopilot(mut self, cfg: SimAutopilotConfig) -> Self {
        self.autopilot = cfg;
        self
    }

    /// The truth the autopilot serves: `f(t)`, `t` in seconds on the rig's
    /// clock ([`Rig::t0`]).
    pub fn truth(mut self, f: impl FnMut(f64) -> TruthState + Send + 'static) -> Self {
        self.truth = Some(Box::new(f));
        self
    }

    /// A DVL on a pseudo-terminal: `{dvl}`.
    pub fn dvl_pty(mut self) -> Self {
        self.dvl = true;
        self
    }

    /// A heading sensor on a pseudo-terminal: `{hdg}`.
    pub fn heading_pty(mut self) -> Self {
        self.hdg = true;
        self
    }

    /// reckon reaches the devices through the symlinks `dvl` and `hdg` in
    /// the rig's directory (`/dev/serial/by-id` style): `{dvl}` and `{hdg}`
    /// are the links, which a test can re-point or remove.
    pub fn linked(mut self) -> Self {
        self.linked = true;
        self
    }

    /// A parameter the autopilot answers PARAM_REQUEST_READ with.
    pub fn param(mut self, name: &str, value: f32) -> Self {
        self.params.push((name.to_string(), value));
        self
    }

    /// reckon's configuration, written as `reckon.toml`.
    pub fn config(self, template: &str) -> Self {
        self.config_file("reckon.toml", template)
    }

    /// reckon's configuration, written as `name`.
    pub fn config_file(mut self, name: &str, template: &str) -> Self {
        self.config = Some((name.to_string(), template.to_string()));
        self
    }

    /// Replace `{key}` with `value` in the configurations.
    pub fn var(mut self, key: &str, value: impl ToString) -> Self {
        self.vars.push((key.to_string(), value.to_string()));
        self
    }

    /// Start the autopilot (needs a tokio runtime), open the devices and
    /// write the configuration.
    pub async fn start(self) -> Rig {
        let mut truth = self.truth.expect("the rig's truth (RigBuilder::truth)");
        let t0 = Instant::now();
        let sim = SimAutopilot::start(self.autopilot, move |_t: f64| {
            truth(t0.elapsed().as_secs_f64())
        })
        .await
        .expect("start the simulated autopilot");
        for (name, value) in &self.params {
            sim.set_param(name, *value);
        }
        let dir = tempfile::tempdir().expect("tempdir");
        let dvl = self.dvl.then(PtyDevice::new);
        let hdg = self.hdg.then(PtyDevice::new);
        let mut vars = vec![
            ("url".to_string(), sim.url()),
            ("dir".to_string(), dir.path().display().to_string()),
        ];
        for (key, dev) in [("dvl", &dvl), ("hdg", &hdg)] {
            let Some(dev) = dev else { continue };
            let path = if self.linked {
                let link = dir.path().join(key);
                dev.link_as(&link);
                link
            } else {
                dev.slave_path.clone()
            };
            vars.push((key.to_string(), path.display().to_string()));
        }
        vars.extend(self.vars);
        let mut rig = Rig {
            t0,
            sim,
            config: dir.path().join("reckon.toml"),
            dir,
            dvl,
            hdg,
            vars,
        };
        if let Some((name, template)) = &self.config {
            rig.config = rig.write_config(name, template);
        }
        rig
    }
}
