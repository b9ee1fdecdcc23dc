//! The link protocol as a pure state machine (sans-IO): which frames come from
//! the vehicle, our header (system id, sequence), heartbeats, stream requests,
//! reboot detection. The link task ([`crate::link::task`]) only moves bytes.

use crate::link::dialect::apm::{self, MavMessage};
use crate::link::dialect::AnyMessage;
use mavlink::{MavHeader, Message};

/// Streams reckon reads from the autopilot (message ids).
pub const STREAMS: &[u32] = &[
    24,  // GPS_RAW_INT
    124, // GPS2_RAW
    33,  // GLOBAL_POSITION_INT
    137, // SCALED_PRESSURE2
    2,   // SYSTEM_TIME
    30,  // ATTITUDE
    49,  // GPS_GLOBAL_ORIGIN
];

/// Vehicle heartbeats missing this long mean the vehicle is lost.
const VEHICLE_TIMEOUT_US: u64 = 5_000_000;
/// Unacknowledged stream requests are repeated this often.
const STREAM_RETRY_US: u64 = 2_000_000;
/// time_boot_ms going back by more than this means the autopilot rebooted.
const REBOOT_BACKSTEP_MS: u32 = 1_000;
/// Until the vehicle's system id is known we heartbeat with this one.
pub const PROVISIONAL_SYSTEM_ID: u8 = 1;
/// With `[mavlink] system_id` unset, how long reckon listens from the first
/// autopilot HEARTBEAT before it binds: ArduSub and PX4 send theirs at 1 Hz,
/// so every autopilot on the network has been heard at least once, and the
/// one bound has sent three (it binds on the first HEARTBEAT at or after
/// the window's end). The live link's window; a replay binds on the first
/// HEARTBEAT it reads (the log holds only the frames the live run took,
/// whose first is the HEARTBEAT it bound on).
pub const BIND_WINDOW_US: u64 = 1_500_000;

#[derive(Debug, Clone)]
pub struct ProtocolConfig {
    pub system_id: Option<u8>,
    pub component_id: u8,
    pub heartbeat_period_us: u64,
    pub stream_interval_us: u64,
    /// With `system_id` unset: listen this long before binding
    /// ([`BIND_WINDOW_US`] live, 0 in a replay).
    pub bind_window_us: u64,
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Vehicle {
    pub system_id: u8,
    pub component_id: u8,
    pub autopilot: apm::MavAutopilot,
}

#[derive(Debug, Clone, PartialEq)]
pub enum ProtocolEvent {
    /// The vehicle's first heartbeat (or the first after it was lost).
    VehicleFound(Vehicle),
    /// No vehicle heartbeat for 5 s.
    VehicleLost,
    /// time_boot_ms went backwards: a new autopilot boot (origin may be set again).
    VehicleRebooted,
    /// With `system_id` unset, more than one autopilot was heard in the
    /// start window: reckon binds to none of them (all heard so far, in
    /// the order heard; again whenever another one is heard).
    VehiclesAmbiguous(Vec<Vehicle>),
    /// An autopilot other than the vehicle (or than the configured
    /// `system_id`): its messages are never used. Once per sender.
    OtherVehicle(Vehicle),
}

#[derive(Debug)]
pub struct LinkProtocol {
    cfg: ProtocolConfig,
    vehicle: Option<Vehicle>,
    vehicle_alive: bool,
    last_vehicle_heartbeat_us: u64,
    last_boot_ms: Option<u32>,
    next_heartbeat_us: u64,
    /// Streams not yet acknowledged and when to (re)send them.
    streams_pending: bool,
    next_stream_request_us: u64,
    acks_since_request: usize,
    sequence: u8,
    boots: u32,
    /// Replies to send right away (TIMESYNC).
    replies: Vec<AnyMessage>,
    /// Choosing the vehicle (`system_id` unset): when the first autopilot
    /// HEARTBEAT was heard and every autopilot heard since.
    window_start_us: Option<u64>,
    candidates: Vec<Vehicle>,
    /// How many candidates the last [`ProtocolEvent::VehiclesAmbiguous`] named.
    ambiguous_reported: usize,
    /// Autopilots heard besides the vehicle (each reported once).
    others: Vec<Vehicle>,
}

impl std::fmt::Display for Vehicle {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "system {} component {}",
            self.system_id, self.component_id
        )
    }
}

