//! [`Resolver`]: resolves each DVL sample of a dive at its time of validity
//! as soon as nothing that arrives later can change the answer, so the
//! dive collector keeps what the smoother needs at the DVL's rate, not every
//! heading and attitude sample at the rate the sensors stream them (issue 25).
//!
//! The smoother's re-integration asks, for every usable DVL sample at time
//! of validity t: the heading there (interpolated, with its yaw rate, the
//! heading buffer's rules), the roll and pitch there (`nav::level::select`,
//! the attitude buffers' rules), the heading sensor's latest heading and the
//! latest depth (for the track's columns), and, across a DVL gap, the heading
//! bridge's nodes (`nav::bridge`). Each answer depends only on the samples
//! next to t (the two that bracket it, the first two of the dive, the last
//! two so far). A [`Track`] keeps a source's samples exactly as the
//! smoother's buffer would hold them (same drops, same replacement of an
//! equal time) but only those some pending or future question can still
//! need; a question is answered by building the smoother's own buffer from
//! the few samples around t. Answers are given in time order once *final*:
//! every sample they use can no longer be replaced and no later sample can
//! fall between them (each source's samples arrive in time order). A source
//! silent for longer than [`HORIZON_US`] (plus four staleness limits) no
//! longer holds answers back: they are given with what is there, as the live
//! navigator saw it. Closing the dive answers everything still pending.
//!
//! Memory: one [`DvlAt`] (56 B) per usable DVL sample and per bridge node,
//! one depth sample (16 B) per DVL sample at most, and a few seconds of raw
//! samples, whatever the heading and attitude rates.

use super::{DvlAt, SmootherConfig};
use crate::nav::bridge::{bridge_nodes, BridgeModel};
use crate::nav::dr::{HeadingAt, HeadingBuffer};
use crate::nav::level::{level_frd, select, AttitudeBuffer};
use crate::sample::{AttitudeSample, DepthSample, DvlSample, HeadingSample};
use std::collections::VecDeque;

/// A source silent for this long (µs, plus four staleness limits) no longer
/// holds the answers back.
pub const HORIZON_US: u64 = 30_000_000;

/// Prune the tracks every this many pushes.
const PRUNE_EVERY: u32 = 256;

/// One source's samples as the smoother's buffer holds them: time and two
/// values (heading: degrees and unused; attitude: roll and pitch, degrees;
/// display tracks: the raw value), with a sequence number.
#[derive(Debug, Clone, Default)]
struct Track {
    entries: VecDeque<(u64, f64, f64)>,
    /// The latest time of this source's input type pushed (µs): later
    /// samples are not earlier than this.
    floor_us: u64,
}

impl Track {
    /// The buffers' rule: an earlier sample is dropped, an equal time
    /// replaces the last.
    fn push_buffered(&mut self, t: u64, a: f64, b: f64) {
        if let Some(&(last, _, _)) = self.entries.back() {
            if t < last {
                return;
            }
            if t == last {
                self.entries.pop_back();
            }
        }
        self.entries.push_back((t, a, b));
    }

    /// Number of entries with time ≤ t.
    fn idx(&self, t: u64) -> usize {
        self.entries.partition_point(|e| e.0 <= t)
    }

    /// Entry `i` can no longer be replaced by a sample of equal time.
    fn frozen(&self, i: usize) -> bool {
        i + 1 < self.entries.len() || self.floor_us > self.entries[i].0
    }

    /// Whether the buffer's answer at `t` (`HeadingBuffer::at` rules, with
    /// staleness `max_age_us`) can no longer change.
    fn final_at(&self, t: u64, max_age_us: u64) -> bool {
        let n = self.entries.len();
        if n == 0 {
            // A first sample after now is more than max_age after t: None.
            return self.floor_us > t.saturating_add(max_age_us);
        }
        let idx = self.idx(t);
        if idx == 0 {
            return self.entries[0].0 - t > max_age_us || (n >= 2 && self.frozen(1));
        }
        if idx == n {
            // Only None can be final: stale now, and a hole if a sample comes.
            let last = self.entries[n - 1].0;
            return self.floor_us > t
                && t - last > max_age_us
                && self.floor_us - last > 2 * max_age_us;
        }
        self.frozen(idx)
    }

    /// The last entry with time ≤ t (a display track's answer), final once
    /// the source is past t.
    fn latest(&self, t: u64) -> Option<(u64, f64, f64)> {
        self.idx(t).checked_sub(1).map(|i| self.entries[i])
    }

