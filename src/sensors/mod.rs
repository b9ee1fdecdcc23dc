//! Sensor protocol decoders (sans-IO) and serial/network input.
//!
//! Every decoder implements [`Decoder`]: bytes go in with the host receive
//! time (`push(&mut self, bytes, receive_time_us)`), typed [`Decoded`] items
//! come out. Decoders never read a clock and never touch a port; the thin
//! tokio shells in [`serial`] and [`tcp`] feed them.
//!
//! Conventions: DVL velocities leave the decoders in the vehicle FRD frame
//! (x forward, y starboard, z down, m/s) as far as the vendor's axes are
//! known; [`Mounting`] then applies the configured yaw offset and per-axis
//! signs. A sample's `time_us` is the receive time passed to the `push` that
//! completed it (for line formats: the push that delivered the line end).
//!
//! Each decoder keeps [`Rejects`] counters by reason; rejected input never
//! produces a sample. Memory is bounded: line formats cap a line at
//! [`MAX_LINE`] bytes ([`MAX_JSON_LINE`] for JSON), PD0 at one ensemble.

pub mod cerulean;
pub mod detect;
mod line;
pub mod mounting;
pub mod nmea;
pub mod nortek;
#[cfg(test)]
mod proptests;
pub mod rdi;
pub mod serial;
pub mod tcp;
pub mod wl;
pub mod wl_json;

use crate::sample::{DvlSample, GpsSample, HeadingSample, Input};
use serde::{Deserialize, Serialize};

pub use detect::{AsciiParser, AutoDecoder};
pub use line::{LineDecoder, LineParser};
pub use mounting::Mounting;
pub use nmea::NmeaConfig;
pub use rdi::{Pd0Config, Pd0Decoder};
pub use serial::{
    serial_task, Clock, PortState, RawChunk, SensorHandle, SensorHealth, SensorTask, SerialConfig,
};
pub use tcp::{tcp_task, TcpConfig};

/// Longest accepted line for the ASCII formats (bytes, line end excluded).
pub const MAX_LINE: usize = 512;
/// Longest accepted line for Water Linked TCP JSON (a velocity report with
/// four transducers and a covariance is ~1 KB).
pub const MAX_JSON_LINE: usize = 8192;

/// One item decoded from a sensor byte stream.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum Decoded {
    /// A DVL bottom-track velocity (the navigation sample).
    Dvl(DvlSample),
    /// A true heading (the navigation sample).
    Heading(HeadingSample),
    /// A GNSS fix from a serial NMEA receiver.
    Gps(GpsSample),
    /// Anything else a device says: replies, transducer and dead-reckoning
    /// reports, water track, attitude, magnetic heading without variation.
    Other(Report),
}

impl Decoded {
    /// Host receive time of the item (µs).
    pub fn time_us(&self) -> u64 {
        match self {
            Decoded::Dvl(s) => s.time_us,
            Decoded::Heading(s) => s.time_us,
            Decoded::Gps(s) => s.time_us,
            Decoded::Other(r) => r.time_us(),
        }
    }

    /// True for the navigation samples (DVL, heading, GPS).
    pub fn is_sample(&self) -> bool {
        !matches!(self, Decoded::Other(_))
    }

    /// The navigator's input for a navigation sample; `None` for reports.
    pub fn to_input(&self) -> Option<Input> {
        match self {
            Decoded::Dvl(s) => Some(Input::Dvl(*s)),
            Decoded::Heading(s) => Some(Input::Heading(*s)),
            Decoded::Gps(s) => Some(Input::Gps(*s)),
            Decoded::Other(_) => None,
        }
    }
}

/// What a command reply or status line said.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ReplyKind {
    /// `wra`: command accepted.
    Ack,
    /// `wrn`: command refused.
    Nack,
    /// `wr?`: malformed command.
    Malformed,
    /// `wr!`: command checksum wrong.
    BadChecksum,
    /// `wrv`: firmware version.
    Version,
    /// `wrw`: product.
    Product,
    /// `wrc`: configuration.
    Config,
    /// `wrs` with 4 fields: time status.
    TimeStatus,
    /// Water Linked TCP JSON `response`.
    Response,
}

