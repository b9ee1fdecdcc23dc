//! The one sans-IO MAVLink framer, used by the link (streams and
//! datagrams), the tlog reader and the tests alike: locate a frame's
//! fields ([`parse_header`]), check its CRC and decode it ([`check`],
//! [`decode`]), and split a byte stream into frames ([`FrameBuffer`]).
//!
//! The CRC is MAVLink's X.25 (CRC-16/MCRF4XX) with the dialect's
//! `CRC_EXTRA`, computed with the `crc` crate's slice-by-16 table: the same
//! function as [`mavlink::calculate_crc`] (a test holds them equal), about
//! a fifth of the replay's time with mavlink-core's byte-wise one. The
//! signature check is mavlink-core's own
//! ([`mavlink::SigningData::verify_signature`] on a
//! [`mavlink::MAVLinkV2MessageRaw`]). mavlink-core's readers are
//! not used for the frame boundaries because they pull from a `Read` and
//! give no way to keep a partial frame between two reads without losing
//! it, nor to learn a frame's length and header before its id is known
//! (the tlog reader must step over records of messages this build does not
//! know, and resynchronise one byte at a time inside a damaged file).

use crate::link::dialect::AnyMessage;
use mavlink::{MavHeader, MavlinkVersion, Message};

/// MAVLink 1 start-of-frame marker.
pub const STX_V1: u8 = 0xFE;
/// MAVLink 2 start-of-frame marker.
pub const STX_V2: u8 = 0xFD;
/// Largest MAVLink 2 frame (header, payload, CRC, signature).
pub const MAX_FRAME_LEN: usize = 1 + 9 + 255 + 2 + 13;
/// MAVLink 2 incompatibility flag: the frame carries a 13-byte signature.
const IFLAG_SIGNED: u8 = 0x01;
/// Never hold more than this many undecoded bytes.
const MAX_BUFFER: usize = 64 * 1024;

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
    /// MAVLink 2 frame with a signature.
    pub signed: bool,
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

/// The outcome of a frame's checksum test.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Crc {
    Valid,
    Invalid,
    /// A message id this build does not know: the CRC cannot be checked.
    UnknownId,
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
                signed: false,
            })
        }
        STX_V2 => {
            if bytes.len() < 10 {
                return Err(FrameProblem::Incomplete(10));
            }
            let incompat = bytes[2];
            if incompat & !IFLAG_SIGNED != 0 {
                return Err(FrameProblem::UnsupportedFlags);
            }
            let payload_len = bytes[1] as usize;
            let signed = incompat & IFLAG_SIGNED != 0;
            Ok(FrameHeader {
                version: 2,
                seq: bytes[4],
                sys_id: bytes[5],
                comp_id: bytes[6],
                msg_id: u32::from_le_bytes([bytes[7], bytes[8], bytes[9], 0]),
                payload_offset: 10,
                payload_len,
                frame_len: 10 + payload_len + 2 + if signed { 13 } else { 0 },
                signed,
            })
        }
        _ => Err(FrameProblem::NoMarker),
    }
}

impl FrameHeader {
    /// The payload slice of `frame` (which must hold the whole frame).
    pub fn payload<'a>(&self, frame: &'a [u8]) -> &'a [u8] {
        let end = (self.payload_offset + self.payload_len).min(frame.len());
        &frame[self.payload_offset.min(end)..end]
    }

    pub fn mavlink_version(&self) -> MavlinkVersion {
        if self.version == 1 {
            MavlinkVersion::V1
        } else {
            MavlinkVersion::V2
        }
    }

    pub fn mav_header(&self) -> MavHeader {
        MavHeader {
            system_id: self.sys_id as u32,
            component_id: self.comp_id,
            sequence: self.seq,
        }
    }
}

/// True when this build knows the message id (ardupilotmega, common, reckon).
pub fn is_known_id(msg_id: u32) -> bool {
    AnyMessage::default_message_from_id(msg_id).is_some()
}

fn raw_v2(frame: &[u8]) -> mavlink::MAVLinkV2MessageRaw {
    let mut raw = mavlink::MAVLinkV2MessageRaw::new();
    let n = frame.len().min(raw.as_slice().len());
    raw.as_mut_slice()[..n].copy_from_slice(&frame[..n]);
    raw
}

