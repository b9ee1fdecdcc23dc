//! Teledyne RDI PD6 (ASCII) and PD0 (binary ensembles).
//!
//! * PD6 `:BS,±T,±L,±N,S` (ship frame, mm/s, vehicle motion):
//!   x = L/1000, y = T/1000, z = −N/1000. The sample is held until the
//!   ensemble's `:BD` (which gives the range to the bottom, used as
//!   altitude) or the next ensemble starts. Invalid: −32768 or status `V`.
//! * PD0 bottom track is the **seabed's** motion relative to the
//!   instrument: negated. Ship (and instrument) coordinates
//!   (stbd, fwd, up): x = −v1/1000, y = −v0/1000, z = +v2/1000. Earth
//!   coordinates (E, N, U) are rotated into the body with the variable
//!   leader's heading (level assumption). Beam coordinates are unsupported.

use super::line::{LineDecoder, LineParser};
use super::{dvl, num, Decoded, Decoder, Reject, Rejects, Report, MAX_LINE};
use crate::geo::wrap_360;
use crate::sample::DvlSample;
use serde::{Deserialize, Serialize};

// ---------------------------------------------------------------- PD6

/// PD6 line parser.
#[derive(Debug, Clone, Default)]
pub struct Pd6Parser {
    pending: Option<DvlSample>,
}

pub type Pd6Decoder = LineDecoder<Pd6Parser>;

pub fn pd6_decoder() -> Pd6Decoder {
    LineDecoder::new(Pd6Parser::default(), MAX_LINE)
}

const PD6_BAD: f64 = -32768.0;

/// A PD6 number, strictly: leading spaces (RDI right-aligns its fixed-width
/// fields), an optional sign, digits, optionally `.` and digits — nothing
/// else (no exponent, no trailing space, no `inf`).
fn pd6_num(f: &str) -> Result<f64, Reject> {
    let s = f.trim_start_matches(' ');
    let unsigned = s.strip_prefix(['+', '-']).unwrap_or(s);
    let (int, frac) = match unsigned.split_once('.') {
        Some((i, f)) => (i, Some(f)),
        None => (unsigned, None),
    };
    let digits = |x: &str| !x.is_empty() && x.bytes().all(|b| b.is_ascii_digit());
    if digits(int) && frac.is_none_or(digits) {
        num(s)
    } else {
        Err(Reject::Malformed)
    }
}

fn pd6_status(f: &str) -> Result<bool, Reject> {
    match f {
        "A" => Ok(true),
        "V" => Ok(false),
        _ => Err(Reject::Malformed),
    }
}

/// Three velocity components (mm/s) and a status; `valid` false on −32768 or V.
fn pd6_velocity(f: &[&str]) -> Result<([f64; 3], bool), Reject> {
    let v = [pd6_num(f[1])?, pd6_num(f[2])?, pd6_num(f[3])?];
    let ok = pd6_status(f[4])? && v.iter().all(|x| *x != PD6_BAD);
    Ok((v, ok))
}

/// The fields of each PD6 sentence, id included.
fn pd6_field_count(id: &str) -> Option<usize> {
    Some(match id {
        ":SA" => 4,
        ":TS" => 7,
        ":BI" | ":WI" | ":BD" | ":WD" => 6,
        ":BS" | ":WS" | ":BE" | ":WE" => 5,
        _ => return None,
    })
}

/// What one checked PD6 line says.
enum Pd6Line {
    Item(Decoded),
    /// `:BS`: held until the ensemble's `:BD`.
    Bottom(DvlSample),
    /// `:BD` range (m).
    Range(f64),
    /// Checked, not used (`:BI :WI :BE :WE :WD`).
    Checked,
}

