//! The status board behind the web page (`[web]`): a pure record of what
//! the run loop saw — solutions and navigator events, STATUSTEXT sent,
//! sensor port health, autopilot link events, recorder counters — turned
//! into a [`StatusView`] (the JSON model of `/api/status`, `/api/track`,
//! `/api/calibration`) once a second.
//!
//! No I/O, no clock: every call carries the run's monotonic time in µs.
//! Every collection is bounded ([`TRACK_CAPACITY`], [`HISTORY_CAPACITY`],
//! [`MESSAGE_CAPACITY`]), so a long mission cannot grow it. The board only
//! observes; nothing in it feeds back into navigation.

use crate::geo::{EllipsoidName, GeoPoint};
use crate::link::dialect::apm::{MavMessage, MavSeverity};
use crate::link::dialect::AnyMessage;
use crate::link::protocol::ProtocolEvent;
use crate::link::task::LinkEvent;
use crate::nav::{CalibrationState, NavEvent, NavSolution, SurfaceState};
use crate::sensors::serial::{PortState, SensorHealth};
use serde::Serialize;
use std::collections::{BTreeMap, HashMap, VecDeque};

/// Track points kept (at most one a second: two hours).
pub const TRACK_CAPACITY: usize = 7200;
/// Surfacings and calibration estimates kept.
pub const HISTORY_CAPACITY: usize = 256;
/// Recent warnings and STATUSTEXT kept.
pub const MESSAGE_CAPACITY: usize = 50;
/// A track point is added at most this often (µs), and on every state change.
const TRACK_PERIOD_US: u64 = 1_000_000;

/// The vehicle's state as the page shows it.
pub fn state_name(s: SurfaceState) -> &'static str {
    match s {
        SurfaceState::Unknown => "unknown",
        SurfaceState::Submerged => "submerged",
        SurfaceState::Surfaced => "surfaced",
        SurfaceState::SurfacedGoodFix => "good_fix",
    }
}

fn port_state_name(s: PortState) -> &'static str {
    match s {
        PortState::Opening => "opening",
        PortState::Open => "open",
        PortState::Receiving => "receiving",
        PortState::Silent => "silent",
        PortState::Disconnected => "disconnected",
    }
}

fn severity_name(s: MavSeverity) -> &'static str {
    use MavSeverity::*;
    match s {
        MAV_SEVERITY_EMERGENCY => "emergency",
        MAV_SEVERITY_ALERT => "alert",
        MAV_SEVERITY_CRITICAL => "critical",
        MAV_SEVERITY_ERROR => "error",
        MAV_SEVERITY_WARNING => "warning",
        MAV_SEVERITY_NOTICE => "notice",
        MAV_SEVERITY_INFO => "info",
        MAV_SEVERITY_DEBUG => "debug",
    }
}

fn age_s(now_us: u64, t_us: Option<u64>) -> Option<f64> {
    t_us.map(|t| now_us.saturating_sub(t) as f64 / 1e6)
}

/// A finite number or `None` (JSON `null`): NaN never reaches the page.
fn finite(v: f64) -> Option<f64> {
    v.is_finite().then_some(v)
}

/// k and β with their 1σ (`/api/status` `calibration`, `/api/calibration` `current`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct CalibrationNow {
    pub k: f64,
    pub beta_deg: f64,
    pub k_sigma: f64,
    pub beta_sigma_deg: f64,
    pub baselines: u32,
}

impl From<CalibrationState> for CalibrationNow {
    fn from(c: CalibrationState) -> Self {
        CalibrationNow {
            k: c.k,
            beta_deg: c.beta_deg,
            k_sigma: c.k_sigma,
            beta_sigma_deg: c.beta_sigma_deg,
            baselines: c.baselines,
        }
    }
}