/// Non-navigation items.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum Report {
    /// A command reply; `fields` is the text after the command letter
    /// (without the leading comma and the checksum), or the JSON object.
    Reply {
        time_us: u64,
        kind: ReplyKind,
        fields: String,
    },
    /// One transducer (beam) of a Water Linked velocity report (`wru`).
    Transducer {
        time_us: u64,
        beam: u8,
        velocity_m_s: f64,
        /// Distance along the beam (m); −1 = failed beam.
        distance_m: f64,
        rssi_dbm: f64,
        nsd_dbm: f64,
    },
    /// Per-beam distances (m) of the old Water Linked `wrt` report; −1 = failed.
    BeamDistances { time_us: u64, distances_m: [f64; 4] },
    /// The device's own dead-reckoning solution (`wrp`, JSON `position_local`).
    DeadReckoning {
        time_us: u64,
        /// Device time stamp (unit unconfirmed for `wrp`; s for JSON `ts`).
        device_time_stamp: f64,
        position_frd_m: [f64; 3],
        position_std_m: f64,
        roll_deg: f64,
        pitch_deg: f64,
        yaw_deg: f64,
        status: i64,
    },
    /// Velocity relative to the water (`wrs`, JSON `velocity_water`). Not a
    /// navigation sample: currents bias it. Same frame and units as DVL samples.
    WaterTrack(DvlSample),
    /// The sensor's own attitude (PD6 `:SA`, PD0 variable leader, Cerulean
    /// `$DVEXT`, `$PIXSE,ATITUD`); its heading is not known to be true.
    Attitude {
        time_us: u64,
        heading_deg: Option<f64>,
        roll_deg: Option<f64>,
        pitch_deg: Option<f64>,
    },
    /// A magnetic heading that could not be made true (no variation in the
    /// sentence and none configured).
    MagneticHeading {
        time_us: u64,
        heading_magnetic_deg: f64,
    },
    /// Environment data (PD6 `:TS`, PD0 variable leader).
    Environment {
        time_us: u64,
        temperature_c: Option<f64>,
        depth_m: Option<f64>,
        sound_speed_m_s: Option<f64>,
        salinity_ppt: Option<f64>,
    },
}

impl Report {
    pub fn time_us(&self) -> u64 {
        match self {
            Report::Reply { time_us, .. }
            | Report::Transducer { time_us, .. }
            | Report::BeamDistances { time_us, .. }
            | Report::DeadReckoning { time_us, .. }
            | Report::Attitude { time_us, .. }
            | Report::MagneticHeading { time_us, .. }
            | Report::Environment { time_us, .. } => *time_us,
            Report::WaterTrack(s) => s.time_us,
        }
    }
}

/// Why input was rejected.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Reject {
    /// Checksum or CRC wrong or missing.
    BadChecksum,
    /// Framing right but a field missing, unparsable or out of range.
    Malformed,
    /// A line longer than the cap in which no sentence was found (its last
    /// `cap` bytes were searched).
    Overlong,
    /// A well-formed line of a sentence this decoder does not know.
    UnknownSentence,
    /// Known sentence in a mode the decoder cannot convert (e.g. PD0 beam
    /// coordinates).
    Unsupported,
}

/// Reject counters by reason, and the line noise skipped.
///
/// `junk_bytes` and `resyncs` are not rejects (not in [`Rejects::total`]):
/// they count what was skipped to find a sentence that was then accepted.
#[derive(Debug, Default, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct Rejects {
    pub bad_checksum: u64,
    pub malformed: u64,
    pub overlong: u64,
    pub unknown_sentence: u64,
    pub unsupported: u64,
    /// Bytes skipped before an accepted sentence (line formats: on the
    /// same line; PD0: before an ensemble's `7F 7F`).
    #[serde(default)]
    pub junk_bytes: u64,
    /// Accepted sentences (ensembles) that had junk skipped before them.
    #[serde(default)]
    pub resyncs: u64,
}

