//! Navigation-core benchmarks: one dead-reckoning step, one navigator DVL
//! push, one identification solve. Baseline measured in the same run: one
//! `f64::sin_cos` (the irreducible trigonometry of a step), so figures can be
//! reported as ratios independent of the machine.

use criterion::{black_box, criterion_group, criterion_main, Criterion};
use reckon::geo::{Ellipsoid, GeoPoint};
use reckon::nav::calib::{identify, Baseline, BaselineKind, SolveOptions};
use reckon::nav::dr::{velocity_ne_m_s, DeadReckoner, StepNoise};
use reckon::nav::{NavConfig, Navigator};
use reckon::sample::{DvlSample, HeadingSample, Input};

fn core(c: &mut Criterion) {
    c.bench_function("baseline/sin_cos", |b| {
        let mut x = 0.1f64;
        b.iter(|| {
            let (s, c) = black_box(x).sin_cos();
            x += 1e-9;
            s + c
        })
    });

    let noise = StepNoise {
        velocity_sigma_m_s: 0.01,
        k_rel_sigma: 0.001,
        beta_sigma_rad: 0.001,
    };
    c.bench_function("dr/step", |b| {
        let mut dr = DeadReckoner::new(
            Ellipsoid::WGS84,
            GeoPoint::from_degrees(30.0, 120.0),
            1.0,
            0.003,
        );
        b.iter(|| {
            let (vn, ve) = velocity_ne_m_s(black_box([1.5, 0.1, 0.0]), black_box(0.7), 1.02, 0.03);
            dr.step(vn, ve, 0.2, noise).unwrap();
            dr.sigma_m(noise)
        })
    });

    // The default (heading bridge: a heading history covering
    // `bridge_max_s`) against the chord bridge's 256-sample history.
    dvl_push(c, "navigator/dvl_push", NavConfig::default());
    dvl_push(
        c,
        "navigator/dvl_push_chord_bridge",
        NavConfig {
            bridge_model: reckon::nav::BridgeModel::Trapezoid,
            ..NavConfig::default()
        },
    );

    let baselines: Vec<Baseline> = (0..8)
        .map(|i| {
            let h = (i as f64 * 40.0).to_radians();
            Baseline {
                kind: BaselineKind::Dive,
                start_time_us: 0,
                end_time_us: 1,
                u_ne_m: [1000.0 * h.cos(), 1000.0 * h.sin()],
                u_basis_ne_m: [[0.0; 2]; 4],
                lever_ne_m: [0.0; 2],
                gps_ne_m: [
                    1030.0 * (h + 0.03).cos(),
                    1030.0 * (h + 0.03).sin() + (i as f64 - 4.0),
                ],
                sigma_m: 2.8,
            }
        })
        .collect();
    c.bench_function("calib/identify_8_baselines", |b| {
        b.iter(|| identify(black_box(&baselines), SolveOptions::default()).unwrap())
    });
}

criterion_group!(benches, core);
criterion_main!(benches);

/// One heading and one DVL sample through the navigator (5 Hz, steady).
fn dvl_push(c: &mut Criterion, name: &str, cfg: NavConfig) {
    c.bench_function(name, |b| {
        let mut nav = Navigator::new(cfg.clone()).unwrap();
        nav.set_origin(0, 30.0, 120.0, 1.0);
        let mut t = 0u64;
        b.iter(|| {
            t += 200_000;
            nav.push(&Input::Heading(HeadingSample {
                time_us: t,
                heading_deg: 45.0,
                roll_deg: None,
                pitch_deg: None,
                valid: true,
            }));
            let ev = nav.push(&Input::Dvl(DvlSample {
                time_us: t,
                velocity_frd_m_s: [1.5, 0.05, 0.0],
                valid: true,
                fom_m_s: Some(0.005),
                covariance_frd: None,
                altitude_m: Some(8.0),
                device_time_of_validity_us: None,
            }));
            black_box(ev.len())
        })
    });
}
