//! `reckon run`: the live bridge.
//!
//! ```text
//! [dvl] serial task ─┐ Decoded (mpsc 256)
//! [heading] task ────┼──────────────▶ navigator task ── AnyMessage (mpsc 256) ──▶ link task ──▶ autopilot
//! link task ─────────┘ LinkEvent (mpsc 256)   (Bridge: pure)            │
//!                        │ frames as received, samples, Log records      │ frames sent
//!                        └─────────────────────────▶ recorder ◀──────────┘ (taps; never wait)
//! ```
//!
//! One task per port; the navigator task owns the pure [`Bridge`]
//! (navigator + outputs + announcements) and never blocks on I/O: outputs
//! are queued with `try_send` (dropped and counted when the link is slow),
//! the recorder is fed through non-blocking taps (drops counted and
//! announced), the calibration is persisted on a blocking thread. Time is
//! the host's monotonic clock in µs, read at the edge (sensor and link tasks
//! stamp samples on receipt); the navigator never reads a clock.

use crate::app::bridge::{Action, Bridge, BridgeConfig, BridgeStats};
use crate::app::config::Config;
use crate::app::state;
use crate::link::dialect::AnyMessage;
use crate::link::protocol::{ProtocolConfig, ProtocolEvent, PROVISIONAL_SYSTEM_ID};
use crate::link::task::{
    link_task, Clock, FrameTap, LinkCounters, LinkEvent, LinkStats, LinkTaskConfig,
};
use crate::nav::smoother::{smooth_dive, DiveRecord, SmootherConfig, SMOOTHED_CSV_HEADER};
use crate::nav::CalibrationState;
use crate::record::{LinkTap, Recorder, RecorderHandle, Tap, TimeBase};
use crate::sample::UtcSample;
use crate::sensors::serial::{RawChunk, SensorHandle, SensorTask};
use crate::sensors::Decoded;
use crate::web::board::StatusBoard;
use std::sync::Arc;
use std::time::{Duration, Instant};
use tokio::sync::{mpsc, watch};

fn host_unix_us() -> Option<u64> {
    let d = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .ok()?;
    // Before 2020 the host clock is not set (no RTC, no NTP yet).
    (d.as_secs() > 1_577_836_800).then_some(d.as_micros() as u64)
}

/// What an earlier run persisted, if anything (a bad file is reported and
/// ignored).
fn load_persisted(cfg: &Config) -> state::Loaded {
    let Some(path) = cfg.state_file.as_ref() else {
        return state::Loaded::default();
    };
    let loaded = match state::load(path) {
        Ok(l) => l.unwrap_or_default(),
        Err(e) => {
            tracing::warn!(error = %e, "ignoring the persisted state");
            return state::Loaded::default();
        }
    };
    let Some(c) = loaded.calibration else {
        return loaded;
    };
    tracing::info!(
        k = c.k,
        beta_deg = c.beta_deg,
        k_sigma = c.k_sigma,
        beta_sigma_deg = c.beta_sigma_deg,
        baselines = c.baselines,
        "calibration restored from the state file"
    );
    loaded
}

/// The state file's writer: one plain OS thread (blocking file I/O, fsync),
/// fed the latest state at most once a second; a state arriving while one
/// is being written waits in a one-slot queue (newer ones are dropped and
/// the next second's carries them).
fn spawn_state_writer(path: std::path::PathBuf) -> std::sync::mpsc::SyncSender<state::Loaded> {
    let (tx, rx) = std::sync::mpsc::sync_channel::<state::Loaded>(1);
    std::thread::spawn(move || {
        let mut failing = false;
        let mut last_cal = None;
        while let Ok(s) = rx.recv() {
            match state::save(&path, &s) {
                Ok(()) => {
                    if failing {
                        tracing::info!(path = %path.display(), "state file written again");
                    }
                    failing = false;
                    if s.calibration != last_cal {
                        if let Some(c) = s.calibration {
                            tracing::info!(path = %path.display(), k = c.k, beta_deg = c.beta_deg, "calibration persisted");
                        }
                        last_cal = s.calibration;
                    }
                }
                Err(e) if !failing => {
                    failing = true;
                    tracing::error!(error = %e, "cannot write the state file");
                }
                Err(_) => {}
            }
        }
    });
    tx
}

