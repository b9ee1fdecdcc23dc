//! Events, not samples: a loss of an input is one *episode*, and everything
//! the bridge (`app::bridge`) sends to the ground station passes one rate
//! limit. Pure bookkeeping (no I/O, no clock: every call carries the time in
//! µs); the bridge decides what is said (`app/bridge/announce.rs`).
//!
//! * [`DvlGap`]: the DVL velocity unusable (bottom lock lost, absurd, no
//!   heading or attitude at its time of validity), from the navigator's
//!   first warning to its "valid again": the distance the published
//!   position coasted and the σ it gained meanwhile. Shorter than
//!   `[outputs.announce] short_gap_s` it is only counted.
//! * [`RateLimit`]: a token bucket (`statustext_per_minute`,
//!   `statustext_burst`).
//! * [`AnnounceCounts`]: STATUSTEXT sent, held back, episodes by kind (the
//!   exit summary of `reckon run`, the status page).

use crate::link::dialect::apm::MavSeverity;
use crate::nav::{NavSolution, NavWarning};
use serde::{Deserialize, Serialize};

/// One text for the ground station, as the status page shows it: the log's
/// wording (Unicode kept) and whether it went out as STATUSTEXT.
#[derive(Debug, Clone, PartialEq)]
pub struct Announcement {
    pub time_us: u64,
    pub severity: MavSeverity,
    pub text: String,
    /// Sent as STATUSTEXT (false: held back by the rate limit, or
    /// `[outputs.announce] statustext = false`).
    pub sent: bool,
}

/// What an episode lost.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum EpisodeKind {
    /// The DVL reported no bottom lock.
    BottomLock,
    /// The DVL velocity was not finite or too fast.
    DvlVelocityAbsurd,
    /// No heading at the DVL's time of validity.
    NoHeading,
    /// No fresh roll/pitch at the DVL's time of validity, or beyond ±80°.
    Attitude,
    /// A sensor port without a valid sample (`silent_after_s`) or
    /// disconnected, not explained by a DVL episode in progress.
    SensorPort,
}

impl EpisodeKind {
    /// The episode a navigator warning opens, if it is one of the DVL
    /// velocity's "unusable" edges.
    pub fn opened_by(w: &NavWarning) -> Option<EpisodeKind> {
        match w {
            NavWarning::BottomLockLost => Some(EpisodeKind::BottomLock),
            NavWarning::DvlVelocityAbsurd => Some(EpisodeKind::DvlVelocityAbsurd),
            NavWarning::DvlVelocityWithoutHeading => Some(EpisodeKind::NoHeading),
            NavWarning::DvlVelocityWithoutAttitude | NavWarning::AttitudeOutOfRange { .. } => {
                Some(EpisodeKind::Attitude)
            }
            _ => None,
        }
    }

    /// What was lost, as the texts say it ("DVL {lost}").
    pub fn lost(self) -> &'static str {
        match self {
            EpisodeKind::BottomLock => "bottom lock lost",
            EpisodeKind::DvlVelocityAbsurd => "velocity absurd",
            EpisodeKind::NoHeading => "velocity unusable: no heading",
            EpisodeKind::Attitude => "velocity unusable: no roll/pitch",
            EpisodeKind::SensorPort => "no valid sample",
        }
    }

    /// What came back, as the texts say it ("DVL {back} after …").
    pub fn back(self) -> &'static str {
        match self {
            EpisodeKind::BottomLock => "bottom lock back",
            EpisodeKind::DvlVelocityAbsurd
            | EpisodeKind::NoHeading
            | EpisodeKind::Attitude
            | EpisodeKind::SensorPort => "velocity usable again",
        }
    }
}

/// Episodes of one kind: those announced (start and end), and those not:
/// shorter than `short_gap_s`, or — a sensor port — within a DVL gap
/// that already said what was missing.
#[derive(Debug, Default, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct EpisodeCount {
    pub not_announced: u64,
    pub announced: u64,
}

/// Episodes by kind.
#[derive(Debug, Default, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct EpisodeCounts {
    pub bottom_lock: EpisodeCount,
    pub dvl_velocity_absurd: EpisodeCount,
    pub no_heading: EpisodeCount,
    pub attitude: EpisodeCount,
    pub sensor_port: EpisodeCount,
}

