//! Announcements: STATUSTEXT, NAMED_VALUE_FLOAT and reckon's own messages.

use crate::link::dialect::apm::{self, MavMessage};
use crate::link::dialect::{reckon, AnyMessage};
use crate::nav::{CalibrationState, NavSolution};

/// STATUSTEXT (text truncated to the 50 bytes of one chunk, on a char boundary).
pub fn statustext(severity: apm::MavSeverity, text: &str) -> AnyMessage {
    let mut end = text.len().min(50);
    while !text.is_char_boundary(end) {
        end -= 1;
    }
    AnyMessage::Apm(MavMessage::STATUSTEXT(apm::STATUSTEXT_DATA {
        severity,
        text: text[..end].into(),
        id: 0,
        chunk_seq: 0,
    }))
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