impl Pd6Parser {
    /// PD6 has no checksum, so a line is accepted only when it has exactly
    /// the sentence's field count and every field has its strict shape.
    fn check(id: &str, f: &[&str], t: u64) -> Result<Pd6Line, Reject> {
        let n = pd6_field_count(id).ok_or(Reject::UnknownSentence)?;
        if f.len() != n {
            return Err(Reject::Malformed);
        }
        let ship = |(v, ok): ([f64; 3], bool)| {
            let [t_, l, n] = v;
            let v = if ok {
                [l / 1000.0, t_ / 1000.0, -n / 1000.0]
            } else {
                [0.0; 3]
            };
            dvl(t, v, ok)
        };
        Ok(match id {
            ":SA" => Pd6Line::Item(Decoded::Other(Report::Attitude {
                time_us: t,
                pitch_deg: Some(pd6_num(f[1])?),
                roll_deg: Some(pd6_num(f[2])?),
                heading_deg: Some(wrap_360(pd6_num(f[3])?)),
            })),
            ":TS" => {
                // YYMMDDHHmmsshh, then salinity, temperature, depth, sound
                // speed and the built-in-test result.
                if f[1].len() != 14 || !f[1].bytes().all(|b| b.is_ascii_digit()) {
                    return Err(Reject::Malformed);
                }
                let bit = f[6].trim_start_matches(' ');
                if bit.is_empty() || !bit.bytes().all(|b| b.is_ascii_hexdigit()) {
                    return Err(Reject::Malformed);
                }
                Pd6Line::Item(Decoded::Other(Report::Environment {
                    time_us: t,
                    salinity_ppt: Some(pd6_num(f[2])?),
                    temperature_c: Some(pd6_num(f[3])?),
                    depth_m: Some(pd6_num(f[4])?),
                    sound_speed_m_s: Some(pd6_num(f[5])?),
                }))
            }
            ":BS" => Pd6Line::Bottom(ship(pd6_velocity(f)?)),
            ":WS" => Pd6Line::Item(Decoded::Other(Report::WaterTrack(ship(pd6_velocity(f)?)))),
            ":BI" | ":WI" => {
                // Instrument frame (X, Y, Z, error): checked, not used (the
                // ship frame :BS is the navigation sample).
                for x in &f[1..5] {
                    pd6_num(x)?;
                }
                pd6_status(f[5])?;
                Pd6Line::Checked
            }
            ":BE" | ":WE" => {
                // Earth frame (E, N, U): checked, not used.
                pd6_velocity(f)?;
                Pd6Line::Checked
            }
            _ => {
                // :BD / :WD: E, N, U distances, range, seconds since good.
                for x in &f[1..4] {
                    pd6_num(x)?;
                }
                let range = pd6_num(f[4])?;
                pd6_num(f[5])?;
                if id == ":BD" {
                    Pd6Line::Range(range)
                } else {
                    Pd6Line::Checked
                }
            }
        })
    }
}

impl LineParser for Pd6Parser {
    /// `:` + two capital letters + `,`.
    fn is_start(&self, at: &[u8]) -> bool {
        matches!(at, [b':', a, b, b',', ..] if a.is_ascii_uppercase() && b.is_ascii_uppercase())
    }

    fn start_byte(&self) -> Option<u8> {
        Some(b':')
    }

    /// Long by design: one arm per PD6 sentence (`:SA :TS :BI :BS :BE :BD`), kept together as one table.
    fn parse_line(&mut self, line: &[u8], t: u64, out: &mut Vec<Decoded>) -> Result<(), Reject> {
        if !self.is_start(line) {
            return Err(Reject::UnknownSentence);
        }
        let line = std::str::from_utf8(line).map_err(|_| Reject::Malformed)?;
        let f: Vec<&str> = line.trim_end().split(',').collect();
        let id = f[0];
        // Checked completely before anything changes: a rejected line
        // leaves the held sample alone.
        let checked = Self::check(id, &f, t)?;
        // A new ensemble (or another :BS) ends the previous one.
        if matches!(id, ":SA" | ":TS" | ":WI" | ":BI" | ":BS") {
            if let Some(p) = self.pending.take() {
                out.push(Decoded::Dvl(p));
            }
        }
        match checked {
            Pd6Line::Item(d) => out.push(d),
            Pd6Line::Bottom(s) => self.pending = Some(s),
            Pd6Line::Range(range) => {
                if let Some(mut p) = self.pending.take() {
                    if range > 0.0 {
                        p.altitude_m = Some(range);
                    }
                    out.push(Decoded::Dvl(p));
                }
            }
            Pd6Line::Checked => {}
        }
        Ok(())
    }

