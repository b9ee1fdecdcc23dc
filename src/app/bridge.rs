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
//! * announcements (STATUSTEXT, NAMED_VALUE_FLOAT, the dialect's messages),
//!   episodes (a loss of an input is one event, not one per sample) and the
//!   one rate limit on STATUSTEXT;
//! * what is logged beside what is sent: `RECKON_NAV_STATUS` whenever the
//!   surface state, bottom lock or reset counter changes, and
//!   `RECKON_CALIBRATION` for every calibration event.
//!
//! The announcements are in `bridge/announce.rs` (the episodes' and the
//! rate limit's bookkeeping in `link::outbound::episodes`), the dive collection in
//! `bridge/dives.rs`, the start and resume in `bridge/resume.rs`.

use crate::app::config::Config;
use crate::app::state::PersistedNav;
use crate::link::config::{
    AnnounceConfig, AttitudeHeading, MavlinkConfig, OnDvlSilent, OutputsConfig,
};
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

mod announce;
mod dives;
mod resume;

pub use crate::link::outbound::{
    AnnounceCounts, Announcement, EpisodeCount, EpisodeCounts, EpisodeKind,
};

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
    /// STATUSTEXT sent and held back, episodes by kind.
    pub announce: AnnounceCounts,
}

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
    /// The latest time the bridge has seen (µs, injected clock): the rate
    /// limit's and the episodes' clock.
    now_us: u64,
    /// The one rate limit on STATUSTEXT.
    rate_limit: outbound::RateLimit,
    /// The `id` of the next chunked STATUSTEXT (never 0).
    next_text_id: u16,
    /// The DVL velocity's gap in progress, if any.
    dvl_gap: Option<outbound::DvlGap>,
    /// The last solution with a usable velocity (where a gap starts from).
    last_valid: Option<NavSolution>,
    /// Sensor ports without valid samples: since when (µs) and whether
    /// that was announced (not when a DVL gap explained it).
    port_gaps: std::collections::HashMap<String, (u64, bool)>,
    /// A DR origin exists (set or resumed): surface states are announced
    /// from then on (before it, "origin set" says what a user needs).
    origin_known: bool,
    /// The surface handover changed once: later changes are announced.
    handover_seen: bool,
    /// The attitude source in use was announced once (the first is logged only).
    attitude_source_seen: bool,
    /// Announcements kept for the status page ([`Bridge::drain_announcements`]).
    announcements: Vec<Announcement>,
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
            now_us: 0,
            rate_limit: outbound::RateLimit::new(
                cfg.outputs.announce.statustext_per_minute,
                cfg.outputs.announce.statustext_burst,
            ),
            next_text_id: 1,
            dvl_gap: None,
            last_valid: None,
            port_gaps: std::collections::HashMap::new(),
            origin_known: false,
            handover_seen: false,
            attitude_source_seen: false,
            announcements: Vec::new(),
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

    pub fn navigator(&self) -> &Navigator {
        &self.nav
    }

    pub fn outputs(&self) -> &Outputs {
        &self.outputs
    }

    /// Feed one input to the navigator and turn what happened into actions.
    pub fn push(&mut self, input: &Input, out: &mut Vec<Action>) {
        if let Input::Utc(u) = input {
            self.utc.update(*u);
        }
        self.see_time(input.time_us());
        self.stats.inputs.count(input);
        self.collect_input(input);
        let events = self.nav.push(input);
        self.collect_events(&events);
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
        self.check_dvl_gap(out);
    }

    /// The bridge's clock: the latest time seen (inputs, link events, ticks).
    fn see_time(&mut self, time_us: u64) {
        self.now_us = self.now_us.max(time_us);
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
        // Bottom lock (a usable velocity) lost and back is an episode
        // (`link::outbound::episodes`), opened and closed by the navigator's
        // warnings; the solutions in between measure it.
        if sol.velocity_valid {
            self.last_valid = Some(*sol);
        } else if let Some(g) = self.dvl_gap.as_mut() {
            g.on_solution(sol);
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
        if let LinkEvent::Protocol { time_us, .. } = &ev {
            self.see_time(*time_us);
        }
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
                ProtocolEvent::VehiclesAmbiguous(vs) => tracing::warn!(
                    time_us,
                    autopilots = %crate::link::protocol::vehicles_text(&vs),
                    "more than one autopilot heard: reckon binds to none; set [mavlink] system_id to the vehicle's"
                ),
                ProtocolEvent::OtherVehicle(v) => tracing::warn!(
                    time_us,
                    system_id = v.system_id,
                    component_id = v.component_id,
                    autopilot = ?v.autopilot,
                    "another autopilot heard: its messages are ignored"
                ),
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
        self.see_time(time_us);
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
        self.see_time(time_us);
        self.check_dvl_gap(out);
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
        self.outputs.set_calibration(&self.nav.calibration());
        self.ctx.unix_time_us = self.utc.unix_us_at(time_us);
        for m in self.outputs.on_tick(time_us, &sols, &self.ctx) {
            out.push(Action::Send(m));
        }
        self.note_handover(time_us, out);
    }

    /// Once a second: status for the ground station.
    pub fn on_status_tick(&mut self, out: &mut Vec<Action>) {
        self.check_dvl_gap(out);
        let Some(sol) = self.nav.solution().copied() else {
            return;
        };
        self.value(out, sol.time_us, "DR_SIG", sol.horizontal_sigma_m);
        if self.announce.reckon_messages {
            out.push(Action::Send(outbound::reckon_nav_status(&sol)));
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
mod tests;