impl Rejects {
    pub fn count(&mut self, reason: Reject) {
        let c = match reason {
            Reject::BadChecksum => &mut self.bad_checksum,
            Reject::Malformed => &mut self.malformed,
            Reject::Overlong => &mut self.overlong,
            Reject::UnknownSentence => &mut self.unknown_sentence,
            Reject::Unsupported => &mut self.unsupported,
        };
        *c = c.saturating_add(1);
    }

    /// Count `bytes` of junk skipped before an accepted sentence (none: no-op).
    pub fn count_junk(&mut self, bytes: u64) {
        if bytes > 0 {
            self.junk_bytes = self.junk_bytes.saturating_add(bytes);
            self.resyncs = self.resyncs.saturating_add(1);
        }
    }

    /// The sum of two sets of counters (e.g. over reconnections).
    pub fn add(&self, other: &Rejects) -> Rejects {
        Rejects {
            bad_checksum: self.bad_checksum.saturating_add(other.bad_checksum),
            malformed: self.malformed.saturating_add(other.malformed),
            overlong: self.overlong.saturating_add(other.overlong),
            unknown_sentence: self.unknown_sentence.saturating_add(other.unknown_sentence),
            unsupported: self.unsupported.saturating_add(other.unsupported),
            junk_bytes: self.junk_bytes.saturating_add(other.junk_bytes),
            resyncs: self.resyncs.saturating_add(other.resyncs),
        }
    }

    /// Rejected lines/ensembles (the five reasons; junk is not counted).
    pub fn total(&self) -> u64 {
        self.by_reason().iter().map(|(_, n)| n).sum()
    }

    /// `(reason, count)` pairs, names as in the JSON/summary output.
    pub fn by_reason(&self) -> [(&'static str, u64); 5] {
        [
            ("bad_checksum", self.bad_checksum),
            ("malformed", self.malformed),
            ("overlong", self.overlong),
            ("unknown_sentence", self.unknown_sentence),
            ("unsupported", self.unsupported),
        ]
    }
}

/// A sans-IO decoder: bytes in, typed items out.
pub trait Decoder: Send {
    /// Feed bytes received at host time `receive_time_us`; decoded items are
    /// appended to `out`.
    fn push_into(&mut self, bytes: &[u8], receive_time_us: u64, out: &mut Vec<Decoded>);

    /// Feed bytes and return the items they completed.
    fn push(&mut self, bytes: &[u8], receive_time_us: u64) -> Vec<Decoded> {
        let mut out = Vec::new();
        self.push_into(bytes, receive_time_us, &mut out);
        out
    }

    /// End of stream: emit anything held back (PD6 holds a `:BS` sample
    /// until its `:BD` range arrives). An unterminated last line is parsed.
    fn flush(&mut self, _out: &mut Vec<Decoded>) {}

    /// Reject counters so far.
    fn rejects(&self) -> Rejects;