impl EpisodeCounts {
    pub fn of(&mut self, kind: EpisodeKind) -> &mut EpisodeCount {
        match kind {
            EpisodeKind::BottomLock => &mut self.bottom_lock,
            EpisodeKind::DvlVelocityAbsurd => &mut self.dvl_velocity_absurd,
            EpisodeKind::NoHeading => &mut self.no_heading,
            EpisodeKind::Attitude => &mut self.attitude,
            EpisodeKind::SensorPort => &mut self.sensor_port,
        }
    }

    /// Every episode, short or announced.
    pub fn total(&self) -> u64 {
        [
            self.bottom_lock,
            self.dvl_velocity_absurd,
            self.no_heading,
            self.attitude,
            self.sensor_port,
        ]
        .iter()
        .map(|c| c.not_announced + c.announced)
        .sum()
    }
}

/// What went to the ground station (`reckon run`'s exit summary, the page).
#[derive(Debug, Default, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct AnnounceCounts {
    /// Texts sent as STATUSTEXT (a chunked text counts once).
    pub statustext_sent: u64,
    /// Texts the rate limit held back (logged, on the page, not sent).
    pub statustext_held_back: u64,
    pub episodes: EpisodeCounts,
}

/// The one rate limit on STATUSTEXT: a token bucket holding `burst`
/// tokens, refilled at `per_minute`, full at start; and a text of a kind
/// sent less than [`REPEAT_US`] ago (a navigator warning repeating) is
/// held back without spending a token, so that one noisy kind cannot
/// starve the others.
#[derive(Debug, Clone)]
pub struct RateLimit {
    tokens: f64,
    burst: f64,
    per_us: f64,
    last_us: Option<u64>,
    /// When each kind last went (µs).
    last_of_kind: std::collections::HashMap<&'static str, u64>,
}

/// The same kind of text goes at most this often (µs).
pub const REPEAT_US: u64 = 10_000_000;

impl RateLimit {
    pub fn new(per_minute: f64, burst: u32) -> RateLimit {
        let burst = f64::from(burst.max(1));
        RateLimit {
            tokens: burst,
            burst,
            per_us: per_minute.max(0.0) / 60e6,
            last_us: None,
            last_of_kind: std::collections::HashMap::new(),
        }
    }

    /// May a text of `kind` (`None`: a text that may repeat) go at
    /// `now_us`? Takes a token if so.
    pub fn admit_kind(&mut self, now_us: u64, kind: Option<&'static str>) -> bool {
        if let Some(k) = kind {
            let last = self.last_of_kind.get(k).copied();
            if last.is_some_and(|t| now_us >= t && now_us - t < REPEAT_US) {
                return false;
            }
        }
        let ok = self.admit(now_us);
        if let (true, Some(k)) = (ok, kind) {
            self.last_of_kind.insert(k, now_us);
        }
        ok
    }

    /// May a text go at `now_us`? Takes a token if so.
    pub fn admit(&mut self, now_us: u64) -> bool {
        if let Some(last) = self.last_us {
            let dt = now_us.saturating_sub(last) as f64;
            self.tokens = (self.tokens + dt * self.per_us).min(self.burst);
        }
        self.last_us = Some(self.last_us.map_or(now_us, |l| l.max(now_us)));
        if self.tokens >= 1.0 {
            self.tokens -= 1.0;
            true
        } else {
            false
        }
    }
}

/// An open gap in the DVL velocity: since when, why, and what the
/// published position did meanwhile.
#[derive(Debug, Clone, PartialEq)]
pub struct DvlGap {
    pub kind: EpisodeKind,
    /// Time of validity of the first unusable sample (µs).
    pub since_us: u64,
    /// σ of the last solution before the gap (m), if there was one.
    pub sigma_before_m: Option<f64>,
    /// Largest σ published during the gap (m).
    pub sigma_max_m: Option<f64>,
    /// Path length of the published position during the gap (m).
    pub coasted_m: f64,
    /// The last position seen (NED from the DR origin, m) and its reset
    /// counter: a reset in between is not a distance coasted.
    last: Option<([f64; 3], u8)>,
    /// The start went to the ground station (or was due: the gap reached
    /// `short_gap_s`).
    pub announced: bool,
}

