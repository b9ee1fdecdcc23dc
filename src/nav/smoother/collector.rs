//! [`DiveCollector`]: cuts the stream the navigator is fed into
//! [`DiveRecord`]s, keeping what the smoother needs at the rate it needs it.

use super::resolve::Resolver;
use super::{DiveFix, DiveRecord, SmootherConfig};
use crate::nav::calib::Baseline;
use crate::nav::deviation::DeviationModel;
use crate::nav::{CalibrationState, NavEvent, SurfaceState};
use crate::sample::{AttitudeSample, DepthSample, DvlSample, HeadingSample, Input};

/// Cuts the navigator's input stream and events into [`DiveRecord`]s.
///
/// Feed every input with [`DiveCollector::push_input`] *before* giving it to
/// the navigator, then each event the navigator returned with
/// [`DiveCollector::push_event`] (with the navigator's calibration and
/// baselines at that moment). A dive opens when the navigator leaves the
/// surface after a good fix (its start fix is the last good-fix solution)
/// and closes at the first good-fix solution after resurfacing.
///
/// Memory is bounded by design (issue 25): from the last good fix on, the
/// samples go through a resolver (`resolve`) that keeps one resolved DVL
/// sample per usable DVL sample (56 B) and drops every heading, attitude
/// and depth sample once no question of the smoother can need it, so what
/// a dive costs is set by the DVL's rate and the dive's length, not by the
/// rates the heading sensor and the autopilot stream at: 24 h at 8 Hz DVL
/// is 691 200 × (56 + ≤ 16) B ≤ 50 MB. Raw samples are kept only for the
/// last few seconds (a new good fix restarts the record from 3 s before
/// it) and, before the first good fix, at most 1024 of them. The record is
/// the one [`super::DiveSamples::record`] gives from every sample, bit for
/// bit, when each source's samples arrive in time order.
#[derive(Debug, Clone)]
pub struct DiveCollector {
    cfg: SmootherConfig,
    /// The latest good-fix solution while surfaced.
    candidate: Option<DiveFix>,
    /// Calibration, baselines and deviation model when the dive opened.
    open: Option<(
        DiveFix,
        CalibrationState,
        Vec<Baseline>,
        Option<DeviationModel>,
    )>,
    /// The last seconds of raw samples while no dive is open (a new good
    /// fix restarts the record from them).
    raw: Raw,
    /// From the candidate start fix on: the dive's record being resolved.
    resolver: Option<Resolver>,
    state: Option<SurfaceState>,
}

/// Raw samples, by kind.
#[derive(Debug, Clone, Default)]
struct Raw {
    dvl: Vec<DvlSample>,
    heading: Vec<HeadingSample>,
    attitude: Vec<AttitudeSample>,
    depth: Vec<DepthSample>,
}

impl Raw {
    fn len(&self) -> usize {
        self.dvl.len() + self.heading.len() + self.attitude.len() + self.depth.len()
    }

    fn retain_from(&mut self, keep_from: u64) {
        self.dvl.retain(|d| d.time_us >= keep_from);
        self.heading.retain(|h| h.time_us >= keep_from);
        self.attitude.retain(|a| a.time_us >= keep_from);
        self.depth.retain(|d| d.time_us >= keep_from);
    }

    fn clear(&mut self) {
        *self = Raw::default();
    }
}

/// Samples kept before a candidate start fix (µs): enough for the first
/// trapezoid step and heading interpolation.
const KEEP_BEFORE_START_US: u64 = 3_000_000;

/// Raw samples kept while no dive is open (µs): a new good fix restarts
/// the record from [`KEEP_BEFORE_START_US`] before it, with margin.
const KEEP_RAW_US: u64 = KEEP_BEFORE_START_US + 10_000_000;

fn push_to(r: &mut Resolver, input: &Input) {
    match input {
        Input::Dvl(d) => r.push_dvl(d),
        Input::Heading(h) => r.push_heading(h),
        Input::Attitude(a) => r.push_attitude(a),
        Input::Depth(d) => r.push_depth(d),
        _ => {}
    }
}

impl DiveCollector {
    /// A collector resolving with the smoother's re-integration settings
    /// (smooth its records with the same `cfg`).
    pub fn new(cfg: &SmootherConfig) -> Self {
        DiveCollector {
            cfg: cfg.clone(),
            candidate: None,
            open: None,
            raw: Raw::default(),
            resolver: None,
            state: None,
        }
    }

    /// Whether a dive is open (started, not yet closed).
    pub fn dive_open(&self) -> bool {
        self.open.is_some()
    }