    fn flush(&mut self, out: &mut Vec<Decoded>) {
        if let Some(p) = self.pending.take() {
            out.push(Decoded::Dvl(p));
        }
    }
}

// ---------------------------------------------------------------- PD0

/// PD0 coordinate frames (fixed leader byte 25, bits 4:3).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Pd0Coordinates {
    Beam,
    Instrument,
    Ship,
    Earth,
}

/// PD0 options.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Pd0Config {
    /// Frame assumed for bottom-track velocities until a fixed leader says.
    pub assumed_coordinates: Pd0Coordinates,
}

impl Default for Pd0Config {
    fn default() -> Self {
        Self {
            assumed_coordinates: Pd0Coordinates::Ship,
        }
    }
}

/// More data types than this in a header is taken for garbage (real
/// ensembles have fewer than a dozen).
const PD0_MAX_DATA_TYPES: usize = 32;

/// Largest buffered input: one maximal ensemble plus checksum.
const PD0_MAX: usize = 65_535 + 2;

/// PD0 decoder: finds `7F 7F`, trusts the length, checks the byte-sum
/// checksum, resumes one byte later on failure.
#[derive(Debug, Clone)]
pub struct Pd0Decoder {
    config: Pd0Config,
    coordinates: Pd0Coordinates,
    buf: Vec<u8>,
    rejects: Rejects,
    skipped_bytes: u64,
    /// `skipped_bytes` when the last ensemble was accepted.
    skipped_at_last_ensemble: u64,
    last_time_us: u64,
}

fn u16_at(b: &[u8], i: usize) -> Option<u16> {
    Some(u16::from_le_bytes([*b.get(i)?, *b.get(i + 1)?]))
}

fn i16_at(b: &[u8], i: usize) -> Option<i16> {
    Some(i16::from_le_bytes([*b.get(i)?, *b.get(i + 1)?]))
}

/// Days since 1970-01-01 of a Gregorian date; `None` for a date that does
/// not exist (e.g. 30 February).
fn days_from_civil(y: i64, m: u8, d: u8) -> Option<i64> {
    let month = time::Month::try_from(m).ok()?;
    let date = time::Date::from_calendar_date(i32::try_from(y).ok()?, month, d).ok()?;
    // 1970-01-01 is Julian day 2 440 588.
    Some(i64::from(date.to_julian_day()) - 2_440_588)
}

/// The variable leader's real-time clock as Unix µs (the instrument clock,
/// taken as UTC): the Y2K clock (bytes 57–64) when present, else the
/// two-digit-year clock (bytes 4–10). `None` when unset or out of range.
fn rtc_unix_us(v: &[u8]) -> Option<u64> {
    let (year, rest) = match v.get(57..65) {
        Some(y2k) if y2k[0] >= 19 => (i64::from(y2k[0]) * 100 + i64::from(y2k[1]), &y2k[2..]),
        _ => {
            let r = v.get(4..11)?;
            (2000 + i64::from(r[0]), &r[1..])
        }
    };
    let [mo, d, h, mi, s, cs] = <[u8; 6]>::try_from(rest).ok()?;
    if !(1..=12).contains(&mo) || !(1..=31).contains(&d) || h > 23 || mi > 59 || s > 60 || cs > 99 {
        return None;
    }
    let days = days_from_civil(year, mo, d)?;
    let secs = days * 86_400 + i64::from(h) * 3600 + i64::from(mi) * 60 + i64::from(s);
    u64::try_from(secs)
        .ok()
        .map(|s| s * 1_000_000 + u64::from(cs) * 10_000)
}

/// Byte sum mod 65536.
pub fn pd0_checksum(bytes: &[u8]) -> u16 {
    bytes
        .iter()
        .fold(0u16, |a, b| a.wrapping_add(u16::from(*b)))
}

impl Pd0Decoder {
    pub fn new(config: Pd0Config) -> Self {
        Self {
            coordinates: config.assumed_coordinates,
            config,
            buf: Vec::new(),
            rejects: Rejects::default(),
            skipped_bytes: 0,
            skipped_at_last_ensemble: 0,
            last_time_us: 0,
        }
    }