/// One identification (`/api/calibration` `history`).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct CalibrationEntry {
    pub time_us: u64,
    /// Origin resets before this estimate (the surfacing it belongs to).
    pub surfacing: u32,
    pub k: f64,
    pub beta_deg: f64,
    pub k_sigma: f64,
    pub beta_sigma_deg: f64,
    pub baselines: u32,
    pub adopted: bool,
    pub reason: String,
}

/// One origin reset (`surfacings`).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Surfacing {
    /// 1, 2, … in order of the run.
    pub index: u32,
    pub time_us: u64,
    pub lat_deg: f64,
    pub lon_deg: f64,
    /// The fix in the track's local frame (m).
    pub north_m: f64,
    pub east_m: f64,
    pub reset_counter: u8,
    /// DR position just before the reset against the fix (m); `null` for the first origin.
    pub dr_error_m: Option<f64>,
    /// Distance travelled since the previous reset (m).
    pub distance_m: f64,
}

/// One point of the track (`/api/track` `points`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct TrackPoint {
    pub seq: u64,
    pub time_us: u64,
    /// Local metres from the track's reference (the first DR origin).
    pub north_m: f64,
    pub east_m: f64,
    pub sigma_m: Option<f64>,
    pub state: &'static str,
    pub bottom_lock: bool,
}

/// One warning or STATUSTEXT (`messages`).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Message {
    pub time_us: u64,
    pub age_s: f64,
    /// `statustext` (sent to the autopilot) or `warning` (from the navigator).
    pub kind: &'static str,
    pub severity: &'static str,
    pub text: String,
    /// How many times in a row it came (1 = once).
    pub count: u32,
}

/// A sensor port (`sensors[]`).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PortStatus {
    pub name: String,
    pub device: String,
    pub protocol: String,
    /// The format being read: what `auto` detection found, or the configured
    /// one once a sample decoded; `null` before.
    pub detected: Option<String>,
    /// `opening`, `open`, `receiving`, `silent`, `disconnected`.
    pub state: &'static str,
    pub samples: u64,
    pub samples_per_s: f64,
    pub rejects: u64,
    pub rejects_by_reason: BTreeMap<&'static str, u64>,
    pub bytes: u64,
    pub opens: u64,
    pub last_sample_age_s: Option<f64>,
    pub last_error: Option<String>,
}

/// The autopilot link (`link`).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct LinkStatus {
    pub connected: bool,
    pub peer: Option<String>,
    pub system_id: Option<u8>,
    pub heartbeat_age_s: Option<f64>,
    /// Autopilot reboots seen.
    pub reboots: u32,
    pub frames: u64,
    /// Messages per second from the autopilot, by name.
    pub rates_hz: BTreeMap<&'static str, f64>,
    pub last_disconnect: Option<String>,
}

/// The flight recorder (`recorder`); the web side adds the current file.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RecorderStatus {
    pub enabled: bool,
    /// Records dropped because the disk could not keep up.
    pub dropped: u64,
    /// Newest log in the recorder's directory (filled by the web server).
    pub current_file: Option<String>,
    pub bytes: Option<u64>,
}

/// The current position (`position`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Position {
    pub lat_deg: f64,
    pub lon_deg: f64,
    pub north_m: f64,
    pub east_m: f64,
    pub depth_m: Option<f64>,
    pub heading_deg: f64,
    pub speed_m_s: Option<f64>,
}

/// `GET /api/status`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct StatusSnapshot {
    pub version: &'static str,
    pub time_us: u64,
    pub uptime_s: f64,
    /// `unknown`, `submerged`, `surfaced` (no good fix yet), `good_fix`.
    pub state: &'static str,
    pub bottom_lock: Option<bool>,
    /// 1σ per-axis horizontal accuracy being injected (m).
    pub horizontal_sigma_m: Option<f64>,
    pub distance_since_reset_m: Option<f64>,
    pub reset_counter: Option<u8>,
    pub solution_age_s: Option<f64>,
    pub solutions_per_s: f64,
    /// Messages sent to the autopilot per second.
    pub outputs_per_s: f64,
    pub position: Option<Position>,
    pub calibration: CalibrationNow,
    pub surfacings: Vec<Surfacing>,
    pub sensors: Vec<PortStatus>,
    pub link: LinkStatus,
    pub recorder: RecorderStatus,
    /// Newest first.
    pub messages: Vec<Message>,
}

