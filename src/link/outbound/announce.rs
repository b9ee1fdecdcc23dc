//! Announcements: STATUSTEXT, NAMED_VALUE_FLOAT and reckon's own messages.

use crate::link::dialect::apm::{self, MavMessage};
use crate::link::dialect::{reckon, AnyMessage};
use crate::nav::{CalibrationState, NavSolution};

/// Bytes of STATUSTEXT's `text` field: one chunk.
pub const STATUSTEXT_CHUNK_BYTES: usize = 50;

/// The most chunks one text is sent in (a longer text is cut, ending "...").
pub const STATUSTEXT_MAX_CHUNKS: usize = 8;

/// STATUSTEXT of `text` in one message, cut to the 50 bytes of one chunk
/// (made ASCII first, [`gcs_ascii`]). [`statustext_chunks`] sends it whole.
pub fn statustext(severity: apm::MavSeverity, text: &str) -> AnyMessage {
    let mut ascii = gcs_ascii(text);
    ascii.truncate(STATUSTEXT_CHUNK_BYTES);
    chunk(severity, &ascii, 0, 0)
}

fn chunk(severity: apm::MavSeverity, text: &str, id: u16, chunk_seq: u8) -> AnyMessage {
    AnyMessage::Apm(MavMessage::STATUSTEXT(apm::STATUSTEXT_DATA {
        severity,
        text: text.into(),
        id,
        chunk_seq,
    }))
}

/// STATUSTEXT of `text` as a ground station shows it whole: made ASCII
/// ([`gcs_ascii`]); within 50 bytes one message with `id` 0 (emitted at
/// once); longer, MAVLink 2 chunks that share `id` (must not be 0) with
/// `chunk_seq` 0, 1, 2…, the last one shorter than 50 bytes so that it
/// carries a NUL (an empty chunk follows a text of exactly 50·n bytes) —
/// the reassembly rule of the MAVLink STATUSTEXT spec, which QGC follows.
/// At most [`STATUSTEXT_MAX_CHUNKS`]; a longer text is cut, ending "...".
pub fn statustext_chunks(severity: apm::MavSeverity, text: &str, id: u16) -> Vec<AnyMessage> {
    let mut ascii = gcs_ascii(text);
    if ascii.len() <= STATUSTEXT_CHUNK_BYTES {
        return vec![chunk(severity, &ascii, 0, 0)];
    }
    let max = STATUSTEXT_CHUNK_BYTES * STATUSTEXT_MAX_CHUNKS - 1;
    if ascii.len() > max {
        ascii.truncate(max - 3);
        ascii.push_str("...");
    }
    let id = id.max(1);
    let bytes = ascii.as_bytes();
    let mut out: Vec<AnyMessage> = bytes
        .chunks(STATUSTEXT_CHUNK_BYTES)
        .enumerate()
        .map(|(i, c)| {
            // ASCII: every byte is a char boundary.
            let piece = std::str::from_utf8(c).unwrap_or_default();
            chunk(severity, piece, id, i as u8)
        })
        .collect();
    if bytes.len().is_multiple_of(STATUSTEXT_CHUNK_BYTES) {
        out.push(chunk(severity, "", id, out.len() as u8));
    }
    out
}

