//! A simulated autopilot endpoint for loopback runs and tests.
//!
//! Binds an ephemeral port on 127.0.0.1 (UDP or TCP), talks MAVLink 2 like
//! ArduSub (or PX4), fed from a [`Truth`] source, and records every frame
//! reckon sends it (typed and as raw bytes, for scoring and for pymavlink).
//!
//! ArduSub flavour: HEARTBEAT type SUBMARINE / autopilot ARDUPILOTMEGA;
//! GPS_RAW_INT with a 3D fix only at the surface; GLOBAL_POSITION_INT with
//! the depth in relative_alt; SCALED_PRESSURE2; SYSTEM_TIME; ATTITUDE;
//! answers COMMAND_LONG SET_MESSAGE_INTERVAL with COMMAND_ACK and applies the
//! interval; takes SET_GPS_GLOBAL_ORIGIN once per boot and then streams
//! GPS_GLOBAL_ORIGIN; echoes a GPS_INPUT with gps_id 1 back as GPS2_RAW (as
//! ArduPilot does), so tests can check it is not taken as truth; and picks
//! its primary GPS between its own receiver (GPS1) and reckon's GPS_INPUT
//! (GPS2) by ArduPilot's rule ([`crate::sim::gps_primary`], with the
//! `GPS_AUTO_SWITCH` / `GPS_PRIMARY` given by [`SimAutopilot::set_param`],
//! else ArduPilot's defaults 1 / 0): [`SimAutopilot::gps_primary`] and
//! [`SimAutopilot::gps_primary_switches`] say which and when.
//! PX4 flavour: HEARTBEAT autopilot PX4, GPS_INPUT is ignored (recorded only),
//! TIMESYNC requests (tc1 = 0) once a second; every ODOMETRY goes through
//! EKF2's external-vision rules ([`crate::sim::px4_ev`]).

mod engine;
pub mod sub_model;

use crate::link::dialect::{apm, AnyMessage};
use crate::link::framing::FrameBuffer;
use crate::sim::gps_primary::{GpsInstance, GpsSelector, Primary};
use engine::Engine;
use mavlink::{MavHeader, Message};
use std::net::SocketAddr;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};
use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio::sync::{watch, Notify};

/// The vehicle's true state at one instant.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TruthState {
    pub lat_deg: f64,
    pub lon_deg: f64,
    /// m, positive down; ≤ `surface_depth_m` counts as surfaced (GPS fix).
    pub depth_m: f64,
    pub heading_deg: f64,
    pub roll_deg: f64,
    pub pitch_deg: f64,
    /// UTC (µs since the Unix epoch).
    pub unix_time_us: u64,
}

/// Where the truth comes from: anything giving the state at a time (s since start).
pub trait Truth: Send + 'static {
    fn state(&mut self, t_s: f64) -> TruthState;
}

