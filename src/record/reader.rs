//! Streaming tlog reader: `(time_unix_us, frame)` records, CRC-checked,
//! garbage skipped and counted, a truncated tail detected. Bounded memory
//! (one fixed buffer), never panics on any input.

use crate::link::framing::{
    check, parse_header, Crc, FrameHeader, FrameProblem, MAX_FRAME_LEN, STX_V1, STX_V2,
};
use serde::{Deserialize, Serialize};
use std::io::{self, Read};
use std::path::Path;

const BUF_LEN: usize = 64 * 1024;
/// After a resynchronisation a candidate's timestamp must lie within this
/// distance of the last good record's (µs) to be believed.
const RESYNC_WINDOW_US: u64 = 3_600_000_000;

/// What the reader met besides good records.
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct ReadStats {
    /// Whole records returned.
    pub records: u64,
    /// Of these, frames whose message id is unknown to this build (CRC not checkable).
    pub unverified: u64,
    /// Candidates rejected (bad CRC, unsupported flags, implausible timestamp).
    pub corrupt: u64,
    /// Bytes skipped while resynchronising.
    pub garbage_bytes: u64,
    /// Number of resynchronisations.
    pub resyncs: u64,
    /// Bytes of an incomplete final record (file cut mid-write), if any.
    pub truncated_tail_bytes: Option<u64>,
}

/// One record borrowed from the reader's buffer.
#[derive(Debug, Clone, Copy)]
pub struct RecordRef<'a> {
    pub time_unix_us: u64,
    /// The raw frame exactly as recorded.
    pub frame: &'a [u8],
    pub header: FrameHeader,
    /// False when the message id is unknown and the CRC could not be checked.
    pub verified: bool,
}

impl RecordRef<'_> {
    pub fn payload(&self) -> &[u8] {
        self.header.payload(self.frame)
    }
    pub fn to_owned(&self) -> Record {
        Record {
            time_unix_us: self.time_unix_us,
            frame: self.frame.to_vec(),
            header: self.header,
            verified: self.verified,
        }
    }
}

/// An owned record.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Record {
    pub time_unix_us: u64,
    pub frame: Vec<u8>,
    pub header: FrameHeader,
    pub verified: bool,
}

/// Reads a pymavlink-style tlog: `u64` big-endian µs since the Unix epoch,
/// then one MAVLink 1 or 2 frame, repeated.
pub struct TlogReader<R> {
    src: R,
    buf: Box<[u8]>,
    start: usize,
    end: usize,
    eof: bool,
    in_sync: bool,
    last_time_us: Option<u64>,
    /// A time that jumped from `last_time_us`, waiting for a second record to confirm it.
    jumped_time_us: Option<u64>,
    stats: ReadStats,
    done: bool,
    consumed: u64,
}

impl TlogReader<std::fs::File> {
    /// Open a file (a clear error if missing or unreadable).
    pub fn open(path: &Path) -> io::Result<Self> {
        let f = std::fs::File::open(path).map_err(|e| {
            io::Error::new(
                e.kind(),
                format!("cannot open tlog {}: {e}", path.display()),
            )
        })?;
        Ok(Self::new(f))
    }
}

impl<R: Read> TlogReader<R> {
    pub fn new(src: R) -> Self {
        TlogReader {
            src,
            buf: vec![0u8; BUF_LEN].into_boxed_slice(),
            start: 0,
            end: 0,
            eof: false,
            in_sync: true,
            last_time_us: None,
            jumped_time_us: None,
            stats: ReadStats::default(),
            done: false,
            consumed: 0,
        }
    }

    pub fn stats(&self) -> &ReadStats {
        &self.stats
    }

    /// Bytes of the input read so far (for progress reporting).
    pub fn bytes_read(&self) -> u64 {
        self.consumed
    }

    /// Make at least `n` bytes available from `start` (less only at end of file).
    fn fill(&mut self, n: usize) -> io::Result<()> {
        while self.end - self.start < n && !self.eof {
            if self.start > 0 && self.buf.len() - self.start < n.max(MAX_FRAME_LEN + 8) {
                self.buf.copy_within(self.start..self.end, 0);
                self.end -= self.start;
                self.start = 0;
            }
            match self.src.read(&mut self.buf[self.end..]) {
                Ok(0) => self.eof = true,
                Ok(k) => {
                    self.end += k;
                    self.consumed += k as u64;
                }
                Err(e) if e.kind() == io::ErrorKind::Interrupted => {}
                Err(e) => return Err(e),
            }
        }
        Ok(())
    }

    /// Skip one byte and look for the next marker that could start a frame
    /// (8 bytes after a record start).
    /// The time a resynchronisation is judged against: a record's time,
    /// unless it jumps more than [`RESYNC_WINDOW_US`] from the last one —
    /// then only once a second record confirms the jump. A flipped bit in
    /// one time stamp (its frame's CRC does not cover it) must not make
    /// every later record look implausible after the next damage.
    fn note_time(&mut self, t: u64) {
        let near = |a: u64| t.abs_diff(a) <= RESYNC_WINDOW_US;
        match self.last_time_us {
            Some(last) if !near(last) && !self.jumped_time_us.is_some_and(near) => {
                self.jumped_time_us = Some(t);
            }
            _ => {
                self.last_time_us = Some(t);
                self.jumped_time_us = None;
            }
        }
    }

