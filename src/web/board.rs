//! The status board behind the web page (`[web]`): a pure record of what
//! the run loop saw — solutions and navigator events, the bridge's
//! announcements (episodes, not samples) and their counts,
//! sensor port health, autopilot link events, recorder counters — turned
//! into a [`StatusView`] (the JSON model of `/api/status`, `/api/track`,
//! `/api/calibration`) once a second.
//!
//! No I/O, no clock: every call carries the run's monotonic time in µs.
//! Every collection is bounded ([`TRACK_CAPACITY`], [`HISTORY_CAPACITY`],
//! [`MESSAGE_CAPACITY`]), so a long mission cannot grow it. The board only
//! observes; nothing in it feeds back into navigation.

use crate::geo::{EllipsoidName, GeoPoint};
use crate::link::dialect::apm::MavSeverity;
use crate::link::dialect::AnyMessage;
use crate::link::protocol::{ProtocolEvent, Vehicle};
use crate::link::task::LinkEvent;
use crate::nav::{CalibrationState, NavEvent, NavSolution, SurfaceState};
use crate::sensors::serial::{PortState, SensorHealth};
use std::collections::{BTreeMap, HashMap, VecDeque};

mod view;
pub use view::{
    CalibrationEntry, CalibrationNow, CalibrationView, LinkStatus, Message, PortStatus, Position,
    RecorderStatus, StatusSnapshot, StatusView, Surfacing, TrackPoint,
};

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
    link_stats: crate::link::task::LinkStats,
    /// The autopilots heard when reckon refused to bind (`system_id` unset).
    refused_autopilots: Vec<Vehicle>,
    /// Autopilots heard besides the vehicle (ignored).
    other_autopilots: Vec<Vehicle>,
    announce: crate::link::outbound::AnnounceCounts,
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
            link_stats: Default::default(),
            refused_autopilots: Vec::new(),
            other_autopilots: Vec::new(),
            announce: Default::default(),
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
            // What a warning says reaches the page as the bridge's
            // announcement (one per episode, not one per sample).
            NavEvent::Warning { .. } => {}
        }
    }

    /// A message the run loop handed to the link (counted).
    pub fn on_sent(&mut self, _time_us: u64, _msg: &AnyMessage) {
        self.outputs += 1;
    }

    /// What the bridge announced (`Bridge::drain_announcements`): sent as
    /// STATUSTEXT, or held back by its rate limit (or with STATUSTEXT off).
    pub fn on_announcement(&mut self, a: &crate::link::outbound::Announcement) {
        let kind = if a.sent { "statustext" } else { "held_back" };
        self.message(a.time_us, kind, severity_name(a.severity), a.text.clone());
    }

    /// The bridge's counts of STATUSTEXT sent, held back, and episodes.
    pub fn on_announce_counts(&mut self, c: crate::link::outbound::AnnounceCounts) {
        self.announce = c;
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
            LinkEvent::Protocol { time_us, event } => match event {
                ProtocolEvent::VehicleFound(v) => self.system_id = Some(v.system_id),
                ProtocolEvent::VehicleRebooted => self.reboots += 1,
                ProtocolEvent::VehicleLost => {}
                ProtocolEvent::VehiclesAmbiguous(vs) => {
                    self.refused_autopilots = vs.clone();
                    let text = format!(
                        "{} autopilots heard ({}): reckon binds to none; set [mavlink] system_id",
                        vs.len(),
                        crate::link::protocol::vehicles_text(vs)
                    );
                    self.message(*time_us, "link", "warning", text);
                }
                ProtocolEvent::OtherVehicle(v) => {
                    self.other_autopilots.push(*v);
                    let text = format!("another autopilot heard, ignored: {v}");
                    self.message(*time_us, "link", "warning", text);
                }
            },
        }
    }

    /// A sensor port's health (polled by the run loop once a second).
    pub fn on_port_health(&mut self, name: &str, health: &SensorHealth) {
        if let Some((_, p)) = self.ports.iter_mut().find(|(n, _)| n == name) {
            p.health = health.clone();
        }
    }

    /// The link task's counters (polled by the run loop once a second).
    pub fn on_link_stats(&mut self, s: crate::link::task::LinkStats) {
        self.link_stats = s;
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
                counters: self.link_stats,
                refused_autopilots: self.refused_autopilots.iter().map(Into::into).collect(),
                other_autopilots: self.other_autopilots.iter().map(Into::into).collect(),
            },
            recorder: RecorderStatus {
                enabled: self.recorder_enabled,
                dropped: self.recorder_dropped,
                current_file: None,
                bytes: None,
            },
            messages,
            announcements: self.announce,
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
mod tests;
