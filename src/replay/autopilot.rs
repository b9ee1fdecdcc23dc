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
use crate::link::protocol::{LinkProtocol, ProtocolConfig};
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

    /// Samples from one frame received at host time `time_us`.
    pub fn decode(&mut self, time_us: u64, h: &FrameHeader, payload: &[u8]) -> Vec<Input> {
        let v = if h.version == 1 {
            MavlinkVersion::V1
        } else {
            MavlinkVersion::V2
        };
        let Ok(msg) = AnyMessage::parse(v, h.msg_id, payload) else {
            return Vec::new();
        };
        let accepted = match self.fixed {
            Some(id) => id == (h.sys_id, h.comp_id),
            None => {
                let hdr = MavHeader {
                    system_id: h.sys_id as u32,
                    component_id: h.comp_id,
                    sequence: h.seq,
                };
                self.protocol.accept(time_us, &hdr, &msg).0
            }
        };
        if !accepted {
            return Vec::new();
        }
        inbound::decode(&self.mavlink, &msg, time_us)
            .into_iter()
            .filter_map(|s| match s {
                AutopilotSample::Input(i) => Some(i),
                AutopilotSample::AttitudeHeading(h) => Some(Input::Heading(h)),
                _ => None,
            })
            .collect()
    }
}