/// MAVLink's X.25 checksum (CRC-16/MCRF4XX), table-driven. An immutable
/// lookup table (8 KiB), not state.
static X25: crc::Crc<u16, crc::Table<16>> =
    crc::Crc::<u16, crc::Table<16>>::new(&crc::CRC_16_MCRF4XX);

/// The MAVLink checksum of `data` (a frame from its length byte to the
/// end of the payload) with the message's `CRC_EXTRA`: equal to
/// [`mavlink::calculate_crc`].
pub fn x25_crc(data: &[u8], extra_crc: u8) -> u16 {
    let mut d = X25.digest();
    d.update(data);
    d.update(&[extra_crc]);
    d.finalize()
}

/// Check the CRC of `frame` (exactly one whole frame described by `h`):
/// MAVLink's X.25 ([`x25_crc`]) with the dialect's `CRC_EXTRA`, computed in
/// place (no copy of the frame: the tlog reader checks millions of records
/// a second).
pub fn check(h: &FrameHeader, frame: &[u8]) -> Crc {
    let end = h.payload_offset + h.payload_len;
    if frame.len() < h.frame_len || frame.len() < end + 2 {
        return Crc::Invalid;
    }
    if !is_known_id(h.msg_id) {
        return Crc::UnknownId;
    }
    let want = u16::from_le_bytes([frame[end], frame[end + 1]]);
    if x25_crc(&frame[1..end], AnyMessage::extra_crc(h.msg_id)) == want {
        Crc::Valid
    } else {
        Crc::Invalid
    }
}

/// Decode the message of a whole, CRC-checked frame.
pub fn decode(h: &FrameHeader, frame: &[u8]) -> Option<AnyMessage> {
    AnyMessage::parse(h.mavlink_version(), h.msg_id, h.payload(frame)).ok()
}

/// Whether the frame passes MAVLink 2 signature verification with
/// `signing` (MAVLink 1 and unsigned frames per its `allow_unsigned`).
pub fn signature_ok(h: &FrameHeader, frame: &[u8], signing: &mavlink::SigningData) -> bool {
    if h.version == 1 {
        // An unsigned frame: mavlink-core answers its `allow_unsigned`.
        return signing.verify_signature(&mavlink::MAVLinkV2MessageRaw::new());
    }
    signing.verify_signature(&raw_v2(frame))
}

/// One frame received from a byte stream or a datagram: the decoded
/// message and the frame exactly as it arrived (signature included).
#[derive(Debug, Clone, PartialEq)]
pub struct ReceivedFrame {
    pub header: MavHeader,
    pub msg: AnyMessage,
    pub raw: Vec<u8>,
}

/// Splits a byte stream (TCP, serial, or one UDP datagram) into frames.
/// Split frames wait for their rest; junk and CRC failures are skipped one
/// byte at a time so an embedded start marker is not lost.
#[derive(Default)]
pub struct FrameBuffer {
    buf: Vec<u8>,
    signing: Option<std::sync::Arc<mavlink::SigningData>>,
    /// Bytes skipped as junk or bad frames.
    pub skipped_bytes: u64,
    /// CRC-valid frames dropped whole (signature verification failed, bad enum value).
    pub dropped_frames: u64,
}

impl FrameBuffer {
    pub fn new() -> Self {
        Self::default()
    }

    /// Verify MAVLink 2 signatures with `signing`.
    pub fn with_signing(signing: Option<std::sync::Arc<mavlink::SigningData>>) -> Self {
        FrameBuffer {
            signing,
            ..Self::default()
        }
    }

    /// Feed bytes; returns every frame they complete.
    pub fn push(&mut self, bytes: &[u8]) -> Vec<ReceivedFrame> {
        self.buf.extend_from_slice(bytes);
        let mut out = Vec::new();
        let used = split_frames(
            &self.buf,
            self.signing.as_deref(),
            &mut out,
            &mut self.skipped_bytes,
            &mut self.dropped_frames,
        );
        self.buf.drain(..used);
        if self.buf.len() > MAX_BUFFER {
            self.skipped_bytes += self.buf.len() as u64;
            self.buf.clear();
        }
        out
    }
}