/// With `recorder.raw_capture`, a channel for a serial task's raw bytes,
/// forwarded to the port's capture file by a small task.
fn raw_tap(
    cfg: &Config,
    rec: &RecorderHandle,
    time_base: TimeBase,
    port: &str,
) -> Option<mpsc::Sender<RawChunk>> {
    if !(cfg.recorder.enabled && cfg.recorder.raw_capture) {
        return None;
    }
    let (tx, mut rx) = mpsc::channel::<RawChunk>(256);
    let handle = rec.clone();
    let port = port.to_string();
    tokio::spawn(async move {
        while let Some(c) = rx.recv().await {
            handle.capture_raw(&port, time_base.to_unix_us(c.time_us), &c.bytes);
        }
    });
    Some(tx)
}

/// Spawn a sensor port's task.
fn spawn_sensor(t: SensorTask) -> SensorHandle {
    SensorHandle {
        task: tokio::spawn(t.run),
        health: t.health,
    }
}

/// The sensor tasks, their names (for announcements) and their channel.
struct Sensors {
    handles: Vec<(&'static str, SensorHandle)>,
    rx: mpsc::Receiver<Decoded>,
}

fn start_sensors(
    cfg: &Config,
    clock: &Clock,
    rec: &RecorderHandle,
    time_base: TimeBase,
) -> anyhow::Result<Sensors> {
    let (tx, rx) = mpsc::channel::<Decoded>(256);
    let mut handles = Vec::new();
    let c = clock.clone();
    let dvl = match (&cfg.dvl, &cfg.dvl_tcp) {
        (Some(d), _) => crate::sensors::serial::serial_task(
            d.clone(),
            move || c(),
            tx.clone(),
            raw_tap(cfg, rec, time_base, &d.path),
        ),
        (None, Some(t)) => crate::sensors::tcp::tcp_task(
            t.clone(),
            move || c(),
            tx.clone(),
            raw_tap(cfg, rec, time_base, &t.address),
        ),
        (None, None) => anyhow::bail!("dvl: no DVL configured"),
    };
    handles.push(("DVL", spawn_sensor(dvl)));
    if let Some(h) = &cfg.heading {
        let c = clock.clone();
        let task = crate::sensors::serial::serial_task(
            h.clone(),
            move || c(),
            tx.clone(),
            raw_tap(cfg, rec, time_base, &h.path),
        );
        handles.push(("heading", spawn_sensor(task)));
    }
    Ok(Sensors { handles, rx })
}

/// What the navigator task holds besides the bridge.
struct Edges {
    cfg: Config,
    clock: Clock,
    recorder: RecorderHandle,
    /// `[web]`: the status page's board, fed what the bridge saw and did.
    board: Option<StatusBoard>,
    web_tx: Option<watch::Sender<Arc<crate::web::board::StatusView>>>,
    tap: Tap<RecorderHandle>,
    outgoing: mpsc::Sender<AnyMessage>,
    dropped: u64,
    /// The state file's writer, when `state_file` is set.
    state_tx: Option<std::sync::mpsc::SyncSender<state::Loaded>>,
    /// The calibration to persist: restored or adopted (never the configured one).
    calibration: Option<CalibrationState>,
    time_base: TimeBase,
    /// With the recorder on: the smoother's settings (from `[nav]`) and the
    /// dive files being smoothed and written on blocking threads.
    smoother: SmootherConfig,
    dive_writes: Vec<tokio::task::JoinHandle<()>>,
    /// The link task's counters, and what the last `link counters` line said.
    link_counters: Arc<LinkCounters>,
    link_logged: LinkStats,
}

/// The `link counters` line is written at most this often (status ticks),
/// and only when a counter changed.
const LINK_STATS_EVERY_TICKS: u32 = 10;

/// Smooth one closed dive and write it atomically (temporary file, then
/// rename) as `dir/dive-YYYYMMDDTHHMMSSZ.csv`. Runs on a blocking thread.
fn write_dive(dir: &std::path::Path, name: &str, rec: &DiveRecord, cfg: &SmootherConfig) {
    let dive = match smooth_dive(rec, cfg) {
        Ok(d) => d,
        Err(r) => {
            tracing::warn!(file = name, reason = %r, "dive not smoothed, no dive file");
            return;
        }
    };
    let mut text = String::with_capacity(80 * (dive.points.len() + 1));
    text.push_str(SMOOTHED_CSV_HEADER);
    text.push('\n');
    for row in dive.to_csv_rows() {
        text.push_str(&row);
        text.push('\n');
    }
    let path = dir.join(name);
    let tmp = dir.join(format!(".{name}.tmp"));
    let res = std::fs::create_dir_all(dir)
        .and_then(|()| std::fs::write(&tmp, text.as_bytes()))
        .and_then(|()| std::fs::rename(&tmp, &path));
    match res {
        Ok(()) => tracing::info!(
            path = %path.display(),
            points = dive.points.len(),
            closure_m = dive.closure_m,
            max_correction_m = dive.max_correction_m,
            "smoothed dive written"
        ),
        Err(e) => {
            let _ = std::fs::remove_file(&tmp);
            tracing::error!(path = %path.display(), error = %e, "cannot write the dive file");
        }
    }
}

impl Edges {
    /// A sensor item: recorded (a tap), then handed to the bridge.
    fn sensor(&mut self, d: &Decoded) {
        if !self.recorder.is_enabled() {
            return;
        }
        match d {
            Decoded::Dvl(s) => self.tap.dvl(s),
            Decoded::Heading(s) => self.tap.heading(s),
            _ => {}
        }
    }

