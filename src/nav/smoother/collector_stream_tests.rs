//! The collector's record while the dive streams in equals the one the
//! whole recording gives (`DiveSamples::record`, the smoother's buffers over
//! every sample), bit for bit, and it holds a bounded number of samples
//! whatever the attitude's rate.

use super::*;
use crate::nav::smoother::test_dives::{earlier_calibration, generate, smooth};
use crate::nav::smoother::{smooth_dive, DiveSamples};
use crate::nav::NavSolution;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

fn solution(fix: &DiveFix, state: SurfaceState) -> NavEvent {
    NavEvent::Solution(NavSolution {
        time_us: fix.time_us,
        lat_deg: fix.lat_deg,
        lon_deg: fix.lon_deg,
        depth_m: None,
        position_ned_m: [0.0; 3],
        origin_lat_deg: fix.lat_deg,
        origin_lon_deg: fix.lon_deg,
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
        horizontal_sigma_m: fix.sigma_m,
        velocity_sigma_m_s: 0.01,
        velocity_valid: true,
        reset_counter: fix.reset_counter,
        surface_state: state,
        distance_since_reset_m: 0.0,
        k: 1.0,
        beta_deg: 0.0,
    })
}

/// A generated dive made busy: the DVL lost for 50 s across its first turn
/// (bridged) and for 2 s now and then, every third heading with roll and
/// pitch and every 50th invalid, the autopilot's attitude at 50 Hz and
/// depth at 5 Hz; with all its samples in time order.
fn busy_dive(seed: u64) -> (DiveSamples, Vec<Input>) {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let (cal, bs) = earlier_calibration(&mut rng);
    let mut s = generate(seed, cal).rec;
    s.earlier_baselines = bs;
    let t0 = s.start_fix.time_us;
    let end = s.end_fix.unwrap().time_us;
    for d in s.dvl.iter_mut() {
        let since = d.time_us.saturating_sub(t0);
        let bridged = (690_000_000..740_000_000).contains(&since);
        d.valid &= !bridged && since % 97_000_000 > 2_000_000;
    }
    for (i, h) in s.heading.iter_mut().enumerate() {
        if i % 3 == 0 {
            h.roll_deg = Some((i as f64 * 0.01).sin());
            h.pitch_deg = Some(2.0 + (i as f64 * 0.013).cos());
        }
        h.valid = i % 50 != 7;
    }
    let first = s.dvl[0].time_us;
    s.attitude = (first / 20_000..=end / 20_000)
        .map(|i| AttitudeSample {
            time_us: i * 20_000,
            roll_deg: 3.0 * (i as f64 * 0.002).sin(),
            pitch_deg: -2.0 + (i as f64 * 0.003).cos(),
        })
        .collect();
    s.depth = (first / 200_000..=end / 200_000)
        .map(|i| DepthSample {
            time_us: i * 200_000,
            depth_m: 10.0 + (i as f64 * 0.01).sin(),
        })
        .collect();
    let mut inputs: Vec<Input> = s.dvl.iter().map(|d| Input::Dvl(*d)).collect();
    inputs.extend(s.heading.iter().map(|h| Input::Heading(*h)));
    inputs.extend(s.attitude.iter().map(|a| Input::Attitude(*a)));
    inputs.extend(s.depth.iter().map(|d| Input::Depth(*d)));
    inputs.sort_by_key(Input::time_us);
    (s, inputs)
}

/// Feed the stream to a collector as the navigator would see the dive:
/// a good fix at the start fix, submerged, a good fix at the end. Returns
/// the record and the most samples the collector held meanwhile.
fn collect(s: &DiveSamples, inputs: &[Input], cfg: &SmootherConfig) -> (DiveRecord, usize) {
    let cal = s.calibration_before;
    let base = &s.earlier_baselines;
    let state = |state| NavEvent::SurfaceState { time_us: 0, state };
    let mut c = DiveCollector::new(cfg);
    c.push_event(&state(SurfaceState::SurfacedGoodFix), cal, base, None);
    let t0 = s.start_fix.time_us;
    let mut held = 0;
    let mut opened = false;
    for i in inputs {
        if !opened && i.time_us() > t0 {
            c.push_event(
                &solution(&s.start_fix, SurfaceState::SurfacedGoodFix),
                cal,
                base,
                None,
            );
            c.push_event(&state(SurfaceState::Submerged), cal, base, None);
            opened = true;
        }
        c.push_input(i);
        held = held.max(c.held());
    }
    let end = s.end_fix.unwrap();
    let rec = c
        .push_event(
            &solution(&end, SurfaceState::SurfacedGoodFix),
            cal,
            base,
            None,
        )
        .expect("the dive closes");
    (rec, held)
}

#[test]
fn the_streamed_record_is_the_whole_recordings_bit_for_bit_and_bounded() {
    for (seed, latency_ms, source) in [
        (21, 0.0, crate::nav::config::AttitudeSource::Auto),
        (22, 20.0, crate::nav::config::AttitudeSource::Autopilot),
        (23, 130.0, crate::nav::config::AttitudeSource::HeadingSensor),
    ] {
        // Given: a busy dive, and the smoother's settings with a DVL latency.
        let (s, inputs) = busy_dive(seed);
        let cfg = SmootherConfig {
            dvl_latency_ms: latency_ms,
            attitude_source: source,
            ..SmootherConfig::default()
        };
        // When: it is collected as it streams in, and resolved from every sample.
        let (streamed, held) = collect(&s, &inputs, &cfg);
        let whole = s.record(&cfg);
        // Then: the same record (Debug: NaN prints as NaN), so the same track.
        assert!(
            whole.bridge_nodes.len() > 100,
            "{}",
            whole.bridge_nodes.len()
        );
        assert!(whole.dvl.len() > 8000, "{}", whole.dvl.len());
        assert_eq!(format!("{streamed:?}"), format!("{whole:?}"), "seed {seed}");
        let a = smooth_dive(&streamed, &cfg).unwrap();
        assert_eq!(a, smooth(&s, &cfg).unwrap());
        // And the collector held a few seconds of samples, not the dive's
        // 90 000 attitude samples (the 50 s bridge holds 500 headings).
        assert!(s.attitude.len() > 90_000);
        assert!(held < 2_500, "seed {seed}: held {held}");
    }
}
