//! Sans-IO MAVLink framing for byte streams (TCP, serial): bytes in, typed
//! frames out. Split frames wait for their rest; junk and CRC failures are
//! skipped one byte at a time so an embedded start marker is not lost.

use crate::link::dialect::{decode_all_signed, AnyMessage};
use mavlink::MavHeader;

const STX_V1: u8 = 0xFE;
const STX_V2: u8 = 0xFD;
/// Never hold more than this many undecoded bytes.
const MAX_BUFFER: usize = 64 * 1024;

#[derive(Default)]
pub struct FrameBuffer {
    buf: Vec<u8>,
    signing: Option<std::sync::Arc<mavlink::SigningData>>,
    /// Bytes skipped as junk or bad frames.
    pub skipped_bytes: u64,
    /// CRC-valid frames dropped whole (signature verification failed, bad enum value).
    pub dropped_frames: u64,
}

fn frame_len(b: &[u8]) -> Option<usize> {
    match *b.first()? {
        STX_V2 => {
            let len = *b.get(1)? as usize;
            let incompat = *b.get(2)?;
            let signed = if incompat & 0x01 != 0 { 13 } else { 0 };
            Some(10 + len + 2 + signed)
        }
        STX_V1 => Some(6 + *b.get(1)? as usize + 2),
        _ => None,
    }
}

/// Whether `f` (exactly one candidate frame) carries a valid checksum.
fn crc_ok(f: &[u8]) -> bool {
    use mavlink::Message;
    let (hdr_end, msgid) = match f[0] {
        STX_V2 if f.len() >= 12 => (10, u32::from_le_bytes([f[7], f[8], f[9], 0])),
        STX_V1 if f.len() >= 8 => (6, u32::from(f[5])),
        _ => return false,
    };
    let end = hdr_end + f[1] as usize;
    if f.len() < end + 2 {
        return false;
    }
    let want = u16::from_le_bytes([f[end], f[end + 1]]);
    mavlink::calculate_crc(&f[1..end], AnyMessage::extra_crc(msgid)) == want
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
    pub fn push(&mut self, bytes: &[u8]) -> Vec<(MavHeader, AnyMessage)> {
        self.buf.extend_from_slice(bytes);
        let mut out = Vec::new();
        let mut start = 0;
        while start < self.buf.len() {
            let b = &self.buf[start..];
            if b[0] != STX_V1 && b[0] != STX_V2 {
                start += 1;
                self.skipped_bytes += 1;
                continue;
            }
            let Some(n) = frame_len(b) else { break };
            if b.len() < n {
                break;
            }
            // The candidate must be one CRC-valid frame starting here: a stray
            // start marker must not swallow the real frames that follow it.
            if crc_ok(&b[..n]) {
                // A whole frame: decoded, or dropped whole (signature
                // verification failed, or a field the dialect refuses).
                let frames = decode_all_signed(&b[..n], self.signing.as_deref());
                if frames.is_empty() {
                    self.dropped_frames += 1;
                }
                out.extend(frames);
                start += n;
                continue;
            }
            start += 1;
            self.skipped_bytes += 1;
        }
        self.buf.drain(..start);
        if self.buf.len() > MAX_BUFFER {
            self.skipped_bytes += self.buf.len() as u64;
            self.buf.clear();
        }
        out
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
            got.extend(fb.push(chunk).into_iter().map(|(h, _)| h.sequence));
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
            .map(|(h, _)| h.sequence)
            .collect();
        assert_eq!(got, vec![1, 3]);
        assert_eq!(fb.dropped_frames, 2);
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
}
