//! Sans-IO MAVLink framing for byte streams (TCP, serial): bytes in, typed
//! frames out. Split frames wait for their rest; junk and CRC failures are
//! skipped one byte at a time so an embedded start marker is not lost.

use crate::link::dialect::{decode_all, AnyMessage};
use mavlink::MavHeader;

const STX_V1: u8 = 0xFE;
const STX_V2: u8 = 0xFD;
/// Never hold more than this many undecoded bytes.
const MAX_BUFFER: usize = 64 * 1024;

#[derive(Debug, Default)]
pub struct FrameBuffer {
    buf: Vec<u8>,
    /// Bytes skipped as junk or bad frames.
    pub skipped_bytes: u64,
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
            let frames = if crc_ok(&b[..n]) {
                decode_all(&b[..n])
            } else {
                Vec::new()
            };
            if frames.len() == 1 {
                out.extend(frames);
                start += n;
            } else {
                start += 1;
                self.skipped_bytes += 1;
            }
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
