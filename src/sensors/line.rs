//! Bounded line splitting and the resynchronisation rule shared by the
//! ASCII formats.
//!
//! **The rule** (one place, every line format): a sentence ends at a line
//! end, but may start anywhere on its line. Line noise (a loose connector,
//! a device booting, a baud-rate glitch) rarely ends in a line break, so
//! the junk and the next sentence arrive on one line. For each line the
//! decoder tries every *start candidate* — each position where the format's
//! start pattern occurs ([`LineParser::is_start`]: `wr` for Water Linked,
//! `$` for NMEA/Nortek/Cerulean, `:` + two capitals + `,` for PD6, `{` for
//! JSON) — from the line end backwards, and accepts the rightmost one from
//! which the rest of the line is a complete, valid sentence (checksum or
//! CRC right, every field parsing; PD6, which has no checksum, by its
//! strict field shape). Rightmost first, because the real start is the
//! last candidate of the line unless the sentence itself contains its
//! format's start pattern: so junk before a sentence is never consulted
//! (no crafted prefix can extend a valid sentence into another one), and a
//! prefix full of start characters costs nothing.
//! The bytes before it are counted in [`Rejects::junk_bytes`] (and the
//! sentence in `resyncs`); nothing is accepted that would not be accepted
//! alone on its own line. A line from which nothing decodes counts one
//! reject: the reason of its rightmost candidate (the first tried),
//! `unknown_sentence` when it had none, `overlong` when it was longer than
//! the cap.
//!
//! Memory stays bounded: of a line longer than the cap only its last `cap`
//! bytes are held (a sentence is never longer than the cap, so one that
//! ends the line is always among them).

use super::{Decoded, Decoder, Reject, Rejects};

/// Splits a byte stream at `\n` / `\r` (so `\r\n`, `\n` and `\r` all end a
/// line), holding at most the last `cap` bytes of an unfinished line.
#[derive(Debug, Clone)]
pub(crate) struct LineSplitter {
    buf: Vec<u8>,
    cap: usize,
    /// Bytes dropped from the head of the current line to stay within `cap`.
    dropped: usize,
}

impl LineSplitter {
    pub(crate) fn new(cap: usize) -> Self {
        Self {
            buf: Vec::new(),
            cap,
            dropped: 0,
        }
    }

    /// Append `part` to the current line, keeping only its last `cap` bytes.
    fn append(&mut self, part: &[u8]) {
        let total = self.buf.len() + part.len();
        if total <= self.cap {
            self.buf.extend_from_slice(part);
        } else if part.len() >= self.cap {
            self.dropped += self.buf.len() + part.len() - self.cap;
            self.buf.clear();
            self.buf.extend_from_slice(&part[part.len() - self.cap..]);
        } else {
            let excess = total - self.cap;
            self.dropped += excess;
            self.buf.drain(..excess);
            self.buf.extend_from_slice(part);
        }
    }

    /// Calls `f(line, dropped)` for each complete non-empty line (line end
    /// excluded): at most its last `cap` bytes, and how many bytes were
    /// dropped before them.
    pub(crate) fn push(&mut self, mut bytes: &[u8], mut f: impl FnMut(&[u8], usize)) {
        while let Some(i) = memchr::memchr2(b'\n', b'\r', bytes) {
            let (part, rest) = bytes.split_at(i);
            bytes = rest.get(1..).unwrap_or(&[]);
            if self.buf.is_empty() && self.dropped == 0 && part.len() <= self.cap {
                // The common case: a whole line inside this chunk, no copy.
                if !part.is_empty() {
                    f(part, 0);
                }
                continue;
            }
            self.append(part);
            if !self.buf.is_empty() {
                f(&self.buf, self.dropped);
            }
            self.buf.clear();
            self.dropped = 0;
        }
        self.append(bytes);
    }

    /// Take the unterminated rest (end of stream) and its dropped count.
    pub(crate) fn take_rest(&mut self) -> (Vec<u8>, usize) {
        let dropped = std::mem::take(&mut self.dropped);
        (std::mem::take(&mut self.buf), dropped)
    }

    /// Bytes held of an unfinished line (never more than the cap).
    pub(crate) fn buffered(&self) -> usize {
        self.buf.len()
    }
}

/// One line format: parses a complete line (line end removed).
pub trait LineParser: Send {
    /// True when a sentence of this format may start at `at[0]` (a start
    /// candidate of the resynchronisation rule; see the module docs). Only
    /// the first few bytes are looked at.
    fn is_start(&self, at: &[u8]) -> bool;