    /// The entries the buffer's answer at `t` uses: the first two, and the
    /// ones around t (its bracket, or the last two).
    fn around(&self, t: u64) -> impl Iterator<Item = &(u64, f64, f64)> {
        let n = self.entries.len();
        let idx = self.idx(t);
        let lo = idx.saturating_sub(2).max(2.min(n));
        let hi = (idx + 2).min(n).max(lo);
        self.entries
            .range(..2.min(n))
            .chain(self.entries.range(lo..hi))
    }

    fn heading_buffer(&self, t: u64, max_age_us: u64) -> HeadingBuffer {
        let mut b = HeadingBuffer::new(8, max_age_us);
        for &(ts, deg, _) in self.around(t) {
            b.push(ts, deg.to_radians());
        }
        b
    }

    fn attitude_buffer(&self, t: u64, max_age_us: u64) -> AttitudeBuffer {
        let mut b = AttitudeBuffer::new(8, max_age_us);
        for &(ts, roll, pitch) in self.around(t) {
            b.push(ts, roll, pitch);
        }
        b
    }

    /// Drop the entries no question can need any more: all but the first
    /// two and the last two before the one at or before `keep_from_us`.
    fn prune(&mut self, keep_from_us: u64) {
        let n = self.entries.len();
        let cut = self
            .idx(keep_from_us)
            .saturating_sub(1)
            .min(n.saturating_sub(2));
        if cut > 2 {
            self.entries.drain(2..cut);
        }
    }
}

/// A question waiting for its answer.
#[derive(Debug, Clone, Copy)]
enum Pending {
    /// A plausible valid DVL sample at its time of validity.
    Dvl {
        time_us: u64,
        velocity_frd_m_s: [f64; 3],
        fom_m_s: Option<f64>,
    },
    /// The heading and depth at the start fix (the track's first point).
    Start { time_us: u64 },
}

impl Pending {
    fn time_us(&self) -> u64 {
        match *self {
            Pending::Dvl { time_us, .. } | Pending::Start { time_us } => time_us,
        }
    }
}

/// What the collector hands the smoother: see [`super::DiveRecord`].
#[derive(Debug, Clone, Default)]
pub(super) struct Resolved {
    pub(super) dvl: Vec<DvlAt>,
    pub(super) bridge_nodes: Vec<DvlAt>,
    pub(super) depth: Vec<DepthSample>,
    pub(super) start_heading_deg: f64,
}

/// The settings of the smoother's re-integration the answers depend on.
#[derive(Debug, Clone, Copy)]
struct Rules {
    latency_us: u64,
    max_age_us: u64,
    cfg_sigma_m_s: f64,
    max_speed_m_s: f64,
    attitude_source: crate::nav::config::AttitudeSource,
    bridge_model: BridgeModel,
    dvl_max_gap_ms: f64,
    bridge_max_s: f64,
}

/// Resolves a dive's samples at the DVL's times of validity (module docs).
#[derive(Debug, Clone)]
pub(super) struct Resolver {
    rules: Rules,
    /// Valid headings (the heading buffer).
    heading: Track,
    /// The heading sensor's roll and pitch.
    sensor: Track,
    /// The autopilot's roll and pitch.
    autopilot: Track,
    /// Every heading sample's heading (the track's heading column).
    heading_raw: Track,
    /// Depth samples.
    depth: Track,
    pending: VecDeque<Pending>,
    /// The last DVL time of validity seen (samples not after it are skipped).
    last_tov_us: Option<u64>,
    /// The last usable DVL: time and levelled velocity (a bridge's start).
    last_used: Option<(u64, [f64; 3])>,
    /// The latest input time.
    now_us: u64,
    pushes: u32,
    out: Resolved,
}

impl Resolver {
    pub(super) fn new(cfg: &SmootherConfig) -> Self {
        Resolver {
            rules: Rules {
                latency_us: (cfg.dvl_latency_ms.max(0.0) * 1000.0) as u64,
                max_age_us: (cfg.heading_max_age_ms.max(0.0) * 1000.0) as u64,
                cfg_sigma_m_s: cfg.dvl_velocity_sigma_m_s,
                max_speed_m_s: cfg.max_speed_m_s,
                attitude_source: cfg.attitude_source,
                bridge_model: cfg.bridge_model,
                dvl_max_gap_ms: cfg.dvl_max_gap_ms,
                bridge_max_s: cfg.bridge_max_s,
            },
            heading: Track::default(),
            sensor: Track::default(),
            autopilot: Track::default(),
            heading_raw: Track::default(),
            depth: Track::default(),
            pending: VecDeque::new(),
            last_tov_us: None,
            last_used: None,
            now_us: 0,
            pushes: 0,
            out: Resolved {
                start_heading_deg: f64::NAN,
                ..Resolved::default()
            },
        }
    }

