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

use crate::link::dialect::apm::{self, MavMessage};
use crate::link::dialect::{encode_v2, AnyMessage};
use crate::link::framing::FrameBuffer;
use crate::sim::gps_primary::{GpsInstance, GpsSelector, Primary};
use mavlink::{MavHeader, Message};
use std::collections::HashMap;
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

const MSG_HEARTBEAT: u32 = 0;
const MSG_SYSTEM_TIME: u32 = 2;
const MSG_GPS_RAW_INT: u32 = 24;
const MSG_ATTITUDE: u32 = 30;
const MSG_GLOBAL_POSITION_INT: u32 = 33;
const MSG_GPS_GLOBAL_ORIGIN: u32 = 49;
const MSG_SCALED_PRESSURE2: u32 = 137;
const MSG_TIMESYNC: u32 = 111;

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
        let shared = Arc::new(Mutex::new(Shared::default()));
        let notify = Arc::new(Notify::new());
        let (stop, stop_rx) = watch::channel(false);
        let start = Instant::now();
        let (addr, io) = match cfg.transport {
            SimTransport::Udp => {
                let s = tokio::net::UdpSocket::bind(bind).await?;
                (s.local_addr()?, Io::Udp(s, None))
            }
            SimTransport::Tcp => {
                let l = tokio::net::TcpListener::bind(bind).await?;
                (l.local_addr()?, Io::TcpListening(l))
            }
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

/// The autopilot's behaviour, independent of the socket.
struct Engine {
    cfg: SimAutopilotConfig,
    truth: Box<dyn Truth>,
    start: Instant,
    boot_start: Instant,
    seq: u8,
    interval_s: HashMap<u32, f64>,
    next_due_s: HashMap<u32, f64>,
    storm_since_s: Option<f64>,
    storm_done: u64,
    gps: Arc<Mutex<GpsSelection>>,
}

impl Engine {
    fn new(
        cfg: SimAutopilotConfig,
        truth: Box<dyn Truth>,
        start: Instant,
        gps: Arc<Mutex<GpsSelection>>,
    ) -> Self {
        let mut interval_s = HashMap::new();
        interval_s.insert(MSG_HEARTBEAT, 1.0);
        for id in [
            MSG_SYSTEM_TIME,
            MSG_GPS_RAW_INT,
            MSG_ATTITUDE,
            MSG_GLOBAL_POSITION_INT,
            MSG_SCALED_PRESSURE2,
        ] {
            interval_s.insert(id, cfg.default_interval_s);
        }
        interval_s.insert(MSG_GPS_GLOBAL_ORIGIN, 1.0);
        if cfg.flavour == Flavour::Px4 {
            // PX4 asks companions for TIMESYNC (tc1 = 0) about once a second.
            interval_s.insert(MSG_TIMESYNC, 1.0);
        }
        Engine {
            cfg,
            truth,
            start,
            boot_start: start,
            seq: 0,
            interval_s,
            next_due_s: HashMap::new(),
            storm_since_s: None,
            storm_done: 0,
            gps,
        }
    }

    fn frame(&mut self, msg: MavMessage) -> Vec<u8> {
        let h = MavHeader {
            system_id: self.cfg.system_id as u32,
            component_id: 1,
            sequence: self.seq,
        };
        self.seq = self.seq.wrapping_add(1);
        encode_v2(h, &AnyMessage::Apm(msg))
    }

    fn boot_ms(&self) -> u32 {
        self.boot_start.elapsed().as_millis() as u32
    }

    fn message(
        &mut self,
        id: u32,
        s: &TruthState,
        origin: Option<apm::GPS_GLOBAL_ORIGIN_DATA>,
        gps_fault: ((f64, f64), bool),
    ) -> Option<MavMessage> {
        let boot_ms = self.boot_ms();
        let surfaced = s.depth_m <= self.cfg.surface_depth_m;
        let ((off_n, off_e), no_fix) = gps_fault;
        let gps_fix = surfaced && !no_fix;
        let (gps_lat, gps_lon) = if off_n != 0.0 || off_e != 0.0 {
            let e = crate::geo::EllipsoidName::Wgs84.ellipsoid();
            let p = crate::geo::GeoPoint::from_degrees(s.lat_deg, s.lon_deg);
            let q = e.direct(p, off_e.atan2(off_n).to_degrees(), off_n.hypot(off_e));
            (q.lat_deg(), q.lon_deg())
        } else {
            (s.lat_deg, s.lon_deg)
        };
        let e7 = |d: f64| (d * 1e7).round() as i32;
        Some(match id {
            MSG_HEARTBEAT => MavMessage::HEARTBEAT(apm::HEARTBEAT_DATA {
                custom_mode: 19, // ArduSub MANUAL
                mavtype: apm::MavType::MAV_TYPE_SUBMARINE,
                autopilot: match self.cfg.flavour {
                    Flavour::ArduSub => apm::MavAutopilot::MAV_AUTOPILOT_ARDUPILOTMEGA,
                    Flavour::Px4 => apm::MavAutopilot::MAV_AUTOPILOT_PX4,
                },
                base_mode: apm::MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
                system_status: apm::MavState::MAV_STATE_ACTIVE,
                mavlink_version: 3,
            }),
            MSG_SYSTEM_TIME => MavMessage::SYSTEM_TIME(apm::SYSTEM_TIME_DATA {
                time_unix_usec: s.unix_time_us,
                time_boot_ms: boot_ms,
            }),
            MSG_GPS_RAW_INT => MavMessage::GPS_RAW_INT(apm::GPS_RAW_INT_DATA {
                time_usec: s.unix_time_us,
                lat: if gps_fix { e7(gps_lat) } else { 0 },
                lon: if gps_fix { e7(gps_lon) } else { 0 },
                alt: if gps_fix {
                    (self.cfg.site_alt_msl_m * 1000.0).round() as i32
                } else {
                    0
                },
                eph: if gps_fix { 80 } else { u16::MAX },
                epv: u16::MAX,
                vel: 0,
                cog: 0,
                fix_type: if gps_fix {
                    apm::GpsFixType::GPS_FIX_TYPE_3D_FIX
                } else {
                    apm::GpsFixType::GPS_FIX_TYPE_NO_FIX
                },
                satellites_visible: if gps_fix { self.cfg.gps_satellites } else { 0 },
                h_acc: if gps_fix { 800 } else { 0 },
                ..Default::default()
            }),
            MSG_ATTITUDE => MavMessage::ATTITUDE(apm::ATTITUDE_DATA {
                time_boot_ms: boot_ms,
                roll: s.roll_deg.to_radians() as f32,
                pitch: s.pitch_deg.to_radians() as f32,
                yaw: crate::geo::wrap_pi(s.heading_deg.to_radians()) as f32,
                ..Default::default()
            }),
            MSG_GLOBAL_POSITION_INT => {
                MavMessage::GLOBAL_POSITION_INT(apm::GLOBAL_POSITION_INT_DATA {
                    time_boot_ms: boot_ms,
                    lat: e7(s.lat_deg),
                    lon: e7(s.lon_deg),
                    alt: ((self.cfg.site_alt_msl_m - s.depth_m) * 1000.0) as i32,
                    relative_alt: (-s.depth_m * 1000.0) as i32,
                    hdg: (crate::geo::wrap_360(s.heading_deg) * 100.0) as u16,
                    ..Default::default()
                })
            }
            MSG_SCALED_PRESSURE2 => MavMessage::SCALED_PRESSURE2(apm::SCALED_PRESSURE2_DATA {
                time_boot_ms: boot_ms,
                press_abs: (self.cfg.surface_pressure_hpa
                    + self.cfg.water_density_kg_m3
                        * crate::link::inbound::G0_M_S2
                        * s.depth_m.max(0.0)
                        / 100.0) as f32,
                press_diff: 0.0,
                temperature: 1500,
                temperature_press_diff: 0,
            }),
            MSG_GPS_GLOBAL_ORIGIN => MavMessage::GPS_GLOBAL_ORIGIN(origin?),
            MSG_TIMESYNC => MavMessage::TIMESYNC(apm::TIMESYNC_DATA {
                tc1: 0,
                ts1: self.boot_start.elapsed().as_nanos() as i64,
                target_system: 0,
                target_component: 0,
            }),
            _ => return None,
        })
    }

    /// Streams due now.
    fn due(&mut self, shared: &Mutex<Shared>) -> Vec<Vec<u8>> {
        let now_s = self.start.elapsed().as_secs_f64();
        let (origin, gps_fault) = {
            let mut g = lock(shared);
            if g.reboot_requested {
                g.reboot_requested = false;
                g.origin = None;
                let mut sel = lock_gps(&self.gps);
                sel.select = GpsSelector::default();
                sel.gps2 = GpsInstance::default();
                self.boot_start = Instant::now();
            }
            let f = &g.faults;
            let offset = if f.glitch_fixes_left > 0 {
                f.glitch_ne_m
            } else {
                f.gps_offset_ne_m
            };
            (g.origin.clone(), (offset, f.gps_no_fix))
        };
        let s = self.truth.state(now_s);
        if self.cfg.flavour == Flavour::ArduSub {
            self.select_gps(shared, now_s, &s, gps_fault.1);
        }
        let mut ids: Vec<u32> = self.interval_s.keys().copied().collect();
        ids.sort_unstable();
        let mut out = Vec::new();
        for id in ids {
            let iv = self.interval_s[&id];
            if iv <= 0.0 {
                continue;
            }
            let due = self.next_due_s.get(&id).copied().unwrap_or(0.0);
            if now_s >= due {
                self.next_due_s.insert(id, now_s + iv);
                if let Some(m) = self.message(id, &s, origin.clone(), gps_fault) {
                    out.push(self.frame(m));
                    if id == MSG_GPS_RAW_INT {
                        let mut g = lock(shared);
                        g.faults.glitch_fixes_left = g.faults.glitch_fixes_left.saturating_sub(1);
                    }
                }
            }
        }
        out.extend(self.storm(shared, now_s));
        out
    }

    /// ArduPilot's `update_primary` at this tick: GPS1 is the simulated
    /// receiver (3D fix with `gps_satellites` at the surface, else no fix),
    /// GPS2 reckon's last GPS_INPUT.
    fn select_gps(&mut self, shared: &Mutex<Shared>, now_s: f64, s: &TruthState, no_fix: bool) {
        let boot_ms = self.boot_ms() as u64;
        let fix = s.depth_m <= self.cfg.surface_depth_m && !no_fix;
        let gps1 = GpsInstance {
            fix_type: if fix { 3 } else { 1 },
            satellites: if fix { self.cfg.gps_satellites } else { 0 },
            h_acc_m: fix.then_some(0.8),
            last_ms: Some(boot_ms),
        };
        let (auto_switch, primary) = {
            let g = lock(shared);
            let param = |name: &str, default: i32| {
                g.params
                    .iter()
                    .find(|(n, _)| n == name)
                    .map_or(default, |(_, v)| v.round() as i32)
            };
            (param("GPS_AUTO_SWITCH", 1), param("GPS_PRIMARY", 0))
        };
        let mut sel = lock_gps(&self.gps);
        let gps2 = sel.gps2;
        let before = sel.select.primary();
        let after = sel
            .select
            .update(boot_ms, auto_switch, primary, [gps1, gps2]);
        if after != before {
            sel.switches.push((now_s, after));
        }
    }

    /// Storm frames due now (fault hook).
    fn storm(&mut self, shared: &Mutex<Shared>, now_s: f64) -> Vec<Vec<u8>> {
        let mut g = lock(shared);
        let f = &mut g.faults;
        if f.storm_per_s <= 0.0 || f.storm.is_empty() {
            self.storm_since_s = None;
            self.storm_done = 0;
            return Vec::new();
        }
        let since = *self.storm_since_s.get_or_insert(now_s);
        let due = ((now_s - since) * f.storm_per_s) as u64;
        let n = due.saturating_sub(self.storm_done).min(10_000);
        let out: Vec<Vec<u8>> = (0..n)
            .map(|i| f.storm[((self.storm_done + i) % f.storm.len() as u64) as usize].clone())
            .collect();
        self.storm_done += n;
        f.storm_sent += n;
        out
    }

    /// The drop-connection fault, taken once.
    fn take_drop(&self, shared: &Mutex<Shared>) -> bool {
        std::mem::take(&mut lock(shared).faults.drop_connection)
    }

    /// Handle one frame from reckon; returns replies.
    fn handle(&mut self, header: MavHeader, msg: AnyMessage, g: &mut Shared) -> Vec<MavMessage> {
        let time_s = self.start.elapsed().as_secs_f64();
        let mut replies = Vec::new();
        if let AnyMessage::Apm(m) = &msg {
            match m {
                MavMessage::COMMAND_LONG(c) if c.target_system == self.cfg.system_id => {
                    let result = if c.command == apm::MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL {
                        let id = c.param1 as u32;
                        let iv = match c.param2 {
                            v if v < 0.0 => 0.0,
                            0.0 => self.cfg.default_interval_s,
                            v => v as f64 / 1e6,
                        };
                        self.interval_s.insert(id, iv);
                        self.next_due_s.remove(&id);
                        apm::MavResult::MAV_RESULT_ACCEPTED
                    } else {
                        apm::MavResult::MAV_RESULT_UNSUPPORTED
                    };
                    replies.push(MavMessage::COMMAND_ACK(apm::COMMAND_ACK_DATA {
                        command: c.command,
                        result,
                        target_system: header.system_id as u8,
                        target_component: header.component_id,
                        ..Default::default()
                    }));
                }
                #[allow(deprecated)]
                MavMessage::SET_GPS_GLOBAL_ORIGIN(o) if o.target_system == self.cfg.system_id => {
                    if g.origin.is_some() {
                        g.origin_attempts_refused += 1;
                    } else {
                        g.origin = Some(apm::GPS_GLOBAL_ORIGIN_DATA {
                            latitude: o.latitude,
                            longitude: o.longitude,
                            altitude: o.altitude,
                            time_usec: o.time_usec,
                        });
                        self.next_due_s.remove(&MSG_GPS_GLOBAL_ORIGIN);
                    }
                }
                MavMessage::ODOMETRY(o) if self.cfg.flavour == Flavour::Px4 => {
                    g.px4_ev.on_odometry(o);
                }
                MavMessage::PARAM_REQUEST_READ(r) if r.target_system == self.cfg.system_id => {
                    replies.extend(param_value(&g.params, r));
                }
                MavMessage::GPS_INPUT(gi)
                    if self.cfg.flavour == Flavour::ArduSub && gi.gps_id == 1 =>
                {
                    let no_h_acc = gi.ignore_flags.contains(
                        apm::GpsInputIgnoreFlags::GPS_INPUT_IGNORE_FLAG_HORIZONTAL_ACCURACY,
                    );
                    lock_gps(&self.gps).gps2 = GpsInstance {
                        fix_type: gi.fix_type as u8,
                        satellites: gi.satellites_visible,
                        h_acc_m: (!no_h_acc).then_some(gi.horiz_accuracy),
                        last_ms: Some(self.boot_ms() as u64),
                    };
                    replies.push(MavMessage::GPS2_RAW(apm::GPS2_RAW_DATA {
                        time_usec: gi.time_usec,
                        lat: gi.lat,
                        lon: gi.lon,
                        alt: (gi.alt * 1000.0) as i32,
                        eph: (gi.hdop * 100.0) as u16,
                        epv: u16::MAX,
                        fix_type: gi.fix_type,
                        satellites_visible: gi.satellites_visible,
                        h_acc: (gi.horiz_accuracy * 1000.0) as u32,
                        ..Default::default()
                    }));
                }
                _ => {}
            }
        }
        g.received.push(Received {
            time_s,
            header,
            msg,
        });
        replies
    }

    /// Record one chunk of bytes and handle the frames it completed, under one
    /// lock (so a snapshot never sees bytes without their frames); returns
    /// the reply frames.
    fn handle_chunk(
        &mut self,
        bytes: &[u8],
        frames: Vec<crate::link::framing::ReceivedFrame>,
        shared: &Mutex<Shared>,
    ) -> Vec<Vec<u8>> {
        let replies: Vec<MavMessage> = {
            let mut g = lock(shared);
            g.raw.extend_from_slice(bytes);
            frames
                .into_iter()
                .flat_map(|f| self.handle(f.header, f.msg, &mut g))
                .collect()
        };
        replies.into_iter().map(|m| self.frame(m)).collect()
    }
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

/// PARAM_VALUE for a PARAM_REQUEST_READ (by name, or by index when
/// `param_index` ≥ 0); `None` for an unknown parameter.
fn param_value(params: &[(String, f32)], r: &apm::PARAM_REQUEST_READ_DATA) -> Option<MavMessage> {
    let index = if r.param_index >= 0 {
        r.param_index as usize
    } else {
        let id = r.param_id.to_str().ok()?.trim_end_matches('\0');
        params.iter().position(|(n, _)| n == id)?
    };
    let (name, value) = params.get(index)?;
    Some(MavMessage::PARAM_VALUE(apm::PARAM_VALUE_DATA {
        param_value: *value,
        param_count: params.len() as u16,
        param_index: index as u16,
        param_id: name.as_str().into(),
        param_type: apm::MavParamType::MAV_PARAM_TYPE_REAL32,
    }))
}

/// Count of received messages with this id.
pub fn count(received: &[Received], msg_id: u32) -> usize {
    received
        .iter()
        .filter(|r| r.msg.message_id() == msg_id)
        .count()
}