impl<F: FnMut(f64) -> TruthState + Send + 'static> Truth for F {
    fn state(&mut self, t_s: f64) -> TruthState {
        self(t_s)
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Flavour {
    ArduSub,
    Px4,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SimTransport {
    /// Reckon connects with `udpout:`.
    Udp,
    /// Reckon connects with `tcpout:`.
    Tcp,
}

#[derive(Debug, Clone)]
pub struct SimAutopilotConfig {
    pub flavour: Flavour,
    pub transport: SimTransport,
    pub system_id: u8,
    /// Default stream interval until reckon asks for another (s).
    pub default_interval_s: f64,
    /// At or above this depth the GPS has a fix (m).
    pub surface_depth_m: f64,
    pub surface_pressure_hpa: f64,
    pub water_density_kg_m3: f64,
    /// Altitude of the water surface above mean sea level (m): GPS_RAW_INT
    /// `alt` at the surface, GLOBAL_POSITION_INT `alt` = this − depth.
    pub site_alt_msl_m: f64,
    /// Satellites the vehicle's GPS reports with its 3D fix (GPS_RAW_INT
    /// and the primary-GPS selection).
    pub gps_satellites: u8,
    /// SITL mode (ArduSub flavour): stands in for an ArduSub SITL to
    /// `reckon sim --live --truth-from`. The vehicle ([`sub_model`]) starts
    /// where the truth is at time 0 and is then flown by MANUAL_CONTROL
    /// (armed, ALT_HOLD); SIM_STATE is served (on SET_MESSAGE_INTERVAL);
    /// the parameters start as a wiped SITL's
    /// ([`sub_model::SITL_DEFAULT_PARAMS`]); GPS1 has a fix whenever
    /// `SIM_GPS1_ENABLE` is 1, at any depth as the SITL's does, of type 6
    /// (RTK) with `SIM_GPS1_TYPE` 1 (u-blox) and 3 with 5 (NMEA).
    pub sitl: bool,
}

impl Default for SimAutopilotConfig {
    fn default() -> Self {
        SimAutopilotConfig {
            flavour: Flavour::ArduSub,
            transport: SimTransport::Udp,
            system_id: 1,
            default_interval_s: 0.2,
            surface_depth_m: 0.3,
            surface_pressure_hpa: 1013.25,
            water_density_kg_m3: 1025.0,
            site_alt_msl_m: 0.0,
            gps_satellites: 12,
            sitl: false,
        }
    }
}

/// One frame reckon sent.
#[derive(Debug, Clone)]
pub struct Received {
    /// Seconds since the simulated autopilot started.
    pub time_s: f64,
    pub header: MavHeader,
    pub msg: AnyMessage,
}

impl Received {
    pub fn msg_id(&self) -> u32 {
        self.msg.message_id()
    }
}

#[derive(Default)]
struct Shared {
    received: Vec<Received>,
    raw: Vec<u8>,
    reboot_requested: bool,
    /// SET_GPS_GLOBAL_ORIGIN accepted in the current boot.
    origin: Option<apm::GPS_GLOBAL_ORIGIN_DATA>,
    origin_attempts_refused: u32,
    /// Parameters answered to PARAM_REQUEST_READ (see [`SimAutopilot::set_param`]).
    params: Vec<(String, f32)>,
    faults: Faults,
    /// PX4 flavour: what EKF2's external-vision rules made of each ODOMETRY.
    px4_ev: crate::sim::px4_ev::Px4Ev,
    /// SITL mode: a copy of the vehicle at the last tick.
    sitl_vehicle: Option<sub_model::SubModel>,
}

/// ArduSub flavour: the primary-GPS selection, GPS2 (reckon's GPS_INPUT,
/// gps_id 1) as AP_GPS holds it, and every switch (seconds since start, new
/// primary). A lock of its own (taken after `Shared`'s, never before), so
/// [`SimAutopilot::gps_primary_switches`] works inside a
/// [`SimAutopilot::wait_for`] predicate.
#[derive(Default)]
struct GpsSelection {
    select: GpsSelector,
    gps2: GpsInstance,
    switches: Vec<(f64, Primary)>,
}

fn lock_gps(m: &Mutex<GpsSelection>) -> std::sync::MutexGuard<'_, GpsSelection> {
    m.lock().unwrap_or_else(|p| p.into_inner())
}

/// Field faults the tests inject (see [`SimAutopilot::set_gps_fault`],
/// [`SimAutopilot::set_storm`], [`SimAutopilot::drop_connection`]).
#[derive(Default)]
struct Faults {
    /// Added to the true position in GPS_RAW_INT (north, east; m).
    gps_offset_ne_m: (f64, f64),
    /// GPS_RAW_INT reports no fix even at the surface.
    gps_no_fix: bool,
    /// The next this many GPS_RAW_INT are offset by `glitch_ne_m`.
    glitch_fixes_left: u32,
    glitch_ne_m: (f64, f64),
    /// Frames sent to reckon at this rate (per second), cycling through `storm`.
    storm_per_s: f64,
    storm: Vec<Vec<u8>>,
    storm_sent: u64,
    /// Close the current TCP connection (the listener stays).
    drop_connection: bool,
}

/// A running simulated autopilot. Dropping it stops it.
pub struct SimAutopilot {
    addr: SocketAddr,
    transport: SimTransport,
    flavour: Flavour,
    shared: Arc<Mutex<Shared>>,
    gps: Arc<Mutex<GpsSelection>>,
    notify: Arc<Notify>,
    stop: watch::Sender<bool>,
    start: Instant,
}

impl Drop for SimAutopilot {
    fn drop(&mut self) {
        let _ = self.stop.send(true);
    }
}

fn lock(m: &Mutex<Shared>) -> std::sync::MutexGuard<'_, Shared> {
    m.lock().unwrap_or_else(|p| p.into_inner())
}