    pub fn push_input(&mut self, input: &Input) {
        if !matches!(
            input,
            Input::Dvl(_) | Input::Heading(_) | Input::Attitude(_) | Input::Depth(_)
        ) {
            return;
        }
        if let Some(r) = self.resolver.as_mut() {
            push_to(r, input);
            r.step();
        }
        if self.open.is_some() {
            return;
        }
        match input {
            Input::Dvl(d) => self.raw.dvl.push(*d),
            Input::Heading(h) => self.raw.heading.push(*h),
            Input::Attitude(a) => self.raw.attitude.push(*a),
            Input::Depth(d) => self.raw.depth.push(*d),
            _ => {}
        }
        if self.raw.len() > 1024 {
            // Nothing to keep a long history for before the first good fix.
            let keep = if self.candidate.is_some() {
                KEEP_RAW_US
            } else {
                KEEP_BEFORE_START_US
            };
            self.raw.retain_from(input.time_us().saturating_sub(keep));
        }
    }

    /// Restart the record at a new candidate start fix: the raw samples
    /// from shortly before it go through a fresh resolver.
    fn restart(&mut self, fix: &DiveFix) {
        self.raw
            .retain_from(fix.time_us.saturating_sub(KEEP_BEFORE_START_US));
        let mut r = Resolver::new(&self.cfg);
        let raw = &self.raw;
        raw.dvl.iter().for_each(|d| r.push_dvl(d));
        raw.heading.iter().for_each(|h| r.push_heading(h));
        raw.attitude.iter().for_each(|a| r.push_attitude(a));
        raw.depth.iter().for_each(|d| r.push_depth(d));
        r.ask_start(fix.time_us);
        r.step();
        self.resolver = Some(r);
    }

    /// The record of the dive opened at `start` from what the resolver holds.
    fn record(
        &mut self,
        (start, cal, base, dev): (
            DiveFix,
            CalibrationState,
            Vec<Baseline>,
            Option<DeviationModel>,
        ),
        end_fix: Option<DiveFix>,
    ) -> DiveRecord {
        let out = self
            .resolver
            .take()
            .map(Resolver::finish)
            .unwrap_or_default();
        DiveRecord {
            start_fix: start,
            end_fix,
            dvl: out.dvl,
            bridge_nodes: out.bridge_nodes,
            start_heading_deg: out.start_heading_deg,
            depth: out.depth,
            calibration_before: cal,
            earlier_baselines: base,
            deviation_before: dev,
        }
    }

    /// Returns the record of a dive that just closed. `deviation` is the
    /// navigator's heading-deviation model in use (`Navigator::deviation`).
    pub fn push_event(
        &mut self,
        ev: &NavEvent,
        calibration: CalibrationState,
        baselines: &[Baseline],
        deviation: Option<&DeviationModel>,
    ) -> Option<DiveRecord> {
        match ev {
            NavEvent::SurfaceState { state, .. } => {
                let was_surfaced = self.state.is_some_and(|s| s.is_surfaced());
                self.state = Some(*state);
                if *state == SurfaceState::Submerged && was_surfaced && self.open.is_none() {
                    if let Some(start) = self.candidate.take() {
                        self.open =
                            Some((start, calibration, baselines.to_vec(), deviation.copied()));
                        self.raw.clear();
                    }
                }
                None
            }
            NavEvent::Solution(s) if s.surface_state == SurfaceState::SurfacedGoodFix => {
                let fix = DiveFix {
                    time_us: s.time_us,
                    lat_deg: s.lat_deg,
                    lon_deg: s.lon_deg,
                    sigma_m: s.horizontal_sigma_m,
                    reset_counter: s.reset_counter,
                };
                let out = self.open.take().map(|o| self.record(o, Some(fix)));
                self.candidate = Some(fix);
                // After a dive the record restarts empty (as the samples
                // were all the dive's); at the surface from 3 s before.
                self.restart(&fix);
                out
            }
            _ => None,
        }
    }

