//! The [`Bridge`]'s dive collection: the navigator's input and event
//! stream, exactly as the navigator is fed it, cut into dives
//! ([`DiveRecord`]) for `nav::smoother`. Split from `bridge.rs` along that
//! seam; the live run and the replay both collect here, so they cannot
//! differ.

use super::Bridge;
use crate::nav::smoother::{DiveCollector, DiveRecord, SmootherConfig};
use crate::nav::NavEvent;
use crate::sample::Input;

impl Bridge {
    /// Cut the navigator's input and event stream into dives
    /// ([`DiveRecord`], for `nav::smoother`); off by default. The live run
    /// and the replay both collect here, so they cannot differ. The
    /// collector resolves with the smoother's settings from the navigator's
    /// `[nav]` (`SmootherConfig::from_nav`, as `reckon run` smooths).
    pub fn collect_dives(&mut self, on: bool) {
        self.dive_collector =
            on.then(|| DiveCollector::new(&SmootherConfig::from_nav(self.nav.config())));
        self.dives.clear();
    }

    /// The dives closed (by a good fix after resurfacing) since the last call.
    pub fn take_dives(&mut self) -> Vec<DiveRecord> {
        std::mem::take(&mut self.dives)
    }

    /// The dive still open (never closed by a good fix), ending collection.
    pub fn finish_dives(&mut self) -> Option<DiveRecord> {
        self.dive_collector.take()?.finish()
    }

    /// Hand one input to the dive collector (when collecting), before the
    /// navigator sees it.
    pub(super) fn collect_input(&mut self, input: &Input) {
        if let Some(c) = self.dive_collector.as_mut() {
            c.push_input(input);
        }
    }

    /// Hand the navigator's events for that input to the dive collector
    /// (when collecting); a dive it closes is kept for [`Bridge::take_dives`].
    pub(super) fn collect_events(&mut self, events: &[NavEvent]) {
        if let Some(c) = self.dive_collector.as_mut() {
            for ev in events {
                if let Some(d) = c.push_event(
                    ev,
                    self.nav.calibration(),
                    self.nav.baselines(),
                    self.nav.deviation(),
                ) {
                    self.dives.push(d);
                }
            }
        }
    }
}
