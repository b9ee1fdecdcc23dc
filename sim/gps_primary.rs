//! ArduPilot's primary-GPS selection (`AP_GPS::update_primary`), as the
//! simulated autopilot's ArduSub flavour applies it to its own simulated
//! receiver (GPS1) and reckon's GPS_INPUT (GPS2). Pure: the caller gives
//! each instance's state and the time.
//!
//! What it models, from AP_GPS.cpp (ArduPilot master, 2025):
//! * `GPS_AUTO_SWITCH` 0 (use primary): always `GPS_PRIMARY`.
//! * 1 (use best): another instance with a higher fix type becomes primary
//!   at once; with the same fix type and at least one more satellite after
//!   20 s since the last switch, at least two more after 5 s.
//! * 2 (blend): blended while both instances report more than "no fix" (fix
//!   type ≥ 2) with a horizontal accuracy, through the blend health counter
//!   (+10 per failed update up to 100, −1 per good one, blended while below
//!   50); when blending stops, the first instance with a 3D fix that is
//!   better (higher fix, or same fix and more satellites) than GPS1 is taken,
//!   then rule 1 applies.
//! * 4 (use primary if 3D fix or better): `GPS_PRIMARY` while it has a 3D
//!   fix, otherwise rule 1.
//! * `GPS_PRIMARY` outside 0..=1 counts as 0. An instance silent for 4 s
//!   (`GPS_TIMEOUT_MS`) falls to fix type 1 with no satellites (AP_GPS_MAV
//!   keeps its driver). Not modelled: RTK moving-baseline pairs, the 400 ms
//!   "old data" test when leaving the blend, `GPSn_TYPE = 0`.

/// `GPS_TIMEOUT_MS`: an instance silent this long loses its fix.
pub const GPS_TIMEOUT_MS: u64 = 4000;

/// One GPS instance as AP_GPS holds it.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct GpsInstance {
    /// MAVLink GPS_FIX_TYPE numbering (AP_GPS status).
    pub fix_type: u8,
    pub satellites: u8,
    /// Horizontal accuracy (m) when reported.
    pub h_acc_m: Option<f32>,
    /// When its last report arrived (ms of autopilot time); `None`: never.
    pub last_ms: Option<u64>,
}

impl GpsInstance {
    /// The state AP_GPS sees at `now_ms`: after [`GPS_TIMEOUT_MS`] without
    /// a report, no fix and no satellites.
    pub fn at(&self, now_ms: u64) -> GpsInstance {
        match self.last_ms {
            Some(t) if now_ms.saturating_sub(t) <= GPS_TIMEOUT_MS => *self,
            _ => GpsInstance {
                fix_type: if self.last_ms.is_some() { 1 } else { 0 },
                satellites: 0,
                h_acc_m: None,
                last_ms: self.last_ms,
            },
        }
    }
}

/// Which GPS the autopilot navigates on.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Primary {
    /// GPS1 (instance 0): the simulated vehicle's own receiver.
    Gps1,
    /// GPS2 (instance 1): reckon's GPS_INPUT.
    Gps2,
    /// The blended solution (`GPS_AUTO_SWITCH = 2`).
    Blended,
}

impl Primary {
    fn index(i: usize) -> Primary {
        if i == 0 {
            Primary::Gps1
        } else {
            Primary::Gps2
        }
    }

    fn instance(self) -> Option<usize> {
        match self {
            Primary::Gps1 => Some(0),
            Primary::Gps2 => Some(1),
            Primary::Blended => None,
        }
    }
}

/// The selection state (`primary_instance`, `_last_instance_swap_ms`,
/// the blend health counter).
#[derive(Debug, Clone, PartialEq)]
pub struct GpsSelector {
    primary: Primary,
    last_swap_ms: u64,
    blend_health: u32,
    /// Blend weights were ever computed (they are kept on a failure).
    blend_weights: bool,
}

impl Default for GpsSelector {
    fn default() -> Self {
        GpsSelector {
            primary: Primary::Gps1,
            last_swap_ms: 0,
            blend_health: 0,
            blend_weights: false,
        }
    }
}

impl GpsSelector {
    pub fn primary(&self) -> Primary {
        self.primary
    }