/// Every whole frame of `bytes` into `out`; returns how many bytes were
/// consumed (the rest is the start of an incomplete frame).
fn split_frames(
    bytes: &[u8],
    signing: Option<&mavlink::SigningData>,
    out: &mut Vec<ReceivedFrame>,
    skipped_bytes: &mut u64,
    dropped_frames: &mut u64,
) -> usize {
    let mut start = 0;
    while start < bytes.len() {
        let b = &bytes[start..];
        let h = match parse_header(b) {
            Ok(h) => h,
            Err(FrameProblem::Incomplete(_)) => break,
            Err(_) => {
                start += 1;
                *skipped_bytes += 1;
                continue;
            }
        };
        if b.len() < h.frame_len {
            break;
        }
        let f = &b[..h.frame_len];
        // The candidate must be one CRC-valid frame starting here: a stray
        // start marker must not swallow the real frames that follow it.
        if check(&h, f) != Crc::Valid {
            start += 1;
            *skipped_bytes += 1;
            continue;
        }
        // A whole frame: decoded, or dropped whole (signature verification
        // failed, or a field the dialect refuses).
        let verified = signing.is_none_or(|s| signature_ok(&h, f, s));
        match decode(&h, f).filter(|_| verified) {
            Some(msg) => out.push(ReceivedFrame {
                header: h.mav_header(),
                msg,
                raw: f.to_vec(),
            }),
            None => *dropped_frames += 1,
        }
        start += h.frame_len;
    }
    start
}

/// Every complete, CRC-valid frame in `bytes` (MAVLink 1 or 2), in order,
/// verifying MAVLink 2 signatures with `signing` when given (frames that
/// fail are dropped; unsigned ones per its `allow_unsigned`). Junk and
/// frames of unknown ids are skipped; an incomplete last frame is ignored.
pub fn frames_in(bytes: &[u8], signing: Option<&mavlink::SigningData>) -> Vec<ReceivedFrame> {
    let mut out = Vec::new();
    let (mut skipped, mut dropped) = (0, 0);
    split_frames(bytes, signing, &mut out, &mut skipped, &mut dropped);
    out
}

/// Frames for the unit tests of the modules that read and write frames.
#[cfg(test)]
pub mod test_support {
    use super::*;
    use crate::link::dialect::{apm, encode_v2};