    /// Ask for the heading and depth at the start fix, in time order with
    /// the DVL samples already pending.
    pub(super) fn ask_start(&mut self, time_us: u64) {
        let at = self.pending.partition_point(|p| p.time_us() <= time_us);
        self.pending.insert(at, Pending::Start { time_us });
    }

    pub(super) fn push_dvl(&mut self, d: &DvlSample) {
        let t = d.time_us.saturating_sub(self.rules.latency_us);
        self.tick(d.time_us);
        if self.last_tov_us.is_some_and(|x| t <= x) {
            return;
        }
        self.last_tov_us = Some(t);
        let v = d.velocity_frd_m_s;
        let plausible =
            v.iter().all(|x| x.is_finite()) && v[0].hypot(v[1]) <= self.rules.max_speed_m_s;
        if d.valid && plausible {
            self.pending.push_back(Pending::Dvl {
                time_us: t,
                velocity_frd_m_s: v,
                fom_m_s: d.fom_m_s,
            });
        }
    }

    pub(super) fn push_heading(&mut self, h: &HeadingSample) {
        self.tick(h.time_us);
        for tr in [&mut self.heading, &mut self.sensor, &mut self.heading_raw] {
            tr.floor_us = tr.floor_us.max(h.time_us);
        }
        self.heading_raw
            .entries
            .push_back((h.time_us, h.heading_deg, 0.0));
        if h.valid && h.heading_deg.is_finite() {
            self.heading.push_buffered(h.time_us, h.heading_deg, 0.0);
            if let (Some(r), Some(p)) = (h.roll_deg, h.pitch_deg) {
                push_attitude(&mut self.sensor, h.time_us, r, p);
            }
        }
    }

    pub(super) fn push_attitude(&mut self, a: &AttitudeSample) {
        self.tick(a.time_us);
        self.autopilot.floor_us = self.autopilot.floor_us.max(a.time_us);
        push_attitude(&mut self.autopilot, a.time_us, a.roll_deg, a.pitch_deg);
    }

    pub(super) fn push_depth(&mut self, d: &DepthSample) {
        self.tick(d.time_us);
        self.depth.floor_us = self.depth.floor_us.max(d.time_us);
        self.depth.entries.push_back((d.time_us, d.depth_m, 0.0));
    }

    fn tick(&mut self, time_us: u64) {
        self.now_us = self.now_us.max(time_us);
        self.pushes += 1;
    }

    /// Answer the questions that are final (or past the horizon), in
    /// order, and now and then drop what no question can need.
    pub(super) fn step(&mut self) {
        let horizon = HORIZON_US + 4 * self.rules.max_age_us;
        while let Some(&p) = self.pending.front() {
            let t = p.time_us();
            if !(self.final_at(&p) || self.now_us > t.saturating_add(horizon)) {
                break;
            }
            self.pending.pop_front();
            self.answer(p);
        }
        if self.pushes >= PRUNE_EVERY {
            self.pushes = 0;
            self.prune();
        }
    }

    /// Close: answer everything still pending with what is there.
    pub(super) fn finish(mut self) -> Resolved {
        while let Some(p) = self.pending.pop_front() {
            self.answer(p);
        }
        self.out
    }

    fn final_at(&self, p: &Pending) -> bool {
        use crate::nav::config::AttitudeSource as S;
        let t = p.time_us();
        let age = self.rules.max_age_us;
        let shown = self.heading_raw.floor_us > t && self.depth.floor_us > t;
        match p {
            Pending::Start { .. } => shown,
            Pending::Dvl { .. } => {
                let attitude = match self.rules.attitude_source {
                    S::Level => true,
                    S::HeadingSensor => self.sensor.final_at(t, age),
                    S::Autopilot => self.autopilot.final_at(t, age),
                    S::Auto => self.sensor.final_at(t, age) && self.autopilot.final_at(t, age),
                };
                shown && attitude && self.heading.final_at(t, age)
            }
        }
    }

    /// The heading sensor's latest heading at `t` (NaN: none); the latest
    /// depth there is kept for the track (once, in time order, so the
    /// smoother's "latest at or before" finds it among the kept ones).
    fn shown_at(&mut self, t: u64) -> f64 {
        if let Some((ts, depth_m, _)) = self.depth.latest(t) {
            let kept = &mut self.out.depth;
            let i = kept.partition_point(|d| d.time_us < ts);
            if kept.get(i).is_none_or(|d| d.time_us != ts) {
                kept.insert(
                    i,
                    DepthSample {
                        time_us: ts,
                        depth_m,
                    },
                );
            }
        }
        self.heading_raw.latest(t).map_or(f64::NAN, |e| e.1)
    }

