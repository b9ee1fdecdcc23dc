//! The record dispatch: each tlog record to the bridge as the live run gave
//! it — autopilot frames through the link task's rule, reckon's own samples
//! as sensor items, its recorded outputs to the determinism check — with the
//! outputs' clock ticked in between.

use super::{count, Replayer};
use crate::app::bridge::Action;
use crate::link::dialect::{self, reckon, AnyMessage};
use crate::link::framing;
use crate::link::task::accept_frame;
use crate::nav::CalibrationState;
use crate::record::RecordRef;
use crate::sample::UtcSample;
use crate::sensors::Decoded;

impl Replayer<'_> {
    /// Process one record.
    pub fn push_record(&mut self, rec: &RecordRef) {
        self.report.records += 1;
        let h = rec.header;
        let Some(msg) = framing::decode(&h, rec.frame) else {
            self.report.other_frames += 1;
            return;
        };
        let t = self.time_map.host_us(rec.time_unix_us);
        if !self.utc_seeded {
            // As the live bridge: host UTC until SYSTEM_TIME arrives.
            self.utc_seeded = true;
            self.bridge.seed_utc(UtcSample {
                time_us: t,
                unix_time_us: rec.time_unix_us,
            });
        }
        self.tick_outputs(t);
        let inputs_before = self.bridge.stats.inputs.total();
        let ours =
            h.comp_id == self.reckon.1 && (self.reckon_any_system || h.sys_id == self.reckon.0);
        if ours {
            self.push_ours(rec.time_unix_us, &msg);
        } else if dialect::is_reckon_id(h.msg_id) {
            self.report.other_frames += 1;
        } else {
            self.route_autopilot_frame(t, rec, &msg);
            if self.bridge.stats.inputs.total() == inputs_before {
                self.report.other_frames += 1;
            }
        }
        if self.bridge.stats.inputs.total() > inputs_before {
            self.report.first_time_us.get_or_insert(t);
            self.report.last_time_us = Some(self.report.last_time_us.map_or(t, |l| l.max(t)));
        }
        self.digest_bridge(t);
    }

    /// The outputs' own clock, simulated: every output deadline up to host
    /// time `t` (the next record's) is ticked at its own time, as the live
    /// run loop does, at the `[outputs]` rates — from the first record on,
    /// restarting when the host clock goes back (a log of a later run).
    /// The messages are counted and shown to the output hook with their
    /// tick time. Navigation does not depend on these ticks.
    fn tick_outputs(&mut self, t: u64) {
        match self.last_tick_us {
            // A new host time base (more than 1 s back; records may be a
            // little out of order): the schedule restarts at `t`.
            Some(prev) if t.saturating_add(1_000_000) < prev => {
                self.bridge.on_output_tick(t, &mut self.actions);
                self.drain_tick(t);
                self.last_tick_us = Some(t);
            }
            Some(_) => {}
            None => self.last_tick_us = Some(t),
        }
        while let Some(due) = self.bridge.next_output_due_us() {
            if due > t {
                break;
            }
            let at = due.max(self.last_tick_us.unwrap_or(t));
            self.bridge.on_output_tick(at, &mut self.actions);
            self.drain_tick(at);
            self.last_tick_us = Some(at);
        }
    }

    fn drain_tick(&mut self, at: u64) {
        for a in self.actions.drain(..) {
            if let Action::Send(m) = a {
                count(&mut self.report.outputs, crate::link::protocol::name(&m));
                if let Some(h) = self.output_hook.as_mut() {
                    h(at, &m);
                }
            }
        }
    }

    /// Give the bridge the link events the live link task made of this
    /// autopilot frame, the frame by reference (it is large).
    fn route_autopilot_frame(&mut self, t: u64, rec: &RecordRef, msg: &AnyMessage) {
        let h = rec.header;
        let accepted = match self.fixed_autopilot {
            Some(id) => id == (h.sys_id, h.comp_id),
            None => {
                let (bridge, actions) = (&mut self.bridge, &mut self.actions);
                let accepted = accept_frame(&mut self.protocol, t, &h.mav_header(), msg, |ev| {
                    bridge.on_link(ev, actions)
                });
                // The live link task sends its TIMESYNC replies at once; the
                // replay has no one to send them to (and must not keep them).
                self.protocol.take_replies();
                accepted
            }
        };
        if accepted {
            self.bridge.on_autopilot_frame(t, msg, &mut self.actions);
        }
    }

    /// One of reckon's own frames: a sample, a record to compare, or an output.
    fn push_ours(&mut self, time_unix_us: u64, msg: &AnyMessage) {
        use reckon::MavMessage as R;
        match msg {
            AnyMessage::Reckon(R::RECKON_DVL_RAW(m)) => {
                self.check_offset(time_unix_us, m.time_usec);
                self.bridge
                    .on_sensor(Decoded::Dvl(m.into()), &mut self.actions);
            }
            AnyMessage::Reckon(R::RECKON_HEADING_RAW(m)) => {
                self.check_offset(time_unix_us, m.time_usec);
                self.bridge
                    .on_sensor(Decoded::Heading(m.into()), &mut self.actions);
            }
            AnyMessage::Reckon(R::RECKON_NAV_STATUS(n)) => self.compare_status(n),
            // The calibration the live run restored from its state file:
            // installed as it did (the first record, logged at its start;
            // the copy it announced later changes nothing).
            AnyMessage::Reckon(R::RECKON_CALIBRATION(c))
                if c.adopted == dialect::CALIBRATION_RESTORED =>
            {
                if !self.restored_calibration {
                    self.restored_calibration = true;
                    self.bridge.restore_calibration(CalibrationState {
                        k: f64::from(c.k),
                        beta_deg: f64::from(c.beta),
                        k_sigma: f64::from(c.k_sigma),
                        beta_sigma_deg: f64::from(c.beta_sigma),
                        baselines: c.baselines,
                    });
                }
            }
            AnyMessage::Reckon(R::RECKON_CALIBRATION(c)) => self.compare_calibration(c),
            // The live run resumed dead reckoning after a restart: so does
            // the replay, with the recorded values.
            AnyMessage::Reckon(R::RECKON_RESUME(m)) => {
                self.report.resumes += 1;
                self.bridge.resume(&dialect::Resume::from(m));
            }
            // Other frames of reckon's: what it injected (not inputs).
            other => {
                self.report.other_frames += 1;
                count(
                    &mut self.report.recorded_outputs,
                    crate::link::protocol::name(other),
                );
            }
        }
    }
}