impl DvlGap {
    /// A gap opened at `since_us` after `before`, the last solution with
    /// a usable velocity (if any).
    pub fn open(kind: EpisodeKind, since_us: u64, before: Option<&NavSolution>) -> DvlGap {
        DvlGap {
            kind,
            since_us,
            sigma_before_m: before.map(|s| s.horizontal_sigma_m),
            sigma_max_m: None,
            coasted_m: 0.0,
            last: before.map(|s| (s.position_ned_m, s.reset_counter)),
            announced: false,
        }
    }

    /// A solution published during the gap.
    pub fn on_solution(&mut self, s: &NavSolution) {
        if let Some((p, rc)) = self.last {
            let d = (s.position_ned_m[0] - p[0]).hypot(s.position_ned_m[1] - p[1]);
            if rc == s.reset_counter && d.is_finite() {
                self.coasted_m += d;
            }
        }
        self.last = Some((s.position_ned_m, s.reset_counter));
        if s.horizontal_sigma_m.is_finite() {
            self.sigma_max_m = Some(
                self.sigma_max_m
                    .map_or(s.horizontal_sigma_m, |m| m.max(s.horizontal_sigma_m)),
            );
        }
    }

    /// Seconds from its first unusable sample to `time_us`.
    pub fn duration_s(&self, time_us: u64) -> f64 {
        time_us.saturating_sub(self.since_us) as f64 * 1e-6
    }

    /// σ gained during the gap (m), when there were solutions either side.
    pub fn sigma_added_m(&self) -> Option<f64> {
        Some((self.sigma_max_m? - self.sigma_before_m?).max(0.0))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_rate_limit_allows_a_burst_then_its_rate() {
        let mut r = RateLimit::new(6.0, 3);
        let admitted = |r: &mut RateLimit, t_s: f64| r.admit((t_s * 1e6) as u64);
        // A full bucket: three at once, the fourth held back.
        assert!(admitted(&mut r, 0.0));
        assert!(admitted(&mut r, 0.0));
        assert!(admitted(&mut r, 0.0));
        assert!(!admitted(&mut r, 0.1));
        // 6 a minute: one more every 10 s.
        assert!(!admitted(&mut r, 9.0));
        assert!(admitted(&mut r, 10.2));
        assert!(!admitted(&mut r, 11.0));
        // An hour of silence refills to the burst, not beyond.
        let n = (0..10).filter(|_| admitted(&mut r, 3600.0)).count();
        assert_eq!(n, 3);
        // Time going backwards never adds tokens.
        assert!(!admitted(&mut r, 100.0));
        // A kind repeating within 10 s is held without spending a token.
        let mut r = RateLimit::new(6.0, 3);
        assert!(r.admit_kind(0, Some("glitch")));
        assert!(!r.admit_kind(1_000_000, Some("glitch")));
        assert!(!r.admit_kind(9_000_000, Some("glitch")));
        assert!(r.admit_kind(9_000_000, Some("other")));
        assert!(r.admit_kind(9_000_000, None));
        assert!(!r.admit_kind(9_500_000, None), "the bucket is empty");
        assert!(r.admit_kind(20_000_000, Some("glitch")));
    }

    #[test]
    fn a_gap_sums_the_path_coasted_and_the_sigma_gained() {
        let mut s = crate::link::outbound::tests::solution();
        s.position_ned_m = [0.0; 3];
        s.reset_counter = 0;
        s.horizontal_sigma_m = 1.0;
        let mut g = DvlGap::open(EpisodeKind::BottomLock, 1_000_000, Some(&s));
        for i in 1..=4 {
            s.position_ned_m = [3.0 * i as f64, 4.0 * i as f64, 0.0];
            s.horizontal_sigma_m = 1.0 + 0.5 * i as f64;
            g.on_solution(&s);
        }
        assert!((g.coasted_m - 20.0).abs() < 1e-9);
        assert_eq!(g.sigma_added_m(), Some(2.0));
        // An origin reset is not a distance coasted.
        s.reset_counter = 1;
        s.position_ned_m = [500.0, 0.0, 0.0];
        g.on_solution(&s);
        assert!((g.coasted_m - 20.0).abs() < 1e-9);
        assert_eq!(g.duration_s(3_500_000), 2.5);
        // Without a solution before it, no σ gained can be said.
        let g = DvlGap::open(EpisodeKind::NoHeading, 0, None);
        assert_eq!(g.sigma_added_m(), None);
    }
}