    fn resync(&mut self) {
        self.stats.corrupt += 1;
        if self.in_sync {
            self.stats.resyncs += 1;
        }
        self.in_sync = false;
        self.start += 1;
        self.stats.garbage_bytes += 1;
    }

    /// The next record, `Ok(None)` at the end (see [`ReadStats::truncated_tail_bytes`]).
    ///
    /// Long by design: one resynchronising scanner whose states (in sync, scanning for a marker, truncated tail) share the buffer cursor.
    pub fn next_record(&mut self) -> io::Result<Option<RecordRef<'_>>> {
        if self.done {
            return Ok(None);
        }
        loop {
            self.fill(8 + 10)?;
            let avail = self.end - self.start;
            if avail == 0 {
                self.done = true;
                return Ok(None);
            }
            if avail < 9 {
                return Ok(self.tail(avail));
            }
            // Fast path: marker where it belongs; else scan for the next one.
            let marker = self.buf[self.start + 8];
            if marker != STX_V1 && marker != STX_V2 {
                let window = &self.buf[self.start + 9..self.end];
                match window.iter().position(|&b| b == STX_V1 || b == STX_V2) {
                    Some(p) => {
                        if self.in_sync {
                            self.stats.resyncs += 1;
                            self.stats.corrupt += 1;
                        }
                        self.in_sync = false;
                        self.start += p + 1;
                        self.stats.garbage_bytes += p as u64 + 1;
                    }
                    None => {
                        // No marker in what we have: drop all but the last 8 bytes.
                        let drop = avail - 8;
                        if self.in_sync {
                            self.stats.resyncs += 1;
                            self.stats.corrupt += 1;
                        }
                        self.in_sync = false;
                        self.start += drop;
                        self.stats.garbage_bytes += drop as u64;
                        if self.eof {
                            return Ok(self.tail(8));
                        }
                    }
                }
                continue;
            }
            let header = match parse_header(&self.buf[self.start + 8..self.end]) {
                Ok(h) => h,
                Err(FrameProblem::Incomplete(_)) => return Ok(self.tail(avail)),
                Err(_) => {
                    self.resync();
                    continue;
                }
            };
            let need = 8 + header.frame_len;
            self.fill(need)?;
            let avail = self.end - self.start;
            if avail < need {
                if self.in_sync {
                    return Ok(self.tail(avail));
                }
                // A false candidate near the end of a damaged file.
                self.resync();
                continue;
            }
            let rec = &self.buf[self.start..self.start + need];
            let time_unix_us = u64::from_be_bytes(rec[..8].try_into().expect("8 bytes"));
            let frame = &rec[8..];
            let (ok, verified) = match check(&header, frame) {
                Crc::Valid => (true, true),
                Crc::Invalid => (false, true),
                // Unknown message: accept only while in sync (its framing fits).
                Crc::UnknownId => (self.in_sync, false),
            };
            let plausible = self.in_sync
                || self
                    .last_time_us
                    .is_none_or(|t| time_unix_us.abs_diff(t) <= RESYNC_WINDOW_US);
            if !ok || !plausible {
                self.resync();
                continue;
            }
            self.in_sync = true;
            self.note_time(time_unix_us);
            self.stats.records += 1;
            if !verified {
                self.stats.unverified += 1;
            }
            let s = self.start;
            self.start += need;
            return Ok(Some(RecordRef {
                time_unix_us,
                frame: &self.buf[s + 8..s + need],
                header,
                verified,
            }));
        }
    }

    fn tail(&mut self, n: usize) -> Option<RecordRef<'static>> {
        self.done = true;
        if n > 0 {
            if self.in_sync {
                self.stats.truncated_tail_bytes = Some(n as u64);
            } else {
                self.stats.garbage_bytes += n as u64;
            }
        }
        self.start = self.end;
        None
    }
}

