//! [`DiveCollector`]: cuts the stream the navigator is fed into
//! [`DiveRecord`]s.

use super::{DiveFix, DiveRecord};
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
/// and closes at the first good-fix solution after resurfacing. While no
/// dive is open only the last couple of seconds of samples are kept.
#[derive(Debug, Clone, Default)]
pub struct DiveCollector {
    /// The latest good-fix solution while surfaced.
    candidate: Option<DiveFix>,
    /// Calibration, baselines and deviation model when the dive opened.
    open: Option<(
        DiveFix,
        CalibrationState,
        Vec<Baseline>,
        Option<DeviationModel>,
    )>,
    dvl: Vec<DvlSample>,
    heading: Vec<HeadingSample>,
    attitude: Vec<AttitudeSample>,
    depth: Vec<DepthSample>,
    state: Option<SurfaceState>,
}

/// Samples kept before a candidate start fix (µs): enough for the first
/// trapezoid step and heading interpolation.
const KEEP_BEFORE_START_US: u64 = 3_000_000;

impl DiveCollector {
    pub fn new() -> Self {
        Self::default()
    }

    /// Whether a dive is open (started, not yet closed).
    pub fn dive_open(&self) -> bool {
        self.open.is_some()
    }

    pub fn push_input(&mut self, input: &Input) {
        match input {
            Input::Dvl(d) => self.dvl.push(*d),
            Input::Heading(h) => self.heading.push(*h),
            Input::Attitude(a) => self.attitude.push(*a),
            Input::Depth(d) => self.depth.push(*d),
            _ => return,
        }
        // Nothing to keep a long history for before the first good fix.
        if self.open.is_none() && self.candidate.is_none() {
            let keep_from = input.time_us().saturating_sub(KEEP_BEFORE_START_US);
            if self.dvl.len() + self.heading.len() + self.attitude.len() + self.depth.len() > 1024 {
                self.dvl.retain(|d| d.time_us >= keep_from);
                self.heading.retain(|h| h.time_us >= keep_from);
                self.attitude.retain(|a| a.time_us >= keep_from);
                self.depth.retain(|d| d.time_us >= keep_from);
            }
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
                let out = self.open.take().map(|(start, cal, base, dev)| DiveRecord {
                    start_fix: start,
                    end_fix: Some(fix),
                    dvl: std::mem::take(&mut self.dvl),
                    heading: std::mem::take(&mut self.heading),
                    attitude: std::mem::take(&mut self.attitude),
                    depth: std::mem::take(&mut self.depth),
                    calibration_before: cal,
                    earlier_baselines: base,
                    deviation_before: dev,
                });
                self.candidate = Some(fix);
                let keep_from = fix.time_us.saturating_sub(KEEP_BEFORE_START_US);
                self.dvl.retain(|d| d.time_us >= keep_from);
                self.heading.retain(|h| h.time_us >= keep_from);
                self.attitude.retain(|a| a.time_us >= keep_from);
                self.depth.retain(|d| d.time_us >= keep_from);
                out
            }
            _ => None,
        }
    }

    /// The dive still open at the end of the log (never closed), if any.
    pub fn finish(self) -> Option<DiveRecord> {
        self.open.map(|(start, cal, base, dev)| DiveRecord {
            start_fix: start,
            end_fix: None,
            dvl: self.dvl,
            heading: self.heading,
            attitude: self.attitude,
            depth: self.depth,
            calibration_before: cal,
            earlier_baselines: base,
            deviation_before: dev,
        })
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
        let mut c = DiveCollector::new();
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
            assert!(c
                .push_event(&sol(t, SurfaceState::Submerged), cal, &[], None)
                .is_none());
        }
        c.push_event(&st(SurfaceState::Surfaced), cal, &[], None);
        t += 200_000;
        c.push_input(&dvl(t));
        assert!(c
            .push_event(&sol(t, SurfaceState::Surfaced), cal, &[], None)
            .is_none());
        c.push_event(&st(SurfaceState::SurfacedGoodFix), cal, &[], None);
        t += 200_000;
        c.push_input(&dvl(t));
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