    /// One `update_primary` at `now_ms` with `GPS_AUTO_SWITCH = auto_switch`
    /// and `GPS_PRIMARY = primary_param`; returns the primary.
    pub fn update(
        &mut self,
        now_ms: u64,
        auto_switch: i32,
        primary_param: i32,
        gps: [GpsInstance; 2],
    ) -> Primary {
        let s = [gps[0].at(now_ms), gps[1].at(now_ms)];
        if auto_switch == 2 {
            if self.blend_ok(&s) {
                self.primary = Primary::Blended;
                return self.primary;
            }
        } else {
            self.blend_health = 0;
        }
        let want = if primary_param == 1 { 1 } else { 0 };
        if auto_switch == 0 {
            self.primary = Primary::index(want);
            return self.primary;
        }
        if self.primary == Primary::Blended {
            // Leaving the blend: GPS1, or GPS2 if it has a 3D fix and is better.
            let better = s[1].fix_type > s[0].fix_type
                || (s[1].fix_type == s[0].fix_type && s[1].satellites > s[0].satellites);
            self.primary = if s[1].fix_type >= 3 && better {
                Primary::Gps2
            } else {
                Primary::Gps1
            };
            self.last_swap_ms = now_ms;
            return self.primary;
        }
        if auto_switch == 4 && s[want].fix_type >= 3 {
            if self.primary != Primary::index(want) {
                self.primary = Primary::index(want);
                self.last_swap_ms = now_ms;
            }
            return self.primary;
        }
        // Use best (and every other value, as ArduPilot's code falls through).
        for i in 0..2 {
            let cur = self.primary.instance().unwrap_or(0);
            if i == cur {
                continue;
            }
            if s[i].fix_type > s[cur].fix_type {
                self.primary = Primary::index(i);
                self.last_swap_ms = now_ms;
                continue;
            }
            let since = now_ms.saturating_sub(self.last_swap_ms);
            let more = s[i].satellites as u32;
            let have = s[cur].satellites as u32;
            if s[i].fix_type == s[cur].fix_type
                && ((more > have && since >= 20_000) || (more >= have + 2 && since >= 5_000))
            {
                self.primary = Primary::index(i);
                self.last_swap_ms = now_ms;
            }
        }
        self.primary
    }

