//! [`RunRecorder`]: the recorder as `reckon run` uses it. The run loop
//! passes every sensor item, link event and outgoing message through it:
//!
//! * `sensor(d)` records DVL and heading samples (`RECKON_DVL_RAW`,
//!   `RECKON_HEADING_RAW`) and returns them *as recorded* — the run loop
//!   feeds that to the bridge, so a replay sees exactly what the navigator saw;
//! * `link_event(&ev)` records each autopilot frame at its receive time
//!   (re-serialised as MAVLink 2 from the decoded message: the link task
//!   does not hand out the raw bytes);
//! * `outgoing(time_us, &msg)` records what was injected;
//! * `watch(time_us, nav)` records `RECKON_NAV_STATUS` when the surface
//!   state, bottom lock or reset counter changes (the bridge itself sends
//!   `RECKON_CALIBRATION` for every calibration event and `RECKON_NAV_STATUS`
//!   at 1 Hz when `outputs.announce.reckon_messages` is on, the default;
//!   `outgoing` records those).
//!
//! A serial NMEA GNSS fix (`Decoded::Gps`) has no message in the dialect and
//! is not recorded: a replay of such a run is not exact.

use super::frame::build_v2;
use super::navlog::NavLog;
use super::reckon_msgs::{surface_state_code, ReckonMsg};
use super::recorder::{Recorder, RecorderHandle, RecorderSummary};
use super::time::TimeBase;
use super::RecorderConfig;
use crate::link::dialect::AnyMessage;
use crate::link::protocol::{ProtocolEvent, PROVISIONAL_SYSTEM_ID};
use crate::link::task::LinkEvent;
use crate::nav::Navigator;
use crate::sample::Input;
use crate::sensors::serial::RawChunk;
use crate::sensors::Decoded;
use mavlink::{MavlinkVersion, Message};

pub struct RunRecorder {
    handle: RecorderHandle,
    log: NavLog<RecorderHandle>,
    time_base: TimeBase,
    fixed_system_id: Option<u8>,
    system_id: u8,
    component_id: u8,
    seq_in: u8,
    raw_capture: bool,
    seq_out: u8,
    last_status: Option<(u8, bool, u8)>,
}

impl RunRecorder {
    /// Start recording (a disabled recorder when `cfg.enabled` is false).
    /// `host_now_us`: the run's clock now, to fix the Unix offset.
    pub fn start(
        cfg: &RecorderConfig,
        host_now_us: u64,
        system_id: Option<u8>,
        component_id: u8,
    ) -> std::io::Result<Self> {
        let handle = Recorder::spawn(cfg.clone())?;
        let time_base = TimeBase::from_wall_clock(host_now_us);
        let sys = system_id.unwrap_or(PROVISIONAL_SYSTEM_ID);
        if handle.is_enabled() {
            tracing::info!(dir = %cfg.dir.display(), unix_offset_us = time_base.unix_offset_us, "flight recorder on");
        }
        Ok(RunRecorder {
            log: NavLog::new(handle.clone(), time_base, sys, component_id),
            handle,
            time_base,
            fixed_system_id: system_id,
            system_id: sys,
            component_id,
            seq_in: 0,
            raw_capture: cfg.enabled && cfg.raw_capture,
            seq_out: 0,
            last_status: None,
        })
    }

    pub fn is_enabled(&self) -> bool {
        self.handle.is_enabled()
    }

    pub fn time_base(&self) -> TimeBase {
        self.time_base
    }

    fn relog(&mut self) {
        self.log = NavLog::new(
            self.handle.clone(),
            self.time_base,
            self.system_id,
            self.component_id,
        );
    }

    /// Record a sensor item; returns it as the replay will see it.
    pub fn sensor(&mut self, d: Decoded) -> Decoded {
        if !self.is_enabled() {
            return d;
        }
        match d {
            Decoded::Dvl(s) => match self.log.dvl(&s) {
                Input::Dvl(r) => Decoded::Dvl(r),
                _ => Decoded::Dvl(s),
            },
            Decoded::Heading(s) => match self.log.heading(&s) {
                Input::Heading(r) => Decoded::Heading(r),
                _ => Decoded::Heading(s),
            },
            other => other,
        }
    }

    fn frame_of(msg: &AnyMessage, seq: u8, sys: u8, comp: u8) -> Vec<u8> {
        let mut payload = [0u8; 255];
        let n = msg.ser(MavlinkVersion::V2, &mut payload);
        let id = msg.message_id();
        build_v2(seq, sys, comp, id, AnyMessage::extra_crc(id), &payload[..n])
    }

    /// Record a frame from the autopilot (and learn the vehicle's system id).
    pub fn link_event(&mut self, ev: &LinkEvent) {
        if !self.is_enabled() {
            return;
        }
        match ev {
            LinkEvent::Frame {
                time_us,
                header,
                msg,
            } => {
                let sys = u8::try_from(header.system_id).unwrap_or(u8::MAX);
                let f = Self::frame_of(msg, header.sequence, sys, header.component_id);
                self.seq_in = header.sequence;
                self.log.frame(*time_us, &f);
            }
            LinkEvent::Protocol {
                event: ProtocolEvent::VehicleFound(v),
                ..
            } if self.fixed_system_id.is_none() && v.system_id != self.system_id => {
                self.system_id = v.system_id;
                self.relog();
            }
            _ => {}
        }
    }

    /// Record a message handed to the link task at host time `time_us`.
    pub fn outgoing(&mut self, time_us: u64, msg: &AnyMessage) {
        if !self.is_enabled() {
            return;
        }
        let f = Self::frame_of(msg, self.seq_out, self.system_id, self.component_id);
        self.seq_out = self.seq_out.wrapping_add(1);
        self.log.frame(time_us, &f);
    }

    /// Record navigation status changes.
    pub fn watch(&mut self, nav: &Navigator) {
        if !self.is_enabled() {
            return;
        }
        if let Some(s) = nav.solution() {
            let key = (
                surface_state_code(s.surface_state),
                s.velocity_valid,
                s.reset_counter,
            );
            if self.last_status != Some(key) {
                self.last_status = Some(key);
                let m = ReckonMsg::NavStatus(super::navlog::nav_status_of(s));
                let f = m.frame(self.seq_out, self.system_id, self.component_id);
                self.seq_out = self.seq_out.wrapping_add(1);
                self.log.frame(s.time_us, &f);
            }
        }
    }

    /// With `raw_capture` on, a channel for a serial task's raw bytes
    /// (`sensors::serial::spawn_serial`'s `raw`), forwarded to the port's
    /// capture file by a small task; `None` otherwise. Call within a tokio runtime.
    pub fn raw_tap(&self, port: &str) -> Option<tokio::sync::mpsc::Sender<RawChunk>> {
        if !self.raw_capture {
            return None;
        }
        let (tx, mut rx) = tokio::sync::mpsc::channel::<RawChunk>(256);
        let handle = self.handle.clone();
        let tb = self.time_base;
        let port = port.to_string();
        tokio::spawn(async move {
            while let Some(c) = rx.recv().await {
                handle.capture_raw(&port, tb.to_unix_us(c.time_us), &c.bytes);
            }
        });
        Some(tx)
    }

    /// Records dropped because the recorder could not keep up.
    pub fn dropped(&self) -> u64 {
        self.handle.dropped()
    }

    /// Flush, sync and close.
    pub async fn close(self) -> std::io::Result<RecorderSummary> {
        drop(self.log);
        self.handle.flush_and_close().await
    }
}
