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
use crate::app::state::PersistedNav;
use crate::link::config::{
    AnnounceConfig, AttitudeHeading, MavlinkConfig, OnDvlSilent, OutputsConfig,
};
use crate::link::dialect::apm::MavSeverity;
use crate::link::dialect::{self, reckon, AnyMessage};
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

mod resume;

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
    /// Autopilot roll/pitch (ATTITUDE), for levelling the DVL velocity.
    #[serde(default)]
    pub attitude: u64,
}

impl InputCounts {
    fn count(&mut self, i: &Input) {
        match i {
            Input::Dvl(_) => self.dvl += 1,
            Input::Heading(_) => self.heading += 1,
            Input::Gps(_) => self.gps += 1,
            Input::Depth(_) => self.depth += 1,
            Input::Utc(_) => self.utc += 1,
            Input::Attitude(_) => self.attitude += 1,
        }
    }

    pub fn total(&self) -> u64 {
        self.dvl + self.heading + self.gps + self.depth + self.utc + self.attitude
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
    /// GPS_INPUT was yielding to the vehicle's GPS (the surface handover).
    gps_yielding: bool,
    /// Last announced state of each sensor port (by name).
    port_states: std::collections::HashMap<String, PortState>,
    /// (surface state, bottom lock, reset counter) of the last logged status.
    last_logged_status: Option<(SurfaceState, bool, u8)>,
    /// The calibration restored from the state file, if any.
    restored: Option<CalibrationState>,
    /// The host's wall clock at start: (host time, UTC µs). The persisted
    /// state's times and a restart's outage are measured on it (the
    /// autopilot's SYSTEM_TIME may be another clock altogether).
    wall: Option<(u64, u64)>,
    /// The persisted navigation state, waiting for the first depth.
    pending_resume: Option<PersistedNav>,
    /// Why the persisted position was not resumed, for the GCS once the
    /// vehicle is found.
    start_note: Option<String>,
    /// The calibration (and start note) went to the GCS.
    announced_start: bool,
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
        let mut nav_cfg = cfg.nav.clone();
        nav_cfg.calibration.heading_model = Some(crate::app::config::resolve_heading_model(
            &cfg.nav,
            &cfg.mavlink,
        ));
        let mut nav = Navigator::new(nav_cfg)?;
        if let Some(c) = persisted {
            nav.set_calibration(c);
        }
        let restored = persisted.filter(|c| nav.calibration() == *c);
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
            gps_yielding: false,
            port_states: std::collections::HashMap::new(),
            last_logged_status: None,
            restored,
            wall: None,
            pending_resume: None,
            start_note: None,
            announced_start: false,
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

    /// The navigator events kept since the last call, by swapping `buf`
    /// (cleared first) with the bridge's buffer: no event is copied.
    pub fn swap_events(&mut self, buf: &mut Vec<NavEvent>) {
        buf.clear();
        std::mem::swap(&mut self.events, buf);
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
                if let Some(d) = c.push_event(
                    ev,
                    self.nav.calibration(),
                    self.nav.baselines(),
                    self.nav.deviation(),
                ) {
                    self.dives.push(d);
                }
            }
        }
        for ev in &events {
            self.on_nav_event(ev, out);
        }
        if self.keep_events {
            // Moved, not cloned.
            self.events.extend(events);
        }
        if let Input::Depth(d) = input {
            if let Some(p) = self.pending_resume.take() {
                self.decide_resume(d.time_us, p, out);
            }
        }
    }

    /// The calibration in use and the start's outcome, once, for the GCS
    /// (when the vehicle is first found: before that nothing is sent).
    fn announce_start(&mut self, time_us: u64, out: &mut Vec<Action>) {
        if self.announced_start {
            return;
        }
        self.announced_start = true;
        let c = self.nav.calibration();
        let origin = if self.restored.is_some() {
            "restored"
        } else {
            "configured"
        };
        self.text(
            out,
            MavSeverity::MAV_SEVERITY_NOTICE,
            format!(
                "cal {origin} k={:.4} b={:.2}deg n={}",
                c.k, c.beta_deg, c.baselines
            ),
        );
        // DR_K / DR_BETA carry estimates (restored or identified), not the
        // configured starting values.
        if self.restored.is_some() {
            self.value(out, time_us, "DR_K", c.k);
            self.value(out, time_us, "DR_BETA", c.beta_deg);
        }
        if self.restored.is_some() && self.announce.reckon_messages {
            let mut m = dialect::calibration_data(time_us, &c, false);
            m.adopted = dialect::CALIBRATION_RESTORED;
            out.push(Action::Send(AnyMessage::Reckon(
                reckon::MavMessage::RECKON_CALIBRATION(m),
            )));
        }
        if let Some(note) = self.start_note.take() {
            self.text(out, MavSeverity::MAV_SEVERITY_WARNING, note);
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
        // The outputs go on their own clock (`on_output_tick`); a new
        // solution only sets the EKF origin when configured.
        self.ctx.unix_time_us = self.utc.unix_us_at(sol.time_us);
        for m in self.outputs.on_new_solution(sol, &self.ctx) {
            out.push(Action::Send(m));
        }
    }

    /// Announce a change of the surface handover (docs/link.md): GPS_INPUT
    /// yielding to the vehicle's own GPS, or reporting reckon's fix again.
    fn note_handover(&mut self, time_us: u64, out: &mut Vec<Action>) {
        let yielding = self.outputs.gps_yielding();
        if yielding == self.gps_yielding {
            return;
        }
        self.gps_yielding = yielding;
        let (log, text) = if yielding {
            (
                "GPS handover: the vehicle's GPS has a 3D fix; GPS_INPUT says no fix",
                "GPS handover: vehicle GPS (3D fix)",
            )
        } else {
            (
                "GPS handover: the vehicle's GPS lost its fix; GPS_INPUT reports reckon's fix",
                "GPS handover: reckon's fix",
            )
        };
        tracing::info!(time_us, yielding, "{log}");
        self.text(out, MavSeverity::MAV_SEVERITY_INFO, text.into());
    }

    /// Long by design: one arm per navigator event, each turning it into its log line and announcements.
    fn on_nav_event(&mut self, ev: &NavEvent, out: &mut Vec<Action>) {
        match *ev {
            NavEvent::Solution(ref sol) => self.on_solution(sol, out),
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
                ref reason,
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
            NavEvent::Warning {
                time_us,
                ref warning,
            } => {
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
                    self.announce_start(time_us, out);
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
            LinkEvent::Frame { time_us, msg, .. } => self.on_autopilot_frame(time_us, &msg, out),
        }
    }

    /// A frame from the vehicle's autopilot (what [`LinkEvent::Frame`]
    /// carries), by reference: the replay hands recorded frames here
    /// without moving the message.
    pub fn on_autopilot_frame(&mut self, time_us: u64, msg: &AnyMessage, out: &mut Vec<Action>) {
        self.stats.autopilot_frames += 1;
        for s in inbound::decode(&self.mavlink, msg, time_us) {
            match s {
                AutopilotSample::Input(i) => {
                    if let Input::Gps(g) = &i {
                        self.outputs.on_vehicle_gps(g);
                    }
                    self.push(&i, out);
                }
                AutopilotSample::AttitudeHeading(h) => {
                    // Roll/pitch always reach the navigator (its
                    // `attitude_source` decides); the yaw only by the
                    // `attitude_heading` rule.
                    if let (Some(roll_deg), Some(pitch_deg)) = (h.roll_deg, h.pitch_deg) {
                        let a = crate::sample::AttitudeSample {
                            time_us: h.time_us,
                            roll_deg,
                            pitch_deg,
                        };
                        self.push(&Input::Attitude(a), out);
                    }
                    let use_it = match self.mavlink.attitude_heading {
                        AttitudeHeading::Off => false,
                        AttitudeHeading::Always => true,
                        AttitudeHeading::Fallback => self
                            .last_serial_heading_us
                            .is_none_or(|t| h.time_us.saturating_sub(t) > SERIAL_HEADING_FRESH_US),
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

    /// Whether GPS_INPUT goes on with the held position while the DVL is
    /// silent: GPS_INPUT on with `on_dvl_silent = "degrade"`.
    pub fn degrades_on_dvl_silence(&self) -> bool {
        let g = &self.outputs.config().gps_input;
        g.enabled && g.on_dvl_silent == OnDvlSilent::Degrade
    }

    /// When [`Bridge::on_output_tick`] is next due (host µs): `None` with no
    /// output enabled; at or before now when due.
    pub fn next_output_due_us(&self) -> Option<u64> {
        self.outputs.next_due_us()
    }

    /// A tick of the outputs' own clock at host time `time_us` (the run
    /// loop at [`Bridge::next_output_due_us`], the replay on a simulated
    /// clock): every output due at its `rate_hz` is sent from the latest
    /// solution propagated to `time_us` (`NavSolution::propagated`: the
    /// navigator's σ model, the coast limit, no velocity made up), while
    /// that solution is at most `[outputs] propagate_max_ms` old. Older,
    /// nothing is sent — except, with the DVL silent (older than
    /// `nav.dvl_max_gap_ms`) and `on_dvl_silent = "degrade"`, GPS_INPUT of
    /// the held solution, σ growing at `lost_lock_speed_m_s`, no velocity,
    /// the fix type falling with σ. Output only: navigation is untouched
    /// (a replay reproduces it whatever the ticks).
    pub fn on_output_tick(&mut self, time_us: u64, out: &mut Vec<Action>) {
        let mut sols = outbound::TickSolutions::default();
        if let Some(last) = self.nav.solution() {
            let age_us = time_us.saturating_sub(last.time_us);
            let fresh_us = (self.outputs.config().propagate_max_ms * 1000.0) as u64;
            let silent_us = (self.nav.config().dvl_max_gap_ms * 1000.0) as u64;
            if age_us <= fresh_us {
                sols.fresh = Some(last.propagated(time_us, &self.nav.propagation()));
            } else if age_us > silent_us && self.degrades_on_dvl_silence() {
                sols.held_gps = self.nav.held_solution(time_us);
            }
        }
        self.outputs
            .set_beta_sigma_deg(self.nav.calibration().beta_sigma_deg);
        self.ctx.unix_time_us = self.utc.unix_us_at(time_us);
        for m in self.outputs.on_tick(time_us, &sols, &self.ctx) {
            out.push(Action::Send(m));
        }
        self.note_handover(time_us, out);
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
            b.on_nav_event(&w(t, s), &mut out);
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

    #[test]
    fn attitude_roll_pitch_reach_the_navigator_whatever_the_heading_rule() {
        use crate::link::dialect::apm;
        for mode in [
            AttitudeHeading::Off,
            AttitudeHeading::Always,
            AttitudeHeading::Fallback,
        ] {
            let mut cfg = bridge_cfg(CFG);
            cfg.mavlink.attitude_heading = mode;
            let mut b = Bridge::new(&cfg, None).unwrap();
            let mut out = Vec::new();
            b.on_link(
                LinkEvent::Frame {
                    time_us: 1_000_000,
                    header: mavlink::MavHeader {
                        system_id: 1,
                        component_id: 1,
                        sequence: 0,
                    },
                    msg: AnyMessage::Apm(apm::MavMessage::ATTITUDE(apm::ATTITUDE_DATA {
                        roll: 0.05,
                        pitch: -0.2,
                        yaw: 1.0,
                        ..Default::default()
                    })),
                    raw: Vec::new(),
                },
                &mut out,
            );
            assert_eq!(b.stats.inputs.attitude, 1, "{mode:?}");
            let used = u64::from(mode != AttitudeHeading::Off);
            assert_eq!(b.stats.inputs.heading, used, "{mode:?}");
        }
    }

    fn texts(out: &[Action]) -> Vec<String> {
        out.iter()
            .filter_map(|a| match a {
                Action::Send(AnyMessage::Apm(
                    crate::link::dialect::apm::MavMessage::STATUSTEXT(s),
                )) => Some(s.text.to_str().unwrap().to_string()),
                _ => None,
            })
            .collect()
    }

    fn vehicle_found(b: &mut Bridge, t: u64, out: &mut Vec<Action>) {
        b.on_link(
            LinkEvent::Protocol {
                time_us: t,
                event: ProtocolEvent::VehicleFound(crate::link::protocol::Vehicle {
                    system_id: 1,
                    component_id: 1,
                    autopilot: crate::link::dialect::apm::MavAutopilot::MAV_AUTOPILOT_ARDUPILOTMEGA,
                }),
            },
            out,
        );
    }

    const UNIX0_US: u64 = 1_765_000_000_000_000;

    fn saved(age_s: f64, surface_state: SurfaceState) -> PersistedNav {
        PersistedNav {
            unix_time_us: UNIX0_US - (age_s * 1e6) as u64,
            lat_deg: -36.8,
            lon_deg: 174.7,
            horizontal_sigma_m: 2.0,
            surface_state,
            reset_counter: 3,
        }
    }

    /// A bridge started at host time 1 s (UTC `UNIX0_US` at 0 s) with the
    /// persisted state `p`, then the vehicle, a depth of `depth_m` at 2 s and
    /// a few heading and DVL samples.
    fn restart(
        p: PersistedNav,
        depth_m: f64,
        depth_source: Option<crate::link::config::DepthSource>,
    ) -> (Bridge, Vec<Action>) {
        let mut cfg = bridge_cfg(CFG);
        if let Some(d) = depth_source {
            cfg.mavlink.depth_source = d;
        }
        let mut b = Bridge::new(&cfg, None).unwrap();
        let mut out = Vec::new();
        b.start(1_000_000, Some(UNIX0_US + 1_000_000), Some(p), &mut out);
        vehicle_found(&mut b, 1_500_000, &mut out);
        b.push(
            &Input::Depth(crate::sample::DepthSample {
                time_us: 2_000_000,
                depth_m,
            }),
            &mut out,
        );
        push_still(&mut b, 5, &mut out);
        (b, out)
    }

    /// `n` heading and DVL samples of a vehicle standing still, 0.2 s apart
    /// from 2.1 s.
    fn push_still(b: &mut Bridge, n: u64, out: &mut Vec<Action>) {
        for i in 0..n {
            let t = 2_100_000 + i * 200_000;
            b.push(
                &Input::Heading(crate::sample::HeadingSample {
                    time_us: t,
                    heading_deg: 90.0,
                    roll_deg: None,
                    pitch_deg: None,
                    valid: true,
                }),
                out,
            );
            b.push(
                &Input::Dvl(crate::sample::DvlSample {
                    time_us: t + 1,
                    velocity_frd_m_s: [0.0, 0.0, 0.0],
                    valid: true,
                    fom_m_s: None,
                    covariance_frd: None,
                    altitude_m: Some(5.0),
                    device_time_of_validity_us: None,
                }),
                out,
            );
        }
    }

    #[test]
    fn a_recent_submerged_state_is_resumed_at_the_first_depth_with_sigma_grown_by_the_outage() {
        let (mut b, mut out) = restart(saved(29.0, SurfaceState::Submerged), 10.0, None);
        // The outputs' clock ticks at the latest solution's time.
        let t_last = b.navigator().solution().unwrap().time_us;
        b.on_output_tick(t_last, &mut out);
        // Outage in UTC: saved 29 s before host time 0, resumed at 2 s.
        let resume: Vec<&reckon::RECKON_RESUME_DATA> = out
            .iter()
            .filter_map(|a| match a {
                Action::Log {
                    msg: AnyMessage::Reckon(reckon::MavMessage::RECKON_RESUME(m)),
                    ..
                } => Some(m),
                _ => None,
            })
            .collect();
        assert_eq!(resume.len(), 1);
        assert_eq!(resume[0].time_usec, 2_000_000);
        assert!((resume[0].outage - 31.0).abs() < 1e-3, "{:?}", resume[0]);
        assert!(texts(&out)
            .iter()
            .any(|t| t == "reckon: position resumed after 31 s, sigma 31 m"));
        let sol = b
            .navigator()
            .solution()
            .expect("no solution after the resume");
        assert!((sol.lat_deg + 36.8).abs() < 1e-9 && (sol.lon_deg - 174.7).abs() < 1e-9);
        let expect = 2.0f64.hypot(31.0);
        assert!(
            sol.horizontal_sigma_m >= expect && sol.horizontal_sigma_m < expect + 0.5,
            "σ {}",
            sol.horizontal_sigma_m
        );
        assert_eq!(sol.reset_counter, 4);
        // GPS_INPUT continues, honestly degraded.
        assert!(out.iter().any(|a| matches!(
            a,
            Action::Send(AnyMessage::Apm(crate::link::dialect::apm::MavMessage::GPS_INPUT(g)))
                if g.horiz_accuracy >= 31.0
        )));
        // The persisted state now carries on from it.
        let p = b.persisted_nav().unwrap();
        assert_eq!(p.reset_counter, 4);
        assert_eq!(p.surface_state, SurfaceState::Submerged);
    }

    #[test]
    fn no_resume_from_an_old_state_at_the_surface_or_when_surfaced_and_the_gcs_is_told_why() {
        for (p, depth_m, why) in [
            (
                saved(200.0, SurfaceState::Submerged),
                10.0,
                "reckon: no resume: state 201 s old, max 120 s",
            ),
            (
                saved(10.0, SurfaceState::SurfacedGoodFix),
                10.0,
                "reckon: no resume: saved at the surface",
            ),
            (
                saved(10.0, SurfaceState::Submerged),
                0.2,
                "reckon: no resume: vehicle at the surface",
            ),
        ] {
            let (b, out) = restart(p, depth_m, None);
            assert!(texts(&out).iter().any(|t| t == why), "{:?}", texts(&out));
            assert!(!b.resume_pending());
            assert!(b.navigator().solution().is_none());
            assert!(!out.iter().any(|a| matches!(
                a,
                Action::Log {
                    msg: AnyMessage::Reckon(reckon::MavMessage::RECKON_RESUME(_)),
                    ..
                }
            )));
        }
    }

    #[test]
    fn without_a_depth_source_nothing_is_resumed_and_nothing_waits() {
        let (b, out) = restart(
            saved(10.0, SurfaceState::Submerged),
            10.0,
            Some(crate::link::config::DepthSource::None),
        );
        assert!(
            !b.resume_pending(),
            "the state file would never be written again"
        );
        assert!(texts(&out)
            .iter()
            .any(|t| t == "reckon: no resume: no depth source"));
        assert!(b.navigator().solution().is_none());
    }

    #[test]
    fn the_calibration_in_use_is_announced_when_the_vehicle_is_found() {
        let cal = CalibrationState {
            k: 1.021,
            beta_deg: -0.8,
            k_sigma: 0.001,
            beta_sigma_deg: 0.05,
            baselines: 4,
        };
        let mut cfg = bridge_cfg(CFG);
        cfg.outputs.announce.reckon_messages = true;
        let mut b = Bridge::new(&cfg, Some(cal)).unwrap();
        let mut out = Vec::new();
        b.start(1, None, None, &mut out);
        // Logged at once (a replay installs it), announced with the vehicle.
        assert!(matches!(
            out.as_slice(),
            [Action::Log { msg: AnyMessage::Reckon(reckon::MavMessage::RECKON_CALIBRATION(m)), .. }]
                if m.adopted == dialect::CALIBRATION_RESTORED && m.k == 1.021f32
        ));
        out.clear();
        vehicle_found(&mut b, 2, &mut out);
        vehicle_found(&mut b, 3, &mut out);
        assert_eq!(
            texts(&out),
            ["reckon: cal restored k=1.0210 b=-0.80deg n=4"]
        );
        let named: Vec<(String, f32)> = out
            .iter()
            .filter_map(|a| match a {
                Action::Send(AnyMessage::Apm(
                    crate::link::dialect::apm::MavMessage::NAMED_VALUE_FLOAT(v),
                )) => Some((
                    v.name.to_str().unwrap().trim_end_matches('\0').to_string(),
                    v.value,
                )),
                _ => None,
            })
            .collect();
        assert_eq!(
            named,
            [
                ("DR_K".to_string(), 1.021f32),
                ("DR_BETA".to_string(), -0.8f32)
            ]
        );
        assert!(out.iter().any(|a| matches!(
            a,
            Action::Send(AnyMessage::Reckon(reckon::MavMessage::RECKON_CALIBRATION(m)))
                if m.adopted == dialect::CALIBRATION_RESTORED
        )));
        // Without a state file: the configured calibration, said so.
        let mut fresh = Bridge::new(&cfg, None).unwrap();
        let mut out = Vec::new();
        fresh.start(1, None, None, &mut out);
        assert!(out.is_empty());
        vehicle_found(&mut fresh, 2, &mut out);
        assert_eq!(
            texts(&out),
            ["reckon: cal configured k=1.0000 b=0.00deg n=0"]
        );
        assert_eq!(out.len(), 1, "only the STATUSTEXT: {out:?}");
    }

    #[test]
    fn with_the_dvl_silent_degrade_sends_the_held_position_with_a_growing_sigma_and_stop_sends_nothing(
    ) {
        use crate::link::dialect::apm::{GpsFixType, MavMessage};
        let gps_inputs = |out: &[Action]| -> Vec<(f32, GpsFixType, u16, i32)> {
            out.iter()
                .filter_map(|a| match a {
                    Action::Send(AnyMessage::Apm(MavMessage::GPS_INPUT(g))) => {
                        Some((g.horiz_accuracy, g.fix_type, g.ignore_flags.bits(), g.lat))
                    }
                    _ => None,
                })
                .collect()
        };
        for mode in [OnDvlSilent::Stop, OnDvlSilent::Degrade] {
            let mut cfg = bridge_cfg(CFG);
            cfg.outputs.gps_input.on_dvl_silent = mode;
            // A resumed submerged state gives a solution (σ 2.0, then DVL at 2–2.9 s).
            let mut b = Bridge::new(&cfg, None).unwrap();
            let mut out = Vec::new();
            b.start(
                1_000_000,
                Some(UNIX0_US + 1_000_000),
                Some(saved(0.0, SurfaceState::Submerged)),
                &mut out,
            );
            b.push(
                &Input::Depth(crate::sample::DepthSample {
                    time_us: 2_000_000,
                    depth_m: 10.0,
                }),
                &mut out,
            );
            push_still(&mut b, 3, &mut out);
            let last = *b.navigator().solution().unwrap();
            let solutions_before = b.stats.solutions;
            out.clear();
            // Within the DVL gap tolerance (2 s): nothing either way.
            b.on_output_tick(last.time_us + 1_500_000, &mut out);
            assert!(gps_inputs(&out).is_empty());
            let ticks = [4.0, 10.0, 40.0];
            for dt in ticks {
                b.on_output_tick(last.time_us + (dt * 1e6) as u64, &mut out);
            }
            let sent = gps_inputs(&out);
            assert_eq!(b.stats.solutions, solutions_before, "navigation changed");
            assert_eq!(*b.navigator().solution().unwrap(), last);
            match mode {
                OnDvlSilent::Stop => {
                    assert!(!b.degrades_on_dvl_silence());
                    assert!(sent.is_empty(), "{sent:?}");
                }
                OnDvlSilent::Degrade => {
                    assert_eq!(sent.len(), 3, "{sent:?}");
                    for ((acc, _, flags, lat), dt) in sent.iter().zip(ticks) {
                        let expect = last.horizontal_sigma_m + dt;
                        assert!(
                            (*acc as f64 - expect).abs() < 1e-3,
                            "σ {acc}, expected {expect}"
                        );
                        assert_eq!(flags & (8 | 16 | 32), 8 | 16 | 32, "velocity not ignored");
                        assert_eq!(*lat, outbound::deg_e7(last.lat_deg).unwrap());
                    }
                    // The fix type falls as configured (3 → 2 → none).
                    assert_eq!(sent[0].1, GpsFixType::GPS_FIX_TYPE_2D_FIX);
                    assert_eq!(sent[1].1, GpsFixType::GPS_FIX_TYPE_2D_FIX);
                    assert_eq!(sent[2].1, GpsFixType::GPS_FIX_TYPE_NO_FIX);
                }
            }
        }
    }
}
