//! [`Bridge`]: the one policy layer between the inputs and the navigator,
//! and between the navigator and the outputs. It is pure (no I/O, no clock,
//! no tokio): decoded sensor samples and link events go in, messages for the
//! autopilot, records for the log and persistence requests come out as
//! [`Action`]s. The live run loop (`app::run`), the replay (`replay`), the
//! synthetic recorded mission of the tests and the unit tests all drive this
//! one type, so a rule written here holds everywhere.
//!
//! Rules that live here and nowhere else:
//! * every DVL and heading sample is reduced to what reckon's dialect carries
//!   (`link::dialect::dvl_as_carried`) before the navigator sees it — the
//!   estimator only ever sees what is logged, recorder on or off;
//! * the `mavlink.attitude_heading` rule (ATTITUDE yaw as heading: off,
//!   always, or as a fallback when no serial heading is fresher than
//!   [`SERIAL_HEADING_FRESH_US`]);
//! * announcements (STATUSTEXT, NAMED_VALUE_FLOAT, the dialect's messages)
//!   and their rate limits;
//! * what is logged beside what is sent: `RECKON_NAV_STATUS` whenever the
//!   surface state, bottom lock or reset counter changes, and
//!   `RECKON_CALIBRATION` for every calibration event.

use crate::app::config::Config;
use crate::link::config::{AnnounceConfig, AttitudeHeading, MavlinkConfig, OutputsConfig};
use crate::link::dialect::apm::MavSeverity;
use crate::link::dialect::{self, AnyMessage};
use crate::link::gps_time::UtcClock;
use crate::link::inbound::{self, AutopilotSample};
use crate::link::outbound::{self, AutopilotContext, Origin, Outputs};
use crate::link::protocol::ProtocolEvent;
use crate::link::task::LinkEvent;
use crate::nav::smoother::{DiveCollector, DiveRecord};
use crate::nav::{
    CalibrationState, NavConfig, NavConfigError, NavEvent, NavSolution, Navigator, SurfaceState,
};
use crate::sample::{Input, UtcSample};
use crate::sensors::serial::PortState;
use crate::sensors::Decoded;
use serde::{Deserialize, Serialize};

/// What the bridge needs of the configuration.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct BridgeConfig {
    pub nav: NavConfig,
    pub mavlink: MavlinkConfig,
    pub outputs: OutputsConfig,
}

impl From<&Config> for BridgeConfig {
    fn from(c: &Config) -> Self {
        BridgeConfig {
            nav: c.nav.clone(),
            mavlink: c.mavlink.clone(),
            outputs: c.outputs.clone(),
        }
    }
}

/// Counts of samples fed to the navigator, by kind.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct InputCounts {
    pub dvl: u64,
    pub heading: u64,
    pub gps: u64,
    pub depth: u64,
    pub utc: u64,
}

impl InputCounts {
    fn count(&mut self, i: &Input) {
        match i {
            Input::Dvl(_) => self.dvl += 1,
            Input::Heading(_) => self.heading += 1,
            Input::Gps(_) => self.gps += 1,
            Input::Depth(_) => self.depth += 1,
            Input::Utc(_) => self.utc += 1,
        }
    }

    pub fn total(&self) -> u64 {
        self.dvl + self.heading + self.gps + self.depth + self.utc
    }
}

/// What the caller must do after an input.
#[allow(clippy::large_enum_variant)] // messages move by value; no allocation per message
#[derive(Debug, Clone, PartialEq)]
pub enum Action {
    /// Queue for the autopilot (and, once sent, the log).
    Send(AnyMessage),
    /// Record in the log only (reckon's own status and calibration records).
    Log {
        time_us: u64,
        msg: AnyMessage,
    },
    PersistCalibration(CalibrationState),
}

/// Counters for the shutdown summary.
#[derive(Debug, Default, Clone, Copy, PartialEq, Eq)]
pub struct BridgeStats {
    pub dvl_samples: u64,
    pub heading_samples: u64,
    pub autopilot_frames: u64,
    /// ATTITUDE yaws fed to the navigator as headings.
    pub attitude_headings: u64,
    pub solutions: u64,
    pub messages_out: u64,
    /// Messages the run loop could not queue for the link (never sent, never recorded).
    pub messages_dropped: u64,
    /// Records the flight recorder dropped (its queue was full).
    pub recorder_dropped: u64,
    /// Inputs fed to the navigator, by kind.
    pub inputs: InputCounts,
}