impl<R: Read> Iterator for TlogReader<R> {
    type Item = io::Result<Record>;
    fn next(&mut self) -> Option<Self::Item> {
        match self.next_record() {
            Ok(Some(r)) => Some(Ok(r.to_owned())),
            Ok(None) => None,
            Err(e) => {
                self.done = true;
                Some(Err(e))
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::link::framing::test_support::heartbeat;

    fn rec(t: u64, seq: u8) -> Vec<u8> {
        let mut v = t.to_be_bytes().to_vec();
        // HEARTBEAT (id 0, extra 50)
        v.extend(heartbeat(seq));
        v
    }

    fn read_all(bytes: &[u8]) -> (Vec<Record>, ReadStats) {
        let mut r = TlogReader::new(bytes);
        let recs: Vec<Record> = (&mut r).map(|x| x.unwrap()).collect();
        (recs, r.stats().clone())
    }

    #[test]
    fn a_flipped_bit_in_one_time_stamp_does_not_lose_the_records_after_later_damage() {
        let t0 = 1_700_000_000_000_000u64;
        let mut b = Vec::new();
        for i in 0..20u64 {
            let mut r = rec(t0 + i * 1000, i as u8);
            if i == 5 {
                r[1] ^= 0x40; // years off, CRC still valid (it covers the frame only)
            }
            b.extend(r);
        }
        b.extend([0xFD, 0x55, 0xFE, 0x01, 0x02, 0x13]);
        for i in 20..40u64 {
            b.extend(rec(t0 + i * 1000, i as u8));
        }
        let (recs, st) = read_all(&b);
        assert_eq!(recs.len(), 40, "{st:?}");
        assert_eq!(recs[39].time_unix_us, t0 + 39_000);
        assert_eq!(st.resyncs, 1, "{st:?}");
        // A real jump (a clock step) is taken once a second record confirms it.
        let mut b = Vec::new();
        for i in 0..10u64 {
            let t = if i < 5 {
                t0
            } else {
                t0 + 10 * RESYNC_WINDOW_US
            };
            b.extend(rec(t + i, i as u8));
        }
        b.extend([0xFD, 0x55, 0x13]);
        b.extend(rec(t0 + 10 * RESYNC_WINDOW_US + 20, 20));
        let (recs, _) = read_all(&b);
        assert_eq!(recs.len(), 11);
    }

    #[test]
    fn clean_file() {
        let mut b = Vec::new();
        for i in 0..100 {
            b.extend(rec(1_700_000_000_000_000 + i, i as u8));
        }
        let (recs, st) = read_all(&b);
        assert_eq!(recs.len(), 100);
        assert_eq!(recs[5].time_unix_us, 1_700_000_000_000_005);
        assert_eq!(recs[5].header.seq, 5);
        assert_eq!(st.corrupt, 0);
        assert_eq!(st.truncated_tail_bytes, None);
    }

    #[test]
    fn truncated_tail_is_reported_at_every_cut() {
        let mut b = Vec::new();
        for i in 0..3 {
            b.extend(rec(1000 + i, i as u8));
        }
        let one = rec(0, 0).len();
        for cut in 1..one {
            let (recs, st) = read_all(&b[..b.len() - cut]);
            assert_eq!(recs.len(), 2, "cut {cut}");
            assert_eq!(
                st.truncated_tail_bytes,
                Some((one - cut) as u64),
                "cut {cut}"
            );
        }
    }

    #[test]
    fn garbage_and_bad_crc_are_skipped() {
        let mut b = rec(1000, 0);
        b.extend_from_slice(&[
            0xFD, 0xFE, 0x00, 0x13, 0xFD, 9, 9, 9, 9, 9, 9, 9, 9, 9, 9, 9,
        ]);
        let mut bad = rec(1001, 1);
        let n = bad.len();
        bad[n - 1] ^= 0xFF; // CRC
        b.extend(bad);
        b.extend(rec(1002, 2));
        b.extend(rec(1003, 3));
        let (recs, st) = read_all(&b);
        let seqs: Vec<u8> = recs.iter().map(|r| r.header.seq).collect();
        assert_eq!(seqs, vec![0, 2, 3]);
        assert!(st.corrupt >= 1);
        assert!(st.garbage_bytes > 0);
    }

    #[test]
    fn random_bytes_never_panic() {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        for _ in 0..200 {
            let n = rng.gen_range(0..3000);
            let mut b: Vec<u8> = (0..n).map(|_| rng.gen()).collect();
            for _ in 0..rng.gen_range(0..20) {
                let p = rng.gen_range(0..=b.len());
                let r = rec(rng.gen_range(0..5000), 1);
                b.splice(p..p, r);
            }
            let (_recs, st) = read_all(&b);
            assert!(st.records <= 20);
        }
    }

    proptest::proptest! {
        #![proptest_config(proptest::prelude::ProptestConfig::with_cases(200))]

        /// Garbage (without MAVLink markers) between records, and a final
        /// cut anywhere: every whole record before the cut is recovered, in order.
        #[test]
        fn garbage_between_records_loses_nothing(
            gaps in proptest::collection::vec(proptest::collection::vec(0u8..0xF0, 0..40), 1..30),
            cut in 0usize..60,
        ) {
            let mut b = Vec::new();
            let mut ends = Vec::new();
            for (i, g) in gaps.iter().enumerate() {
                b.extend_from_slice(g);
                b.extend(rec(1_000_000 + i as u64, i as u8));
                ends.push(b.len());
            }
            let cut = cut.min(b.len());
            let b = &b[..b.len() - cut];
            let whole = ends.iter().filter(|e| **e <= b.len()).count();
            let (recs, _st) = read_all(b);
            let seqs: Vec<u8> = recs.iter().map(|r| r.header.seq).collect();
            proptest::prop_assert_eq!(seqs, (0..whole as u8).collect::<Vec<_>>());
        }
    }
}
