//! `reckon run`: the live bridge.
//!
//! ```text
//! [dvl] serial task ─┐ Decoded (mpsc 256)
//! [heading] task ────┼──────────────▶ navigator task ── AnyMessage (mpsc 256) ──▶ link task ──▶ autopilot
//! link task ─────────┘ LinkEvent (mpsc 256)   (Bridge: pure)
//! ```
//!
//! One task per port; the navigator task owns the pure [`Bridge`]
//! (navigator + outputs + announcements) and never blocks on I/O: outputs
//! are queued with `try_send` (dropped and counted when the link is slow),
//! the calibration is persisted on a blocking thread. Time is the host's
//! monotonic clock in µs, read at the edge (sensor and link tasks stamp
//! samples on receipt); the navigator never reads a clock.

use crate::app::config::Config;
use crate::app::state;
use crate::link::config::{AnnounceConfig, AttitudeHeading, MavlinkConfig};
use crate::link::dialect::apm::MavSeverity;
use crate::link::dialect::AnyMessage;
use crate::link::gps_time::UtcClock;
use crate::link::inbound::{self, AutopilotSample};
use crate::link::outbound::{self, AutopilotContext, Origin, Outputs};
use crate::link::protocol::{ProtocolConfig, ProtocolEvent};
use crate::link::task::{spawn_link, Clock, LinkEvent, LinkTaskConfig};
use crate::nav::{
    CalibrationState, NavConfigError, NavEvent, NavSolution, Navigator, SurfaceState,
};
use crate::sample::{Input, UtcSample};
use crate::sensors::serial::PortState;
use crate::sensors::Decoded;
use std::sync::Arc;
use std::time::{Duration, Instant};
use tokio::sync::{mpsc, watch};

/// What the navigator task must do after an input.
#[allow(clippy::large_enum_variant)] // messages move by value; no allocation per message
#[derive(Debug, Clone, PartialEq)]
pub enum Action {
    Send(AnyMessage),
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
}

/// The same navigator warning goes to the GCS at most this often.
const WARNING_REPEAT_US: u64 = 10_000_000;

