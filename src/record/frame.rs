//! Sans-IO MAVLink frame helpers: locate a frame's fields, check its CRC
//! against a table of known messages, build frames from payloads.
//!
//! The CRC check uses rust-mavlink's [`mavlink::calculate_crc`] and the
//! `CRC_EXTRA` bytes of the generated `ardupilotmega` dialect plus reckon's
//! own messages ([`super::reckon_msgs`]).

use std::sync::OnceLock;

/// MAVLink 1 start-of-frame marker.
pub const STX_V1: u8 = 0xFE;
/// MAVLink 2 start-of-frame marker.
pub const STX_V2: u8 = 0xFD;
/// Largest MAVLink 2 frame (header, payload, CRC, signature).
pub const MAX_FRAME_LEN: usize = 1 + 9 + 255 + 2 + 13;

/// Header fields of one framed MAVLink message.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct FrameHeader {
    /// 1 or 2.
    pub version: u8,
    pub seq: u8,
    pub sys_id: u8,
    pub comp_id: u8,
    pub msg_id: u32,
    /// Offset of the payload inside the frame.
    pub payload_offset: usize,
    pub payload_len: usize,
    /// Whole frame length including CRC and signature.
    pub frame_len: usize,
}

/// Why a candidate is not a frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FrameProblem {
    /// Not enough bytes yet; the number is how many the frame needs in total.
    Incomplete(usize),
    /// First byte is not a MAVLink marker.
    NoMarker,
    /// MAVLink 2 incompatibility flags this reader does not understand.
    UnsupportedFlags,
}

/// Parse the header of the frame starting at `bytes[0]`.
pub fn parse_header(bytes: &[u8]) -> Result<FrameHeader, FrameProblem> {
    let Some(&stx) = bytes.first() else {
        return Err(FrameProblem::Incomplete(1));
    };
    match stx {
        STX_V1 => {
            if bytes.len() < 6 {
                return Err(FrameProblem::Incomplete(6));
            }
            let payload_len = bytes[1] as usize;
            Ok(FrameHeader {
                version: 1,
                seq: bytes[2],
                sys_id: bytes[3],
                comp_id: bytes[4],
                msg_id: bytes[5] as u32,
                payload_offset: 6,
                payload_len,
                frame_len: 6 + payload_len + 2,
            })
        }
        STX_V2 => {
            if bytes.len() < 10 {
                return Err(FrameProblem::Incomplete(10));
            }
            let incompat = bytes[2];
            if incompat & !0x01 != 0 {
                return Err(FrameProblem::UnsupportedFlags);
            }
            let payload_len = bytes[1] as usize;
            let sig = if incompat & 0x01 != 0 { 13 } else { 0 };
            Ok(FrameHeader {
                version: 2,
                seq: bytes[4],
                sys_id: bytes[5],
                comp_id: bytes[6],
                msg_id: u32::from_le_bytes([bytes[7], bytes[8], bytes[9], 0]),
                payload_offset: 10,
                payload_len,
                frame_len: 10 + payload_len + 2 + sig,
            })
        }
        _ => Err(FrameProblem::NoMarker),
    }
}

impl FrameHeader {
    /// The payload slice of `frame` (which must hold the whole frame).
    pub fn payload<'a>(&self, frame: &'a [u8]) -> &'a [u8] {
        &frame[self.payload_offset..self.payload_offset + self.payload_len]
    }

    /// True if the frame's checksum matches with `extra_crc`.
    pub fn crc_ok(&self, frame: &[u8], extra_crc: u8) -> bool {
        let end = self.payload_offset + self.payload_len;
        if frame.len() < end + 2 {
            return false;
        }
        let expected = u16::from_le_bytes([frame[end], frame[end + 1]]);
        mavlink::calculate_crc(&frame[1..end], extra_crc) == expected
    }
}

/// `CRC_EXTRA` of every message this build knows: ardupilotmega (which
/// includes common) and reckon's dialect. `None` for unknown ids.
pub fn known_extra_crc(msg_id: u32) -> Option<u8> {
    static TABLE: OnceLock<Vec<Option<u8>>> = OnceLock::new();
    if let Some(extra) = super::reckon_msgs::extra_crc(msg_id) {
        return Some(extra);
    }
    let table = TABLE.get_or_init(|| {
        use mavlink::Message;
        (0..=u16::MAX as u32)
            .map(|id| {
                mavlink::dialects::ardupilotmega::MavMessage::default_message_from_id(id)
                    .map(|_| mavlink::dialects::ardupilotmega::MavMessage::extra_crc(id))
            })
            .collect()
    });
    table.get(msg_id as usize).copied().flatten()
}