impl SimAutopilot {
    /// Bind `127.0.0.1:0` and start serving (needs a tokio runtime).
    pub async fn start(
        cfg: SimAutopilotConfig,
        truth: impl Truth,
    ) -> std::io::Result<SimAutopilot> {
        Self::start_at(cfg, truth, "127.0.0.1:0".parse().expect("address")).await
    }

    /// [`SimAutopilot::start`] on a given address: a new autopilot on the
    /// port a stopped one used (the link-loss tests).
    pub async fn start_at(
        cfg: SimAutopilotConfig,
        truth: impl Truth,
        bind: SocketAddr,
    ) -> std::io::Result<SimAutopilot> {
        let io = match cfg.transport {
            SimTransport::Udp => Io::Udp(tokio::net::UdpSocket::bind(bind).await?, None),
            SimTransport::Tcp => Io::TcpListening(tokio::net::TcpListener::bind(bind).await?),
        };
        Self::serve(cfg, truth, io)
    }

    /// [`SimAutopilot::start`] (TCP) on a listener the caller made: a test
    /// binds a socket, lets connections to it be refused, then listens.
    pub fn start_on(
        cfg: SimAutopilotConfig,
        truth: impl Truth,
        listener: tokio::net::TcpListener,
    ) -> std::io::Result<SimAutopilot> {
        let cfg = SimAutopilotConfig {
            transport: SimTransport::Tcp,
            ..cfg
        };
        Self::serve(cfg, truth, Io::TcpListening(listener))
    }

    fn serve(cfg: SimAutopilotConfig, truth: impl Truth, io: Io) -> std::io::Result<SimAutopilot> {
        let mut shared = Shared::default();
        if cfg.sitl {
            shared.params = sub_model::SITL_DEFAULT_PARAMS
                .iter()
                .map(|(n, v)| (n.to_string(), *v))
                .collect();
        }
        let shared = Arc::new(Mutex::new(shared));
        let notify = Arc::new(Notify::new());
        let (stop, stop_rx) = watch::channel(false);
        let start = Instant::now();
        let addr = match &io {
            Io::Udp(s, _) => s.local_addr()?,
            Io::TcpListening(l) => l.local_addr()?,
        };
        let gps = Arc::new(Mutex::new(GpsSelection::default()));
        let engine = Engine::new(cfg.clone(), Box::new(truth), start, gps.clone());
        tokio::spawn(run(io, engine, shared.clone(), notify.clone(), stop_rx));
        Ok(SimAutopilot {
            addr,
            transport: cfg.transport,
            flavour: cfg.flavour,
            shared,
            gps,
            notify,
            stop,
            start,
        })
    }

    pub fn addr(&self) -> SocketAddr {
        self.addr
    }

    /// The `[mavlink] url` reckon should use to reach this autopilot.
    pub fn url(&self) -> String {
        match self.transport {
            SimTransport::Udp => format!("udpout:{}", self.addr),
            SimTransport::Tcp => format!("tcpout:{}", self.addr),
        }
    }