    /// The byte every start candidate begins with, when there is one (lets
    /// the candidate search use `memrchr`).
    fn start_byte(&self) -> Option<u8> {
        None
    }

    /// Parse one sentence that runs from `line[0]` to the line end, received
    /// at `time_us`; push items to `out`. On `Err` nothing of the line may
    /// be kept (the decoder also truncates `out`).
    fn parse_line(
        &mut self,
        line: &[u8],
        time_us: u64,
        out: &mut Vec<Decoded>,
    ) -> Result<(), Reject>;

    /// End of stream: emit anything held back.
    fn flush(&mut self, _out: &mut Vec<Decoded>) {}
}

/// The resynchronisation rule: decode the rightmost start candidate of
/// `line` whose tail is a valid sentence; count junk or one reject.
pub(crate) fn decode_line<P: LineParser + ?Sized>(
    parser: &mut P,
    rejects: &mut Rejects,
    line: &[u8],
    dropped: usize,
    time_us: u64,
    out: &mut Vec<Decoded>,
) {
    let mut first_err = None;
    let mut end = line.len();
    let first = parser.start_byte();
    loop {
        let i = match first {
            Some(b) => memchr::memrchr(b, &line[..end]),
            None => (0..end).rev().find(|&i| parser.is_start(&line[i..])),
        };
        let Some(i) = i else { break };
        end = i;
        let tail = &line[i..];
        if !parser.is_start(tail) {
            continue;
        }
        let mark = out.len();
        match parser.parse_line(tail, time_us, out) {
            Ok(()) => {
                rejects.count_junk((dropped + i) as u64);
                return;
            }
            Err(r) => {
                out.truncate(mark);
                first_err.get_or_insert(r);
            }
        }
    }
    rejects.count(if dropped > 0 {
        Reject::Overlong
    } else {
        first_err.unwrap_or(Reject::UnknownSentence)
    });
}

/// A [`Decoder`] made of a bounded line splitter and a [`LineParser`],
/// applying the resynchronisation rule to every line.
#[derive(Debug, Clone)]
pub struct LineDecoder<P> {
    splitter: LineSplitter,
    parser: P,
    rejects: Rejects,
    last_time_us: u64,
}

impl<P: LineParser> LineDecoder<P> {
    /// A decoder accepting sentences up to `max_line` bytes.
    pub fn new(parser: P, max_line: usize) -> Self {
        Self {
            splitter: LineSplitter::new(max_line),
            parser,
            rejects: Rejects::default(),
            last_time_us: 0,
        }
    }

    pub fn parser(&self) -> &P {
        &self.parser
    }

    pub fn parser_mut(&mut self) -> &mut P {
        &mut self.parser
    }

    /// Bytes held of an unfinished line (never more than the cap).
    pub fn buffered(&self) -> usize {
        self.splitter.buffered()
    }
}

impl<P: LineParser> Decoder for LineDecoder<P> {
    fn push_into(&mut self, bytes: &[u8], receive_time_us: u64, out: &mut Vec<Decoded>) {
        self.last_time_us = receive_time_us;
        let Self {
            splitter,
            parser,
            rejects,
            ..
        } = self;
        splitter.push(bytes, |line, dropped| {
            decode_line(parser, rejects, line, dropped, receive_time_us, out)
        });
    }

    fn flush(&mut self, out: &mut Vec<Decoded>) {
        let (rest, dropped) = self.splitter.take_rest();
        if !rest.is_empty() {
            // The unterminated last line: stamped with the last push's time.
            decode_line(
                &mut self.parser,
                &mut self.rejects,
                &rest,
                dropped,
                self.last_time_us,
                out,
            );
        }
        self.parser.flush(out);
    }

