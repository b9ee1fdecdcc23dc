//! Surfacing state machine: submerged → surfaced → surfaced with a good fix.
//!
//! * Depth decides surfaced/submerged with hysteresis: surfaced at or above
//!   `surface_depth_m`, submerged again only below
//!   `surface_depth_m + hysteresis_m`.
//! * While surfaced, every fix is gated (fix type, horizontal accuracy,
//!   HDOP, satellites); gated-good fixes must keep coming (no gap over
//!   [`MAX_FIX_GAP_US`]) for `dwell_s` before the state becomes
//!   `SurfacedGoodFix`. A bad fix or a gap drops back to `Surfaced`.

use crate::nav::config::SurfacingConfig;
use crate::sample::GpsSample;
use serde::{Deserialize, Serialize};

/// A gap between good fixes longer than this breaks the dwell (µs).
pub const MAX_FIX_GAP_US: u64 = 2_500_000;

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SurfaceState {
    /// No depth information yet.
    Unknown,
    Submerged,
    /// At the surface, GPS not (yet) good enough.
    Surfaced,
    /// At the surface with a fix that passed every gate for the dwell time.
    SurfacedGoodFix,
}

impl SurfaceState {
    pub fn is_surfaced(self) -> bool {
        matches!(self, SurfaceState::Surfaced | SurfaceState::SurfacedGoodFix)
    }
    /// Small integer for telemetry: 0 unknown, 1 submerged, 2 surfaced, 3 good fix.
    pub fn code(self) -> u8 {
        match self {
            SurfaceState::Unknown => 0,
            SurfaceState::Submerged => 1,
            SurfaceState::Surfaced => 2,
            SurfaceState::SurfacedGoodFix => 3,
        }
    }
}

/// Why a fix did not pass the gates.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FixGate {
    Good,
    FixType,
    Accuracy,
    Hdop,
    Satellites,
    NotFinite,
}

pub fn gate_fix(cfg: &SurfacingConfig, fix: &GpsSample) -> FixGate {
    if !(fix.lat_deg.is_finite() && fix.lon_deg.is_finite()) || fix.lat_deg.abs() > 90.0 {
        return FixGate::NotFinite;
    }
    if fix.fix_type < cfg.min_fix_type {
        return FixGate::FixType;
    }
    if let Some(h) = fix.h_acc_m {
        if !(h.is_finite() && h <= cfg.max_h_acc_m) {
            return FixGate::Accuracy;
        }
    }
    if let Some(h) = fix.hdop {
        if !(h.is_finite() && h <= cfg.max_hdop) {
            return FixGate::Hdop;
        }
    }
    if let Some(s) = fix.satellites {
        if s < cfg.min_satellites {
            return FixGate::Satellites;
        }
    }
    FixGate::Good
}

#[derive(Debug, Clone)]
pub struct SurfacingMachine {
    cfg: SurfacingConfig,
    state: SurfaceState,
    at_surface: Option<bool>,
    good_since_us: Option<u64>,
    last_good_us: Option<u64>,
}

impl SurfacingMachine {
    pub fn new(cfg: SurfacingConfig) -> Self {
        SurfacingMachine {
            cfg,
            state: SurfaceState::Unknown,
            at_surface: None,
            good_since_us: None,
            last_good_us: None,
        }
    }

    pub fn state(&self) -> SurfaceState {
        self.state
    }

    fn set(&mut self, s: SurfaceState) -> Option<SurfaceState> {
        if s != self.state {
            self.state = s;
            Some(s)
        } else {
            None
        }
    }

    /// Feed a depth (m, positive down). Returns the new state if it changed.
    pub fn on_depth(&mut self, time_us: u64, depth_m: f64) -> Option<SurfaceState> {
        if !depth_m.is_finite() {
            return None;
        }
        let surfaced = match self.at_surface {
            None | Some(false) => depth_m <= self.cfg.surface_depth_m,
            Some(true) => depth_m <= self.cfg.surface_depth_m + self.cfg.hysteresis_m,
        };
        self.at_surface = Some(surfaced);
        if !surfaced {
            self.good_since_us = None;
            self.last_good_us = None;
            return self.set(SurfaceState::Submerged);
        }
        if self.state == SurfaceState::SurfacedGoodFix {
            // Still good unless the fixes stopped.
            if self
                .last_good_us
                .is_some_and(|t| time_us.saturating_sub(t) > MAX_FIX_GAP_US)
            {
                self.good_since_us = None;
                return self.set(SurfaceState::Surfaced);
            }
            return None;
        }
        self.set(SurfaceState::Surfaced)
    }