/// `GET /api/calibration`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct CalibrationView {
    pub current: CalibrationNow,
    pub history: Vec<CalibrationEntry>,
}

/// Everything the web task serves, published once a second.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct StatusView {
    pub status: StatusSnapshot,
    pub track: Vec<TrackPoint>,
    pub calibration: CalibrationView,
}

struct PortEntry {
    device: String,
    protocol: String,
    health: SensorHealth,
    last_rate: (u64, u64),
}

/// What the run loop saw, kept bounded.
pub struct StatusBoard {
    start_us: u64,
    solution: Option<NavSolution>,
    last_solution_us: Option<u64>,
    surface_state: SurfaceState,
    calibration: CalibrationState,
    reference: Option<GeoPoint>,
    track: VecDeque<TrackPoint>,
    next_seq: u64,
    last_track: Option<(u64, &'static str, bool, u8)>,
    surfacings: VecDeque<Surfacing>,
    resets: u32,
    history: VecDeque<CalibrationEntry>,
    messages: VecDeque<Message>,
    ports: Vec<(String, PortEntry)>,
    solutions: u64,
    outputs: u64,
    last_rates: (u64, u64, u64),
    rate_solutions: f64,
    rate_outputs: f64,
    link_connected: bool,
    link_peer: Option<String>,
    link_last_disconnect: Option<String>,
    system_id: Option<u8>,
    last_heartbeat_us: Option<u64>,
    reboots: u32,
    frames: u64,
    by_name: HashMap<&'static str, u64>,
    last_by_name: HashMap<&'static str, u64>,
    last_link_rate_us: u64,
    rates_hz: BTreeMap<&'static str, f64>,
    recorder_enabled: bool,
    recorder_dropped: u64,
}

impl StatusBoard {
    /// A board for a run starting at `start_us` with calibration `cal` in use.
    pub fn new(start_us: u64, cal: CalibrationState) -> StatusBoard {
        StatusBoard {
            start_us,
            solution: None,
            last_solution_us: None,
            surface_state: SurfaceState::Unknown,
            calibration: cal,
            reference: None,
            track: VecDeque::new(),
            next_seq: 0,
            last_track: None,
            surfacings: VecDeque::new(),
            resets: 0,
            history: VecDeque::new(),
            messages: VecDeque::new(),
            ports: Vec::new(),
            solutions: 0,
            outputs: 0,
            last_rates: (start_us, 0, 0),
            rate_solutions: 0.0,
            rate_outputs: 0.0,
            link_connected: false,
            link_peer: None,
            link_last_disconnect: None,
            system_id: None,
            last_heartbeat_us: None,
            reboots: 0,
            frames: 0,
            by_name: HashMap::new(),
            last_by_name: HashMap::new(),
            last_link_rate_us: start_us,
            rates_hz: BTreeMap::new(),
            recorder_enabled: false,
            recorder_dropped: 0,
        }
    }

    /// Declare a sensor port (in the order the page lists them).
    pub fn add_port(&mut self, name: &str, device: &str, protocol: &str) {
        self.ports.push((
            name.to_string(),
            PortEntry {
                device: device.to_string(),
                protocol: protocol.to_string(),
                health: SensorHealth::default(),
                last_rate: (self.start_us, 0),
            },
        ));
    }

    fn local_ne(&mut self, lat_deg: f64, lon_deg: f64) -> (f64, f64) {
        let p = GeoPoint::from_degrees(lat_deg, lon_deg);
        if !p.is_finite() {
            return (f64::NAN, f64::NAN);
        }
        let r = *self.reference.get_or_insert(p);
        EllipsoidName::Wgs84
            .ellipsoid()
            .local_ne_m(r, p)
            .unwrap_or((f64::NAN, f64::NAN))
    }

