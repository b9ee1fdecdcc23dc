//! The outputs' own clock: one deadline per enabled output, each at its
//! configured `rate_hz`, independent of when DVL samples (and so new
//! solutions) arrive. Pure: the caller passes the time (µs, injected).
//!
//! A deadline keeps its phase (`next += period`) while the caller ticks on
//! time; a caller late by a whole period or more (a stall) gets one send
//! and the deadline moves to `now + period`: a stall never bursts. A clock
//! that went back (a new time base) restarts the deadline.

use crate::link::config::OutputsConfig;

/// One scheduled output.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum OutputKind {
    GpsInput,
    VisionPositionDelta,
    VisionSpeedEstimate,
    VisionPositionEstimate,
    GlobalVisionPositionEstimate,
    Odometry,
}

impl OutputKind {
    pub const ALL: [OutputKind; 6] = [
        OutputKind::GpsInput,
        OutputKind::VisionPositionDelta,
        OutputKind::VisionSpeedEstimate,
        OutputKind::VisionPositionEstimate,
        OutputKind::GlobalVisionPositionEstimate,
        OutputKind::Odometry,
    ];

    /// `(enabled, rate_hz)` of this output in `cfg`.
    pub fn setting(self, cfg: &OutputsConfig) -> (bool, f64) {
        match self {
            OutputKind::GpsInput => (cfg.gps_input.enabled, cfg.gps_input.rate_hz),
            OutputKind::VisionPositionDelta => (
                cfg.vision_position_delta.enabled,
                cfg.vision_position_delta.rate_hz,
            ),
            OutputKind::VisionSpeedEstimate => (
                cfg.vision_speed_estimate.enabled,
                cfg.vision_speed_estimate.rate_hz,
            ),
            OutputKind::VisionPositionEstimate => (
                cfg.vision_position_estimate.enabled,
                cfg.vision_position_estimate.rate_hz,
            ),
            OutputKind::GlobalVisionPositionEstimate => (
                cfg.global_vision_position_estimate.enabled,
                cfg.global_vision_position_estimate.rate_hz,
            ),
            OutputKind::Odometry => (cfg.odometry.enabled, cfg.odometry.rate_hz),
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq)]
struct Slot {
    kind: OutputKind,
    period_us: u64,
    /// `None`: due at the first tick.
    next_us: Option<u64>,
}

/// The deadlines of the enabled outputs.
#[derive(Debug, Clone, PartialEq)]
pub struct Schedule {
    slots: Vec<Slot>,
}

impl Schedule {
    pub fn new(cfg: &OutputsConfig) -> Schedule {
        let slots = OutputKind::ALL
            .iter()
            .filter_map(|&kind| {
                let (enabled, rate_hz) = kind.setting(cfg);
                (enabled && rate_hz.is_finite() && rate_hz > 0.0).then(|| Slot {
                    kind,
                    period_us: ((1e6 / rate_hz).round() as u64).max(1),
                    next_us: None,
                })
            })
            .collect();
        Schedule { slots }
    }

    /// The earliest deadline: `None` with no output enabled; `Some(0)` when
    /// an output has not been sent yet (due at once).
    pub fn next_due_us(&self) -> Option<u64> {
        self.slots.iter().map(|s| s.next_us.unwrap_or(0)).min()
    }

    /// The period of `kind` (µs), if enabled.
    pub fn period_us(&self, kind: OutputKind) -> Option<u64> {
        self.slots
            .iter()
            .find(|s| s.kind == kind)
            .map(|s| s.period_us)
    }

    /// The outputs due at `time_us`, their deadlines moved on.
    pub fn due(&mut self, time_us: u64) -> Vec<OutputKind> {
        let mut due = Vec::new();
        for s in &mut self.slots {
            let next = match s.next_us {
                // A clock that went back by more than a period: restart.
                Some(n) if n > time_us.saturating_add(s.period_us) => None,
                n => n,
            };
            match next {
                Some(n) if time_us < n => {}
                Some(n) => {
                    due.push(s.kind);
                    let after = n + s.period_us;
                    // Late by a period or more: one send, no burst.
                    s.next_us = Some(if after <= time_us {
                        time_us + s.period_us
                    } else {
                        after
                    });
                }
                None => {
                    due.push(s.kind);
                    s.next_us = Some(time_us + s.period_us);
                }
            }
        }
        due
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::link::config::Toggle;

    fn cfg() -> OutputsConfig {
        let mut c = OutputsConfig::default();
        c.gps_input.enabled = true;
        c.gps_input.rate_hz = 5.0;
        c.odometry.enabled = true;
        c.odometry.rate_hz = 20.0;
        c.vision_speed_estimate = Toggle {
            enabled: false,
            rate_hz: 50.0,
        };
        c
    }

    #[test]
    fn each_enabled_output_is_due_at_its_own_rate_whatever_the_tick_rate() {
        let mut s = Schedule::new(&cfg());
        assert_eq!(s.next_due_us(), Some(0));
        assert_eq!(s.period_us(OutputKind::GpsInput), Some(200_000));
        assert_eq!(s.period_us(OutputKind::VisionSpeedEstimate), None);
        // Ticks at 1 kHz with 300 µs of jitter for 10 s.
        let mut counts = std::collections::BTreeMap::new();
        for i in 0..10_000u64 {
            let t = 1_000_000 + i * 1000 + (i * 7919) % 300;
            for k in s.due(t) {
                *counts.entry(k).or_insert(0u32) += 1;
            }
        }
        assert_eq!(counts[&OutputKind::GpsInput], 50);
        assert_eq!(counts[&OutputKind::Odometry], 200);
        assert_eq!(counts.len(), 2);
    }

    #[test]
    fn a_stall_gives_one_send_not_a_burst_and_a_clock_going_back_restarts() {
        let mut s = Schedule::new(&cfg());
        assert_eq!(s.due(0).len(), 2);
        // Stalled 3 s: each output once, then on its period again.
        assert_eq!(s.due(3_000_000).len(), 2);
        assert!(s.due(3_000_001).is_empty());
        assert_eq!(s.next_due_us(), Some(3_050_000));
        assert_eq!(s.due(3_050_000), [OutputKind::Odometry]);
        // The clock went back 2 s: due at once.
        assert_eq!(s.due(1_000_000).len(), 2);
        assert_eq!(s.next_due_us(), Some(1_050_000));
        // Nothing enabled: nothing ever due.
        let mut none = Schedule::new(&OutputsConfig::default());
        assert_eq!(none.next_due_us(), None);
        assert!(none.due(5).is_empty());
    }
}
