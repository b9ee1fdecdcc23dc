//! Bounded line splitting shared by the ASCII formats.

use super::{Decoded, Decoder, Reject, Rejects};

/// Splits a byte stream at `\n` / `\r` (so `\r\n`, `\n` and `\r` all end a
/// line), holding at most `cap` bytes of an unfinished line. A line longer
/// than `cap` is reported once as overlong and discarded up to the next
/// line end.
#[derive(Debug, Clone)]
pub(crate) struct LineSplitter {
    buf: Vec<u8>,
    cap: usize,
    discarding: bool,
}

impl LineSplitter {
    pub(crate) fn new(cap: usize) -> Self {
        Self {
            buf: Vec::new(),
            cap,
            discarding: false,
        }
    }

    /// Calls `f(Ok(line))` for each complete non-empty line (line end
    /// excluded) and `f(Err(()))` once per overlong line.
    pub(crate) fn push(&mut self, mut bytes: &[u8], mut f: impl FnMut(Result<&[u8], ()>)) {
        while let Some(i) = memchr::memchr2(b'\n', b'\r', bytes) {
            let (part, rest) = bytes.split_at(i);
            bytes = rest.get(1..).unwrap_or(&[]);
            if self.discarding {
                self.discarding = false;
            } else if self.buf.is_empty() {
                if part.len() > self.cap {
                    f(Err(()));
                } else if !part.is_empty() {
                    f(Ok(part));
                }
            } else if self.buf.len() + part.len() > self.cap {
                f(Err(()));
            } else {
                self.buf.extend_from_slice(part);
                f(Ok(&self.buf));
            }
            self.buf.clear();
        }
        if self.discarding {
            return;
        }
        if self.buf.len() + bytes.len() > self.cap {
            f(Err(()));
            self.discarding = true;
            self.buf.clear();
        } else {
            self.buf.extend_from_slice(bytes);
        }
    }

    /// Take the unterminated rest (end of stream).
    pub(crate) fn take_rest(&mut self) -> Vec<u8> {
        self.discarding = false;
        std::mem::take(&mut self.buf)
    }
}

/// One line format: parses a complete line (line end removed).
pub trait LineParser: Send {
    /// Parse one line received at `time_us`; push items to `out`.
    fn parse_line(
        &mut self,
        line: &[u8],
        time_us: u64,
        out: &mut Vec<Decoded>,
    ) -> Result<(), Reject>;

    /// End of stream: emit anything held back.
    fn flush(&mut self, _out: &mut Vec<Decoded>) {}
}

/// A [`Decoder`] made of a bounded line splitter and a [`LineParser`].
#[derive(Debug, Clone)]
pub struct LineDecoder<P> {
    splitter: LineSplitter,
    parser: P,
    rejects: Rejects,
    last_time_us: u64,
}

impl<P: LineParser> LineDecoder<P> {
    /// A decoder accepting lines up to `max_line` bytes.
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
        self.splitter.buf.len()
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
        splitter.push(bytes, |line| match line {
            Ok(line) => {
                if let Err(r) = parser.parse_line(line, receive_time_us, out) {
                    rejects.count(r);
                }
            }
            Err(()) => rejects.count(Reject::Overlong),
        });
    }

    fn flush(&mut self, out: &mut Vec<Decoded>) {
        let rest = self.splitter.take_rest();
        if !rest.is_empty() {
            // The unterminated last line: stamped with the last push's time.
            if let Err(r) = self.parser.parse_line(&rest, self.last_time_us, out) {
                self.rejects.count(r);
            }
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

    fn split(cap: usize, chunks: &[&[u8]]) -> (Vec<Vec<u8>>, usize) {
        let mut s = LineSplitter::new(cap);
        let mut lines = Vec::new();
        let mut overlong = 0;
        for c in chunks {
            s.push(c, |l| match l {
                Ok(l) => lines.push(l.to_vec()),
                Err(()) => overlong += 1,
            });
        }
        (lines, overlong)
    }

    #[test]
    fn splits_all_line_ends_and_joins_chunks() {
        let (lines, o) = split(16, &[b"ab\r\ncd\nef", b"gh\rij", b"\n"]);
        assert_eq!(
            lines,
            vec![
                b"ab".to_vec(),
                b"cd".to_vec(),
                b"efgh".to_vec(),
                b"ij".to_vec()
            ]
        );
        assert_eq!(o, 0);
    }

    #[test]
    fn overlong_lines_are_counted_once_and_skipped() {
        let long = [b'x'; 40];
        let (lines, o) = split(16, &[&long, &long, b"\nok\n"]);
        assert_eq!(lines, vec![b"ok".to_vec()]);
        assert_eq!(o, 1);
        let (lines, o) = split(16, &[b"0123456789abcdefXYZ\nok\n"]);
        assert_eq!(lines, vec![b"ok".to_vec()]);
        assert_eq!(o, 1);
        // exactly at the cap is fine
        let (lines, o) = split(4, &[b"ab", b"cd\n"]);
        assert_eq!(lines, vec![b"abcd".to_vec()]);
        assert_eq!(o, 0);
        let (_, o) = split(4, &[b"ab", b"cde\n"]);
        assert_eq!(o, 1);
    }
}