/// Build an unsigned MAVLink 2 frame around `payload` (trailing zero bytes
/// are trimmed as the MAVLink 2 specification requires, keeping at least one).
pub fn build_v2(
    seq: u8,
    sys_id: u8,
    comp_id: u8,
    msg_id: u32,
    extra_crc: u8,
    payload: &[u8],
) -> Vec<u8> {
    let mut len = payload.len().min(255);
    while len > 1 && payload[len - 1] == 0 {
        len -= 1;
    }
    let id = msg_id.to_le_bytes();
    let mut out = Vec::with_capacity(12 + len);
    out.extend_from_slice(&[
        STX_V2, len as u8, 0, 0, seq, sys_id, comp_id, id[0], id[1], id[2],
    ]);
    out.extend_from_slice(&payload[..len]);
    let crc = mavlink::calculate_crc(&out[1..], extra_crc);
    out.extend_from_slice(&crc.to_le_bytes());
    out
}

/// Serialise a message of the `ardupilotmega` dialect (or any [`mavlink::Message`])
/// into a MAVLink 2 frame.
pub fn build_v2_message<M: mavlink::Message>(seq: u8, sys_id: u8, comp_id: u8, msg: &M) -> Vec<u8> {
    let mut payload = [0u8; 255];
    let n = msg.ser(mavlink::MavlinkVersion::V2, &mut payload);
    build_v2(
        seq,
        sys_id,
        comp_id,
        msg.message_id(),
        M::extra_crc(msg.message_id()),
        &payload[..n],
    )
}

/// A payload as the receiver sees it: MAVLink 2 trims trailing zeros, so
/// the decoder pads the payload back to the message's full length.
pub fn padded<const N: usize>(payload: &[u8]) -> [u8; N] {
    let mut out = [0u8; N];
    let n = payload.len().min(N);
    out[..n].copy_from_slice(&payload[..n]);
    out
}

/// The MAVLink `CRC_EXTRA` computed as mavgen does, from the message name and
/// its base fields in wire order (`(c_type, name, array_len)`).
pub fn compute_extra_crc(name: &str, fields_wire_order: &[(&str, &str, u8)]) -> u8 {
    fn acc(crc: &mut u16, bytes: &[u8]) {
        for &b in bytes {
            let mut tmp = b ^ (*crc & 0xff) as u8;
            tmp ^= tmp << 4;
            let t = tmp as u16;
            *crc = (*crc >> 8) ^ (t << 8) ^ (t << 3) ^ (t >> 4);
        }
    }
    let mut crc = 0xffffu16;
    acc(&mut crc, name.as_bytes());
    acc(&mut crc, b" ");
    for (ty, fname, array_len) in fields_wire_order {
        acc(&mut crc, ty.as_bytes());
        acc(&mut crc, b" ");
        acc(&mut crc, fname.as_bytes());
        acc(&mut crc, b" ");
        if *array_len > 0 {
            acc(&mut crc, &[*array_len]);
        }
    }
    ((crc & 0xff) ^ (crc >> 8)) as u8
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn extra_crc_of_heartbeat_matches_mavgen() {
        let fields = [
            ("uint32_t", "custom_mode", 0),
            ("uint8_t", "type", 0),
            ("uint8_t", "autopilot", 0),
            ("uint8_t", "base_mode", 0),
            ("uint8_t", "system_status", 0),
            ("uint8_t", "mavlink_version", 0),
        ];
        assert_eq!(compute_extra_crc("HEARTBEAT", &fields), 50);
        assert_eq!(known_extra_crc(0), Some(50));
        assert_eq!(known_extra_crc(24), Some(24)); // GPS_RAW_INT
        assert_eq!(known_extra_crc(4_000_000), None);
    }

    #[test]
    fn built_frame_parses_and_checks() {
        let f = build_v2(7, 1, 191, 0, 50, &[1, 0, 0, 0, 2, 3, 4, 5, 3]);
        let h = parse_header(&f).unwrap();
        assert_eq!(
            (h.version, h.seq, h.sys_id, h.comp_id, h.msg_id),
            (2, 7, 1, 191, 0)
        );
        assert_eq!(h.frame_len, f.len());
        assert!(h.crc_ok(&f, 50));
        assert!(!h.crc_ok(&f, 51));
        assert_eq!(parse_header(&f[..5]), Err(FrameProblem::Incomplete(10)));
        assert_eq!(parse_header(&[0x00, 1]), Err(FrameProblem::NoMarker));
    }
}