/// `text` in ASCII, as every ground station shows it: σ, β, ±, ° written
/// out (`sigma`, `beta`, `+/-`, `deg`), dashes, ×, ≤, ≥, →, … and µ by
/// their ASCII equivalents, control characters as spaces, anything else
/// as `?`. The log lines keep the Unicode.
pub fn gcs_ascii(text: &str) -> String {
    let mut out = String::with_capacity(text.len() + 8);
    for c in text.chars() {
        let prev_alnum = out
            .chars()
            .last()
            .is_some_and(|p| p.is_ascii_alphanumeric());
        let prev_digit = out.chars().last().is_some_and(|p| p.is_ascii_digit());
        let word = |w: &str| {
            if prev_alnum {
                format!(" {w}")
            } else {
                w.to_string()
            }
        };
        match c {
            ' '..='~' => out.push(c),
            '\t' | '\n' | '\r' => out.push(' '),
            'σ' => out.push_str(&word("sigma")),
            'β' => out.push_str(&word("beta")),
            '±' => out.push_str("+/-"),
            '°' => out.push_str(if prev_digit { " deg" } else { "deg" }),
            '–' | '—' | '−' => out.push('-'),
            '×' => out.push('x'),
            '≤' => out.push_str("<="),
            '≥' => out.push_str(">="),
            '→' => out.push_str("->"),
            '…' => out.push_str("..."),
            'µ' | 'μ' => out.push('u'),
            '²' => out.push('2'),
            '³' => out.push('3'),
            '‘' | '’' => out.push('\''),
            '“' | '”' => out.push('"'),
            c if c.is_control() => out.push(' '),
            _ => out.push('?'),
        }
    }
    out
}

/// STATUSTEXT reassembled as a ground station does (the MAVLink spec's
/// rule, QGC's): `id` 0 is a whole text; chunks of one `id` are joined in
/// `chunk_seq` order until one holds a NUL (is shorter than 50 bytes).
#[derive(Debug, Default, Clone)]
pub struct StatustextJoiner {
    pending: Option<(u16, u8, String)>,
}

impl StatustextJoiner {
    /// One STATUSTEXT; the whole text once it is complete. A chunk out of
    /// sequence drops what was pending (and starts again at `chunk_seq` 0).
    pub fn push(&mut self, s: &apm::STATUSTEXT_DATA) -> Option<String> {
        let raw = s.text.as_slice();
        let len = raw.iter().position(|b| *b == 0).unwrap_or(raw.len());
        let piece = String::from_utf8_lossy(&raw[..len]).into_owned();
        let last = len < STATUSTEXT_CHUNK_BYTES;
        if s.id == 0 {
            return Some(piece);
        }
        let mut text = match self.pending.take() {
            Some((id, seq, t)) if id == s.id && seq.wrapping_add(1) == s.chunk_seq => t,
            _ if s.chunk_seq == 0 => String::new(),
            _ => return None,
        };
        text.push_str(&piece);
        if last {
            Some(text)
        } else {
            self.pending = Some((s.id, s.chunk_seq, text));
            None
        }
    }
}

/// NAMED_VALUE_FLOAT (name at most 10 characters).
pub fn named_value_float(time_boot_ms: u32, name: &str, value: f64) -> AnyMessage {
    let mut end = name.len().min(10);
    while !name.is_char_boundary(end) {
        end -= 1;
    }
    let name = &name[..end];
    AnyMessage::Apm(MavMessage::NAMED_VALUE_FLOAT(apm::NAMED_VALUE_FLOAT_DATA {
        time_boot_ms,
        value: value as f32,
        name: name.into(),
    }))
}

/// `RECKON_NAV_STATUS` for a solution (the conversion lives with the dialect).
pub fn reckon_nav_status(sol: &NavSolution) -> AnyMessage {
    AnyMessage::Reckon(reckon::MavMessage::RECKON_NAV_STATUS(sol.into()))
}

/// `RECKON_DVL_RAW` for a DVL sample; NaN = not given.
pub fn reckon_dvl_raw(s: &crate::sample::DvlSample) -> AnyMessage {
    AnyMessage::Reckon(reckon::MavMessage::RECKON_DVL_RAW(s.into()))
}

/// `RECKON_HEADING_RAW` for a heading sample; NaN = not given.
pub fn reckon_heading_raw(s: &crate::sample::HeadingSample) -> AnyMessage {
    AnyMessage::Reckon(reckon::MavMessage::RECKON_HEADING_RAW(s.into()))
}

/// `RECKON_CALIBRATION` for a calibration estimate.
pub fn reckon_calibration(time_us: u64, c: &CalibrationState, adopted: bool) -> AnyMessage {
    AnyMessage::Reckon(reckon::MavMessage::RECKON_CALIBRATION(
        crate::link::dialect::calibration_data(time_us, c, adopted),
    ))
}