    fn answer(&mut self, p: Pending) {
        let (t, v, fom) = match p {
            Pending::Start { time_us } => {
                self.out.start_heading_deg = self.shown_at(time_us);
                return;
            }
            Pending::Dvl {
                time_us,
                velocity_frd_m_s,
                fom_m_s,
            } => (time_us, velocity_frd_m_s, fom_m_s),
        };
        let age = self.rules.max_age_us;
        let Some(h) = self.heading.heading_buffer(t, age).at(t) else {
            return;
        };
        let sensor = self.sensor.attitude_buffer(t, age);
        let autopilot = self.autopilot.attitude_buffer(t, age);
        let Some((att, _)) = select(self.rules.attitude_source, &sensor, &autopilot, t)
            .filter(|(a, _)| a.is_usable())
        else {
            return;
        };
        let sigma_m_s = fom
            .filter(|f| f.is_finite() && *f > 0.0 && *f < 1.0)
            .unwrap_or(self.rules.cfg_sigma_m_s);
        let v_lev = level_frd(v, att);
        if let Some((tp, vp)) = self.last_used {
            self.bridge(tp, vp, t, v_lev);
        }
        let heading_deg = self.shown_at(t);
        self.out
            .dvl
            .push(DvlAt::new(t, v_lev, h, sigma_m_s, heading_deg));
        self.last_used = Some((t, v_lev));
    }

    /// The heading bridge's nodes from the usable sample at `tp` to the one
    /// at `tc`, when the smoother will bridge that gap.
    fn bridge(&mut self, tp: u64, vp: [f64; 3], tc: u64, vc: [f64; 3]) {
        let r = self.rules;
        let dt = (tc - tp) as f64 * 1e-6;
        if dt > r.bridge_max_s || dt * 1000.0 <= r.dvl_max_gap_ms {
            return;
        }
        // The heading buffer from the entry at or before tp to now.
        let from = self.heading.idx(tp).saturating_sub(1);
        let mut b = HeadingBuffer::new(self.heading.entries.len() - from + 2, r.max_age_us);
        for &(ts, deg, _) in self.heading.entries.range(from..) {
            b.push(ts, deg.to_radians());
        }
        for n in bridge_nodes(r.bridge_model, &b, tp, vp, tc, vc) {
            let heading_deg = self.shown_at(n.time_us);
            self.out.bridge_nodes.push(DvlAt::new(
                n.time_us,
                n.v_level_frd_m_s,
                n.heading,
                0.0,
                heading_deg,
            ));
        }
    }

    /// Drop what no pending or future question can need: questions come at
    /// times after the last time of validity seen, a bridge starts at the
    /// last usable sample (while a gap from it can still be bridged).
    fn prune(&mut self) {
        let mut keep = self.last_tov_us.unwrap_or(0);
        if let Some(p) = self.pending.front() {
            keep = keep.min(p.time_us());
        }
        let mut keep_heading = keep;
        if let Some((tp, _)) = self.last_used {
            let bridgeable =
                (keep.saturating_sub(tp)) as f64 * 1e-6 <= self.rules.bridge_max_s + 1.0;
            if bridgeable && self.rules.bridge_model == BridgeModel::Heading {
                keep_heading = keep_heading.min(tp);
            }
        }
        self.heading.prune(keep_heading);
        self.sensor.prune(keep);
        self.autopilot.prune(keep);
        self.heading_raw.prune(keep_heading);
        self.depth.prune(keep_heading);
    }
}

/// The attitude buffer's rule: a non-finite value or a pitch beyond ±90°
/// is not an attitude; then the buffers' order rule.
fn push_attitude(tr: &mut Track, t: u64, roll_deg: f64, pitch_deg: f64) {
    if roll_deg.is_finite() && pitch_deg.is_finite() && pitch_deg.abs() <= 90.0 {
        tr.push_buffered(t, roll_deg, pitch_deg);
    }
}

impl DvlAt {
    fn new(
        t: u64,
        v_level_frd_m_s: [f64; 3],
        h: HeadingAt,
        sigma_m_s: f64,
        heading_deg: f64,
    ) -> Self {
        DvlAt {
            time_us: t,
            v_level_fr_m_s: [v_level_frd_m_s[0], v_level_frd_m_s[1]],
            heading_rad: h.heading_rad,
            yaw_rate_rad_s: h.yaw_rate_rad_s,
            sigma_m_s,
            heading_deg,
        }
    }
}

#[cfg(test)]
impl Resolver {
    /// Samples and questions held, not counting what was resolved.
    pub(super) fn held(&self) -> usize {
        [
            &self.heading,
            &self.sensor,
            &self.autopilot,
            &self.heading_raw,
            &self.depth,
        ]
        .iter()
        .map(|t| t.entries.len())
        .sum::<usize>()
            + self.pending.len()
    }
}