/// A serial heading younger than this suppresses the ATTITUDE fallback.
const SERIAL_HEADING_FRESH_US: u64 = 1_000_000;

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
    last_warning_us: std::collections::HashMap<String, u64>,
    warned_no_ekf_origin: bool,
    /// Last announced state of each sensor port (by name).
    port_states: std::collections::HashMap<String, PortState>,
    pub stats: BridgeStats,
    /// [web] status page: sees every navigator event (None: page off).
    pub board: Option<crate::app::status::StatusBoard>,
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
        cfg: &Config,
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
            stats: BridgeStats::default(),
            board: None,
        })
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
        for ev in self.nav.push(input) {
            if let Some(b) = self.board.as_mut() {
                b.on_nav_event(&ev); // [web]
            }
            self.on_nav_event(ev, out);
        }
    }

    fn on_solution(&mut self, sol: &NavSolution, out: &mut Vec<Action>) {
        self.stats.solutions += 1;
        if self.last_bottom_lock != Some(sol.bottom_lock) {
            if sol.bottom_lock {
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
            self.last_bottom_lock = Some(sol.bottom_lock);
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
                if self.announce.reckon_messages {
                    out.push(Action::Send(outbound::reckon_calibration(
                        time_us, &estimate, adopted,
                    )));
                }
                if adopted {
                    out.push(Action::PersistCalibration(self.nav.calibration()));
                }
            }
            NavEvent::Warning { time_us, text } => {
                tracing::warn!(time_us, %text, "navigator warning");
                // The same warning at most every 10 s on the GCS (it stays in the log).
                let last = self.last_warning_us.get(&text).copied();
                if last
                    .is_none_or(|t| time_us.saturating_sub(t) >= WARNING_REPEAT_US || time_us < t)
                {
                    self.last_warning_us.insert(text.clone(), time_us);
                    if self.last_warning_us.len() > 64 {
                        self.last_warning_us
                            .retain(|_, t| time_us.saturating_sub(*t) < WARNING_REPEAT_US);
                    }
                    self.text(out, MavSeverity::MAV_SEVERITY_WARNING, text);
                }
            }
        }
    }

    /// One decoded sensor item (DVL, heading, serial GNSS).
    pub fn on_sensor(&mut self, d: Decoded, out: &mut Vec<Action>) {
        match d {
            Decoded::Dvl(s) => {
                self.stats.dvl_samples += 1;
                self.push(&Input::Dvl(s), out);
            }
            Decoded::Heading(s) => {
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

    /// Use the host's UTC until the autopilot's SYSTEM_TIME arrives.
    pub fn seed_utc(&mut self, s: UtcSample) {
        if !self.utc.is_set() {
            self.utc.update(s);
        }
    }
}

fn host_unix_us() -> Option<u64> {
    let d = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .ok()?;
    // Before 2020 the host clock is not set (no RTC, no NTP yet).
    (d.as_secs() > 1_577_836_800).then_some(d.as_micros() as u64)
}

/// Run the bridge until `shutdown` turns true.
pub async fn run(cfg: Config, mut shutdown: watch::Receiver<bool>) -> anyhow::Result<BridgeStats> {
    let url = cfg
        .validate(true)
        .map_err(|(k, r)| anyhow::anyhow!("{k}: {r}"))?;
    let start = Instant::now();
    let clock: Clock = Arc::new(move || start.elapsed().as_micros() as u64);
    // [web] bound first: a port in use stops reckon before anything starts.
    let web_server = match cfg
        .web
        .validate()
        .map_err(|(k, r)| anyhow::anyhow!("{k}: {r}"))?
    {
        Some(addr) => Some(
            crate::web::WebServer::bind(addr, &cfg.web)
                .await
                .map_err(|e| anyhow::anyhow!("web.listen: cannot listen on {addr}: {e}"))?,
        ),
        None => None,
    };

    let persisted = match &cfg.state_file {
        Some(p) => match state::load(p) {
            Ok(c) => c,
            Err(e) => {
                tracing::warn!(error = %e, "ignoring the persisted state");
                None
            }
        },
        None => None,
    };
    if let Some(c) = &persisted {
        tracing::info!(
            k = c.k,
            beta_deg = c.beta_deg,
            k_sigma = c.k_sigma,
            beta_sigma_deg = c.beta_sigma_deg,
            baselines = c.baselines,
            "calibration restored from the state file"
        );
    }
    let mut bridge = Bridge::new(&cfg, persisted).map_err(|e| anyhow::anyhow!("{e}"))?;
    if let Some(u) = host_unix_us() {
        bridge.seed_utc(UtcSample {
            time_us: clock(),
            unix_time_us: u,
        });
    }

    let signing = match &cfg.mavlink.signing {
        Some(s) => Some(Arc::new(
            s.signing_data().map_err(|e| anyhow::anyhow!("{e}"))?,
        )),
        None => None,
    };
    let mut link = spawn_link(
        LinkTaskConfig {
            url: url.clone(),
            protocol: ProtocolConfig {
                system_id: cfg.mavlink.system_id,
                component_id: cfg.mavlink.component_id,
                heartbeat_period_us: (1e6 / cfg.mavlink.heartbeat_hz) as u64,
                stream_interval_us: (1e6 / cfg.mavlink.stream_hz) as u64,
            },
            reconnect_max: Duration::from_secs_f64(cfg.mavlink.reconnect_max_s),
            signing: signing.clone(),
        },
        clock.clone(),
        shutdown.clone(),
    );

    // Flight recorder (record::RunRecorder): every sample, autopilot frame
    // and injected message; the bridge is fed the samples as recorded;
    // with recorder.raw_capture, the serial ports' raw bytes too.
    let mut rec = crate::record::RunRecorder::start(
        &cfg.recorder,
        clock(),
        cfg.mavlink.system_id,
        cfg.mavlink.component_id,
    )
    .map_err(|e| anyhow::anyhow!("recorder: {e}"))?;

    let (sensor_tx, mut sensor_rx) = mpsc::channel::<Decoded>(256);
    let mut sensors = Vec::new();
    let mut port_names: Vec<&'static str> = vec!["DVL"];
    let c = clock.clone();
    match (&cfg.dvl, &cfg.dvl_tcp) {
        (Some(d), _) => sensors.push(crate::sensors::serial::spawn_serial(
            d.clone(),
            move || c(),
            sensor_tx.clone(),
            rec.raw_tap(&d.path),
        )),
        (None, Some(t)) => sensors.push(crate::sensors::tcp::spawn_tcp(
            t.clone(),
            move || c(),
            sensor_tx.clone(),
            rec.raw_tap(&t.address),
        )),
        (None, None) => anyhow::bail!("dvl: no DVL configured"),
    }
    if let Some(h) = &cfg.heading {
        port_names.push("heading");
        let c = clock.clone();
        sensors.push(crate::sensors::serial::spawn_serial(
            h.clone(),
            move || c(),
            sensor_tx.clone(),
            rec.raw_tap(&h.path),
        ));
    }
    drop(sensor_tx);

    // [web] the status board and the server, fed once a second through a watch.
    let mut web_tx = None;
    let mut web_task = None;
    if let Some(server) = web_server {
        let mut board =
            crate::app::status::StatusBoard::new(clock(), bridge.navigator().calibration());
        let proto = |f: crate::sensors::Format| {
            serde_json::to_value(f)
                .ok()
                .and_then(|v| v.as_str().map(str::to_string))
                .unwrap_or_default()
        };
        match (&cfg.dvl, &cfg.dvl_tcp) {
            (Some(d), _) => board.add_port("DVL", &d.path, &proto(d.protocol)),
            (None, Some(t)) => board.add_port("DVL", &t.socket_address(), &proto(t.protocol)),
            (None, None) => {}
        }
        if let Some(h) = &cfg.heading {
            board.add_port("heading", &h.path, &proto(h.protocol));
        }
        let (tx, rx) = watch::channel(Arc::new(board.publish(clock())));
        bridge.board = Some(board);
        if let Ok(a) = server.local_addr() {
            tracing::info!(listen = %a, "status page on http://{a}/");
        }
        let state = crate::web::WebState {
            view: rx,
            logs_dir: cfg.recorder.enabled.then(|| cfg.recorder.dir.clone()),
        };
        web_task = Some(
            server
                .spawn(state, shutdown.clone())
                .map_err(|e| anyhow::anyhow!("web: cannot start the server thread: {e}"))?,
        );
        web_tx = Some(tx);
    }

    let mut status = tokio::time::interval(Duration::from_secs(1));
    status.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
    let mut dropped: u64 = 0;
    let mut actions = Vec::new();
    loop {
        tokio::select! {
            biased;
            _ = shutdown.changed() => break,
            d = sensor_rx.recv() => match d {
                Some(d) => bridge.on_sensor(rec.sensor(d), &mut actions),
                None if *shutdown.borrow() => break,
                None => anyhow::bail!("all sensor tasks ended"),
            },
            ev = link.events.recv() => match ev {
                Some(ev) => {
                    rec.link_event(&ev);
                    if let Some(b) = bridge.board.as_mut() {
                        b.on_link_event(&ev); // [web]
                    }
                    bridge.on_link(ev, &mut actions)
                }
                // The link task also watches `shutdown` and may end first.
                None if *shutdown.borrow() => break,
                None => anyhow::bail!("the MAVLink link task ended"),
            },
            _ = status.tick() => {
                bridge.on_status_tick(&mut actions);
                for (s, name) in sensors.iter().zip(&port_names) {
                    let state = s.health.borrow().state;
                    bridge.on_port_state(name, state, &mut actions);
                    if let Some(b) = bridge.board.as_mut() {
                        b.on_port_health(name, &s.health.borrow()); // [web]
                    }
                }
                if let (Some(b), Some(tx)) = (bridge.board.as_mut(), &web_tx) {
                    // [web] never blocks: the page reads the latest view.
                    b.on_recorder(rec.is_enabled(), rec.dropped());
                    tx.send_replace(Arc::new(b.publish(clock())));
                }
            }
        }
        for a in actions.drain(..) {
            match a {
                Action::Send(m) => {
                    rec.outgoing(clock(), &m);
                    if let Some(b) = bridge.board.as_mut() {
                        b.on_sent(clock(), &m); // [web]
                    }
                    match link.outgoing.try_send(m) {
                        Ok(()) => bridge.stats.messages_out += 1,
                        Err(_) => {
                            dropped += 1;
                            if dropped.is_power_of_two() {
                                tracing::warn!(dropped, "link queue full: output dropped");
                            }
                        }
                    }
                }
                Action::PersistCalibration(c) => {
                    if let Some(p) = cfg.state_file.clone() {
                        tokio::task::spawn_blocking(move || match state::save(&p, &c) {
                            Ok(()) => {
                                tracing::info!(path = %p.display(), k = c.k, beta_deg = c.beta_deg, "calibration persisted")
                            }
                            Err(e) => tracing::error!(error = %e, "cannot persist the calibration"),
                        });
                    }
                }
            }
        }
        rec.watch(bridge.navigator());
    }
    tracing::info!(stats = ?bridge.stats, dropped, "shutting down");
    match rec.close().await {
        Ok(s) => tracing::info!(
            records = s.writer.records,
            files = s.writer.files_opened,
            dropped = s.dropped,
            "flight recorder closed"
        ),
        Err(e) => tracing::error!(error = %e, "flight recorder: cannot close the log"),
    }
    drop(sensor_rx);
    for s in sensors {
        s.task.abort();
    }
    let _ = tokio::time::timeout(Duration::from_secs(2), link.join).await;
    if let Some(t) = web_task {
        let join = tokio::task::spawn_blocking(move || t.join());
        let _ = tokio::time::timeout(Duration::from_secs(2), join).await; // [web]
    }
    Ok(bridge.stats)
}

#[cfg(test)]
mod tests {
    use super::*;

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
        let cfg = Config::from_toml(CFG, "t").unwrap();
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
        let cfg = Config::from_toml(CFG, "t").unwrap();
        let mut b = Bridge::new(&cfg, None).unwrap();
        let mut out = Vec::new();
        let w = |t: u64, s: &str| NavEvent::Warning {
            time_us: t,
            text: s.into(),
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
        assert_eq!(texts, ["reckon: a", "reckon: b", "reckon: a"]);
    }

    #[test]
    fn persisted_calibration_is_installed_at_start() {
        let cfg = Config::from_toml(CFG, "t").unwrap();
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
        };
        for (mode, serial_heading, used) in [
            (AttitudeHeading::Off, false, false),
            (AttitudeHeading::Always, true, true),
            (AttitudeHeading::Fallback, false, true),
            (AttitudeHeading::Fallback, true, false),
        ] {
            let mut cfg = Config::from_toml(CFG, "t").unwrap();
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