    /// Feed a fix. Returns the new state if it changed, and whether this
    /// fix counts as good (passed the gates while surfaced with the dwell met).
    pub fn on_fix(&mut self, fix: &GpsSample) -> (Option<SurfaceState>, bool) {
        if self.at_surface != Some(true) {
            return (None, false);
        }
        let t = fix.time_us;
        if gate_fix(&self.cfg, fix) != FixGate::Good {
            self.good_since_us = None;
            self.last_good_us = None;
            return (self.set(SurfaceState::Surfaced), false);
        }
        if self
            .last_good_us
            .is_some_and(|l| t.saturating_sub(l) > MAX_FIX_GAP_US)
        {
            self.good_since_us = None;
        }
        let since = *self.good_since_us.get_or_insert(t);
        self.last_good_us = Some(t);
        let dwell_us = (self.cfg.dwell_s.max(0.0) * 1e6) as u64;
        if t.saturating_sub(since) >= dwell_us {
            (self.set(SurfaceState::SurfacedGoodFix), true)
        } else {
            (self.set(SurfaceState::Surfaced), false)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn fix(t_s: f64) -> GpsSample {
        GpsSample {
            time_us: (t_s * 1e6) as u64,
            lat_deg: 10.0,
            lon_deg: 20.0,
            alt_m: 0.0,
            fix_type: 3,
            h_acc_m: Some(1.5),
            hdop: Some(0.9),
            satellites: Some(10),
        }
    }

    #[test]
    fn full_cycle_with_dwell_and_hysteresis() {
        let mut m = SurfacingMachine::new(SurfacingConfig::default());
        assert_eq!(m.state(), SurfaceState::Unknown);
        assert_eq!(m.on_depth(0, 5.0), Some(SurfaceState::Submerged));
        // GPS while submerged is ignored.
        assert_eq!(m.on_fix(&fix(0.5)), (None, false));
        assert_eq!(m.on_depth(1_000_000, 0.4), Some(SurfaceState::Surfaced));
        for i in 0..5 {
            let (s, good) = m.on_fix(&fix(1.0 + i as f64));
            assert_eq!((s, good), (None, false), "dwell not met at {i}");
        }
        assert_eq!(
            m.on_fix(&fix(6.0)),
            (Some(SurfaceState::SurfacedGoodFix), true)
        );
        // Waves: 0.7 m is within the hysteresis band, still surfaced.
        assert_eq!(m.on_depth(6_500_000, 0.7), None);
        assert_eq!(m.state(), SurfaceState::SurfacedGoodFix);
        assert_eq!(m.on_depth(7_000_000, 0.9), Some(SurfaceState::Submerged));
        // Coming back to 0.7 m is not surfacing (hysteresis).
        assert_eq!(m.on_depth(8_000_000, 0.7), None);
    }

    #[test]
    fn bad_fix_and_gap_break_the_dwell() {
        let mut m = SurfacingMachine::new(SurfacingConfig::default());
        m.on_depth(0, 0.1);
        for i in 0..4 {
            m.on_fix(&fix(i as f64));
        }
        let mut bad = fix(4.0);
        bad.satellites = Some(3);
        assert!(!m.on_fix(&bad).1);
        // Dwell restarts at 5 s: good only at 10 s.
        for i in 5..10 {
            assert!(!m.on_fix(&fix(i as f64)).1);
        }
        assert!(m.on_fix(&fix(10.0)).1);
        // A 3 s gap in fixes drops the good state on the next depth sample.
        assert_eq!(m.on_depth(13_500_000, 0.1), Some(SurfaceState::Surfaced));
    }

    #[test]
    fn gates() {
        let cfg = SurfacingConfig::default();
        let mut f = fix(0.0);
        assert_eq!(gate_fix(&cfg, &f), FixGate::Good);
        f.fix_type = 2;
        assert_eq!(gate_fix(&cfg, &f), FixGate::FixType);
        f.fix_type = 3;
        f.h_acc_m = Some(9.0);
        assert_eq!(gate_fix(&cfg, &f), FixGate::Accuracy);
        f.h_acc_m = None;
        f.hdop = Some(f64::NAN);
        assert_eq!(gate_fix(&cfg, &f), FixGate::Hdop);
        f.hdop = None;
        f.lat_deg = f64::NAN;
        assert_eq!(gate_fix(&cfg, &f), FixGate::NotFinite);
    }
}