    /// A link event: an autopilot frame is recorded as it arrived (a tap),
    /// then the event is handed to the bridge.
    fn link_event(&mut self, ev: &LinkEvent) {
        if let Some(b) = self.board.as_mut() {
            b.on_link_event(ev);
        }
        match ev {
            LinkEvent::Protocol {
                event: ProtocolEvent::VehicleFound(v),
                ..
            } => self.tap.vehicle_found(v.system_id),
            LinkEvent::Frame { time_us, raw, .. } if self.recorder.is_enabled() => {
                self.tap.frame(*time_us, raw)
            }
            _ => {}
        }
    }

    /// What the bridge saw (its navigator events) goes to the status board.
    fn observe(&mut self, bridge: &mut Bridge) {
        if let Some(b) = self.board.as_mut() {
            for ev in bridge.drain_events() {
                b.on_nav_event(&ev);
            }
            for a in bridge.drain_announcements() {
                b.on_announcement(&a);
            }
            b.on_announce_counts(bridge.stats.announce);
        }
    }

    /// Once a second: sensor health and recorder counters to the board,
    /// and a new view for the page (never blocks: the page reads the latest).
    /// The link's counters: to the page, and to the log (the stats line)
    /// every [`LINK_STATS_EVERY_TICKS`] ticks when they changed.
    fn link_stats(&mut self, tick: u32) -> LinkStats {
        let s = self.link_counters.read();
        if tick.is_multiple_of(LINK_STATS_EVERY_TICKS) && s != self.link_logged {
            self.link_logged = s;
            tracing::info!(
                frames = s.frames,
                skipped_bytes = s.skipped_bytes,
                crc_failed = s.crc_failed,
                unknown_id = s.unknown_id,
                bad_signature = s.bad_signature,
                undecodable = s.undecodable,
                other_system = s.other_system,
                other_component = s.other_component,
                unbound = s.unbound,
                other_autopilots = s.other_autopilots,
                "link counters"
            );
        }
        s
    }

    fn publish(&mut self, sensors: &Sensors, link: LinkStats) {
        let (Some(b), Some(tx)) = (self.board.as_mut(), &self.web_tx) else {
            return;
        };
        b.on_link_stats(link);
        for (name, s) in &sensors.handles {
            b.on_port_health(name, &s.health.borrow());
        }
        b.on_recorder(self.recorder.is_enabled(), self.recorder.dropped());
        tx.send_replace(Arc::new(b.publish((self.clock)())));
    }

