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

use crate::link::dialect::{known_extra_crc, AnyMessage};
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
    known_extra_crc(msg_id).is_some()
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
    // A lookup in the dialects' sorted id lists (no message is built).
    let Some(extra) = known_extra_crc(h.msg_id) else {
        return Crc::UnknownId;
    };
    let want = u16::from_le_bytes([frame[end], frame[end + 1]]);
    if x25_crc(&frame[1..end], extra) == want {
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

/// What the framer does with a candidate frame whose claimed length runs
/// past the bytes it has: the one difference between a stream and a
/// datagram.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Mode {
    /// TCP, serial: more bytes will come. The candidate waits for its rest
    /// — at most [`MAX_FRAME_LEN`] bytes — and then its CRC decides: a
    /// stray start marker delays the frames behind it by at most its
    /// claimed length, and loses none of them.
    #[default]
    Stream,
    /// One UDP datagram: it is all there is. An incomplete candidate is
    /// junk (one byte skipped, the scan goes on), so a stray marker with a
    /// large claimed length cannot take the valid frames after it.
    Datagram,
}

/// What a framer met besides the frames it returned. Every skipped byte is
/// counted once; each rejected candidate once, by its reason. A candidate
/// is any start marker with a whole header: a corrupted frame, or a
/// marker byte inside junk.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct FrameCounters {
    /// Frames returned (CRC-valid, decoded, signature verified if asked).
    pub frames: u64,
    /// Bytes skipped: junk, and the first byte of every rejected candidate.
    pub skipped_bytes: u64,
    /// Whole candidates of a known id whose CRC failed.
    pub crc_failed: u64,
    /// Whole candidates of an id this build does not know (another
    /// dialect's frame, or junk): the CRC cannot be checked.
    pub unknown_id: u64,
    /// CRC-valid frames dropped by MAVLink 2 signature verification.
    pub bad_signature: u64,
    /// CRC-valid frames the dialect refuses (e.g. an enum value it does not have).
    pub undecodable: u64,
}

impl FrameCounters {
    /// Add `other` to these counters.
    pub fn add(&mut self, other: &FrameCounters) {
        self.frames += other.frames;
        self.skipped_bytes += other.skipped_bytes;
        self.crc_failed += other.crc_failed;
        self.unknown_id += other.unknown_id;
        self.bad_signature += other.bad_signature;
        self.undecodable += other.undecodable;
    }
}

/// The one framer: splits a byte stream (TCP, serial) or datagrams (UDP,
/// one [`FrameBuffer::push`] per datagram) into frames, per its [`Mode`].
/// Junk and rejected candidates are skipped one byte at a time so that a
/// start marker inside them is not lost.
#[derive(Default)]
pub struct FrameBuffer {
    buf: Vec<u8>,
    mode: Mode,
    signing: Option<std::sync::Arc<mavlink::SigningData>>,
    /// What was met besides the frames returned.
    pub counters: FrameCounters,
}

impl FrameBuffer {
    /// A stream framer without signature verification.
    pub fn new() -> Self {
        Self::default()
    }

    /// A stream framer verifying MAVLink 2 signatures with `signing`.
    pub fn with_signing(signing: Option<std::sync::Arc<mavlink::SigningData>>) -> Self {
        Self::with_mode(Mode::Stream, signing)
    }

    /// A framer of `mode` verifying MAVLink 2 signatures with `signing`.
    pub fn with_mode(mode: Mode, signing: Option<std::sync::Arc<mavlink::SigningData>>) -> Self {
        FrameBuffer {
            mode,
            signing,
            ..Self::default()
        }
    }

    pub fn mode(&self) -> Mode {
        self.mode
    }

    /// Bytes held back: the start of an incomplete frame (stream mode).
    pub fn pending(&self) -> usize {
        self.buf.len()
    }

    /// The counters so far, reset to zero.
    pub fn take_counters(&mut self) -> FrameCounters {
        std::mem::take(&mut self.counters)
    }