    /// Bytes skipped while looking for `7F 7F` (garbage and resyncs).
    pub fn skipped_bytes(&self) -> u64 {
        self.skipped_bytes
    }

    /// Bytes held of an unfinished ensemble (at most one maximal ensemble).
    pub fn buffered(&self) -> usize {
        self.buf.len()
    }

    pub fn config(&self) -> &Pd0Config {
        &self.config
    }

    /// Decode one checksum-verified ensemble.
    ///
    /// Long by design: walks the ensemble's data types in order (fixed leader, variable leader, bottom track).
    fn ensemble(&mut self, e: &[u8], t: u64, out: &mut Vec<Decoded>) -> Result<(), Reject> {
        let ndt = usize::from(*e.get(5).ok_or(Reject::Malformed)?);
        let mut bt: Option<&[u8]> = None;
        let mut heading_deg = None;
        let mut time_of_validity_us = None;
        for k in 0..ndt {
            let off = usize::from(u16_at(e, 6 + 2 * k).ok_or(Reject::Malformed)?);
            let id = u16_at(e, off).ok_or(Reject::Malformed)?;
            let block = e.get(off..).ok_or(Reject::Malformed)?;
            match id {
                0x0000 => {
                    let cm = *block.get(25).ok_or(Reject::Malformed)?;
                    self.coordinates = match (cm >> 3) & 3 {
                        0 => Pd0Coordinates::Beam,
                        1 => Pd0Coordinates::Instrument,
                        2 => Pd0Coordinates::Ship,
                        _ => Pd0Coordinates::Earth,
                    };
                }
                0x0080 => {
                    let raw = |i| u16_at(block, i).ok_or(Reject::Malformed);
                    let sraw = |i| i16_at(block, i).ok_or(Reject::Malformed);
                    let h = f64::from(raw(18)?) / 100.0;
                    heading_deg = Some(wrap_360(h));
                    out.push(Decoded::Other(Report::Attitude {
                        time_us: t,
                        heading_deg,
                        pitch_deg: Some(f64::from(sraw(20)?) / 100.0),
                        roll_deg: Some(f64::from(sraw(22)?) / 100.0),
                    }));
                    out.push(Decoded::Other(Report::Environment {
                        time_us: t,
                        temperature_c: Some(f64::from(sraw(26)?) / 100.0),
                        depth_m: Some(f64::from(raw(16)?) / 10.0),
                        sound_speed_m_s: Some(f64::from(raw(14)?)),
                        salinity_ppt: u16_at(block, 24).map(f64::from),
                    }));
                    time_of_validity_us = rtc_unix_us(block);
                }
                0x0600 => bt = Some(block),
                _ => {}
            }
        }
        let Some(bt) = bt else { return Ok(()) };
        let vel = |i: usize| i16_at(bt, 24 + 2 * i).ok_or(Reject::Malformed);
        let v = [vel(0)?, vel(1)?, vel(2)?];
        vel(3)?; // error velocity: may be −32768 in a 3-beam solution
        let valid_raw = v.iter().all(|x| *x != i16::MIN);
        let mm = |x: i16| f64::from(x) / 1000.0;
        let (velocity, valid) = if !valid_raw {
            ([0.0; 3], false)
        } else {
            match self.coordinates {
                Pd0Coordinates::Ship | Pd0Coordinates::Instrument => {
                    ([-mm(v[1]), -mm(v[0]), mm(v[2])], true)
                }
                Pd0Coordinates::Earth => {
                    let h = heading_deg.ok_or(Reject::Unsupported)?;
                    let (n, e_, d) = (-mm(v[1]), -mm(v[0]), mm(v[2]));
                    let (s, c) = h.to_radians().sin_cos();
                    ([n * c + e_ * s, -n * s + e_ * c, d], true)
                }
                Pd0Coordinates::Beam => return Err(Reject::Unsupported),
            }
        };
        let mut sample = dvl(t, velocity, valid);
        sample.device_time_of_validity_us = time_of_validity_us;
        let mut sum = 0.0;
        let mut count = 0u32;
        for i in 0..4 {
            let low = u32::from(u16_at(bt, 16 + 2 * i).ok_or(Reject::Malformed)?);
            let high = bt.get(77 + i).map_or(0, |b| u32::from(*b));
            let cm = low | (high << 16);
            if cm > 0 {
                sum += f64::from(cm) / 100.0;
                count += 1;
            }
        }
        if count > 0 {
            sample.altitude_m = Some(sum / f64::from(count));
        }
        out.push(Decoded::Dvl(sample));
        Ok(())
    }
}