    /// Carry out the bridge's actions.
    fn act(&mut self, actions: &mut Vec<Action>, stats: &mut BridgeStats) {
        for a in actions.drain(..) {
            if let (Action::Send(m), Some(b)) = (&a, self.board.as_mut()) {
                b.on_sent((self.clock)(), m);
            }
            match a {
                // Recorded by the link task once it is on the wire.
                Action::Send(m) => match self.outgoing.try_send(m) {
                    Ok(()) => stats.messages_out += 1,
                    Err(_) => {
                        self.dropped += 1;
                        stats.messages_dropped = self.dropped;
                        if self.dropped.is_power_of_two() {
                            tracing::warn!(
                                dropped = self.dropped,
                                "link queue full: output dropped"
                            );
                        }
                    }
                },
                Action::Log { time_us, msg } => {
                    if self.recorder.is_enabled() {
                        self.tap.log(time_us, &msg);
                    }
                }
                // Written with the next state (within a second).
                Action::PersistCalibration(c) => self.calibration = Some(c),
            }
        }
    }

    /// Dives the bridge closed: smoothed and written on a blocking thread,
    /// never on this task (the live outputs are not delayed).
    fn dives(&mut self, bridge: &mut Bridge) {
        self.dive_writes.retain(|h| !h.is_finished());
        for rec in bridge.take_dives() {
            let dir = self.cfg.recorder.dir.clone();
            let name = crate::record::time::dive_file_name(
                self.time_base.to_unix_us(rec.start_fix.time_us),
            );
            let cfg = self.smoother.clone();
            self.dive_writes.push(tokio::task::spawn_blocking(move || {
                write_dive(&dir, &name, &rec, &cfg)
            }));
        }
    }