    fn message(&mut self, time_us: u64, kind: &'static str, severity: &'static str, text: String) {
        if let Some(m) = self.messages.front_mut() {
            if m.kind == kind && m.text == text {
                m.count = m.count.saturating_add(1);
                m.time_us = time_us;
                return;
            }
        }
        self.messages.push_front(Message {
            time_us,
            age_s: 0.0,
            kind,
            severity,
            text,
            count: 1,
        });
        self.messages.truncate(MESSAGE_CAPACITY);
    }

    fn on_solution(&mut self, s: &NavSolution) {
        self.solutions += 1;
        self.solution = Some(*s);
        self.last_solution_us = Some(s.time_us);
        let state = state_name(s.surface_state);
        let key = (s.time_us, state, s.velocity_valid, s.reset_counter);
        let due = match self.last_track {
            None => true,
            Some((t, st, lock, rc)) => {
                s.time_us.saturating_sub(t) >= TRACK_PERIOD_US
                    || st != state
                    || lock != s.velocity_valid
                    || rc != s.reset_counter
            }
        };
        if !due {
            return;
        }
        let (n, e) = self.local_ne(s.lat_deg, s.lon_deg);
        let (Some(north_m), Some(east_m)) = (finite(n), finite(e)) else {
            return;
        };
        self.last_track = Some(key);
        self.track.push_back(TrackPoint {
            seq: self.next_seq,
            time_us: s.time_us,
            north_m,
            east_m,
            sigma_m: finite(s.horizontal_sigma_m),
            state,
            bottom_lock: s.velocity_valid,
        });
        self.next_seq += 1;
        while self.track.len() > TRACK_CAPACITY {
            self.track.pop_front();
        }
    }

    /// One navigator event (the bridge forwards each one).
    pub fn on_nav_event(&mut self, ev: &NavEvent) {
        match ev {
            NavEvent::Solution(s) => self.on_solution(s),
            NavEvent::SurfaceState { state, .. } => self.surface_state = *state,
            NavEvent::OriginReset {
                time_us,
                lat_deg,
                lon_deg,
                reset_counter,
                dr_error_m,
                distance_m,
            } => {
                self.resets += 1;
                let (n, e) = self.local_ne(*lat_deg, *lon_deg);
                self.surfacings.push_back(Surfacing {
                    index: self.resets,
                    time_us: *time_us,
                    lat_deg: *lat_deg,
                    lon_deg: *lon_deg,
                    north_m: finite(n).unwrap_or(0.0),
                    east_m: finite(e).unwrap_or(0.0),
                    reset_counter: *reset_counter,
                    dr_error_m: dr_error_m.and_then(finite),
                    distance_m: *distance_m,
                });
                while self.surfacings.len() > HISTORY_CAPACITY {
                    self.surfacings.pop_front();
                }
            }
            NavEvent::Calibration {
                time_us,
                estimate,
                adopted,
                reason,
            } => {
                if *adopted {
                    self.calibration = *estimate;
                }
                self.history.push_back(CalibrationEntry {
                    time_us: *time_us,
                    surfacing: self.resets,
                    k: estimate.k,
                    beta_deg: estimate.beta_deg,
                    k_sigma: estimate.k_sigma,
                    beta_sigma_deg: estimate.beta_sigma_deg,
                    baselines: estimate.baselines,
                    adopted: *adopted,
                    reason: reason.clone(),
                });
                while self.history.len() > HISTORY_CAPACITY {
                    self.history.pop_front();
                }
            }
            NavEvent::Warning { time_us, warning } => {
                self.message(*time_us, "warning", "warning", warning.to_string())
            }
        }
    }

