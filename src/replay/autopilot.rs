//! Autopilot frames → navigator samples, for the replay: the very code the
//! live loop runs — [`LinkProtocol::accept`] decides which frames are the
//! vehicle's (from its HEARTBEAT), [`inbound::decode`] turns them into
//! samples with the `[mavlink]` configuration (GPS instance, depth source,
//! water density).
//!
//! `ATTITUDE` headings are returned as `Input::Heading`; the replay applies
//! the bridge's `mavlink.attitude_heading` rule to them.

use crate::link::config::MavlinkConfig;
use crate::link::dialect::AnyMessage;
use crate::link::inbound::{self, AutopilotSample};
use crate::link::outbound::Origin;
use crate::link::protocol::{LinkProtocol, ProtocolConfig, ProtocolEvent};

/// What an autopilot frame tells the outputs.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum AutopilotNews {
    EkfOrigin(Origin),
    Rebooted,
}
use crate::record::frame::FrameHeader;
use crate::sample::Input;
use mavlink::{MavHeader, MavlinkVersion, Message};

pub struct AutopilotDecoder {
    mavlink: MavlinkConfig,
    protocol: LinkProtocol,
    fixed: Option<(u8, u8)>,
}

impl AutopilotDecoder {
    /// `reckon`: reckon's own identity in the log; `fixed`: take only this
    /// sender as the autopilot instead of finding it from its HEARTBEAT.
    pub fn new(mavlink: MavlinkConfig, reckon: (u8, u8), fixed: Option<(u8, u8)>) -> Self {
        let protocol = LinkProtocol::new(ProtocolConfig {
            system_id: mavlink.system_id,
            component_id: reckon.1,
            heartbeat_period_us: 1_000_000,
            stream_interval_us: 200_000,
        });
        AutopilotDecoder {
            mavlink,
            protocol,
            fixed,
        }
    }

    /// The vehicle's system id, once its HEARTBEAT was seen.
    pub fn vehicle_system_id(&self) -> Option<u8> {
        match self.fixed {
            Some((s, _)) => Some(s),
            None => self.protocol.vehicle().map(|v| v.system_id),
        }
    }

    /// Samples from one frame received at host time `time_us`.
    pub fn decode(&mut self, time_us: u64, h: &FrameHeader, payload: &[u8]) -> Vec<Input> {
        self.decode_all(time_us, h, payload).0
    }

    /// Samples, and what matters to the outputs (EKF origin, reboot).
    pub fn decode_all(
        &mut self,
        time_us: u64,
        h: &FrameHeader,
        payload: &[u8],
    ) -> (Vec<Input>, Vec<AutopilotNews>) {
        let v = if h.version == 1 {
            MavlinkVersion::V1
        } else {
            MavlinkVersion::V2
        };
        let Ok(msg) = AnyMessage::parse(v, h.msg_id, payload) else {
            return (Vec::new(), Vec::new());
        };
        let mut news = Vec::new();
        let accepted = match self.fixed {
            Some(id) => id == (h.sys_id, h.comp_id),
            None => {
                let hdr = MavHeader {
                    system_id: h.sys_id as u32,
                    component_id: h.comp_id,
                    sequence: h.seq,
                };
                let (ok, events) = self.protocol.accept(time_us, &hdr, &msg);
                if events.contains(&ProtocolEvent::VehicleRebooted) {
                    news.push(AutopilotNews::Rebooted);
                }
                ok
            }
        };
        if !accepted {
            return (Vec::new(), news);
        }
        let mut inputs = Vec::new();
        for s in inbound::decode(&self.mavlink, &msg, time_us) {
            match s {
                AutopilotSample::Input(i) => inputs.push(i),
                AutopilotSample::AttitudeHeading(h) => inputs.push(Input::Heading(h)),
                AutopilotSample::EkfOrigin {
                    lat_deg,
                    lon_deg,
                    alt_m,
                } => news.push(AutopilotNews::EkfOrigin(Origin {
                    lat_deg,
                    lon_deg,
                    alt_m,
                })),
                AutopilotSample::CommandAck { .. } => {}
            }
        }
        (inputs, news)
    }
}