    /// The dive still open at the end of the log (never closed), if any.
    pub fn finish(mut self) -> Option<DiveRecord> {
        let open = self.open.take()?;
        Some(self.record(open, None))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Long by design: one scripted stream (surface with a fix, dive,
    /// resurface to a good fix, dive again and leave it open), asserting on
    /// the collector after each phase.
    #[test]
    fn collector_cuts_dives_from_the_navigator_stream() {
        use crate::nav::NavSolution;
        let cal = CalibrationState {
            k: 1.0,
            beta_deg: 0.0,
            k_sigma: 0.05,
            beta_sigma_deg: 5.0,
            baselines: 0,
        };
        let sol = |t: u64, state: SurfaceState| {
            NavEvent::Solution(NavSolution {
                time_us: t,
                lat_deg: 45.0,
                lon_deg: 10.0 + t as f64 * 1e-12,
                depth_m: None,
                position_ned_m: [0.0; 3],
                origin_lat_deg: 45.0,
                origin_lon_deg: 10.0,
                origin_alt_m: None,
                velocity_ned_m_s: [0.0; 3],
                velocity_frd_m_s: [0.0; 3],
                delta_position_frd_m: [0.0; 3],
                delta_time_us: 0,
                delta_yaw_rad: 0.0,
                heading_deg: 0.0,
                roll_deg: None,
                pitch_deg: None,
                level_attitude_deg: None,
                horizontal_sigma_m: 2.0,
                velocity_sigma_m_s: 0.01,
                velocity_valid: true,
                reset_counter: 1,
                surface_state: state,
                distance_since_reset_m: 0.0,
                k: 1.0,
                beta_deg: 0.0,
            })
        };
        let dvl = |t: u64| {
            Input::Dvl(DvlSample {
                time_us: t,
                velocity_frd_m_s: [1.0, 0.0, 0.0],
                valid: true,
                fom_m_s: None,
                covariance_frd: None,
                altitude_m: None,
                device_time_of_validity_us: None,
            })
        };
        let heading = |t: u64| {
            Input::Heading(HeadingSample {
                time_us: t,
                heading_deg: 90.0,
                roll_deg: None,
                pitch_deg: None,
                valid: true,
            })
        };
        let mut c = DiveCollector::new(&SmootherConfig::default());
        let st = |s| NavEvent::SurfaceState {
            time_us: 0,
            state: s,
        };
        assert!(c
            .push_event(&st(SurfaceState::Surfaced), cal, &[], None)
            .is_none());
        assert!(c
            .push_event(&st(SurfaceState::SurfacedGoodFix), cal, &[], None)
            .is_none());
        let mut t = 0;
        for _ in 0..100 {
            t += 200_000;
            c.push_input(&dvl(t));
            c.push_input(&heading(t));
            assert!(c
                .push_event(&sol(t, SurfaceState::SurfacedGoodFix), cal, &[], None)
                .is_none());
        }
        let start_t = t;
        assert!(!c.dive_open());
        c.push_event(&st(SurfaceState::Submerged), cal, &[], None);
        assert!(c.dive_open());
        for _ in 0..1000 {
            t += 200_000;
            c.push_input(&dvl(t));
            c.push_input(&heading(t));
            assert!(c
                .push_event(&sol(t, SurfaceState::Submerged), cal, &[], None)
                .is_none());
        }
        c.push_event(&st(SurfaceState::Surfaced), cal, &[], None);
        t += 200_000;
        c.push_input(&dvl(t));
        c.push_input(&heading(t));
        assert!(c
            .push_event(&sol(t, SurfaceState::Surfaced), cal, &[], None)
            .is_none());
        c.push_event(&st(SurfaceState::SurfacedGoodFix), cal, &[], None);
        t += 200_000;
        c.push_input(&dvl(t));
        c.push_input(&heading(t));
        let rec = c
            .push_event(&sol(t, SurfaceState::SurfacedGoodFix), cal, &[], None)
            .expect("the dive closes at the first good fix");
        assert_eq!(rec.start_fix.time_us, start_t);
        assert_eq!(rec.end_fix.unwrap().time_us, t);
        // Samples from shortly before the start fix to the end fix only.
        assert!(rec.dvl.first().unwrap().time_us >= start_t - KEEP_BEFORE_START_US);
        assert!(rec.dvl.first().unwrap().time_us <= start_t);
        assert_eq!(rec.dvl.last().unwrap().time_us, t);
        assert!(!c.dive_open());
        // A dive still open at the end of the log has no end fix.
        c.push_event(&st(SurfaceState::Submerged), cal, &[], None);
        t += 200_000;
        c.push_input(&dvl(t));
        let open = c.finish().unwrap();
        assert!(open.end_fix.is_none());
    }
}

#[cfg(test)]
impl DiveCollector {
    /// Samples and questions held (raw, the resolver's tracks, pending),
    /// not counting the resolved record.
    fn held(&self) -> usize {
        self.raw.len() + self.resolver.as_ref().map_or(0, Resolver::held)
    }
}

#[cfg(test)]
#[path = "collector_stream_tests.rs"]
mod stream_tests;
