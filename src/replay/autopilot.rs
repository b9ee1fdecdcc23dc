//! Autopilot frames → navigator samples, for the replay.
//!
//! PROVISIONAL until the link branch's `link::inbound::decode` is merged:
//! the replay must use the very decoder the live loop uses, so this module
//! is then reduced to a call of it.

use crate::sample::{DepthSample, GpsSample, Input, UtcSample};
use mavlink::dialects::ardupilotmega::MavMessage;
use mavlink::{MavlinkVersion, Message};

/// SYSTEM_TIME before 2020-01-01 means the autopilot has no UTC yet.
const MIN_PLAUSIBLE_UNIX_US: u64 = 1_577_836_800_000_000;

/// Decode one autopilot frame (message id + payload) received at host time `time_us`.
pub fn decode(version: u8, msg_id: u32, payload: &[u8], time_us: u64) -> Vec<Input> {
    let v = if version == 1 {
        MavlinkVersion::V1
    } else {
        MavlinkVersion::V2
    };
    let Ok(msg) = MavMessage::parse(v, msg_id, payload) else {
        return Vec::new();
    };
    match msg {
        MavMessage::GPS_RAW_INT(g) => vec![Input::Gps(GpsSample {
            time_us,
            lat_deg: g.lat as f64 * 1e-7,
            lon_deg: g.lon as f64 * 1e-7,
            alt_m: g.alt as f64 * 1e-3,
            fix_type: g.fix_type as u8,
            h_acc_m: None,
            hdop: (g.eph != u16::MAX).then(|| g.eph as f64 / 100.0),
            satellites: (g.satellites_visible != u8::MAX).then_some(g.satellites_visible),
        })],
        MavMessage::GLOBAL_POSITION_INT(p) => {
            vec![Input::Depth(DepthSample {
                time_us,
                depth_m: -(p.relative_alt as f64) * 1e-3,
            })]
        }
        MavMessage::SYSTEM_TIME(t) if t.time_unix_usec >= MIN_PLAUSIBLE_UNIX_US => {
            vec![Input::Utc(UtcSample {
                time_us,
                unix_time_us: t.time_unix_usec,
            })]
        }
        _ => Vec::new(),
    }
}