    /// For the auto-detecting decoder: the format it locked onto.
    fn detected_format(&self) -> Option<Format> {
        None
    }
}

/// The wire formats, as named on the command line and in the configuration.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "kebab-case")]
pub enum Format {
    /// Water Linked DVL serial (`wrz`, `wru`, `wrp`, `wrs`, `wrx`, `wrt`, replies).
    WlSerial,
    /// Water Linked TCP JSON lines.
    WlJson,
    /// Teledyne RDI PD6 ASCII.
    Pd6,
    /// Teledyne RDI PD0 binary ensembles.
    Pd0,
    /// Nortek `$PNORBT7` / `$PNORBT9`.
    Pnorbt,
    /// Cerulean DVL-75 `$DVPDL` / `$DVEXT`.
    Cerulean,
    /// NMEA heading (`HDT THS HDG HDM PASHR PIXSE`) and GNSS (`GGA RMC`).
    Nmea,
    /// Detect from the first bytes.
    Auto,
}

/// Options for [`build_decoder`].
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DecoderOptions {
    pub mounting: Mounting,
    pub nmea: NmeaConfig,
    pub pd0: Pd0Config,
}

/// The decoder for `format`, with the mounting applied to its DVL output.
pub fn build_decoder(format: Format, options: &DecoderOptions) -> Box<dyn Decoder> {
    let inner: Box<dyn Decoder> = match format {
        Format::WlSerial => Box::new(wl::decoder()),
        Format::WlJson => Box::new(wl_json::decoder()),
        Format::Pd6 => Box::new(rdi::pd6_decoder()),
        Format::Pd0 => Box::new(Pd0Decoder::new(options.pd0.clone())),
        Format::Pnorbt => Box::new(nortek::decoder()),
        Format::Cerulean => Box::new(cerulean::decoder()),
        Format::Nmea => Box::new(nmea::decoder(options.nmea.clone())),
        Format::Auto => Box::new(AutoDecoder::new(options.nmea.clone(), options.pd0.clone())),
    };
    if options.mounting.is_identity() {
        inner
    } else {
        Box::new(MountedDecoder {
            inner,
            mounting: options.mounting.clone(),
        })
    }
}

/// A decoder whose DVL and water-track output passes through a [`Mounting`].
pub struct MountedDecoder {
    pub inner: Box<dyn Decoder>,
    pub mounting: Mounting,
}

impl MountedDecoder {
    fn map(&self, out: &mut [Decoded]) {
        for d in out {
            match d {
                Decoded::Dvl(s) | Decoded::Other(Report::WaterTrack(s)) => {
                    *s = self.mounting.apply(s);
                }
                _ => {}
            }
        }
    }
}

impl Decoder for MountedDecoder {
    fn push_into(&mut self, bytes: &[u8], receive_time_us: u64, out: &mut Vec<Decoded>) {
        let start = out.len();
        self.inner.push_into(bytes, receive_time_us, out);
        self.map(&mut out[start..]);
    }

    fn flush(&mut self, out: &mut Vec<Decoded>) {
        let start = out.len();
        self.inner.flush(out);
        self.map(&mut out[start..]);
    }

    fn rejects(&self) -> Rejects {
        self.inner.rejects()
    }

