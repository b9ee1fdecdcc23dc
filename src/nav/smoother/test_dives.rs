//! Generated dives with their truth, shared by the smoother's tests.

use super::*;
use crate::nav::calib::identify;
use crate::nav::deviation::{harmonic_basis, identify_deviation};
use crate::nav::dr::{calibrated_frd_m_s, frd_to_ne};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};

pub(super) const K_TRUE: f64 = 0.97;
pub(super) const BETA_TRUE_DEG: f64 = 1.8;
pub(super) const GPS_SIGMA_M: f64 = 2.0;

/// Resolve the samples into the record (as the collector does) and smooth it.
pub(super) fn smooth(s: &DiveSamples, cfg: &SmootherConfig) -> Result<SmoothedDive, SmoothRefusal> {
    smooth_dive(&s.record(cfg), cfg)
}

/// A generated dive with its truth (N, E relative to the start fix) per DVL time.
pub(super) struct Generated {
    pub(super) rec: DiveSamples,
    pub(super) truth: Vec<(u64, [f64; 2])>,
}

pub(super) fn gauss(rng: &mut ChaCha8Rng, s: f64) -> f64 {
    Normal::new(0.0, s).unwrap().sample(rng)
}

/// A valid heading sample (deg, wrapped to [0, 360)).
fn heading_sample(time_us: u64, heading_deg: f64) -> HeadingSample {
    HeadingSample {
        time_us,
        heading_deg: crate::geo::wrap_360(heading_deg),
        roll_deg: None,
        pitch_deg: None,
        valid: true,
    }
}

/// A valid DVL sample of horizontal FRD velocity `v`, with 0.01 m/s white
/// noise on each axis (forward drawn first).
fn noisy_dvl(rng: &mut ChaCha8Rng, time_us: u64, v: [f64; 2]) -> DvlSample {
    let forward = v[0] + gauss(rng, 0.01);
    let starboard = v[1] + gauss(rng, 0.01);
    DvlSample {
        time_us,
        velocity_frd_m_s: [forward, starboard, 0.0],
        valid: true,
        fom_m_s: None,
        covariance_frd: None,
        altitude_m: Some(10.0),
        device_time_of_validity_us: None,
    }
}

/// Three legs with turns, 1 m/s, DVL 5 Hz (σ 1 cm/s), heading 10 Hz with a
/// slow random-walk bias, unmodelled random-walk drift, GPS fixes with σ 2 m at both ends. The
/// calibration before the dive is `cal_before`.
///
/// Long by design: one mission written out in time order (truth, DVL,
/// heading, fixes share the random stream, so their order is the seed's).
pub(super) fn generate(seed: u64, cal_before: CalibrationState) -> Generated {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let ell = Ellipsoid::WGS84;
    let t0_us = 1_000_000_000u64;
    let origin = GeoPoint::from_degrees(45.0, 10.0);
    // The start fix is the truth plus GPS noise: truth starts at −noise.
    let mut p = [gauss(&mut rng, GPS_SIGMA_M), gauss(&mut rng, GPS_SIGMA_M)];
    let start_fix = DiveFix {
        time_us: t0_us,
        lat_deg: origin.lat_deg(),
        lon_deg: origin.lon_deg(),
        sigma_m: GPS_SIGMA_M,
        reset_counter: 1,
    };
    let legs = [(30.0f64, 700.0), (100.0, 500.0), (60.0, 600.0)];
    let mut heading_deg: f64 = legs[0].0;
    let mut bias_rad = 0.0;
    let mut dvl = Vec::new();
    let mut heading = Vec::new();
    let mut truth = vec![(t0_us, p)];
    let dt_us = 100_000u64; // 10 Hz truth/heading, DVL every other step
    let mut t = t0_us - 2 * dt_us;
    let mut leg = 0;
    let mut leg_t = 0.0;
    let end_us = t0_us + 1_800_000_000;
    // Samples from slightly before the fix (the first trapezoid).
    while t <= end_us {
        let target = legs[leg].0;
        let diff = crate::geo::wrap_180(target - heading_deg);
        heading_deg += diff.clamp(-0.3, 0.3); // 3°/s turns
        let h = heading_deg.to_radians();
        let v_frd = [1.0, 0.05, 0.0];
        if t > t0_us {
            let (vn, ve) = frd_to_ne(v_frd, h);
            // Unmodelled error as the model has it: a random walk in
            // distance with q_d = f²·D (f = 0.3 %, D = 1800 m).
            let rw = (0.003f64.powi(2) * 1800.0 * 0.1).sqrt();
            p[0] += vn * dt_us as f64 * 1e-6 + gauss(&mut rng, rw);
            p[1] += ve * dt_us as f64 * 1e-6 + gauss(&mut rng, rw);
            truth.push((t, p));
            bias_rad += gauss(&mut rng, 5e-5 * (dt_us as f64 * 1e-6).sqrt());
            leg_t += dt_us as f64 * 1e-6;
            if leg_t > legs[leg].1 && leg + 1 < legs.len() {
                leg += 1;
                leg_t = 0.0;
            }
        }
        heading.push(heading_sample(t, (h + bias_rad).to_degrees()));
        if (t / dt_us).is_multiple_of(2) {
            // The DVL measures R(−β)·v/k (eq. 5 inverted), plus noise.
            let m = calibrated_frd_m_s(v_frd, 1.0 / K_TRUE, -BETA_TRUE_DEG.to_radians());
            dvl.push(noisy_dvl(&mut rng, t, [m[0], m[1]]));
        }
        t += dt_us;
    }
    let end_true = truth.last().unwrap().1;
    let end_geo = ell
        .offset(
            origin,
            end_true[0] + gauss(&mut rng, GPS_SIGMA_M),
            end_true[1] + gauss(&mut rng, GPS_SIGMA_M),
        )
        .unwrap();
    let end_fix = DiveFix {
        time_us: truth.last().unwrap().0,
        lat_deg: end_geo.lat_deg(),
        lon_deg: end_geo.lon_deg(),
        sigma_m: GPS_SIGMA_M,
        reset_counter: 2,
    };
    Generated {
        rec: DiveSamples {
            start_fix,
            end_fix: Some(end_fix),
            dvl,
            heading,
            attitude: Vec::new(),
            depth: Vec::new(),
            calibration_before: cal_before,
            earlier_baselines: Vec::new(),
            deviation_before: None,
        },
        truth,
    }
}

