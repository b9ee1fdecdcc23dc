//! The recorder is a tap, not a stage: nothing passes *through* it on its
//! way to the navigator or the autopilot, so recording on or off changes
//! nothing that is computed or sent.
//!
//! * [`LinkTap`]: the link task publishes every frame it handed to the
//!   transport (a message dropped on a full queue never is); the tap
//!   queues them for the recorder thread without waiting.
//! * [`Tap`]: what the application records as the navigator task takes it,
//!   so that the log holds the inputs in the order the navigator used them:
//!   the autopilot frames exactly as they arrived (`LinkEvent::Frame::raw`:
//!   MAVLink 1 or 2, signature kept), the DVL and heading samples the sensor
//!   tasks decoded (`RECKON_DVL_RAW` / `RECKON_HEADING_RAW`, encoded by the
//!   dialect's bindings — exactly what the navigator is fed once `Bridge`
//!   reduced them to the dialect's precision) and the log-only records the
//!   bridge asks for (`RECKON_NAV_STATUS` on changes, `RECKON_CALIBRATION`).
//!
//! Every record is stamped `time_base.to_unix_us(time_us)` (see [`super::time`]).

use super::recorder::RecorderHandle;
use super::time::TimeBase;
use super::writer::TlogWriter;
use crate::link::dialect::{encode_v2, reckon, AnyMessage};
use crate::link::task::FrameTap;
use crate::sample::{DvlSample, HeadingSample};
use mavlink::MavHeader;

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

/// The link task's frames into the recorder (see [`FrameTap`]).
pub struct LinkTap {
    handle: RecorderHandle,
    time_base: TimeBase,
}

impl LinkTap {
    pub fn new(handle: RecorderHandle, time_base: TimeBase) -> Self {
        LinkTap { handle, time_base }
    }
}

impl FrameTap for LinkTap {
    fn sent(&self, time_us: u64, frame: &[u8]) {
        // Never blocks: a full queue drops the record and counts it.
        self.handle
            .record(self.time_base.to_unix_us(time_us), frame);
    }
}

/// reckon's own records (samples, log-only messages) with reckon's identity.
pub struct Tap<S> {
    sink: S,
    time_base: TimeBase,
    system_id: u8,
    component_id: u8,
    /// A configured system id is kept; otherwise the vehicle's is learnt.
    fixed_system_id: bool,
    seq: u8,
}

impl<S: RecordSink> Tap<S> {
    /// `system_id`: the configured one, or `None` to use `provisional` until
    /// the vehicle is found ([`Tap::vehicle_found`]).
    pub fn new(
        sink: S,
        time_base: TimeBase,
        system_id: Option<u8>,
        provisional: u8,
        component_id: u8,
    ) -> Self {
        Tap {
            sink,
            time_base,
            system_id: system_id.unwrap_or(provisional),
            component_id,
            fixed_system_id: system_id.is_some(),
            seq: 0,
        }
    }

    pub fn time_base(&self) -> TimeBase {
        self.time_base
    }

    /// The vehicle's system id became known: reckon's records carry it.
    pub fn vehicle_found(&mut self, system_id: u8) {
        if !self.fixed_system_id {
            self.system_id = system_id;
        }
    }

    fn put(&mut self, time_us: u64, msg: &AnyMessage) {
        let header = MavHeader {
            system_id: self.system_id as u32,
            component_id: self.component_id,
            sequence: self.seq,
        };
        self.seq = self.seq.wrapping_add(1);
        let f = encode_v2(header, msg);
        self.sink.record(self.time_base.to_unix_us(time_us), &f);
    }

    /// Record a DVL sample as `RECKON_DVL_RAW` at its time.
    pub fn dvl(&mut self, s: &DvlSample) {
        let m = AnyMessage::Reckon(reckon::MavMessage::RECKON_DVL_RAW(s.into()));
        self.put(s.time_us, &m);
    }

    /// Record a heading sample as `RECKON_HEADING_RAW` at its time.
    pub fn heading(&mut self, s: &HeadingSample) {
        let m = AnyMessage::Reckon(reckon::MavMessage::RECKON_HEADING_RAW(s.into()));
        self.put(s.time_us, &m);
    }

    /// Record a log-only message of reckon's at host time `time_us`.
    pub fn log(&mut self, time_us: u64, msg: &AnyMessage) {
        self.put(time_us, msg);
    }

    /// Record a frame exactly as given (one that was on the wire).
    pub fn frame(&mut self, time_us: u64, frame: &[u8]) {
        self.sink.record(self.time_base.to_unix_us(time_us), frame);
    }

    pub fn sink(&mut self) -> &mut S {
        &mut self.sink
    }

    pub fn into_sink(self) -> S {
        self.sink
    }
}