    /// An ArduSub HEARTBEAT from system 1, component 1 (21 bytes).
    pub fn heartbeat(seq: u8) -> Vec<u8> {
        let hb = apm::HEARTBEAT_DATA {
            custom_mode: 0,
            mavtype: apm::MavType::MAV_TYPE_SUBMARINE,
            autopilot: apm::MavAutopilot::MAV_AUTOPILOT_ARDUPILOTMEGA,
            base_mode: apm::MavModeFlag::from_bits_truncate(81),
            system_status: apm::MavState::MAV_STATE_ACTIVE,
            mavlink_version: 3,
        };
        let h = MavHeader {
            system_id: 1,
            component_id: 1,
            sequence: seq,
        };
        encode_v2(h, &AnyMessage::Apm(apm::MavMessage::HEARTBEAT(hb)))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::link::dialect::{apm, encode_v2};

    fn frame(seq: u8) -> Vec<u8> {
        let h = MavHeader {
            system_id: 1,
            component_id: 1,
            sequence: seq,
        };
        encode_v2(
            h,
            &AnyMessage::Apm(apm::MavMessage::SYSTEM_TIME(apm::SYSTEM_TIME_DATA {
                time_unix_usec: 1,
                time_boot_ms: seq as u32,
            })),
        )
    }

    #[test]
    fn split_back_to_back_and_junk() {
        let mut fb = FrameBuffer::new();
        let mut all = vec![0x00, 0xFD, 0x01];
        all.extend(frame(1));
        all.extend(frame(2));
        let mut bad = frame(3);
        bad[12] ^= 0x55; // payload corrupted: CRC fails
        all.extend(bad);
        all.extend(frame(4));
        let mut got = Vec::new();
        for chunk in all.chunks(5) {
            got.extend(fb.push(chunk).into_iter().map(|f| f.header.sequence));
        }
        assert_eq!(got, vec![1, 2, 4]);
        assert!(fb.skipped_bytes > 0);
        assert!(fb.buf.is_empty());
    }

    #[test]
    fn signed_stream_verified_and_a_bad_signature_drops_only_that_frame() {
        use crate::link::dialect::encode_v2_signed;
        use mavlink::{SigningConfig, SigningData};
        let key = [42u8; 32];
        let tx = SigningData::from_config(SigningConfig::new(key, 1, true, false));
        let h = |s| MavHeader {
            system_id: 1,
            component_id: 1,
            sequence: s,
        };
        let m = AnyMessage::Apm(apm::MavMessage::HEARTBEAT(Default::default()));
        let mut bytes = encode_v2_signed(h(1), &m, &tx);
        let mut forged = encode_v2_signed(h(2), &m, &tx);
        let n = forged.len();
        forged[n - 1] ^= 1; // last signature byte: CRC still fine, signature not
        bytes.extend(forged);
        bytes.extend(encode_v2_signed(h(3), &m, &tx));
        bytes.extend(frame(4)); // unsigned
        let rx = std::sync::Arc::new(SigningData::from_config(SigningConfig::new(
            key, 0, true, false,
        )));
        let mut fb = FrameBuffer::with_signing(Some(rx));
        let got: Vec<u8> = fb
            .push(&bytes)
            .into_iter()
            .map(|f| f.header.sequence)
            .collect();
        assert_eq!(got, vec![1, 3]);
        assert_eq!(fb.dropped_frames, 2);
    }

    #[test]
    fn x25_is_mavlink_cores_crc() {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        for len in 0..300 {
            let data: Vec<u8> = (0..len).map(|_| rng.gen()).collect();
            let extra: u8 = rng.gen();
            assert_eq!(
                x25_crc(&data, extra),
                mavlink::calculate_crc(&data, extra),
                "{len} bytes, extra {extra}"
            );
        }
        // CRC-16/MCRF4XX's check value (over "123456789", the last byte
        // standing for CRC_EXTRA).
        assert_eq!(x25_crc(b"12345678", b'9'), 0x6F91);
    }

    #[test]
    fn one_byte_at_a_time() {
        let mut fb = FrameBuffer::new();
        let f = frame(9);
        let mut n = 0;
        for b in &f {
            n += fb.push(std::slice::from_ref(b)).len();
        }
        assert_eq!(n, 1);
    }

    #[test]
    fn headers_of_both_versions_and_bad_candidates() {
        let f = frame(7);
        let h = parse_header(&f).unwrap();
        assert_eq!(
            (h.version, h.seq, h.sys_id, h.comp_id, h.msg_id),
            (2, 7, 1, 1, 2)
        );
        assert_eq!(h.frame_len, f.len());
        assert_eq!(check(&h, &f), Crc::Valid);
        let mut bad = f.clone();
        bad[10] ^= 1;
        assert_eq!(check(&h, &bad), Crc::Invalid);
        assert_eq!(parse_header(&f[..5]), Err(FrameProblem::Incomplete(10)));
        assert_eq!(parse_header(&[0x00, 1]), Err(FrameProblem::NoMarker));
        let mut flags = f.clone();
        flags[2] = 0x04;
        assert_eq!(parse_header(&flags), Err(FrameProblem::UnsupportedFlags));
        // MAVLink 1, built by mavlink-core.
        let mut v1 = mavlink::MAVLinkV1MessageRaw::new();
        v1.serialize_message(
            MavHeader {
                system_id: 3,
                component_id: 4,
                sequence: 5,
            },
            &AnyMessage::Apm(apm::MavMessage::HEARTBEAT(Default::default())),
        );
        let v1 = v1.raw_bytes().to_vec();
        let h1 = parse_header(&v1).unwrap();
        assert_eq!((h1.version, h1.seq, h1.sys_id, h1.msg_id), (1, 5, 3, 0));
        assert_eq!(check(&h1, &v1), Crc::Valid);
        let mut fb = FrameBuffer::new();
        let got = fb.push(&v1);
        assert_eq!(got.len(), 1);
        assert_eq!(got[0].raw, v1, "the frame as it arrived");
        // An unknown id cannot be checked.
        let mut unknown = f.clone();
        unknown[7] = 0xFF;
        unknown[8] = 0xFF;
        unknown[9] = 0x0F;
        assert_eq!(
            check(&parse_header(&unknown).unwrap(), &unknown),
            Crc::UnknownId
        );
    }
}
