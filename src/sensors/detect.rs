//! Format detection (`--format auto`) and the combined ASCII parser.
//!
//! [`AsciiParser`] tries each line against every ASCII format by its first
//! byte (`w` Water Linked, `{` WL JSON, `:` PD6, `$` NMEA/Nortek/Cerulean).
//! [`AutoDecoder`] feeds the first bytes to both the combined ASCII decoder
//! and a PD0 decoder and locks onto whichever decodes something first.

use super::line::{LineDecoder, LineParser};
use super::nmea::{Families, NmeaConfig, NmeaParser};
use super::rdi::{Pd0Config, Pd0Decoder, Pd6Parser};
use super::wl::WlSerialParser;
use super::wl_json::WlJsonParser;
use super::{Decoded, Decoder, Format, Reject, Rejects, MAX_JSON_LINE};

/// Every ASCII format at once, dispatched on a line's first byte.
#[derive(Debug, Clone)]
pub struct AsciiParser {
    wl: WlSerialParser,
    json: WlJsonParser,
    pd6: Pd6Parser,
    nmea: NmeaParser,
    first: Option<Format>,
}

impl AsciiParser {
    pub fn new(nmea: NmeaConfig) -> Self {
        Self {
            wl: WlSerialParser,
            json: WlJsonParser,
            pd6: Pd6Parser::default(),
            nmea: NmeaParser::new(nmea, Families::ALL),
            first: None,
        }
    }

    /// The format of the first line that decoded.
    pub fn first_format(&self) -> Option<Format> {
        self.first
    }
}

fn nmea_family(line: &[u8]) -> Format {
    if line.starts_with(b"$PNORBT") {
        Format::Pnorbt
    } else if line.starts_with(b"$DV") {
        Format::Cerulean
    } else {
        Format::Nmea
    }
}

impl LineParser for AsciiParser {
    fn is_start(&self, at: &[u8]) -> bool {
        self.wl.is_start(at)
            || self.json.is_start(at)
            || self.pd6.is_start(at)
            || self.nmea.is_start(at)
    }

    fn parse_line(&mut self, line: &[u8], t: u64, out: &mut Vec<Decoded>) -> Result<(), Reject> {
        let (format, r) = match line.first() {
            Some(b'w') => (Format::WlSerial, self.wl.parse_line(line, t, out)),
            Some(b'{') => (Format::WlJson, self.json.parse_line(line, t, out)),
            Some(b':') => (Format::Pd6, self.pd6.parse_line(line, t, out)),
            Some(b'$') => (nmea_family(line), self.nmea.parse_line(line, t, out)),
            _ => return Err(Reject::UnknownSentence),
        };
        if r.is_ok() && self.first.is_none() {
            self.first = Some(format);
        }
        r
    }

    fn flush(&mut self, out: &mut Vec<Decoded>) {
        self.pd6.flush(out);
    }
}

