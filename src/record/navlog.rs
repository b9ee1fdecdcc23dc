//! [`NavLog`]: the one layer through which a live run records what the
//! navigator sees and says, so that a replay reproduces it exactly.
//!
//! * `dvl` / `heading`: record the sample as `RECKON_DVL_RAW` /
//!   `RECKON_HEADING_RAW` and return the sample *as recorded* — feed that to
//!   the navigator (the dialect's f32 fields quantise the values);
//! * `frame`: an autopilot frame read, or a frame injected, exactly as on the wire;
//! * `events`: `RECKON_CALIBRATION` for every calibration event and
//!   `RECKON_NAV_STATUS` whenever the surface state, bottom lock or reset
//!   counter changes (and at most once a second otherwise).
//!
//! Every record is stamped `time_base.to_unix_us(time_us)` (see [`super::time`]).

use super::reckon_msgs::{
    dvl_as_recorded, heading_as_recorded, surface_state_code, CalibrationMsg, NavStatusMsg,
    ReckonMsg,
};
use super::recorder::RecorderHandle;
use super::time::TimeBase;
use super::writer::TlogWriter;
use crate::nav::{NavEvent, NavSolution};
use crate::sample::{DvlSample, HeadingSample, Input};

/// Where records go.
pub trait RecordSink {
    fn record(&mut self, time_unix_us: u64, frame: &[u8]);
}

impl RecordSink for RecorderHandle {
    fn record(&mut self, time_unix_us: u64, frame: &[u8]) {
        RecorderHandle::record(self, time_unix_us, frame);
    }
}

impl RecordSink for TlogWriter {
    fn record(&mut self, time_unix_us: u64, frame: &[u8]) {
        if let Err(e) = self.write_record(time_unix_us, frame) {
            tracing::warn!(error = %e, "cannot write tlog record");
        }
    }
}

impl RecordSink for Vec<(u64, Vec<u8>)> {
    fn record(&mut self, time_unix_us: u64, frame: &[u8]) {
        self.push((time_unix_us, frame.to_vec()));
    }
}

/// Interval between unchanged `RECKON_NAV_STATUS` records (µs).
pub const NAV_STATUS_INTERVAL_US: u64 = 1_000_000;

pub struct NavLog<S> {
    sink: S,
    time_base: TimeBase,
    sys_id: u8,
    comp_id: u8,
    seq: u8,
    last_status: Option<(u64, u8, bool, u8)>,
}

impl<S: RecordSink> NavLog<S> {
    /// `sys_id`/`comp_id`: the identity reckon's own messages carry
    /// (the vehicle's system id, component 191 by default).
    pub fn new(sink: S, time_base: TimeBase, sys_id: u8, comp_id: u8) -> Self {
        NavLog {
            sink,
            time_base,
            sys_id,
            comp_id,
            seq: 0,
            last_status: None,
        }
    }

    pub fn time_base(&self) -> TimeBase {
        self.time_base
    }
    pub fn sink(&mut self) -> &mut S {
        &mut self.sink
    }
    pub fn into_sink(self) -> S {
        self.sink
    }

    fn put(&mut self, time_us: u64, msg: ReckonMsg) {
        let f = msg.frame(self.seq, self.sys_id, self.comp_id);
        self.seq = self.seq.wrapping_add(1);
        self.sink.record(self.time_base.to_unix_us(time_us), &f);
    }

    /// Record a DVL sample; returns the input to feed the navigator.
    pub fn dvl(&mut self, s: &DvlSample) -> Input {
        let r = dvl_as_recorded(s);
        self.put(r.time_us, ReckonMsg::DvlRaw(r));
        Input::Dvl(r)
    }

    /// Record a heading sample; returns the input to feed the navigator.
    pub fn heading(&mut self, s: &HeadingSample) -> Input {
        let r = heading_as_recorded(s);
        self.put(r.time_us, ReckonMsg::HeadingRaw(r));
        Input::Heading(r)
    }

    /// Record a frame read from or written to the autopilot, as on the wire,
    /// at host time `time_us` (for a frame read: the time given to the
    /// samples decoded from it).
    pub fn frame(&mut self, time_us: u64, frame: &[u8]) {
        self.sink.record(self.time_base.to_unix_us(time_us), frame);
    }

    /// Record calibration events and navigation status changes.
    pub fn events(&mut self, events: &[NavEvent]) {
        for e in events {
            match e {
                NavEvent::Calibration {
                    time_us,
                    estimate,
                    adopted,
                    ..
                } => {
                    self.put(
                        *time_us,
                        ReckonMsg::Calibration(CalibrationMsg::new(*time_us, estimate, *adopted)),
                    );
                }
                NavEvent::Solution(s) => {
                    let key = (
                        surface_state_code(s.surface_state),
                        s.velocity_valid,
                        s.reset_counter,
                    );
                    let due = match self.last_status {
                        None => true,
                        Some((t, a, b, c)) => {
                            (a, b, c) != key
                                || s.time_us.saturating_sub(t) >= NAV_STATUS_INTERVAL_US
                        }
                    };
                    if due {
                        self.last_status = Some((s.time_us, key.0, key.1, key.2));
                        self.put(s.time_us, ReckonMsg::NavStatus(nav_status_of(s)));
                    }
                }
                _ => {}
            }
        }
    }
}

/// The `RECKON_NAV_STATUS` describing a solution.
pub fn nav_status_of(s: &NavSolution) -> NavStatusMsg {
    NavStatusMsg {
        time_us: s.time_us,
        horizontal_sigma_m: s.horizontal_sigma_m as f32,
        distance_m: s.distance_since_reset_m as f32,
        surface_state: surface_state_code(s.surface_state),
        bottom_lock: s.velocity_valid,
        reset_counter: s.reset_counter,
    }
}
