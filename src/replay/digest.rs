//! The summary: what the bridge did with each record — its navigator
//! events, baselines, dives (smoothed) and the messages it would send —
//! gathered into the [`ReplayReport`](super::ReplayReport).

use super::{count, CalibrationPoint, DiveSummary, Replayer, Surfacing, TrackPoint, RECENT};
use crate::app::bridge::Action;
use crate::link::dialect;
use crate::nav::smoother::{smooth_dive, DiveRecord};
use crate::nav::NavEvent;

impl Replayer<'_> {
    /// What the bridge did with the record: events into the report, the
    /// messages it would send counted (and shown to the output hook).
    pub(super) fn digest_bridge(&mut self, t: u64) {
        // The bridge's kept events, taken by swapping buffers (no copy).
        let mut events = std::mem::take(&mut self.events);
        self.bridge.swap_events(&mut events);
        for e in &events {
            self.digest(e);
            if let Some(h) = self.hook.as_mut() {
                h(e);
            }
        }
        events.clear();
        self.events = events;
        if self.smoother.is_some() {
            for rec in self.bridge.take_dives() {
                self.smooth(&rec);
            }
        }
        if let Some(b) = self.bridge.navigator().baselines().last() {
            if self.report.baselines.last() != Some(b) {
                self.report.baselines.push(*b);
                self.report.baselines_formed += 1;
            }
        }
        // By reference: a message is large, and only counted and shown.
        for a in &self.actions {
            if let Action::Send(m) = a {
                count(&mut self.report.outputs, crate::link::protocol::name(m));
                if let Some(h) = self.output_hook.as_mut() {
                    h(t, m);
                }
            }
        }
        self.actions.clear();
    }

    /// Smooth one dive as `reckon run` does, into the report.
    pub(super) fn smooth(&mut self, rec: &DiveRecord) {
        let Some(cfg) = &self.smoother else {
            return;
        };
        let file =
            crate::record::time::dive_file_name(self.time_map.unix_us(rec.start_fix.time_us));
        let mut summary = DiveSummary {
            start_time_us: rec.start_fix.time_us,
            end_time_us: rec.end_fix.map(|f| f.time_us),
            smoothed: false,
            reason: None,
            closure_m: None,
            max_correction_m: None,
            k: None,
            beta_deg: None,
            distance_m: None,
            file,
        };
        match smooth_dive(rec, cfg) {
            Ok(d) => {
                summary.smoothed = true;
                summary.closure_m = Some(d.closure_m);
                summary.max_correction_m = Some(d.max_correction_m);
                summary.k = Some(d.k);
                summary.beta_deg = Some(d.beta_deg);
                summary.distance_m = Some(d.distance_m);
                self.report.smoothed_dives.push(d);
            }
            Err(r) => summary.reason = Some(r.to_string()),
        }
        self.report.dives.push(summary);
    }

    fn digest(&mut self, e: &NavEvent) {
        match e {
            NavEvent::Solution(s) => {
                self.report.solutions += 1;
                if self.recent.len() == RECENT {
                    self.recent.pop_front();
                }
                self.recent.push_back(*s);
                if self
                    .last_track_us
                    .is_none_or(|l| s.time_us >= l + 1_000_000)
                {
                    self.last_track_us = Some(s.time_us);
                    self.report.track.push(TrackPoint {
                        time_us: s.time_us,
                        lat_deg: s.lat_deg,
                        lon_deg: s.lon_deg,
                        depth_m: s.depth_m,
                        horizontal_sigma_m: s.horizontal_sigma_m,
                    });
                }
                self.report.final_solution = Some(*s);
            }
            NavEvent::OriginReset {
                time_us,
                lat_deg,
                lon_deg,
                reset_counter,
                dr_error_m,
                distance_m,
            } => {
                self.distance_before_reset_m += distance_m;
                let pct = dr_error_m
                    .filter(|_| *distance_m > 0.0)
                    .map(|e| 100.0 * e / distance_m);
                self.report.surfacings.push(Surfacing {
                    time_us: *time_us,
                    time_unix_us: self.time_map.unix_us(*time_us),
                    lat_deg: *lat_deg,
                    lon_deg: *lon_deg,
                    reset_counter: *reset_counter,
                    dr_error_m: *dr_error_m,
                    distance_m: *distance_m,
                    dr_error_pct: pct,
                });
                // Break the track at a reset so maps show the jump.
                self.last_track_us = None;
            }
            NavEvent::Calibration {
                time_us,
                estimate,
                adopted,
                reason,
            } => {
                self.recent_cal
                    .push_back(dialect::calibration_data(*time_us, estimate, *adopted));
                self.report.calibration.push(CalibrationPoint {
                    time_us: *time_us,
                    k: estimate.k,
                    beta_deg: estimate.beta_deg,
                    k_sigma: estimate.k_sigma,
                    beta_sigma_deg: estimate.beta_sigma_deg,
                    baselines: estimate.baselines,
                    adopted: *adopted,
                    reason: reason.clone(),
                });
            }
            NavEvent::Warning { .. } => self.report.warnings += 1,
            NavEvent::SurfaceState { .. } => {}
        }
    }
}