    /// `AP_GPS_Blended::calc_weights` reduced to what decides it here:
    /// weights exist while both instances are above "no fix" with a
    /// horizontal accuracy; a failed update keeps the last weights (as
    /// ArduPilot does) and only moves the health counter.
    fn blend_ok(&mut self, s: &[GpsInstance; 2]) -> bool {
        let weights = s.iter().all(|g| g.fix_type >= 2)
            && s.iter().any(|g| g.h_acc_m.is_some_and(|a| a > 0.0));
        if weights {
            self.blend_health = self.blend_health.saturating_sub(1);
            self.blend_weights = true;
        } else {
            self.blend_health = (self.blend_health + 10).min(100);
        }
        self.blend_weights && self.blend_health < 50
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn g(fix_type: u8, satellites: u8, last_ms: u64) -> GpsInstance {
        GpsInstance {
            fix_type,
            satellites,
            h_acc_m: Some(1.0),
            last_ms: Some(last_ms),
        }
    }

    /// Run `update` at 50 Hz from `from_ms` to `to_ms` with instances
    /// refreshed every step; the first time the primary became `want`.
    fn first(
        sel: &mut GpsSelector,
        from_ms: u64,
        to_ms: u64,
        mode: i32,
        primary: i32,
        gps: impl Fn(u64) -> [GpsInstance; 2],
        want: Primary,
    ) -> Option<u64> {
        (from_ms..=to_ms)
            .step_by(20)
            .find(|&t| sel.update(t, mode, primary, gps(t)) == want)
    }

    #[test]
    fn use_best_higher_fix_at_once_then_satellites_with_hysteresis() {
        let mut sel = GpsSelector::default();
        // Both 3D from boot; GPS2 one satellite more: after 20 s since the
        // last swap (boot, 0 ms).
        let t = first(
            &mut sel,
            0,
            60_000,
            1,
            0,
            |t| [g(3, 9, t), g(3, 10, t)],
            Primary::Gps2,
        );
        assert_eq!(t, Some(20_000));
        // GPS1 two more: 5 s after that swap.
        let t = first(
            &mut sel,
            20_020,
            60_000,
            1,
            0,
            |t| [g(3, 12, t), g(3, 10, t)],
            Primary::Gps1,
        );
        assert_eq!(t, Some(25_000));
        // Equal satellites: never.
        assert_eq!(
            first(
                &mut sel,
                25_020,
                90_000,
                1,
                0,
                |t| [g(3, 10, t), g(3, 10, t)],
                Primary::Gps2
            ),
            None
        );
        // GPS1 loses its fix: GPS2 at once (no hysteresis on fix type).
        assert_eq!(
            first(
                &mut sel,
                90_000,
                91_000,
                1,
                0,
                |t| [g(1, 0, t), g(3, 10, t)],
                Primary::Gps2
            ),
            Some(90_000)
        );
        // GPS1 back with 3D and fewer satellites: stays on GPS2 for good.
        assert_eq!(
            first(
                &mut sel,
                90_020,
                200_000,
                1,
                0,
                |t| [g(3, 9, t), g(3, 10, t)],
                Primary::Gps1
            ),
            None
        );
        // ... but an RTK fix wins at once.
        assert_eq!(
            first(
                &mut sel,
                200_000,
                201_000,
                1,
                0,
                |t| [g(6, 9, t), g(3, 10, t)],
                Primary::Gps1
            ),
            Some(200_000)
        );
    }

    #[test]
    fn a_silent_instance_times_out_after_4_s() {
        let mut sel = GpsSelector::default();
        sel.update(0, 1, 0, [g(3, 10, 0), g(1, 0, 0)]);
        // GPS1 stops reporting at 1 s (last fix 3D): GPS2 (3D) wins only when
        // GPS1 has been silent for more than 4 s.
        let t = first(
            &mut sel,
            1_000,
            10_000,
            1,
            0,
            |t| [g(3, 10, 1_000), g(3, 8, t)],
            Primary::Gps2,
        );
        assert_eq!(t, Some(5_020));
        assert_eq!(
            GpsInstance::default().at(0).fix_type,
            0,
            "never heard: no GPS"
        );
    }

    #[test]
    fn use_none_and_primary_if_3d() {
        let mut sel = GpsSelector::default();
        // Mode 0: the primary parameter, whatever the fixes.
        assert_eq!(
            sel.update(0, 0, 1, [g(6, 20, 0), g(1, 0, 0)]),
            Primary::Gps2
        );
        assert_eq!(
            sel.update(20, 0, 0, [g(1, 0, 20), g(3, 10, 20)]),
            Primary::Gps1
        );
        assert_eq!(
            sel.update(40, 0, 7, [g(1, 0, 40), g(3, 10, 40)]),
            Primary::Gps1,
            "out of range: 0"
        );
        // Mode 4, primary GPS2: GPS2 while it has 3D, whatever GPS1 has.
        let mut sel = GpsSelector::default();
        assert_eq!(
            sel.update(0, 4, 1, [g(6, 20, 0), g(3, 10, 0)]),
            Primary::Gps2
        );
        // GPS2 below 3D: use best, so GPS1 at once.
        assert_eq!(
            sel.update(20, 4, 1, [g(3, 9, 20), g(1, 0, 20)]),
            Primary::Gps1
        );
        // Mode 4, primary GPS1: back to GPS1 the moment it has 3D.
        let mut sel = GpsSelector::default();
        assert_eq!(
            sel.update(0, 4, 0, [g(1, 0, 0), g(3, 10, 0)]),
            Primary::Gps2
        );
        assert_eq!(
            sel.update(20, 4, 0, [g(3, 5, 20), g(3, 10, 20)]),
            Primary::Gps1
        );
    }

    #[test]
    fn blend_while_both_have_a_fix_and_hard_switch_after_5_failures() {
        let mut sel = GpsSelector::default();
        assert_eq!(
            sel.update(0, 2, 0, [g(3, 9, 0), g(3, 10, 0)]),
            Primary::Blended
        );
        // GPS2 reports no fix: blending fails; the health counter reaches 50
        // after 5 failed updates (it was 0), then the hard switch (GPS1).
        let mut steps = Vec::new();
        for k in 1..=6u64 {
            steps.push(sel.update(k * 20, 2, 0, [g(3, 9, k * 20), g(1, 0, k * 20)]));
        }
        assert_eq!(steps[..4], [Primary::Blended; 4]);
        assert_eq!(steps[4], Primary::Gps1);
        assert_eq!(steps[5], Primary::Gps1);
        // GPS1 loses its fix, GPS2 has 3D: blending still fails; use best.
        assert_eq!(
            sel.update(200, 2, 0, [g(1, 0, 200), g(3, 10, 200)]),
            Primary::Gps2
        );
    }
}