    fn rejects(&self) -> Rejects {
        self.rejects
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn split(cap: usize, chunks: &[&[u8]]) -> Vec<(Vec<u8>, usize)> {
        let mut s = LineSplitter::new(cap);
        let mut lines = Vec::new();
        for c in chunks {
            s.push(c, |l, d| lines.push((l.to_vec(), d)));
            assert!(s.buffered() <= cap);
        }
        lines
    }

    #[test]
    fn splits_all_line_ends_and_joins_chunks() {
        let lines = split(16, &[b"ab\r\ncd\nef", b"gh\rij", b"\n"]);
        let want: Vec<(Vec<u8>, usize)> = [&b"ab"[..], b"cd", b"efgh", b"ij"]
            .iter()
            .map(|l| (l.to_vec(), 0))
            .collect();
        assert_eq!(lines, want);
    }

    #[test]
    fn long_lines_keep_their_last_cap_bytes() {
        let long = [b'x'; 40];
        let lines = split(16, &[&long, &long, b"0123456789abcdef\nok\n"]);
        assert_eq!(
            lines,
            vec![(b"0123456789abcdef".to_vec(), 80), (b"ok".to_vec(), 0)]
        );
        // one chunk longer than the cap, with and without a held head
        let lines = split(16, &[b"0123456789abcdefXYZ\nok\n"]);
        assert_eq!(lines[0], (b"3456789abcdefXYZ".to_vec(), 3));
        let lines = split(4, &[b"ab", b"cdefg\n"]);
        assert_eq!(lines, vec![(b"defg".to_vec(), 3)]);
        let lines = split(4, &[b"ab", b"c", b"de\n"]);
        assert_eq!(lines, vec![(b"bcde".to_vec(), 1)]);
        // exactly at the cap: nothing dropped
        let lines = split(4, &[b"ab", b"cd\n"]);
        assert_eq!(lines, vec![(b"abcd".to_vec(), 0)]);
    }

    /// A toy format: `<` + digits + `>` ; start candidates at `<`.
    struct Angle;
    impl LineParser for Angle {
        fn is_start(&self, at: &[u8]) -> bool {
            at.first() == Some(&b'<')
        }
        fn parse_line(&mut self, l: &[u8], t: u64, out: &mut Vec<Decoded>) -> Result<(), Reject> {
            // Pushes before validating, to check that a rejected candidate
            // leaves nothing behind.
            out.push(Decoded::Other(crate::sensors::Report::MagneticHeading {
                time_us: t,
                heading_magnetic_deg: 0.0,
            }));
            let inner = l
                .strip_prefix(b"<")
                .and_then(|x| x.strip_suffix(b">"))
                .ok_or(Reject::Malformed)?;
            if inner.is_empty() || !inner.iter().all(|b| b.is_ascii_digit() || *b == b'<') {
                return Err(Reject::BadChecksum);
            }
            Ok(())
        }
    }

    #[test]
    fn the_rule_takes_the_rightmost_candidate_whose_tail_is_valid() {
        let mut d = LineDecoder::new(Angle, 16);
        // junk with its own start characters, then a sentence
        let out = d.push(b"x<<a<1<12>\n", 7);
        assert_eq!(out.len(), 1);
        let r = d.rejects();
        assert_eq!((r.junk_bytes, r.resyncs, r.total()), (6, 1, 0));
        // a clean line: no junk counted
        d.push(b"<3>\n", 7);
        assert_eq!(d.rejects().resyncs, 1);
        // both "<1<2>" and "<2>" are valid here: the rightmost wins
        d.push(b"<1<2>\n", 7);
        assert_eq!(d.rejects().junk_bytes, 6 + 2);
        // a rightmost candidate that fails falls back to an earlier one
        let out = d.push(b"<1<>\n", 7);
        assert_eq!(out.len(), 1);
        assert_eq!(d.rejects().total(), 0);
        // nothing valid: one reject, the last candidate's reason
        let out = d.push(b"<a<b>\nno start\n", 7);
        assert!(out.is_empty());
        let r = d.rejects();
        assert_eq!((r.bad_checksum, r.unknown_sentence), (1, 1));
        // a line longer than the cap: its tail is searched…
        let mut long = vec![b'<'; 45];
        long.extend(b"123>\n");
        let out = d.push(&long, 7);
        assert_eq!(out.len(), 1);
        // 33 dropped from the head, 11 candidates of the kept 16 bytes tried
        assert_eq!(d.rejects().junk_bytes, 6 + 2 + 33 + 11);
        // …and counted overlong when nothing is found
        let out = d.push(&[b'<'; 100], 7);
        assert!(out.is_empty());
        d.push(b"\n", 7);
        assert_eq!(d.rejects().overlong, 1);
        assert_eq!(d.buffered(), 0);
        // the unterminated rest at end of stream follows the same rule
        let mut out = d.push(b"junk<9>", 8);
        d.flush(&mut out);
        assert_eq!(out.len(), 1);
        assert_eq!(d.rejects().resyncs, 4);
    }
}