/// The same navigator warning goes to the GCS at most this often.
const WARNING_REPEAT_US: u64 = 10_000_000;

/// A serial heading younger than this suppresses the ATTITUDE fallback.
pub const SERIAL_HEADING_FRESH_US: u64 = 1_000_000;

/// The navigator task's logic, without I/O: sensor samples and link events
/// in, messages for the autopilot (and persistence requests) out.
pub struct Bridge {
    nav: Navigator,
    outputs: Outputs,
    utc: UtcClock,
    ctx: AutopilotContext,
    mavlink: MavlinkConfig,
    announce: AnnounceConfig,
    last_serial_heading_us: Option<u64>,
    last_bottom_lock: Option<bool>,
    /// When each kind of navigator warning last went to the GCS.
    last_warning_us: std::collections::HashMap<&'static str, u64>,
    warned_no_ekf_origin: bool,
    /// Last announced state of each sensor port (by name).
    port_states: std::collections::HashMap<String, PortState>,
    /// (surface state, bottom lock, reset counter) of the last logged status.
    last_logged_status: Option<(SurfaceState, bool, u8)>,
    /// When on, every navigator event is kept for [`Bridge::drain_events`].
    keep_events: bool,
    events: Vec<NavEvent>,
    /// When on ([`Bridge::collect_dives`]), the dives cut from exactly what
    /// the navigator is fed, for the smoother.
    dive_collector: Option<DiveCollector>,
    dives: Vec<DiveRecord>,
    pub stats: BridgeStats,
}

fn state_text(s: SurfaceState) -> &'static str {
    match s {
        SurfaceState::Unknown => "depth unknown",
        SurfaceState::Submerged => "submerged",
        SurfaceState::Surfaced => "surfaced, waiting for a good GPS fix",
        SurfaceState::SurfacedGoodFix => "surfaced with a good GPS fix",
    }
}

impl Bridge {
    pub fn new(
        cfg: &BridgeConfig,
        persisted: Option<CalibrationState>,
    ) -> Result<Bridge, NavConfigError> {
        let mut nav = Navigator::new(cfg.nav.clone())?;
        if let Some(c) = persisted {
            nav.set_calibration(c);
        }
        Ok(Bridge {
            nav,
            outputs: Outputs::new(cfg.outputs.clone()),
            utc: UtcClock::default(),
            ctx: AutopilotContext::default(),
            mavlink: cfg.mavlink.clone(),
            announce: cfg.outputs.announce.clone(),
            last_serial_heading_us: None,
            last_bottom_lock: None,
            last_warning_us: std::collections::HashMap::new(),
            warned_no_ekf_origin: false,
            port_states: std::collections::HashMap::new(),
            last_logged_status: None,
            keep_events: false,
            events: Vec::new(),
            dive_collector: None,
            dives: Vec::new(),
            stats: BridgeStats::default(),
        })
    }

    /// Keep every navigator event for [`Bridge::drain_events`] (replay
    /// reports, status pages); off by default.
    pub fn keep_events(&mut self, on: bool) {
        self.keep_events = on;
    }