/// An honest calibration before the dive: identified on two earlier
/// baselines with GPS noise; returns it with the baselines.
pub(super) fn earlier_calibration(rng: &mut ChaCha8Rng) -> (CalibrationState, Vec<Baseline>) {
    let a = a_of(K_TRUE, BETA_TRUE_DEG.to_radians());
    let bs: Vec<Baseline> = [[900.0, 300.0], [-200.0, 700.0]]
        .iter()
        .map(|u: &[f64; 2]| {
            let d = position(&a, *u, [0.0; 2]);
            let s = GPS_SIGMA_M * std::f64::consts::SQRT_2;
            Baseline {
                kind: BaselineKind::Dive,
                start_time_us: 0,
                end_time_us: 1,
                u_ne_m: *u,
                u_basis_ne_m: [[0.0; 2]; 4],
                lever_ne_m: [0.0; 2],
                gps_ne_m: [d[0] + gauss(rng, s), d[1] + gauss(rng, s)],
                sigma_m: s,
            }
        })
        .collect();
    let e = identify(&bs, SolveOptions::default()).unwrap();
    (
        CalibrationState {
            k: e.k,
            beta_deg: e.beta_rad.to_degrees(),
            k_sigma: e.k_sigma,
            beta_sigma_deg: e.beta_sigma_rad.to_degrees(),
            baselines: 2,
        },
        bs,
    )
}

pub(super) fn errors(g: &Generated, s: &SmoothedDive) -> Vec<(f64, f64, f64)> {
    // (radial error, σ, |north error|) at each smoothed point.
    s.points
        .iter()
        .map(|p| {
            let i = g.truth.partition_point(|(t, _)| *t < p.time_us);
            let tr = g.truth[i.min(g.truth.len() - 1)].1;
            let (en, ee) = (p.north_m - tr[0], p.east_m - tr[1]);
            (en.hypot(ee), p.sigma_m, en.abs())
        })
        .collect()
}

/// The magnetic deviation of `nav::deviation`'s tests: k = 0.97,
/// β = 1.8°, 3° first and 1° second harmonic, as a complex gain.
pub(super) fn deviation_truth() -> DeviationModel {
    let b = BETA_TRUE_DEG.to_radians();
    let g0 = [K_TRUE * b.cos(), K_TRUE * b.sin()];
    let i_times = |a_deg: f64| {
        let a = a_deg.to_radians();
        [-g0[1] * a, g0[0] * a]
    };
    DeviationModel {
        c0: g0,
        c1: i_times(2.0),
        s1: i_times(-2.2),
        c2: i_times(0.7),
        s2: i_times(0.6),
        sigma: None,
        baselines: 0,
    }
}