/// Which format bytes look like: a valid PD0 ensemble, else the format of
/// the first line that decodes. `None` if nothing decodes.
pub fn detect_format(bytes: &[u8]) -> Option<Format> {
    let mut d = AutoDecoder::new(NmeaConfig::default(), Pd0Config::default());
    let mut out = Vec::new();
    d.push_into(bytes, 0, &mut out);
    if d.detected().is_none() {
        d.flush(&mut out);
    }
    d.detected()
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Lock {
    Ascii,
    Pd0,
}

/// Detects the format from the first bytes, then decodes only that one.
pub struct AutoDecoder {
    ascii: LineDecoder<AsciiParser>,
    pd0: Pd0Decoder,
    lock: Option<Lock>,
}

impl AutoDecoder {
    pub fn new(nmea: NmeaConfig, pd0: Pd0Config) -> Self {
        Self {
            ascii: LineDecoder::new(AsciiParser::new(nmea), MAX_JSON_LINE),
            pd0: Pd0Decoder::new(pd0),
            lock: None,
        }
    }

    /// The detected format, once something decoded.
    pub fn detected(&self) -> Option<Format> {
        match self.lock {
            None => None,
            Some(Lock::Pd0) => Some(Format::Pd0),
            Some(Lock::Ascii) => self.ascii.parser().first_format(),
        }
    }
}

pub(crate) fn add(a: Rejects, b: Rejects) -> Rejects {
    a.add(&b)
}

impl Decoder for AutoDecoder {
    fn push_into(&mut self, bytes: &[u8], t: u64, out: &mut Vec<Decoded>) {
        match self.lock {
            Some(Lock::Ascii) => self.ascii.push_into(bytes, t, out),
            Some(Lock::Pd0) => self.pd0.push_into(bytes, t, out),
            None => {
                let start = out.len();
                self.pd0.push_into(bytes, t, out);
                if out.len() > start {
                    self.lock = Some(Lock::Pd0);
                    return;
                }
                self.ascii.push_into(bytes, t, out);
                if out.len() > start {
                    self.lock = Some(Lock::Ascii);
                    // Release the PD0 buffer (up to 64 KiB of ASCII).
                    self.pd0 = Pd0Decoder::new(self.pd0.config().clone());
                }
            }
        }
    }

    fn flush(&mut self, out: &mut Vec<Decoded>) {
        match self.lock {
            Some(Lock::Pd0) => self.pd0.flush(out),
            Some(Lock::Ascii) => self.ascii.flush(out),
            None => {
                // An ensemble may still wait behind a junk header claiming
                // more bytes than came: PD0's end of stream skips it.
                let start = out.len();
                self.pd0.flush(out);
                if out.len() > start {
                    self.lock = Some(Lock::Pd0);
                    return;
                }
                self.ascii.flush(out);
                if out.len() > start {
                    self.lock = Some(Lock::Ascii);
                }
            }
        }
    }

    fn rejects(&self) -> Rejects {
        match self.lock {
            Some(Lock::Ascii) => self.ascii.rejects(),
            Some(Lock::Pd0) => self.pd0.rejects(),
            None => add(self.ascii.rejects(), self.pd0.rejects()),
        }
    }

    fn detected_format(&self) -> Option<Format> {
        self.detected()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sensors::rdi::tests::spec_ensemble;

    #[test]
    fn detects_each_format() {
        let cases: [(&[u8], Format); 7] = [
            (b"junk\r\nwrx,112.83,0.007,0.017,0.006,0.000,0.93,y,0*d2\r\n", Format::WlSerial),
            (crate::sensors::wl_json::tests::VELOCITY.as_bytes(), Format::WlJson),
            (b":BS,  +100,  +500,   -20,A\r\n", Format::Pd6),
            (b"$PNORBT7,1452244916.7508,1.234,-1.234,0.1234,0.1234,0.1234,12.34,23.45,23.45,23.45,23.45*39\r\n", Format::Pnorbt),
            (b"$DVPDL,160401000,100000,0.000000,-0.000000,-0.000000,0.000,-0.000,-0.000,0*55\r\n", Format::Cerulean),
            (b"$HEHDT,116.581,T*25\r\n", Format::Nmea),
            (&[], Format::Pd0),
        ];
        for (bytes, want) in cases.iter().take(6) {
            let mut b = bytes.to_vec();
            b.push(b'\n');
            assert_eq!(
                detect_format(&b),
                Some(*want),
                "{}",
                String::from_utf8_lossy(bytes)
            );
        }
        let mut b = b"\x00\x01garbage".to_vec();
        b.extend(spec_ensemble());
        assert_eq!(detect_format(&b), Some(Format::Pd0));
        assert_eq!(detect_format(b"nothing here\n"), None);
    }

    #[test]
    fn auto_decoder_decodes_after_locking() {
        let mut d = AutoDecoder::new(NmeaConfig::default(), Pd0Config::default());
        let mut stream = spec_ensemble();
        stream.extend(spec_ensemble());
        let out = d.push(&stream, 1);
        assert_eq!(
            out.iter().filter(|x| matches!(x, Decoded::Dvl(_))).count(),
            2
        );
        assert_eq!(d.detected(), Some(Format::Pd0));
        let mut d = AutoDecoder::new(NmeaConfig::default(), Pd0Config::default());
        let out = d.push(b"$HEHDT,116.581,T*25\r\n$HETHS,191.75,A*16\r\nwrx,112.83,0.007,0.017,0.006,0.000,0.93,y,0*d2\n", 1);
        assert_eq!(out.len(), 3);
        assert_eq!(d.detected(), Some(Format::Nmea));
    }
}