/// Autopilots for a log line or the page: "system 1 component 1, system 2 component 1".
pub fn vehicles_text(vs: &[Vehicle]) -> String {
    vs.iter()
        .map(|v| v.to_string())
        .collect::<Vec<_>>()
        .join(", ")
}

fn same_sender(a: &Vehicle, b: &Vehicle) -> bool {
    a.system_id == b.system_id && a.component_id == b.component_id
}

fn is_vehicle_autopilot(hb: &apm::HEARTBEAT_DATA) -> bool {
    hb.autopilot != apm::MavAutopilot::MAV_AUTOPILOT_INVALID
        && !matches!(
            hb.mavtype,
            apm::MavType::MAV_TYPE_GCS | apm::MavType::MAV_TYPE_ONBOARD_CONTROLLER
        )
}

fn time_boot_ms(m: &MavMessage) -> Option<u32> {
    match m {
        MavMessage::SYSTEM_TIME(d) => Some(d.time_boot_ms),
        MavMessage::ATTITUDE(d) => Some(d.time_boot_ms),
        MavMessage::GLOBAL_POSITION_INT(d) => Some(d.time_boot_ms),
        MavMessage::SCALED_PRESSURE2(d) => Some(d.time_boot_ms),
        _ => None,
    }
}

impl LinkProtocol {
    pub fn new(cfg: ProtocolConfig) -> Self {
        LinkProtocol {
            cfg,
            vehicle: None,
            vehicle_alive: false,
            last_vehicle_heartbeat_us: 0,
            last_boot_ms: None,
            next_heartbeat_us: 0,
            streams_pending: false,
            next_stream_request_us: 0,
            acks_since_request: 0,
            sequence: 0,
            boots: 0,
            replies: Vec::new(),
            window_start_us: None,
            candidates: Vec::new(),
            ambiguous_reported: 0,
            others: Vec::new(),
        }
    }

    /// Autopilots heard other than the vehicle, in the order heard (with
    /// `system_id` unset and no vehicle bound: every one heard).
    pub fn other_vehicles(&self) -> &[Vehicle] {
        if self.vehicle.is_none() && self.cfg.system_id.is_none() {
            &self.candidates
        } else {
            &self.others
        }
    }

    pub fn vehicle(&self) -> Option<Vehicle> {
        self.vehicle
    }

    /// Number of reboots seen.
    pub fn boots(&self) -> u32 {
        self.boots
    }

    /// The system id we send with: configured, else the vehicle's.
    pub fn system_id(&self) -> u8 {
        self.cfg
            .system_id
            .or(self.vehicle.map(|v| v.system_id))
            .unwrap_or(PROVISIONAL_SYSTEM_ID)
    }

    /// The header for our next frame.
    pub fn next_header(&mut self) -> MavHeader {
        let h = MavHeader {
            system_id: self.system_id() as u32,
            component_id: self.cfg.component_id,
            sequence: self.sequence,
        };
        self.sequence = self.sequence.wrapping_add(1);
        h
    }

    /// A (new) transport connected: ask for the streams again.
    pub fn on_connected(&mut self, time_us: u64) {
        self.streams_pending = self.vehicle.is_some();
        self.next_stream_request_us = time_us;
        self.next_heartbeat_us = time_us;
    }