    fn detected_format(&self) -> Option<Format> {
        self.inner.detected_format()
    }
}

/// Parse a decimal field (surrounding spaces allowed, as in PD6); non-finite
/// values are malformed.
pub(crate) fn num(field: &str) -> Result<f64, Reject> {
    if let Some(v) = plain_decimal(field.as_bytes().trim_ascii()) {
        return Ok(v);
    }
    let v: f64 = field.trim().parse().map_err(|_| Reject::Malformed)?;
    if v.is_finite() {
        Ok(v)
    } else {
        Err(Reject::Malformed)
    }
}

/// The common field shape `[+-]digits[.digits]` with at most 15 digits,
/// without `str::parse`'s general machinery: the digits as an integer
/// (exact, < 2^53) divided by 10^decimals (exact up to 10^22) is one
/// correctly rounded operation, so the same `f64` as `parse` gives.
/// Anything else is None (and left to `trim` and `parse`: a field whose
/// ASCII-trimmed bytes are all sign, digits and point has nothing else
/// for `str::trim` to remove).
fn plain_decimal(s: &[u8]) -> Option<f64> {
    const POW10: [f64; 16] = [
        1e0, 1e1, 1e2, 1e3, 1e4, 1e5, 1e6, 1e7, 1e8, 1e9, 1e10, 1e11, 1e12, 1e13, 1e14, 1e15,
    ];
    let (negative, body) = match s.split_first()? {
        (b'-', rest) => (true, rest),
        (b'+', rest) => (false, rest),
        _ => (false, s),
    };
    let (mut m, mut digits, mut decimals): (u64, usize, Option<usize>) = (0, 0, None);
    for &b in body {
        match b {
            b'0'..=b'9' if digits < 15 => {
                m = m * 10 + u64::from(b - b'0');
                digits += 1;
                if let Some(d) = decimals.as_mut() {
                    *d += 1;
                }
            }
            b'.' if decimals.is_none() && digits > 0 => decimals = Some(0),
            _ => return None,
        }
    }
    let decimals = match decimals {
        Some(0) => return None,
        Some(d) => d,
        None if digits > 0 => 0,
        None => return None,
    };
    let v = m as f64 / POW10[decimals];
    Some(if negative { -v } else { v })
}

/// Parse an optional decimal field: empty = `None`.
pub(crate) fn opt_num(field: &str) -> Result<Option<f64>, Reject> {
    if field.trim().is_empty() {
        Ok(None)
    } else {
        num(field).map(Some)
    }
}

/// A DVL sample with only the required fields set.
pub(crate) fn dvl(time_us: u64, velocity_frd_m_s: [f64; 3], valid: bool) -> DvlSample {
    DvlSample {
        time_us,
        velocity_frd_m_s,
        valid,
        fom_m_s: None,
        covariance_frd: None,
        altitude_m: None,
        device_time_of_validity_us: None,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rejects_count_by_reason() {
        let mut r = Rejects::default();
        r.count(Reject::BadChecksum);
        r.count(Reject::BadChecksum);
        r.count(Reject::Overlong);
        assert_eq!(r.bad_checksum, 2);
        assert_eq!(r.overlong, 1);
        assert_eq!(r.total(), 3);
    }

    #[test]
    fn decoded_to_input() {
        let d = Decoded::Dvl(dvl(3, [1.0, 2.0, 3.0], true));
        assert!(matches!(d.to_input(), Some(Input::Dvl(s)) if s.time_us == 3));
        let r = Decoded::Other(Report::MagneticHeading {
            time_us: 1,
            heading_magnetic_deg: 2.0,
        });
        assert!(r.to_input().is_none());
        assert_eq!(r.time_us(), 1);
    }

    #[test]
    fn plain_decimals_parse_to_the_same_bits_as_str_parse() {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        let mut fast = 0;
        for i in 0..300_000u32 {
            let s = match i % 3 {
                // What the devices print: fixed decimals.
                0 => format!("{:.*}", (i % 8) as usize, rng.gen_range(-1e4..1e4f64)),
                // Random digit strings with a sign and a point anywhere.
                1 => {
                    let len = rng.gen_range(1..19);
                    let mut s: String = (0..len)
                        .map(|_| char::from(b'0' + rng.gen_range(0..10u8)))
                        .collect();
                    if rng.gen_bool(0.7) {
                        s.insert(rng.gen_range(0..=s.len()), '.');
                    }
                    match rng.gen_range(0..3) {
                        0 => format!("-{s}"),
                        1 => format!("+{s}"),
                        _ => s,
                    }
                }
                // Shortest round-trip forms of any finite value.
                _ => {
                    let v = f64::from_bits(rng.gen::<u64>());
                    if v.is_finite() {
                        v.to_string()
                    } else {
                        "1.5".into()
                    }
                }
            };
            let want = s.parse::<f64>().ok().filter(|v| v.is_finite());
            if let Some(v) = plain_decimal(s.as_bytes()) {
                fast += 1;
                assert_eq!(Some(v.to_bits()), want.map(f64::to_bits), "{s}");
            }
            assert_eq!(
                num(&s).ok().map(f64::to_bits),
                want.map(f64::to_bits),
                "{s}"
            );
        }
        assert!(fast > 100_000, "{fast}");
        for s in [
            "-0", "-0.000", "+0.5", "1.", ".5", "-", "+", "", "1e5", "0x1", "1.2.3", "12 ",
        ] {
            let want = s.trim().parse::<f64>().ok().map(f64::to_bits);
            assert_eq!(num(s).ok().map(f64::to_bits), want, "{s:?}");
        }
    }

    #[test]
    fn numbers() {
        assert_eq!(num("  +12.5"), Ok(12.5));
        assert_eq!(num("-32768"), Ok(-32768.0));
        assert!(num("nan").is_err());
        assert!(num("inf").is_err());
        assert!(num("").is_err());
        assert_eq!(opt_num(""), Ok(None));
        assert_eq!(crate::geo::wrap_360(-10.0), 350.0);
        assert_eq!(crate::geo::wrap_360(360.0), 0.0);
        assert_eq!(crate::geo::wrap_360(-1e-20), 0.0);
    }
}