    /// Feed bytes (the next piece of the stream, or one whole datagram);
    /// returns every frame they complete.
    pub fn push(&mut self, bytes: &[u8]) -> Vec<ReceivedFrame> {
        let mut out = Vec::new();
        let signing = self.signing.as_deref();
        if self.buf.is_empty() {
            // Nothing held back: frame the input in place (every datagram,
            // most stream reads), keeping only an incomplete tail.
            let used = split_frames(bytes, self.mode, signing, &mut out, &mut self.counters);
            self.buf.extend_from_slice(&bytes[used..]);
        } else {
            self.buf.extend_from_slice(bytes);
            let used = split_frames(&self.buf, self.mode, signing, &mut out, &mut self.counters);
            self.buf.drain(..used);
        }
        // A held-back tail is shorter than one frame by construction; the
        // bound is kept as a guard.
        if self.buf.len() > MAX_BUFFER {
            self.counters.skipped_bytes += self.buf.len() as u64;
            self.buf.clear();
        }
        out
    }
}

/// Every whole frame of `bytes` into `out`, counting the rest; returns how
/// many bytes were consumed. In [`Mode::Stream`] the rest is the start of
/// an incomplete frame (fewer than [`MAX_FRAME_LEN`] bytes); in
/// [`Mode::Datagram`] everything is consumed.
fn split_frames(
    bytes: &[u8],
    mode: Mode,
    signing: Option<&mavlink::SigningData>,
    out: &mut Vec<ReceivedFrame>,
    counters: &mut FrameCounters,
) -> usize {
    let mut start = 0;
    while start < bytes.len() {
        let b = &bytes[start..];
        if b[0] != STX_V2 && b[0] != STX_V1 {
            // Junk up to the next marker, in one step.
            let n = memchr::memchr2(STX_V2, STX_V1, b).unwrap_or(b.len());
            start += n;
            counters.skipped_bytes += n as u64;
            continue;
        }
        let whole = match parse_header(b) {
            Ok(h) if b.len() >= h.frame_len => Some(h),
            // Stream: wait for the rest (at most one frame's length; then
            // the CRC decides). Datagram: nothing more will come.
            Ok(_) | Err(FrameProblem::Incomplete(_)) if mode == Mode::Stream => break,
            _ => None,
        };
        match whole.filter(|h| take_frame(h, &b[..h.frame_len], signing, out, counters)) {
            Some(h) => start += h.frame_len,
            None => {
                start += 1;
                counters.skipped_bytes += 1;
            }
        }
    }
    start
}

/// One whole candidate `f` described by `h`: `false` when it is not a
/// frame (CRC failed, unknown id: the caller skips one byte); `true` when
/// it is one, returned or dropped whole (signature verification failed, or
/// a field the dialect refuses).
fn take_frame(
    h: &FrameHeader,
    f: &[u8],
    signing: Option<&mavlink::SigningData>,
    out: &mut Vec<ReceivedFrame>,
    counters: &mut FrameCounters,
) -> bool {
    // The candidate must be one CRC-valid frame starting here: a stray
    // start marker must not swallow the real frames that follow it.
    match check(h, f) {
        Crc::Valid => {}
        Crc::Invalid => {
            counters.crc_failed += 1;
            return false;
        }
        Crc::UnknownId => {
            counters.unknown_id += 1;
            return false;
        }
    }
    if !signing.is_none_or(|s| signature_ok(h, f, s)) {
        counters.bad_signature += 1;
        return true;
    }
    match decode(h, f) {
        Some(msg) => {
            counters.frames += 1;
            out.push(ReceivedFrame {
                header: h.mav_header(),
                msg,
                raw: f.to_vec(),
            });
        }
        None => counters.undecodable += 1,
    }
    true
}

/// Every CRC-valid frame in `bytes` (MAVLink 1 or 2) taken as one whole
/// datagram ([`Mode::Datagram`]), in order, verifying MAVLink 2 signatures
/// with `signing` when given (frames that fail are dropped; unsigned ones
/// per its `allow_unsigned`). Junk, incomplete candidates and frames of
/// unknown ids are skipped.
pub fn frames_in(bytes: &[u8], signing: Option<&mavlink::SigningData>) -> Vec<ReceivedFrame> {
    frames_in_counted(bytes, signing, &mut FrameCounters::default())
}

/// [`frames_in`], adding what it met to `counters`.
pub fn frames_in_counted(
    bytes: &[u8],
    signing: Option<&mavlink::SigningData>,
    counters: &mut FrameCounters,
) -> Vec<ReceivedFrame> {
    let mut out = Vec::new();
    split_frames(bytes, Mode::Datagram, signing, &mut out, counters);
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
mod tests;