    /// Whether a frame is the vehicle's (autopilot) and should be decoded, and
    /// what it tells about the vehicle. Our own frames (same system and
    /// component id) and other components (GCS, other companions) are refused.
    ///
    /// Long by design: one decision table (our own frames, the vehicle's HEARTBEAT, reboot detection, other components).
    pub fn accept(
        &mut self,
        time_us: u64,
        header: &MavHeader,
        msg: &AnyMessage,
    ) -> (bool, Vec<ProtocolEvent>) {
        let mut events = Vec::new();
        if header.system_id == self.system_id() as u32
            && header.component_id == self.cfg.component_id
        {
            return (false, events);
        }
        let AnyMessage::Apm(m) = msg else {
            return (false, events);
        };
        if let MavMessage::HEARTBEAT(hb) = m {
            let sysid = u8::try_from(header.system_id).ok();
            if let (Some(system_id), true) = (sysid, is_vehicle_autopilot(hb)) {
                let v = Vehicle {
                    system_id,
                    component_id: header.component_id,
                    autopilot: hb.autopilot,
                };
                return (self.vehicle_heartbeat(time_us, v, &mut events), events);
            }
            return (false, events);
        }
        let Some(v) = self.vehicle else {
            return (false, events);
        };
        if header.system_id != v.system_id as u32 || header.component_id != v.component_id {
            return (false, events);
        }
        if let Some(ms) = time_boot_ms(m) {
            if let Some(last) = self.last_boot_ms {
                if ms.saturating_add(REBOOT_BACKSTEP_MS) < last {
                    self.boots += 1;
                    self.streams_pending = true;
                    self.acks_since_request = 0;
                    self.next_stream_request_us = time_us;
                    events.push(ProtocolEvent::VehicleRebooted);
                }
            }
            self.last_boot_ms = Some(ms);
        }
        // TIMESYNC request (tc1 = 0): answer with our clock (the one that
        // stamps ODOMETRY/VISION time_usec) in ns, echoing ts1. PX4 converts
        // our time stamps with it.
        if let MavMessage::TIMESYNC(ts) = m {
            if ts.tc1 == 0 {
                self.replies
                    .push(AnyMessage::Apm(MavMessage::TIMESYNC(apm::TIMESYNC_DATA {
                        tc1: (time_us as i64).saturating_mul(1000),
                        ts1: ts.ts1,
                        target_system: v.system_id,
                        target_component: v.component_id,
                    })));
            }
        }
        if let MavMessage::COMMAND_ACK(a) = m {
            // Only acks addressed to us (a GCS asks for intervals too); old
            // firmware leaves the target fields 0.
            let to_us = (a.target_system == 0 || a.target_system == self.system_id())
                && (a.target_component == 0 || a.target_component == self.cfg.component_id);
            if a.command == apm::MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL && to_us {
                self.acks_since_request += 1;
                if self.acks_since_request >= STREAMS.len() {
                    self.streams_pending = false;
                }
            }
        }
        (true, events)
    }

    /// An autopilot's HEARTBEAT: whether it is the vehicle's (taken).
    /// The vehicle is the one bound, else the configured `system_id`'s
    /// first, else the only autopilot heard through the start window.
    fn vehicle_heartbeat(
        &mut self,
        time_us: u64,
        v: Vehicle,
        events: &mut Vec<ProtocolEvent>,
    ) -> bool {
        let take = match (self.vehicle, self.cfg.system_id) {
            (Some(k), _) => same_sender(&k, &v),
            (None, Some(c)) => c == v.system_id,
            (None, None) => self.choose(time_us, v, events),
        };
        if !take {
            if self.vehicle.is_some() || self.cfg.system_id.is_some() {
                self.note_other(v, events);
            }
            return false;
        }
        self.vehicle = Some(v);
        self.last_vehicle_heartbeat_us = time_us;
        if !self.vehicle_alive {
            self.vehicle_alive = true;
            self.streams_pending = true;
            self.acks_since_request = 0;
            self.next_stream_request_us = time_us;
            events.push(ProtocolEvent::VehicleFound(v));
        }
        true
    }