    /// A message the run loop handed to the link (counted; STATUSTEXT kept).
    pub fn on_sent(&mut self, time_us: u64, msg: &AnyMessage) {
        self.outputs += 1;
        if let AnyMessage::Apm(MavMessage::STATUSTEXT(s)) = msg {
            let text = String::from_utf8_lossy(s.text.as_slice())
                .trim_end_matches('\0')
                .to_string();
            self.message(time_us, "statustext", severity_name(s.severity), text);
        }
    }

    /// An event from the link task.
    pub fn on_link_event(&mut self, ev: &LinkEvent) {
        match ev {
            LinkEvent::Connected { peer } => {
                self.link_connected = true;
                self.link_peer = Some(peer.clone());
            }
            LinkEvent::Disconnected { reason } => {
                self.link_connected = false;
                self.link_last_disconnect = Some(reason.clone());
            }
            LinkEvent::Frame { time_us, msg, .. } => {
                self.frames += 1;
                let name = crate::link::protocol::name(msg);
                *self.by_name.entry(name).or_insert(0) += 1;
                if name == "HEARTBEAT" {
                    self.last_heartbeat_us = Some(*time_us);
                }
            }
            LinkEvent::Protocol { event, .. } => match event {
                ProtocolEvent::VehicleFound(v) => self.system_id = Some(v.system_id),
                ProtocolEvent::VehicleRebooted => self.reboots += 1,
                ProtocolEvent::VehicleLost => {}
            },
        }
    }

    /// A sensor port's health (polled by the run loop once a second).
    pub fn on_port_health(&mut self, name: &str, health: &SensorHealth) {
        if let Some((_, p)) = self.ports.iter_mut().find(|(n, _)| n == name) {
            p.health = health.clone();
        }
    }

    /// The recorder's counters.
    pub fn on_recorder(&mut self, enabled: bool, dropped: u64) {
        self.recorder_enabled = enabled;
        self.recorder_dropped = dropped;
    }

    /// The calibration in use changed outside an identification (restored state).
    pub fn set_calibration(&mut self, cal: CalibrationState) {
        self.calibration = cal;
    }