    /// The navigator events kept since the last call.
    pub fn drain_events(&mut self) -> std::vec::Drain<'_, NavEvent> {
        self.events.drain(..)
    }

    /// Cut the navigator's input and event stream into dives
    /// ([`DiveRecord`], for `nav::smoother`); off by default. The live run
    /// and the replay both collect here, so they cannot differ.
    pub fn collect_dives(&mut self, on: bool) {
        self.dive_collector = on.then(DiveCollector::new);
        self.dives.clear();
    }

    /// The dives closed (by a good fix after resurfacing) since the last call.
    pub fn take_dives(&mut self) -> Vec<DiveRecord> {
        std::mem::take(&mut self.dives)
    }

    /// The dive still open (never closed by a good fix), ending collection.
    pub fn finish_dives(&mut self) -> Option<DiveRecord> {
        self.dive_collector.take()?.finish()
    }

    pub fn navigator(&self) -> &Navigator {
        &self.nav
    }

    pub fn outputs(&self) -> &Outputs {
        &self.outputs
    }

    fn text(&self, out: &mut Vec<Action>, severity: MavSeverity, text: String) {
        if self.announce.statustext {
            out.push(Action::Send(outbound::statustext(
                severity,
                &format!("reckon: {text}"),
            )));
        }
    }

    fn value(&self, out: &mut Vec<Action>, time_us: u64, name: &str, v: f64) {
        if self.announce.named_value_float {
            out.push(Action::Send(outbound::named_value_float(
                (time_us / 1000) as u32,
                name,
                v,
            )));
        }
    }

    /// Feed one input to the navigator and turn what happened into actions.
    pub fn push(&mut self, input: &Input, out: &mut Vec<Action>) {
        if let Input::Utc(u) = input {
            self.utc.update(*u);
        }
        self.stats.inputs.count(input);
        if let Some(c) = self.dive_collector.as_mut() {
            c.push_input(input);
        }
        let events = self.nav.push(input);
        if let Some(c) = self.dive_collector.as_mut() {
            for ev in &events {
                if let Some(d) = c.push_event(ev, self.nav.calibration(), self.nav.baselines()) {
                    self.dives.push(d);
                }
            }
        }
        for ev in events {
            if self.keep_events {
                self.events.push(ev.clone());
            }
            self.on_nav_event(ev, out);
        }
    }

    /// Log `RECKON_NAV_STATUS` when the surface state, bottom lock or reset
    /// counter changed since the last one logged.
    fn log_status_change(&mut self, sol: &NavSolution, out: &mut Vec<Action>) {
        let key = (sol.surface_state, sol.velocity_valid, sol.reset_counter);
        if self.last_logged_status != Some(key) {
            self.last_logged_status = Some(key);
            out.push(Action::Log {
                time_us: sol.time_us,
                msg: outbound::reckon_nav_status(sol),
            });
        }
    }

    fn on_solution(&mut self, sol: &NavSolution, out: &mut Vec<Action>) {
        self.stats.solutions += 1;
        self.log_status_change(sol, out);
        if self.last_bottom_lock != Some(sol.velocity_valid) {
            if sol.velocity_valid {
                if self.last_bottom_lock.is_some() {
                    tracing::info!(time_us = sol.time_us, "DVL bottom lock regained");
                    self.text(
                        out,
                        MavSeverity::MAV_SEVERITY_INFO,
                        "DVL bottom lock regained".into(),
                    );
                }
            } else {
                tracing::warn!(
                    time_us = sol.time_us,
                    sigma_m = sol.horizontal_sigma_m,
                    "DVL bottom lock lost: holding position, no velocity sent"
                );
                self.text(
                    out,
                    MavSeverity::MAV_SEVERITY_WARNING,
                    "DVL bottom lock lost".into(),
                );
            }
            self.last_bottom_lock = Some(sol.velocity_valid);
        }
        let oc = self.outputs.config();
        let needs_origin =
            oc.vision_position_estimate.enabled || oc.global_vision_position_estimate.enabled;
        if needs_origin && self.outputs.ekf_origin().is_none() && !self.warned_no_ekf_origin {
            self.warned_no_ekf_origin = true;
            tracing::warn!("VISION_POSITION_ESTIMATE held back: the autopilot's EKF origin is unknown (no GPS_GLOBAL_ORIGIN yet; set outputs.ekf_origin or enable outputs.set_gps_global_origin)");
        }
        self.ctx.unix_time_us = self.utc.unix_us_at(sol.time_us);
        for m in self.outputs.on_solution(sol, &self.ctx) {
            out.push(Action::Send(m));
        }
    }

    fn on_nav_event(&mut self, ev: NavEvent, out: &mut Vec<Action>) {
        match ev {
            NavEvent::Solution(sol) => self.on_solution(&sol, out),
            NavEvent::SurfaceState { time_us, state } => {
                tracing::info!(time_us, ?state, "surface state");
                let sev = if state == SurfaceState::SurfacedGoodFix {
                    MavSeverity::MAV_SEVERITY_NOTICE
                } else {
                    MavSeverity::MAV_SEVERITY_INFO
                };
                self.text(out, sev, state_text(state).into());
            }
            NavEvent::OriginReset {
                time_us,
                lat_deg,
                lon_deg,
                reset_counter,
                dr_error_m,
                distance_m,
            } => {
                tracing::info!(
                    time_us,
                    lat_deg,
                    lon_deg,
                    reset_counter,
                    ?dr_error_m,
                    distance_m,
                    "DR origin reset to the GPS fix"
                );
                match dr_error_m {
                    Some(e) => {
                        self.text(
                            out,
                            MavSeverity::MAV_SEVERITY_NOTICE,
                            format!("origin reset, DR error {e:.1} m over {distance_m:.0} m"),
                        );
                        self.value(out, time_us, "DR_ERR", e);
                    }
                    None => self.text(
                        out,
                        MavSeverity::MAV_SEVERITY_NOTICE,
                        format!("origin set {lat_deg:.6} {lon_deg:.6}"),
                    ),
                }
            }
            NavEvent::Calibration {
                time_us,
                estimate,
                adopted,
                reason,
            } => {
                tracing::info!(time_us, k = estimate.k, beta_deg = estimate.beta_deg, k_sigma = estimate.k_sigma, beta_sigma_deg = estimate.beta_sigma_deg, baselines = estimate.baselines, adopted, %reason, "calibration");
                let verb = if adopted { "adopted" } else { "kept old" };
                let sev = if adopted {
                    MavSeverity::MAV_SEVERITY_NOTICE
                } else {
                    MavSeverity::MAV_SEVERITY_INFO
                };
                self.text(
                    out,
                    sev,
                    format!(
                        "cal {verb} k={:.4} b={:.2}deg n={}",
                        estimate.k, estimate.beta_deg, estimate.baselines
                    ),
                );
                self.value(out, time_us, "DR_K", estimate.k);
                self.value(out, time_us, "DR_BETA", estimate.beta_deg);
                let msg = outbound::reckon_calibration(time_us, &estimate, adopted);
                if self.announce.reckon_messages {
                    out.push(Action::Send(msg));
                } else {
                    out.push(Action::Log { time_us, msg });
                }
                if adopted {
                    out.push(Action::PersistCalibration(self.nav.calibration()));
                }
            }
            NavEvent::Warning { time_us, warning } => {
                let text = warning.to_string();
                tracing::warn!(time_us, kind = warning.kind(), %text, "navigator warning");
                // The same kind of warning at most every 10 s on the GCS
                // (whatever its numbers; every one stays in the log).
                let kind = warning.kind();
                let last = self.last_warning_us.get(kind).copied();
                if last
                    .is_none_or(|t| time_us.saturating_sub(t) >= WARNING_REPEAT_US || time_us < t)
                {
                    self.last_warning_us.insert(kind, time_us);
                    self.text(out, MavSeverity::MAV_SEVERITY_WARNING, text);
                }
            }
        }
    }

    /// One decoded sensor item (DVL, heading, serial GNSS). DVL and heading
    /// samples are reduced to what the dialect carries first, so the
    /// navigator sees exactly what a replay of the log will see.
    pub fn on_sensor(&mut self, d: Decoded, out: &mut Vec<Action>) {
        match d {
            Decoded::Dvl(s) => {
                self.stats.dvl_samples += 1;
                self.push(&Input::Dvl(dialect::dvl_as_carried(&s)), out);
            }
            Decoded::Heading(s) => {
                let s = dialect::heading_as_carried(&s);
                self.stats.heading_samples += 1;
                self.last_serial_heading_us = Some(s.time_us);
                if self.mavlink.attitude_heading != AttitudeHeading::Always {
                    self.push(&Input::Heading(s), out);
                }
            }
            Decoded::Gps(s) => self.push(&Input::Gps(s), out),
            Decoded::Other(r) => tracing::trace!(?r, "sensor report"),
        }
    }

    /// One event from the link task.
    pub fn on_link(&mut self, ev: LinkEvent, out: &mut Vec<Action>) {
        match ev {
            LinkEvent::Connected { peer } => tracing::info!(%peer, "autopilot link up"),
            LinkEvent::Disconnected { reason } => tracing::warn!(%reason, "autopilot link down"),
            LinkEvent::Protocol { time_us, event } => match event {
                ProtocolEvent::VehicleFound(v) => {
                    tracing::info!(time_us, system_id = v.system_id, component_id = v.component_id, autopilot = ?v.autopilot, "vehicle found");
                    self.ctx.vehicle_system_id = Some(v.system_id);
                }
                ProtocolEvent::VehicleLost => tracing::warn!(time_us, "vehicle heartbeat lost"),
                ProtocolEvent::VehicleRebooted => {
                    tracing::warn!(
                        time_us,
                        "autopilot rebooted: streams requested again, origin may be set again"
                    );
                    self.outputs.on_reboot();
                }
            },
            LinkEvent::Frame { time_us, msg, .. } => {
                self.stats.autopilot_frames += 1;
                for s in inbound::decode(&self.mavlink, &msg, time_us) {
                    match s {
                        AutopilotSample::Input(i) => self.push(&i, out),
                        AutopilotSample::AttitudeHeading(h) => {
                            let use_it = match self.mavlink.attitude_heading {
                                AttitudeHeading::Off => false,
                                AttitudeHeading::Always => true,
                                AttitudeHeading::Fallback => {
                                    self.last_serial_heading_us.is_none_or(|t| {
                                        h.time_us.saturating_sub(t) > SERIAL_HEADING_FRESH_US
                                    })
                                }
                            };
                            if use_it {
                                self.stats.attitude_headings += 1;
                                self.push(&Input::Heading(h), out);
                            }
                        }
                        AutopilotSample::EkfOrigin {
                            lat_deg,
                            lon_deg,
                            alt_m,
                        } => {
                            if self.outputs.ekf_origin().is_none() {
                                tracing::info!(lat_deg, lon_deg, alt_m, "autopilot EKF origin");
                            }
                            self.outputs.on_ekf_origin(Origin {
                                lat_deg,
                                lon_deg,
                                alt_m,
                            });
                        }
                        AutopilotSample::CommandAck { command, result } => {
                            tracing::debug!(?command, ?result, "command ack");
                        }
                    }
                }
            }
        }
    }

    /// Once a second: status for the ground station.
    pub fn on_status_tick(&mut self, out: &mut Vec<Action>) {
        let Some(sol) = self.nav.solution().copied() else {
            return;
        };
        self.value(out, sol.time_us, "DR_SIG", sol.horizontal_sigma_m);
        if self.announce.reckon_messages {
            out.push(Action::Send(outbound::reckon_nav_status(&sol)));
        }
    }

    /// A sensor port's health state (polled once a second): a port going
    /// silent or disconnected, and its recovery, are announced once each
    /// (the reopen attempts in between, `Opening`/`Open`, are not).
    pub fn on_port_state(&mut self, name: &str, state: PortState, out: &mut Vec<Action>) {
        let last = self.port_states.get(name).copied();
        let (sev, text) = match state {
            PortState::Silent | PortState::Disconnected if last == Some(state) => return,
            PortState::Silent => (MavSeverity::MAV_SEVERITY_WARNING, "silent"),
            PortState::Disconnected => (MavSeverity::MAV_SEVERITY_WARNING, "disconnected"),
            PortState::Receiving
                if matches!(last, Some(PortState::Silent | PortState::Disconnected)) =>
            {
                (MavSeverity::MAV_SEVERITY_INFO, "receiving again")
            }
            PortState::Receiving => {
                self.port_states.insert(name.to_string(), state);
                return;
            }
            PortState::Opening | PortState::Open => return,
        };
        self.port_states.insert(name.to_string(), state);
        if state == PortState::Receiving {
            tracing::info!(port = name, "sensor port {text}");
        } else {
            tracing::warn!(port = name, ?state, "sensor port {text}");
        }
        self.text(out, sev, format!("{name} {text}"));
    }

    /// The flight recorder's drop count (polled once a second): a new drop
    /// is announced, at most every [`WARNING_REPEAT_US`] of announcements.
    pub fn on_recorder_dropped(&mut self, total: u64, out: &mut Vec<Action>) {
        if total > self.stats.recorder_dropped {
            let new = total - self.stats.recorder_dropped;
            self.stats.recorder_dropped = total;
            tracing::warn!(
                new,
                total,
                "flight recorder dropped records (disk too slow)"
            );
            self.text(
                out,
                MavSeverity::MAV_SEVERITY_WARNING,
                format!("recorder dropped {total} records"),
            );
        }
    }

    /// Use the host's UTC until the autopilot's SYSTEM_TIME arrives.
    pub fn seed_utc(&mut self, s: UtcSample) {
        if !self.utc.is_set() {
            self.utc.update(s);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn bridge_cfg(text: &str) -> BridgeConfig {
        BridgeConfig::from(&Config::from_toml(text, "t").unwrap())
    }

    const CFG: &str = r#"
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
"#;

    #[test]
    fn sensor_ports_going_silent_and_back_are_announced_once() {
        let cfg = bridge_cfg(CFG);
        let mut b = Bridge::new(&cfg, None).unwrap();
        let mut out = Vec::new();
        for s in [
            PortState::Opening,
            PortState::Open,
            PortState::Receiving,
            PortState::Silent,
            PortState::Silent,
            PortState::Receiving,
            PortState::Disconnected,
            PortState::Opening,
            PortState::Disconnected,
            PortState::Open,
            PortState::Receiving,
        ] {
            b.on_port_state("DVL", s, &mut out);
        }
        let texts: Vec<String> = out
            .iter()
            .filter_map(|a| match a {
                Action::Send(AnyMessage::Apm(
                    crate::link::dialect::apm::MavMessage::STATUSTEXT(s),
                )) => Some(s.text.to_str().unwrap().to_string()),
                _ => None,
            })
            .collect();
        assert_eq!(
            texts,
            [
                "reckon: DVL silent",
                "reckon: DVL receiving again",
                "reckon: DVL disconnected",
                "reckon: DVL receiving again"
            ]
        );
    }

    #[test]
    fn repeated_warnings_are_rate_limited_on_the_gcs() {
        let cfg = bridge_cfg(CFG);
        let mut b = Bridge::new(&cfg, None).unwrap();
        let mut out = Vec::new();
        use crate::nav::NavWarning;
        // Two kinds of warning, "a" and "b", short enough for one STATUSTEXT.
        let warning = |s: &str| match s {
            "a" => NavWarning::DvlVelocityValidAgain,
            _ => NavWarning::DvlVelocityWithoutHeading,
        };
        let w = |t: u64, s: &str| NavEvent::Warning {
            time_us: t,
            warning: warning(s),
        };
        for (t, s) in [
            (0, "a"),
            (1_000_000, "a"),
            (2_000_000, "b"),
            (10_000_000, "a"),
            (10_500_000, "b"),
        ] {
            b.on_nav_event(w(t, s), &mut out);
        }
        let texts: Vec<String> = out
            .iter()
            .filter_map(|a| match a {
                Action::Send(AnyMessage::Apm(
                    crate::link::dialect::apm::MavMessage::STATUSTEXT(s),
                )) => Some(s.text.to_str().unwrap().to_string()),
                _ => None,
            })
            .collect();
        let gcs = |s: &str| format!("reckon: {}", warning(s));
        assert_eq!(texts, [gcs("a"), gcs("b"), gcs("a")]);
    }

    #[test]
    fn persisted_calibration_is_installed_at_start() {
        let cfg = bridge_cfg(CFG);
        let cal = CalibrationState {
            k: 1.021,
            beta_deg: -0.8,
            k_sigma: 0.001,
            beta_sigma_deg: 0.05,
            baselines: 4,
        };
        let b = Bridge::new(&cfg, Some(cal)).unwrap();
        assert_eq!(b.navigator().calibration(), cal);
        let fresh = Bridge::new(&cfg, None).unwrap();
        assert_eq!(fresh.navigator().calibration().k, cfg.nav.calibration.k);
    }

    #[test]
    fn attitude_heading_is_used_only_as_configured() {
        use crate::link::dialect::apm;
        let att = |t: u64| LinkEvent::Frame {
            time_us: t,
            header: mavlink::MavHeader {
                system_id: 1,
                component_id: 1,
                sequence: 0,
            },
            msg: AnyMessage::Apm(apm::MavMessage::ATTITUDE(apm::ATTITUDE_DATA {
                yaw: 1.0,
                ..Default::default()
            })),
            raw: Vec::new(),
        };
        for (mode, serial_heading, used) in [
            (AttitudeHeading::Off, false, false),
            (AttitudeHeading::Always, true, true),
            (AttitudeHeading::Fallback, false, true),
            (AttitudeHeading::Fallback, true, false),
        ] {
            let mut cfg = bridge_cfg(CFG);
            cfg.mavlink.attitude_heading = mode;
            let mut b = Bridge::new(&cfg, None).unwrap();
            let mut out = Vec::new();
            if serial_heading {
                b.on_sensor(
                    Decoded::Heading(crate::sample::HeadingSample {
                        time_us: 1_000_000,
                        heading_deg: 10.0,
                        roll_deg: None,
                        pitch_deg: None,
                        valid: true,
                    }),
                    &mut out,
                );
            }
            b.on_link(att(1_500_000), &mut out);
            assert_eq!(b.stats.autopilot_frames, 1);
            assert_eq!(
                b.stats.attitude_headings, used as u64,
                "{mode:?} serial={serial_heading}"
            );
            // A stale serial heading (> 1 s) lets the fallback take over.
            if mode == AttitudeHeading::Fallback && serial_heading {
                b.on_link(att(2_600_000), &mut out);
                assert_eq!(b.stats.attitude_headings, 1);
            }
        }
    }
}