    /// The start window (`system_id` unset, nothing bound yet): bind on
    /// `v`'s HEARTBEAT at or after the window's end if it is the only
    /// autopilot heard; with more than one, refuse and say so.
    fn choose(&mut self, time_us: u64, v: Vehicle, events: &mut Vec<ProtocolEvent>) -> bool {
        let start = *self.window_start_us.get_or_insert(time_us);
        if !self.candidates.iter().any(|c| same_sender(c, &v)) {
            self.candidates.push(v);
        }
        if time_us < start.saturating_add(self.cfg.bind_window_us) {
            return false;
        }
        if self.candidates.len() == 1 {
            self.candidates.clear();
            return true;
        }
        if self.candidates.len() > self.ambiguous_reported {
            self.ambiguous_reported = self.candidates.len();
            events.push(ProtocolEvent::VehiclesAmbiguous(self.candidates.clone()));
        }
        false
    }

    fn note_other(&mut self, v: Vehicle, events: &mut Vec<ProtocolEvent>) {
        if !self.others.iter().any(|o| same_sender(o, &v)) {
            self.others.push(v);
            events.push(ProtocolEvent::OtherVehicle(v));
        }
    }

    /// Replies to send immediately (answering TIMESYNC must not wait for a tick:
    /// PX4 discards round trips over 10 ms).
    pub fn take_replies(&mut self) -> Vec<AnyMessage> {
        std::mem::take(&mut self.replies)
    }

    /// Messages due at `time_us` (heartbeat, stream requests) and events
    /// (vehicle lost).
    pub fn poll(&mut self, time_us: u64) -> (Vec<AnyMessage>, Vec<ProtocolEvent>) {
        let mut out = Vec::new();
        let mut events = Vec::new();
        if time_us >= self.next_heartbeat_us {
            out.push(heartbeat());
            self.next_heartbeat_us = time_us + self.cfg.heartbeat_period_us;
        }
        if self.vehicle_alive
            && time_us.saturating_sub(self.last_vehicle_heartbeat_us) > VEHICLE_TIMEOUT_US
        {
            self.vehicle_alive = false;
            events.push(ProtocolEvent::VehicleLost);
        }
        if let (true, Some(v)) = (self.streams_pending, self.vehicle) {
            if time_us >= self.next_stream_request_us {
                self.acks_since_request = 0;
                for &id in STREAMS {
                    out.push(set_message_interval(
                        v.system_id,
                        v.component_id,
                        id,
                        self.cfg.stream_interval_us,
                    ));
                }
                self.next_stream_request_us = time_us + STREAM_RETRY_US;
            }
        }
        (out, events)
    }
}

/// Our HEARTBEAT: an onboard controller, not an autopilot.
pub fn heartbeat() -> AnyMessage {
    AnyMessage::Apm(MavMessage::HEARTBEAT(apm::HEARTBEAT_DATA {
        custom_mode: 0,
        mavtype: apm::MavType::MAV_TYPE_ONBOARD_CONTROLLER,
        autopilot: apm::MavAutopilot::MAV_AUTOPILOT_INVALID,
        base_mode: apm::MavModeFlag::empty(),
        system_status: apm::MavState::MAV_STATE_ACTIVE,
        mavlink_version: 3,
    }))
}

/// MAV_CMD_SET_MESSAGE_INTERVAL (511): param1 message id, param2 interval (µs).
pub fn set_message_interval(
    target_system: u8,
    target_component: u8,
    msg_id: u32,
    interval_us: u64,
) -> AnyMessage {
    AnyMessage::Apm(MavMessage::COMMAND_LONG(apm::COMMAND_LONG_DATA {
        param1: msg_id as f32,
        param2: interval_us as f32,
        command: apm::MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL,
        target_system,
        target_component,
        ..Default::default()
    }))
}

/// Name of a message for logs.
pub fn name(m: &AnyMessage) -> &'static str {
    m.message_name()
}

#[cfg(test)]
mod tests;