    /// Rates over the time since the previous call, then the view (call about once a second).
    ///
    /// Long by design: assembles the view's fields one after the other, as docs/web.md lists them.
    pub fn publish(&mut self, now_us: u64) -> StatusView {
        let rate = |dn: u64, dt_us: u64| {
            if dt_us == 0 {
                0.0
            } else {
                dn as f64 / (dt_us as f64 / 1e6)
            }
        };
        let (t0, s0, o0) = self.last_rates;
        if now_us > t0 {
            let dt = now_us - t0;
            self.rate_solutions = rate(self.solutions - s0, dt);
            self.rate_outputs = rate(self.outputs - o0, dt);
            self.last_rates = (now_us, self.solutions, self.outputs);
            let dt_link = now_us.saturating_sub(self.last_link_rate_us);
            self.rates_hz = self
                .by_name
                .iter()
                .map(|(k, v)| {
                    let before = self.last_by_name.get(k).copied().unwrap_or(0);
                    (*k, rate(v - before, dt_link))
                })
                .collect();
            self.last_by_name = self.by_name.clone();
            self.last_link_rate_us = now_us;
        }
        let sensors = self
            .ports
            .iter_mut()
            .map(|(name, p)| {
                let (t0, n0) = p.last_rate;
                let samples_per_s = if now_us > t0 {
                    let r = rate(p.health.samples.saturating_sub(n0), now_us - t0);
                    p.last_rate = (now_us, p.health.samples);
                    r
                } else {
                    0.0
                };
                PortStatus {
                    name: name.clone(),
                    device: p.device.clone(),
                    protocol: p.protocol.clone(),
                    detected: p.health.detected.and_then(|f| {
                        serde_json::to_value(f)
                            .ok()
                            .and_then(|v| v.as_str().map(str::to_string))
                    }),
                    state: port_state_name(p.health.state),
                    samples: p.health.samples,
                    samples_per_s,
                    rejects: p.health.rejects.total(),
                    rejects_by_reason: p.health.rejects.by_reason().into_iter().collect(),
                    bytes: p.health.bytes,
                    opens: p.health.opens,
                    last_sample_age_s: age_s(now_us, p.health.last_sample_time_us),
                    last_error: p.health.last_error.clone(),
                }
            })
            .collect();
        let position = self.solution.map(|s| {
            let north_east = self
                .track
                .back()
                .filter(|p| p.time_us == s.time_us)
                .map(|p| (p.north_m, p.east_m));
            let (n, e) = north_east.unwrap_or_else(|| {
                let (n, e) = self.local_ne(s.lat_deg, s.lon_deg);
                (finite(n).unwrap_or(0.0), finite(e).unwrap_or(0.0))
            });
            Position {
                lat_deg: s.lat_deg,
                lon_deg: s.lon_deg,
                north_m: n,
                east_m: e,
                depth_m: s.depth_m.and_then(finite),
                heading_deg: s.heading_deg,
                speed_m_s: finite(s.velocity_ned_m_s[0].hypot(s.velocity_ned_m_s[1])),
            }
        });
        let messages = self
            .messages
            .iter()
            .map(|m| Message {
                age_s: now_us.saturating_sub(m.time_us) as f64 / 1e6,
                ..m.clone()
            })
            .collect();
        let sol = self.solution;
        let status = StatusSnapshot {
            version: env!("CARGO_PKG_VERSION"),
            time_us: now_us,
            uptime_s: now_us.saturating_sub(self.start_us) as f64 / 1e6,
            state: state_name(sol.map_or(self.surface_state, |s| s.surface_state)),
            bottom_lock: sol.map(|s| s.velocity_valid),
            horizontal_sigma_m: sol.and_then(|s| finite(s.horizontal_sigma_m)),
            distance_since_reset_m: sol.and_then(|s| finite(s.distance_since_reset_m)),
            reset_counter: sol.map(|s| s.reset_counter),
            solution_age_s: age_s(now_us, self.last_solution_us),
            solutions_per_s: self.rate_solutions,
            outputs_per_s: self.rate_outputs,
            position,
            calibration: self.calibration.into(),
            surfacings: self.surfacings.iter().cloned().collect(),
            sensors,
            link: LinkStatus {
                connected: self.link_connected,
                peer: self.link_peer.clone(),
                system_id: self.system_id,
                heartbeat_age_s: age_s(now_us, self.last_heartbeat_us),
                reboots: self.reboots,
                frames: self.frames,
                rates_hz: self.rates_hz.clone(),
                last_disconnect: self.link_last_disconnect.clone(),
            },
            recorder: RecorderStatus {
                enabled: self.recorder_enabled,
                dropped: self.recorder_dropped,
                current_file: None,
                bytes: None,
            },
            messages,
        };
        StatusView {
            status,
            track: self.track.iter().copied().collect(),
            calibration: CalibrationView {
                current: self.calibration.into(),
                history: self.history.iter().cloned().collect(),
            },
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::link::dialect::apm;

    fn cal(k: f64) -> CalibrationState {
        CalibrationState {
            k,
            beta_deg: 0.5,
            k_sigma: 0.01,
            beta_sigma_deg: 0.2,
            baselines: 1,
        }
    }

    fn sol(t_us: u64, north_m: f64, state: SurfaceState) -> NavSolution {
        let p = EllipsoidName::Wgs84.ellipsoid().offset(
            GeoPoint::from_degrees(-33.85, 151.25),
            north_m,
            0.0,
        );
        let p = p.unwrap();
        NavSolution {
            time_us: t_us,
            lat_deg: p.lat_deg(),
            lon_deg: p.lon_deg(),
            depth_m: Some(2.0),
            position_ned_m: [north_m, 0.0, 2.0],
            origin_lat_deg: -33.85,
            origin_lon_deg: 151.25,
            origin_alt_m: None,
            velocity_ned_m_s: [1.0, 0.0, 0.0],
            velocity_frd_m_s: [1.0, 0.0, 0.0],
            delta_position_frd_m: [0.1, 0.0, 0.0],
            delta_time_us: 100_000,
            delta_yaw_rad: 0.0,
            heading_deg: 0.0,
            roll_deg: None,
            pitch_deg: None,
            horizontal_sigma_m: 1.5,
            velocity_sigma_m_s: 0.01,
            velocity_valid: true,
            reset_counter: 1,
            surface_state: state,
            distance_since_reset_m: north_m,
            k: 1.0,
            beta_deg: 0.0,
        }
    }

    #[test]
    fn track_is_decimated_to_one_point_a_second_and_bounded() {
        let mut b = StatusBoard::new(0, cal(1.0));
        // 10 Hz for 100 s: 1000 solutions, 100 track points at 1 s spacing.
        for i in 0..1000u64 {
            b.on_nav_event(&NavEvent::Solution(sol(
                i * 100_000,
                i as f64 * 0.1,
                SurfaceState::Submerged,
            )));
        }
        let v = b.publish(100_000_000);
        assert_eq!(v.track.len(), 100);
        assert!(v
            .track
            .windows(2)
            .all(|w| w[1].seq == w[0].seq + 1 && w[1].time_us - w[0].time_us == 1_000_000));
        // Local metres from the first point: 0.1 m per solution, north.
        let last = v.track.last().unwrap();
        assert!((last.north_m - 99.0).abs() < 0.01, "{}", last.north_m);
        assert!(last.east_m.abs() < 0.01);
        // A state change adds a point at once.
        b.on_nav_event(&NavEvent::Solution(sol(
            100_050_000,
            100.0,
            SurfaceState::Surfaced,
        )));
        assert_eq!(b.publish(101_000_000).track.len(), 101);
        // Bounded: two hours and a half of points keep the last TRACK_CAPACITY.
        for i in 0..9000u64 {
            b.on_nav_event(&NavEvent::Solution(sol(
                200_000_000 + i * 1_000_000,
                0.0,
                SurfaceState::Submerged,
            )));
        }
        let v = b.publish(10_000_000_000);
        assert_eq!(v.track.len(), TRACK_CAPACITY);
        assert_eq!(v.track.last().unwrap().seq, 101 + 9000 - 1);
    }

    #[test]
    fn rates_come_from_the_counters_over_the_last_interval() {
        let mut b = StatusBoard::new(0, cal(1.0));
        b.add_port("DVL", "/dev/x", "wl-serial");
        let _ = b.publish(1_000_000);
        for i in 0..20u64 {
            b.on_nav_event(&NavEvent::Solution(sol(
                1_000_000 + i * 100_000,
                0.0,
                SurfaceState::Submerged,
            )));
        }
        for _ in 0..30 {
            b.on_sent(
                1,
                &AnyMessage::Apm(MavMessage::HEARTBEAT(Default::default())),
            );
        }
        let h = SensorHealth {
            state: PortState::Receiving,
            samples: 16,
            last_sample_time_us: Some(2_500_000),
            ..Default::default()
        };
        b.on_port_health("DVL", &h);
        let s = b.publish(3_000_000).status;
        assert_eq!(s.solutions_per_s, 10.0);
        assert_eq!(s.outputs_per_s, 15.0);
        assert_eq!(s.sensors[0].samples_per_s, 8.0);
        assert_eq!(s.sensors[0].state, "receiving");
        assert_eq!(s.sensors[0].last_sample_age_s, Some(0.5));
        // Nothing new: the rates fall to zero.
        let s = b.publish(4_000_000).status;
        assert_eq!((s.solutions_per_s, s.outputs_per_s), (0.0, 0.0));
        assert_eq!(s.solution_age_s, Some(4.0 - 2.9));
    }

    #[test]
    fn surfacings_calibrations_and_messages_are_kept_bounded() {
        let mut b = StatusBoard::new(0, cal(1.0));
        for i in 0..(HISTORY_CAPACITY as u64 + 10) {
            b.on_nav_event(&NavEvent::OriginReset {
                time_us: i,
                lat_deg: -33.85,
                lon_deg: 151.25,
                reset_counter: i as u8,
                dr_error_m: Some(f64::NAN),
                distance_m: 100.0,
            });
            b.on_nav_event(&NavEvent::Calibration {
                time_us: i,
                estimate: cal(1.0 + i as f64 * 1e-4),
                adopted: i % 2 == 0,
                reason: "test".into(),
            });
        }
        let v = b.publish(1);
        assert_eq!(v.status.surfacings.len(), HISTORY_CAPACITY);
        assert_eq!(
            v.status.surfacings.last().unwrap().index,
            HISTORY_CAPACITY as u32 + 10
        );
        // A NaN DR error never reaches the JSON: null.
        assert!(v.status.surfacings.iter().all(|s| s.dr_error_m.is_none()));
        let json = serde_json::to_string(&v).unwrap();
        assert!(!json.contains("NaN"));
        assert_eq!(v.calibration.history.len(), HISTORY_CAPACITY);
        // The calibration in use is the last adopted one.
        let last_adopted = v
            .calibration
            .history
            .iter()
            .rev()
            .find(|h| h.adopted)
            .unwrap();
        assert_eq!(v.calibration.current.k, last_adopted.k);
        assert_eq!(v.status.calibration.k, last_adopted.k);

        // Messages: newest first, repeats folded, bounded.
        for i in 0..100u64 {
            b.on_nav_event(&NavEvent::Warning {
                time_us: i,
                warning: crate::nav::NavWarning::DvlGapNotBridged { gap_s: i as f64 },
            });
        }
        for _ in 0..3 {
            b.on_sent(
                200,
                &AnyMessage::Apm(MavMessage::STATUSTEXT(apm::STATUSTEXT_DATA {
                    severity: MavSeverity::MAV_SEVERITY_WARNING,
                    text: "reckon: DVL silent".into(),
                    ..Default::default()
                })),
            );
        }
        let m = b.publish(1_000_200).status.messages;
        assert_eq!(m.len(), MESSAGE_CAPACITY);
        assert_eq!(m[0].text, "reckon: DVL silent");
        assert_eq!(
            (m[0].kind, m[0].severity, m[0].count),
            ("statustext", "warning", 3)
        );
        assert_eq!(m[0].age_s, 1.0);
        let newest = crate::nav::NavWarning::DvlGapNotBridged { gap_s: 99.0 };
        assert_eq!(m[1].text, newest.to_string());
    }

    #[test]
    fn link_events_give_heartbeat_age_reboots_and_rates() {
        let mut b = StatusBoard::new(0, cal(1.0));
        b.on_link_event(&LinkEvent::Connected { peer: "p".into() });
        let hb = |t: u64| LinkEvent::Frame {
            time_us: t,
            header: mavlink::MavHeader::default(),
            msg: AnyMessage::Apm(MavMessage::HEARTBEAT(Default::default())),
            raw: Vec::new(),
        };
        let _ = b.publish(0);
        for t in [100_000, 1_100_000] {
            b.on_link_event(&hb(t));
        }
        b.on_link_event(&LinkEvent::Protocol {
            time_us: 1,
            event: ProtocolEvent::VehicleRebooted,
        });
        let l = b.publish(2_000_000).status.link;
        assert!(l.connected);
        assert_eq!(l.heartbeat_age_s, Some(0.9));
        assert_eq!(l.reboots, 1);
        assert_eq!(l.frames, 2);
        assert_eq!(l.rates_hz["HEARTBEAT"], 1.0);
        b.on_link_event(&LinkEvent::Disconnected {
            reason: "gone".into(),
        });
        let l = b.publish(3_000_000).status.link;
        assert!(!l.connected);
        assert_eq!(l.last_disconnect.as_deref(), Some("gone"));
        assert_eq!(l.rates_hz["HEARTBEAT"], 0.0);
    }
}