/// Surface legs with GPS (σ 2 m per fix) as the navigator forms them: a
/// compass swing (twelve 100 m legs around the compass) and a survey at
/// five headings (600 m legs), with the regressors of the true gain.
pub(super) fn swing_baselines(truth: &DeviationModel, rng: &mut ChaCha8Rng) -> Vec<Baseline> {
    let legs = (0..12)
        .map(|i| (30.0 * i as f64, 100.0))
        .chain([10.0, 80.0, 150.0, 220.0, 290.0].map(|h| (h, 600.0)));
    legs.map(|(heading_deg, length_m): (f64, f64)| {
        let (dt, speed) = (0.25, 1.5);
        let (mut u, mut ub) = ([0.0; 2], [[0.0; 2]; 4]);
        for i in 0..(length_m / speed / dt) as usize {
            let h = (heading_deg + 3.0 * (i as f64 * 0.02).sin()).to_radians();
            let un = [speed * h.cos() * dt, speed * h.sin() * dt];
            u = [u[0] + un[0], u[1] + un[1]];
            for (acc, f) in ub.iter_mut().zip(harmonic_basis(h)) {
                acc[0] += f * un[0];
                acc[1] += f * un[1];
            }
        }
        let d = truth.displacement(u, &ub);
        let s = GPS_SIGMA_M * std::f64::consts::SQRT_2;
        Baseline {
            kind: BaselineKind::SurfaceLeg,
            start_time_us: 0,
            end_time_us: 1,
            u_ne_m: u,
            u_basis_ne_m: ub,
            lever_ne_m: [0.0; 2],
            gps_ne_m: [d[0] + gauss(rng, s), d[1] + gauss(rng, s)],
            sigma_m: s,
        }
    })
    .collect()
}

/// A 2000 s dive at 1 m/s on five legs 90° and 45° apart (20°, 110°,
/// 200°, 290°, 65°), heading 10 Hz, DVL 5 Hz (σ 1 cm/s), unmodelled
/// random-walk drift, GPS fixes σ 2 m at both ends. The truth moves by
/// g(H)·R(H)·v_measured (the deviation model is the truth); the
/// deviation model in use is identified from a compass swing and a
/// survey (the earlier baselines), the constant calibration from the
/// same baselines.
///
/// Long by design: one mission written out in time order, like
/// `generate`.
pub(super) fn generate_deviation(seed: u64) -> Generated {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let truth_model = deviation_truth();
    let earlier = swing_baselines(&truth_model, &mut rng);
    let before = identify_deviation(&earlier, DeviationOptions::default()).unwrap();
    let e = identify(&earlier, SolveOptions::default()).unwrap();
    let cal = CalibrationState {
        k: e.k,
        beta_deg: e.beta_rad.to_degrees(),
        k_sigma: e.k_sigma,
        beta_sigma_deg: e.beta_sigma_rad.to_degrees(),
        baselines: earlier.len() as u32,
    };
    let t0_us = 1_000_000_000u64;
    let origin = GeoPoint::from_degrees(45.0, 10.0);
    let mut p = [gauss(&mut rng, GPS_SIGMA_M), gauss(&mut rng, GPS_SIGMA_M)];
    let legs = [20.0f64, 110.0, 200.0, 290.0, 65.0];
    let (mut heading_deg, mut dvl, mut heading) = (legs[0], Vec::new(), Vec::new());
    let mut truth = vec![(t0_us, p)];
    let dt_us = 100_000u64;
    let end_us = t0_us + 2_000_000_000;
    let v_frd = [1.0, 0.05, 0.0];
    let mut t = t0_us - 2 * dt_us;
    while t <= end_us {
        let leg = (t.saturating_sub(t0_us) / 400_000_000).min(4) as usize;
        let diff = crate::geo::wrap_180(legs[leg] - heading_deg);
        heading_deg += diff.clamp(-0.3, 0.3);
        let h = heading_deg.to_radians();
        if t > t0_us {
            let (un, ue) = frd_to_ne(v_frd, h);
            let (vn, ve) = truth_model.apply((un, ue), h);
            let rw = (0.003f64.powi(2) * 2000.0 * 0.1).sqrt();
            p[0] += vn * 0.1 + gauss(&mut rng, rw);
            p[1] += ve * 0.1 + gauss(&mut rng, rw);
            truth.push((t, p));
        }
        heading.push(heading_sample(t, heading_deg));
        if (t / dt_us).is_multiple_of(2) {
            dvl.push(noisy_dvl(&mut rng, t, [v_frd[0], v_frd[1]]));
        }
        t += dt_us;
    }
    let (end_t, end_true) = *truth.last().unwrap();
    let end_geo = Ellipsoid::WGS84
        .offset(
            origin,
            end_true[0] + gauss(&mut rng, GPS_SIGMA_M),
            end_true[1] + gauss(&mut rng, GPS_SIGMA_M),
        )
        .unwrap();
    let fix = |time_us, lat_deg, lon_deg, reset_counter| DiveFix {
        time_us,
        lat_deg,
        lon_deg,
        sigma_m: GPS_SIGMA_M,
        reset_counter,
    };
    Generated {
        rec: DiveSamples {
            start_fix: fix(t0_us, origin.lat_deg(), origin.lon_deg(), 1),
            end_fix: Some(fix(end_t, end_geo.lat_deg(), end_geo.lon_deg(), 2)),
            dvl,
            heading,
            attitude: Vec::new(),
            depth: Vec::new(),
            calibration_before: cal,
            earlier_baselines: earlier,
            deviation_before: Some(before),
        },
        truth,
    }
}
