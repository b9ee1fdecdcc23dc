//! The determinism check: reckon's recorded outputs (`RECKON_NAV_STATUS`,
//! `RECKON_CALIBRATION`) and sample time offsets against the replayed ones,
//! into [`Determinism`](super::Determinism).

use super::Replayer;
use crate::link::dialect::reckon;

impl Replayer<'_> {
    pub(super) fn check_offset(&mut self, time_unix_us: u64, time_us: u64) {
        let off = time_unix_us as i64 - time_us as i64;
        let dev = off.abs_diff(self.time_map.unix_offset_us);
        if dev != 0 {
            self.report.time_map_exact = false;
            self.report.time_map_max_deviation_us = self.report.time_map_max_deviation_us.max(dev);
        }
    }

    fn mismatch(&mut self, what: String) {
        if self.report.determinism.first_mismatch.is_none() {
            self.report.determinism.first_mismatch = Some(what);
        }
    }

    pub(super) fn compare_status(&mut self, n: &reckon::RECKON_NAV_STATUS_DATA) {
        let d = &mut self.report.determinism;
        d.nav_status_recorded += 1;
        match self.recent.iter().rev().find(|s| s.time_us == n.time_usec) {
            Some(s) => {
                let mine = reckon::RECKON_NAV_STATUS_DATA::from(s);
                if mine == *n {
                    d.nav_status_matched += 1;
                } else {
                    d.nav_status_mismatched += 1;
                    self.mismatch(format!(
                        "RECKON_NAV_STATUS at {}: recorded {n:?}, replayed {mine:?}",
                        n.time_usec
                    ));
                }
            }
            None => {
                d.nav_status_unmatched += 1;
                self.mismatch(format!(
                    "RECKON_NAV_STATUS at {}: no replayed solution at that time",
                    n.time_usec
                ));
            }
        }
    }

    pub(super) fn compare_calibration(&mut self, c: &reckon::RECKON_CALIBRATION_DATA) {
        self.report.determinism.calibration_recorded += 1;
        // Matched by content among the recent replayed events (the live run
        // may record one event more than once: sent and watched).
        if self.recent_cal.iter().rev().any(|m| m == c) {
            self.report.determinism.calibration_matched += 1;
            return;
        }
        let other = self
            .recent_cal
            .iter()
            .rev()
            .find(|m| m.time_usec == c.time_usec)
            .cloned();
        self.report.determinism.calibration_mismatched += 1;
        self.mismatch(format!(
            "RECKON_CALIBRATION at {}: recorded {c:?}, replayed {other:?}",
            c.time_usec
        ));
    }
}
