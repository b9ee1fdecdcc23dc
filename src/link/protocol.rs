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

#[derive(Debug, Clone)]
pub struct ProtocolConfig {
    pub system_id: Option<u8>,
    pub component_id: u8,
    pub heartbeat_period_us: u64,
    pub stream_interval_us: u64,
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
            let sysid_ok = u8::try_from(header.system_id)
                .ok()
                .filter(|s| self.cfg.system_id.is_none_or(|c| c == *s));
            if let (Some(sysid), true) = (sysid_ok, is_vehicle_autopilot(hb)) {
                let v = Vehicle {
                    system_id: sysid,
                    component_id: header.component_id,
                    autopilot: hb.autopilot,
                };
                let known = self.vehicle.is_some_and(|k| {
                    k.system_id == v.system_id && k.component_id == v.component_id
                });
                if self.vehicle.is_none() || known {
                    self.vehicle = Some(v);
                    self.last_vehicle_heartbeat_us = time_us;
                    if !self.vehicle_alive {
                        self.vehicle_alive = true;
                        self.streams_pending = true;
                        self.acks_since_request = 0;
                        self.next_stream_request_us = time_us;
                        events.push(ProtocolEvent::VehicleFound(v));
                    }
                    return (true, events);
                }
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
mod tests {
    use super::*;

    fn cfg() -> ProtocolConfig {
        ProtocolConfig {
            system_id: None,
            component_id: 191,
            heartbeat_period_us: 1_000_000,
            stream_interval_us: 200_000,
        }
    }
    fn hdr(s: u32, c: u8) -> MavHeader {
        MavHeader {
            system_id: s,
            component_id: c,
            sequence: 0,
        }
    }
    fn vehicle_hb() -> AnyMessage {
        AnyMessage::Apm(MavMessage::HEARTBEAT(apm::HEARTBEAT_DATA {
            mavtype: apm::MavType::MAV_TYPE_SUBMARINE,
            autopilot: apm::MavAutopilot::MAV_AUTOPILOT_ARDUPILOTMEGA,
            ..Default::default()
        }))
    }
    fn systime(ms: u32) -> AnyMessage {
        AnyMessage::Apm(MavMessage::SYSTEM_TIME(apm::SYSTEM_TIME_DATA {
            time_unix_usec: 0,
            time_boot_ms: ms,
        }))
    }

    #[test]
    fn learns_the_vehicle_system_id_and_uses_it() {
        let mut p = LinkProtocol::new(cfg());
        assert_eq!(p.system_id(), PROVISIONAL_SYSTEM_ID);
        // A GCS heartbeat is not the vehicle.
        let gcs = AnyMessage::Apm(MavMessage::HEARTBEAT(apm::HEARTBEAT_DATA {
            mavtype: apm::MavType::MAV_TYPE_GCS,
            autopilot: apm::MavAutopilot::MAV_AUTOPILOT_INVALID,
            ..Default::default()
        }));
        assert!(!p.accept(0, &hdr(255, 190), &gcs).0);
        let (ok, ev) = p.accept(0, &hdr(7, 1), &vehicle_hb());
        assert!(ok);
        assert!(matches!(ev.as_slice(), [ProtocolEvent::VehicleFound(v)] if v.system_id == 7));
        assert_eq!(p.system_id(), 7);
        let h = p.next_header();
        assert_eq!((h.system_id, h.component_id), (7, 191));
        assert_eq!(p.next_header().sequence, h.sequence.wrapping_add(1));
        // Frames from other systems/components, and our own, are refused.
        assert!(!p.accept(0, &hdr(8, 1), &systime(5)).0);
        assert!(!p.accept(0, &hdr(7, 191), &systime(5)).0);
        assert!(p.accept(0, &hdr(7, 1), &systime(5)).0);
    }

    #[test]
    fn heartbeat_is_an_onboard_controller_at_the_configured_rate() {
        let mut p = LinkProtocol::new(cfg());
        let (m, _) = p.poll(0);
        let [AnyMessage::Apm(MavMessage::HEARTBEAT(hb))] = m.as_slice() else {
            panic!("{m:?}")
        };
        assert_eq!(hb.mavtype, apm::MavType::MAV_TYPE_ONBOARD_CONTROLLER);
        assert_eq!(hb.autopilot, apm::MavAutopilot::MAV_AUTOPILOT_INVALID);
        assert!(p.poll(999_999).0.is_empty());
        assert_eq!(p.poll(1_000_000).0.len(), 1);
    }

    #[test]
    fn requests_streams_until_acknowledged_and_again_after_reboot() {
        let mut p = LinkProtocol::new(cfg());
        p.accept(0, &hdr(1, 1), &vehicle_hb());
        let (m, _) = p.poll(0);
        let reqs: Vec<_> = m
            .iter()
            .filter_map(|m| match m {
                AnyMessage::Apm(MavMessage::COMMAND_LONG(c)) => Some(c),
                _ => None,
            })
            .collect();
        assert_eq!(reqs.len(), STREAMS.len());
        assert!(reqs
            .iter()
            .all(|c| c.command == apm::MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL
                && c.param2 == 200_000.0
                && c.target_system == 1));
        assert_eq!(reqs[0].param1, 24.0);
        // Not acknowledged: repeated after 2 s.
        assert!(p.poll(1_000_000).0.iter().all(|m| m.message_id() == 0));
        let cmds = |m: Vec<AnyMessage>| m.iter().filter(|m| m.message_id() == 76).count();
        assert_eq!(cmds(p.poll(2_000_000).0), STREAMS.len());
        let ack = AnyMessage::Apm(MavMessage::COMMAND_ACK(apm::COMMAND_ACK_DATA {
            command: apm::MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL,
            result: apm::MavResult::MAV_RESULT_ACCEPTED,
            ..Default::default()
        }));
        // Acks addressed to a GCS do not count.
        let AnyMessage::Apm(MavMessage::COMMAND_ACK(a)) = &ack else {
            unreachable!()
        };
        let gcs_ack = AnyMessage::Apm(MavMessage::COMMAND_ACK(apm::COMMAND_ACK_DATA {
            target_system: 255,
            target_component: 190,
            ..a.clone()
        }));
        for _ in STREAMS {
            p.accept(2_050_000, &hdr(1, 1), &gcs_ack);
        }
        assert_eq!(cmds(p.poll(4_050_000).0), STREAMS.len(), "still pending");
        for _ in STREAMS {
            p.accept(4_100_000, &hdr(1, 1), &ack);
        }
        assert!(p.poll(6_500_000).0.iter().all(|m| m.message_id() == 0));
        // Boot time runs forward: no reboot. Backwards: reboot, streams again.
        assert!(p
            .accept(4_600_000, &hdr(1, 1), &systime(60_000))
            .1
            .is_empty());
        assert!(p
            .accept(4_700_000, &hdr(1, 1), &systime(60_100))
            .1
            .is_empty());
        let (_, ev) = p.accept(4_800_000, &hdr(1, 1), &systime(300));
        assert_eq!(ev, vec![ProtocolEvent::VehicleRebooted]);
        assert_eq!(p.boots(), 1);
        assert_eq!(cmds(p.poll(4_800_000).0), STREAMS.len());
    }

    #[test]
    fn answers_timesync_requests_with_our_clock_in_ns() {
        let mut p = LinkProtocol::new(cfg());
        p.accept(0, &hdr(1, 1), &vehicle_hb());
        let req = |tc1| {
            AnyMessage::Apm(MavMessage::TIMESYNC(apm::TIMESYNC_DATA {
                tc1,
                ts1: 123_456_789,
                target_system: 0,
                target_component: 0,
            }))
        };
        assert!(p.accept(2_500_000, &hdr(1, 1), &req(0)).0);
        let r = p.take_replies();
        let [AnyMessage::Apm(MavMessage::TIMESYNC(t))] = r.as_slice() else {
            panic!("{r:?}")
        };
        assert_eq!(
            (t.tc1, t.ts1, t.target_system, t.target_component),
            (2_500_000_000, 123_456_789, 1, 1)
        );
        assert!(p.take_replies().is_empty());
        // A reply (tc1 != 0) is not answered; nor a request from another system.
        p.accept(2_600_000, &hdr(1, 1), &req(5));
        p.accept(2_600_000, &hdr(9, 1), &req(0));
        assert!(p.take_replies().is_empty());
    }

    #[test]
    fn vehicle_lost_after_five_silent_seconds_and_found_again() {
        let mut p = LinkProtocol::new(cfg());
        p.accept(0, &hdr(1, 1), &vehicle_hb());
        assert!(p.poll(5_000_000).1.is_empty());
        assert_eq!(p.poll(5_000_001).1, vec![ProtocolEvent::VehicleLost]);
        let (_, ev) = p.accept(6_000_000, &hdr(1, 1), &vehicle_hb());
        assert!(matches!(ev.as_slice(), [ProtocolEvent::VehicleFound(_)]));
    }

    #[test]
    fn configured_system_id_only_accepts_that_vehicle() {
        let mut p = LinkProtocol::new(ProtocolConfig {
            system_id: Some(2),
            ..cfg()
        });
        assert_eq!(p.system_id(), 2);
        assert!(!p.accept(0, &hdr(1, 1), &vehicle_hb()).0);
        assert!(p.accept(0, &hdr(2, 1), &vehicle_hb()).0);
    }
}