    /// Hand the current state to the writer (once a second; never waits).
    fn persist(&self, nav: Option<state::PersistedNav>) {
        if let Some(tx) = &self.state_tx {
            let _ = tx.try_send(state::Loaded {
                calibration: self.calibration,
                nav,
            });
        }
    }
}

/// `[web]`: the status board (its ports named as configured), the watch
/// channel the page reads, and the server's own thread.
fn start_web(
    server: crate::web::WebServer,
    edges: &mut Edges,
    bridge: &mut Bridge,
    shutdown: &watch::Receiver<bool>,
) -> anyhow::Result<std::thread::JoinHandle<()>> {
    let cfg = &edges.cfg;
    let mut board = StatusBoard::new((edges.clock)(), bridge.navigator().calibration());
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
    let (tx, rx) = watch::channel(Arc::new(board.publish((edges.clock)())));
    if let Ok(a) = server.local_addr() {
        tracing::info!(listen = %a, "status page on http://{a}/");
    }
    let state = crate::web::WebState {
        view: rx,
        logs_dir: cfg.recorder.enabled.then(|| cfg.recorder.dir.clone()),
    };
    let thread = server
        .spawn(state, shutdown.clone())
        .map_err(|e| anyhow::anyhow!("web: cannot start the server thread: {e}"))?;
    bridge.keep_events(true);
    edges.board = Some(board);
    edges.web_tx = Some(tx);
    Ok(thread)
}

/// `[web]`: bind the status page's port (or nothing when it is off).
async fn bind_web(cfg: &Config) -> anyhow::Result<Option<crate::web::WebServer>> {
    let addr = cfg
        .web
        .validate()
        .map_err(|(k, r)| anyhow::anyhow!("{k}: {r}"))?;
    match addr {
        Some(addr) => Ok(Some(
            crate::web::WebServer::bind(addr, &cfg.web)
                .await
                .map_err(|e| anyhow::anyhow!("web.listen: cannot listen on {addr}: {e}"))?,
        )),
        None => Ok(None),
    }
}

/// The link task, with the recorder's tap on what it sends; spawned.
fn start_link(
    cfg: &Config,
    url: crate::link::url::LinkUrl,
    clock: &Clock,
    recorder: &RecorderHandle,
    time_base: TimeBase,
    shutdown: &watch::Receiver<bool>,
) -> anyhow::Result<(crate::link::task::LinkHandle, tokio::task::JoinHandle<()>)> {
    let signing = match &cfg.mavlink.signing {
        Some(s) => Some(Arc::new(
            s.signing_data().map_err(|e| anyhow::anyhow!("{e}"))?,
        )),
        None => None,
    };
    let link_tap = recorder
        .is_enabled()
        .then(|| Arc::new(LinkTap::new(recorder.clone(), time_base)) as Arc<dyn FrameTap>);
    let (link, link_future) = link_task(
        LinkTaskConfig {
            url,
            protocol: ProtocolConfig {
                system_id: cfg.mavlink.system_id,
                component_id: cfg.mavlink.component_id,
                heartbeat_period_us: (1e6 / cfg.mavlink.heartbeat_hz) as u64,
                stream_interval_us: (1e6 / cfg.mavlink.stream_hz) as u64,
                bind_window_us: crate::link::protocol::BIND_WINDOW_US,
            },
            reconnect_max: Duration::from_secs_f64(cfg.mavlink.reconnect_max_s),
            signing,
            tap: link_tap,
        },
        clock.clone(),
        shutdown.clone(),
    );
    Ok((link, tokio::spawn(link_future)))
}

/// The orderly end: the last state written, the tasks stopped, the link
/// task joined (every frame it sent is then in the recorder's queue), the
/// web thread joined, and the recorder flushed and closed last.
async fn shut_down(
    mut edges: Edges,
    bridge: &Bridge,
    sensors: Sensors,
    link: crate::link::task::LinkHandle,
    link_join: tokio::task::JoinHandle<()>,
    web_thread: Option<std::thread::JoinHandle<()>>,
) -> anyhow::Result<()> {
    // The last state, written before the process ends.
    if let (Some(p), false) = (edges.cfg.state_file.clone(), bridge.resume_pending()) {
        let s = state::Loaded {
            calibration: edges.calibration,
            nav: bridge.persisted_nav(),
        };
        drop(edges.state_tx.take());
        if let Err(e) = tokio::task::spawn_blocking(move || state::save(&p, &s)).await? {
            tracing::error!(error = %e, "cannot write the state file");
        }
    }
    drop(sensors.rx);
    for (_, s) in sensors.handles {
        s.task.abort();
    }
    drop(link);
    let _ = tokio::time::timeout(Duration::from_secs(2), link_join).await;
    if let Some(t) = web_thread {
        let join = tokio::task::spawn_blocking(move || t.join());
        let _ = tokio::time::timeout(Duration::from_secs(2), join).await;
    }
    for h in edges.dive_writes.drain(..) {
        let _ = tokio::time::timeout(Duration::from_secs(5), h).await;
    }
    // The link task is done: every frame it sent is in the queue. Close last.
    match edges.recorder.flush_and_close().await {
        Ok(s) => tracing::info!(
            records = s.writer.records,
            files = s.writer.files_opened,
            dropped = s.dropped,
            "flight recorder closed"
        ),
        Err(e) => tracing::error!(error = %e, "flight recorder: cannot close the log"),
    }
    Ok(())
}

/// Run the bridge until `shutdown` turns true.
///
/// Long by design: the setup in order (each step a function above) and the one select loop whose arms share the bridge, the edges and the action buffer.
pub async fn run(cfg: Config, mut shutdown: watch::Receiver<bool>) -> anyhow::Result<BridgeStats> {
    let url = cfg
        .validate(true)
        .map_err(|(k, r)| anyhow::anyhow!("{k}: {r}"))?;
    let start = Instant::now();
    let clock: Clock = Arc::new(move || start.elapsed().as_micros() as u64);
    // [web] bound first: a port in use stops reckon before anything starts.
    let web_server = bind_web(&cfg).await?;
    let persisted = load_persisted(&cfg);
    let mut bridge = Bridge::new(&BridgeConfig::from(&cfg), persisted.calibration)
        .map_err(|e| anyhow::anyhow!("{e}"))?;
    let (t_start, wall) = (clock(), host_unix_us());
    if let Some(u) = wall {
        bridge.seed_utc(UtcSample {
            time_us: t_start,
            unix_time_us: u,
        });
    }
    let mut actions = Vec::new();
    bridge.start(t_start, wall, persisted.nav, &mut actions);
    // Flight recorder: taps on the link task's frames and on the samples
    // and log records here; nothing waits for it.
    let recorder =
        Recorder::spawn(cfg.recorder.clone()).map_err(|e| anyhow::anyhow!("recorder: {e}"))?;
    let time_base = TimeBase::from_wall_clock(clock());
    if recorder.is_enabled() {
        tracing::info!(dir = %cfg.recorder.dir.display(), unix_offset_us = time_base.unix_offset_us, "flight recorder on");
    }
    let (mut link, link_join) = start_link(&cfg, url, &clock, &recorder, time_base, &shutdown)?;
    let mut sensors = start_sensors(&cfg, &clock, &recorder, time_base)?;
    let tap = Tap::new(
        recorder.clone(),
        time_base,
        cfg.mavlink.system_id,
        PROVISIONAL_SYSTEM_ID,
        cfg.mavlink.component_id,
    );
    let mut edges = Edges {
        state_tx: cfg.state_file.clone().map(spawn_state_writer),
        calibration: persisted.calibration,
        cfg,
        clock: clock.clone(),
        recorder,
        board: None,
        web_tx: None,
        tap,
        outgoing: link.outgoing.clone(),
        dropped: 0,
        time_base,
        smoother: SmootherConfig::from_nav(bridge.navigator().config()),
        dive_writes: Vec::new(),
        link_counters: link.counters.clone(),
        link_logged: LinkStats::default(),
    };
    // Dive files go beside the tlogs; without the recorder there are none
    // (the replay of a log could not reproduce them).
    if edges.recorder.is_enabled() {
        bridge.collect_dives(true);
    } else {
        tracing::info!("flight recorder off: no smoothed dive files");
    }
    let web_thread = match web_server {
        Some(server) => Some(start_web(server, &mut edges, &mut bridge, &shutdown)?),
        None => None,
    };
    edges.act(&mut actions, &mut bridge.stats);
    // The outputs' own clock: the loop sleeps until the bridge's next
    // output deadline (host µs on `clock`), whatever the DVL does; a late
    // wake-up sends each due output once (the schedule never bursts).
    let deadline =
        |due_us: u64| tokio::time::Instant::from_std(start + Duration::from_micros(due_us));
    let mut next_output_us = bridge.next_output_due_us();
    let mut status = tokio::time::interval(Duration::from_secs(1));
    status.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
    let mut ticks = 0u32;
    loop {
        tokio::select! {
            biased;
            _ = shutdown.changed() => break,
            d = sensors.rx.recv() => match d {
                Some(d) => {
                    edges.sensor(&d);
                    bridge.on_sensor(d, &mut actions);
                }
                None if *shutdown.borrow() => break,
                None => anyhow::bail!("all sensor tasks ended"),
            },
            ev = link.events.recv() => match ev {
                Some(ev) => {
                    edges.link_event(&ev);
                    bridge.on_link(ev, &mut actions)
                }
                // The link task also watches `shutdown` and may end first.
                None if *shutdown.borrow() => break,
                None => anyhow::bail!("the MAVLink link task ended"),
            },
            _ = tokio::time::sleep_until(deadline(next_output_us.unwrap_or(0))), if next_output_us.is_some() => {
                bridge.on_output_tick(clock(), &mut actions);
            }
            _ = status.tick() => {
                bridge.on_status_tick(&mut actions);
                for (name, s) in &sensors.handles {
                    let state = s.health.borrow().state;
                    bridge.on_port_state(name, state, &mut actions);
                }
                bridge.on_recorder_dropped(edges.recorder.dropped(), &mut actions);
                ticks = ticks.wrapping_add(1);
                let link_stats = edges.link_stats(ticks);
                edges.publish(&sensors, link_stats);
                // Until a resume is decided the file keeps what it had.
                if !bridge.resume_pending() {
                    edges.persist(bridge.persisted_nav());
                }
            }
        }
        edges.observe(&mut bridge);
        edges.act(&mut actions, &mut bridge.stats);
        edges.dives(&mut bridge);
        next_output_us = bridge.next_output_due_us();
    }
    let a = bridge.stats.announce;
    tracing::info!(
        statustext_sent = a.statustext_sent,
        statustext_held_back = a.statustext_held_back,
        episodes = a.episodes.total(),
        episodes_by_kind = %serde_json::to_string(&a.episodes).unwrap_or_default(),
        "announcements: {} STATUSTEXT sent, {} held back by the rate limit, {} episodes",
        a.statustext_sent,
        a.statustext_held_back,
        a.episodes.total()
    );
    tracing::info!(stats = ?bridge.stats, link = ?link.counters.read(), "shutting down");
    shut_down(edges, &bridge, sensors, link, link_join, web_thread).await?;
    Ok(bridge.stats)
}