impl Decoder for Pd0Decoder {
    fn push_into(&mut self, bytes: &[u8], t: u64, out: &mut Vec<Decoded>) {
        self.last_time_us = t;
        let mut input = bytes;
        while !input.is_empty() {
            // Bound the buffer: never more than one maximal ensemble.
            let room = PD0_MAX.saturating_sub(self.buf.len()).max(1);
            let take = room.min(input.len());
            self.buf.extend_from_slice(&input[..take]);
            input = &input[take..];
            self.process(t, out, false);
            if self.buf.len() >= PD0_MAX {
                // Cannot happen after process() (a full ensemble is always
                // consumed or skipped), but keep memory bounded regardless.
                self.buf.remove(0);
                self.skipped_bytes += 1;
            }
        }
    }

    /// End of stream: an ensemble still waiting for its bytes never comes;
    /// skip its header byte by byte and decode whatever follows it.
    fn flush(&mut self, out: &mut Vec<Decoded>) {
        self.process(self.last_time_us, out, true);
    }

    fn rejects(&self) -> Rejects {
        self.rejects
    }
}

impl Pd0Decoder {
    /// Decode what the buffer holds. At `eof`, a header still waiting for
    /// bytes is skipped instead of waited for.
    fn process(&mut self, t: u64, out: &mut Vec<Decoded>, eof: bool) {
        let buf = std::mem::take(&mut self.buf);
        let mut start = 0usize;
        loop {
            let hay = &buf[start..];
            let found = memchr::memmem::find(hay, &[0x7F, 0x7F]);
            let Some(i) = found else {
                // Keep a trailing 7F: it may start a header.
                let keep = usize::from(!eof && hay.last() == Some(&0x7F));
                let skip = hay.len() - keep;
                self.skipped_bytes += skip as u64;
                start += skip;
                break;
            };
            self.skipped_bytes += i as u64;
            start += i;
            let h = &buf[start..];
            if h.len() < 6 {
                if eof {
                    start += 1;
                    self.skipped_bytes += 1;
                    continue;
                }
                break;
            }
            let n = usize::from(u16_at(h, 2).unwrap_or(0));
            let ndt = usize::from(h[5]);
            if ndt == 0 || ndt > PD0_MAX_DATA_TYPES || n < 6 + 2 * ndt {
                self.rejects.count(Reject::Malformed);
                start += 1;
                self.skipped_bytes += 1;
                continue;
            }
            // Check the offsets received so far (before waiting for more).
            let offsets_ok = (0..ndt).all(|k| {
                u16_at(h, 6 + 2 * k)
                    .is_none_or(|o| usize::from(o) + 2 <= n && usize::from(o) >= 6 + 2 * ndt)
            });
            if !offsets_ok {
                self.rejects.count(Reject::Malformed);
                start += 1;
                self.skipped_bytes += 1;
                continue;
            }
            if h.len() < n + 2 {
                if eof {
                    start += 1;
                    self.skipped_bytes += 1;
                    continue;
                }
                break;
            }
            let stored = u16_at(h, n).unwrap_or(0);
            if pd0_checksum(&h[..n]) != stored {
                self.rejects.count(Reject::BadChecksum);
                start += 1;
                self.skipped_bytes += 1;
                continue;
            }
            // Checksum right: the bytes skipped since the last ensemble were junk.
            self.rejects
                .count_junk(self.skipped_bytes - self.skipped_at_last_ensemble);
            self.skipped_at_last_ensemble = self.skipped_bytes;
            if let Err(r) = self.ensemble(&h[..n], t, out) {
                self.rejects.count(r);
            }
            start += n + 2;
        }
        let mut buf = buf;
        buf.drain(..start);
        self.buf = buf;
    }
}

#[cfg(test)]
pub(crate) mod tests;