    /// Give the autopilot a parameter: PARAM_REQUEST_READ for it (by name)
    /// is answered with PARAM_VALUE; unknown names get no answer, as
    /// ArduPilot and PX4 do.
    pub fn set_param(&self, name: &str, value: f32) {
        let mut g = lock(&self.shared);
        match g.params.iter_mut().find(|(n, _)| n == name) {
            Some(p) => p.1 = value,
            None => g.params.push((name.to_string(), value)),
        }
    }

    /// The value of a parameter now (as set, or by PARAM_SET).
    pub fn param(&self, name: &str) -> Option<f32> {
        lock(&self.shared)
            .params
            .iter()
            .find(|(n, _)| n == name)
            .map(|(_, v)| *v)
    }

    /// SITL mode: the vehicle now (`None` before its first tick, or not in SITL mode).
    pub fn sitl_vehicle(&self) -> Option<sub_model::SubModel> {
        lock(&self.shared).sitl_vehicle
    }

    /// Seconds since start (the truth's time base).
    pub fn elapsed_s(&self) -> f64 {
        self.start.elapsed().as_secs_f64()
    }

    /// Every frame received so far.
    pub fn received(&self) -> Vec<Received> {
        lock(&self.shared).received.clone()
    }

    /// Frames and exact bytes received so far, consistent with each other
    /// (taken under one lock; bytes of a partial TCP frame aside).
    pub fn snapshot(&self) -> (Vec<Received>, Vec<u8>) {
        let g = lock(&self.shared);
        (g.received.clone(), g.raw.clone())
    }

    /// The exact bytes received so far (MAVLink frames back to back).
    pub fn raw_bytes(&self) -> Vec<u8> {
        lock(&self.shared).raw.clone()
    }

    /// Simulate a reboot: time_boot_ms restarts from 0, the EKF origin is forgotten.
    pub fn reboot(&self) {
        lock(&self.shared).reboot_requested = true;
    }

    /// The EKF origin set by SET_GPS_GLOBAL_ORIGIN in this boot, if any.
    pub fn ekf_origin(&self) -> Option<apm::GPS_GLOBAL_ORIGIN_DATA> {
        lock(&self.shared).origin.clone()
    }

    /// PX4 flavour: the EKF2 external-vision verdicts on every ODOMETRY so far
    /// (position fused, resets, unannounced jumps; see [`crate::sim::px4_ev`]).
    pub fn px4_ev_counts(&self) -> crate::sim::px4_ev::EvCounts {
        lock(&self.shared).px4_ev.counts
    }

    /// ArduSub flavour: the GPS the autopilot navigates on now (GPS1 from
    /// boot, as ArduPilot starts; `None` for PX4).
    pub fn gps_primary(&self) -> Option<Primary> {
        let g = lock_gps(&self.gps);
        (self.flavour == Flavour::ArduSub).then(|| g.select.primary())
    }

    /// ArduSub flavour: every change of primary GPS so far (seconds since
    /// start, the new primary), in order.
    pub fn gps_primary_switches(&self) -> Vec<(f64, Primary)> {
        lock_gps(&self.gps).switches.clone()
    }

    /// SET_GPS_GLOBAL_ORIGIN refused because the origin was already set this boot.
    pub fn origin_attempts_refused(&self) -> u32 {
        lock(&self.shared).origin_attempts_refused
    }

    // --- Fault hooks (tests/faults.rs) ---

    /// GPS glitches: offset the reported fix by (north, east) metres, and/or
    /// report no fix even at the surface.
    pub fn set_gps_fault(&self, offset_ne_m: (f64, f64), no_fix: bool) {
        let mut g = lock(&self.shared);
        g.faults.gps_offset_ne_m = offset_ne_m;
        g.faults.gps_no_fix = no_fix;
    }

    /// A short GPS glitch: the next `fixes` GPS_RAW_INT are offset by
    /// (north, east) metres, then the fix is true again.
    pub fn gps_glitch(&self, offset_ne_m: (f64, f64), fixes: u32) {
        let mut g = lock(&self.shared);
        g.faults.glitch_ne_m = offset_ne_m;
        g.faults.glitch_fixes_left = fixes;
    }

    /// GPS_RAW_INT sent with a glitch offset so far (see [`Self::gps_glitch`]).
    pub fn glitch_fixes_left(&self) -> u32 {
        lock(&self.shared).faults.glitch_fixes_left
    }

    /// A message storm: send `frames` (complete MAVLink frames, cycled) to
    /// reckon at `per_s` frames a second besides the normal streams; 0 stops.
    pub fn set_storm(&self, per_s: f64, frames: Vec<Vec<u8>>) {
        let mut g = lock(&self.shared);
        g.faults.storm_per_s = per_s;
        g.faults.storm = frames;
    }

    /// Storm frames sent so far.
    pub fn storm_sent(&self) -> u64 {
        lock(&self.shared).faults.storm_sent
    }

    /// TCP: close the current connection (reckon must reconnect).
    pub fn drop_connection(&self) {
        lock(&self.shared).faults.drop_connection = true;
    }

    /// Wait until `pred` holds over everything received, or time out.
    pub async fn wait_for<F>(
        &self,
        timeout: Duration,
        mut pred: F,
    ) -> Result<Vec<Received>, Vec<Received>>
    where
        F: FnMut(&[Received]) -> bool,
    {
        let deadline = tokio::time::Instant::now() + timeout;
        loop {
            let notified = self.notify.notified();
            {
                let g = lock(&self.shared);
                if pred(&g.received) {
                    return Ok(g.received.clone());
                }
            }
            if tokio::time::timeout_at(deadline, notified).await.is_err() {
                return Err(self.received());
            }
        }
    }
}

enum Io {
    Udp(tokio::net::UdpSocket, Option<SocketAddr>),
    TcpListening(tokio::net::TcpListener),
}

async fn run(
    io: Io,
    mut engine: Engine,
    shared: Arc<Mutex<Shared>>,
    notify: Arc<Notify>,
    mut stop: watch::Receiver<bool>,
) {
    let mut tick = tokio::time::interval(Duration::from_millis(10));
    let mut buf = vec![0u8; 65536];
    match io {
        Io::Udp(sock, mut peer) => loop {
            tokio::select! {
                _ = stop.changed() => return,
                _ = tick.tick() => {
                    if let Some(p) = peer {
                        for f in engine.due(&shared) {
                            let _ = sock.send_to(&f, p).await;
                        }
                    }
                }
                r = sock.recv_from(&mut buf) => {
                    let Ok((n, from)) = r else { continue };
                    peer = Some(from);
                    let frames = crate::link::framing::frames_in(&buf[..n], None);
                    for f in engine.handle_chunk(&buf[..n], frames, &shared) {
                        let _ = sock.send_to(&f, from).await;
                    }
                    notify.notify_waiters();
                }
            }
        },
        Io::TcpListening(listener) => loop {
            let stream = tokio::select! {
                _ = stop.changed() => return,
                r = listener.accept() => match r { Ok((s, _)) => s, Err(_) => continue },
            };
            let (mut rd, mut wr) = stream.into_split();
            let mut frames = FrameBuffer::new();
            loop {
                tokio::select! {
                    _ = stop.changed() => return,
                    _ = tick.tick() => {
                        if engine.take_drop(&shared) { break; }
                        let mut failed = false;
                        for f in engine.due(&shared) {
                            failed |= wr.write_all(&f).await.is_err();
                        }
                        if failed { break; }
                    }
                    r = rd.read(&mut buf) => {
                        let n = match r { Ok(0) | Err(_) => break, Ok(n) => n };
                        let done = frames.push(&buf[..n]);
                        for f in engine.handle_chunk(&buf[..n], done, &shared) {
                            let _ = wr.write_all(&f).await;
                        }
                        notify.notify_waiters();
                    }
                }
            }
        },
    }
}

/// Count of received messages with this id.
pub fn count(received: &[Received], msg_id: u32) -> usize {
    received
        .iter()
        .filter(|r| r.msg.message_id() == msg_id)
        .count()
}
