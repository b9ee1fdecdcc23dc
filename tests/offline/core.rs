//! Navigation-core tests against independent reference values and properties.
//!
//! Reference values come from GeographicLib's Python implementation (Karney),
//! produced by `tests/python/geodesy_reference.py`: radii of curvature derived
//! numerically from short geodesics, distances from `Geodesic.Inverse`, and
//! end points from `Geodesic.Direct`. None of it shares code with reckon.

use crate::common;

use proptest::prelude::*;
use reckon::geo::{Ellipsoid, GeoError, GeoPoint};
use reckon::nav::calib::{identify, Baseline, BaselineKind, SolveOptions};
use reckon::nav::dr::velocity_ne_m_s;

/// (lat_deg, M_m, N·cos φ_m) for WGS-84.
const RADII: &[(f64, f64, f64)] = &[
    (-75.0, 6395262.323065, 1655962.952364),
    (-45.0, 6367381.815959, 4517590.878848),
    (-10.0, 6337358.121439, 6281872.829603),
    (0.0, 6335439.327293, 6378137.000000),
    (10.0, 6337358.121439, 6281872.829603),
    (33.5, 6354869.008390, 5324069.576600),
    (60.0, 6383453.857723, 3197104.586923),
    (80.0, 6397643.326603, 1111164.870809),
];

/// (lat1, lon1, lat2, lon2, s12_m) on WGS-84, incl. antimeridian crossings.
const DISTANCES: &[(f64, f64, f64, f64, f64)] = &[
    (40.0, -3.0, 40.05, -2.93, 8156.424554),
    (-33.9, 151.2, -33.95, 151.28, 9245.448093),
    (0.0, 179.99, 0.01, -179.99, 2485.855710),
    (-60.0, -179.95, -60.02, 179.97, 4988.021688),
    (71.0, 25.0, 71.07, 25.2, 10661.529153),
    (10.0, 10.0, 10.0, 10.0, 0.0),
];

/// (lat, lon, azimuth, s12) → (lat2, lon2).
const DIRECT: &[(f64, f64, f64, f64, f64, f64)] = &[
    (45.0, 7.0, 0.0, 1000.0, 45.008998319222, 7.0),
    (-45.0, 7.0, 180.0, 1000.0, -45.008998319222, 7.0),
    (
        20.0,
        179.999,
        90.0,
        500.0,
        19.999999935591,
        -179.996222036107,
    ),
    (
        -20.0,
        -179.999,
        270.0,
        500.0,
        -19.999999935591,
        179.996222036107,
    ),
];

#[test]
fn radii_of_curvature_match_geographiclib() {
    let e = Ellipsoid::WGS84;
    for &(lat, m, ncos) in RADII {
        let phi = lat.to_radians();
        assert!((e.meridian_radius_m(phi) - m).abs() < 1e-3, "M at {lat}");
        let ours = e.prime_vertical_radius_m(phi) * phi.cos();
        assert!(
            (ours - ncos).abs() < 1e-3,
            "N cos φ at {lat}: {ours} vs {ncos}"
        );
        // The paper's curvatures are the reciprocals.
        assert!((e.rho1_rad_per_m(phi) * m - 1.0).abs() < 1e-9);
        assert!((e.rho2_rad_per_m(phi).unwrap() * ncos - 1.0).abs() < 1e-9);
    }
}

#[test]
fn named_ellipsoids() {
    let w = Ellipsoid::WGS84;
    assert!((w.semi_minor_m() - 6_356_752.314_245).abs() < 1e-5);
    let g = Ellipsoid::GRS80;
    assert!((g.semi_minor_m() - 6_356_752.314_140).abs() < 1e-5);
    let p = Ellipsoid::PAPER;
    assert_eq!(
        (p.semi_major_m(), p.semi_minor_m()),
        (6_378_137.0, 6_356_755.0)
    );
    // The paper's b differs from WGS-84's by 2.7 m: e² differs by ~1e-6.
    assert!((p.e2() - w.e2()).abs() > 5e-7 && (p.e2() - w.e2()).abs() < 1e-6);
}

#[test]
fn geodesic_distance_matches_geographiclib() {
    let e = Ellipsoid::WGS84;
    for &(a, b, c, d, s) in DISTANCES {
        let got = e.distance_m(GeoPoint::from_degrees(a, b), GeoPoint::from_degrees(c, d));
        assert!((got - s).abs() < 1e-5, "({a},{b})→({c},{d}): {got} vs {s}");
    }
}

#[test]
fn north_east_steps_match_geographiclib_direct() {
    let e = Ellipsoid::WGS84;
    for &(lat, lon, az, s, lat2, lon2) in DIRECT {
        let p = GeoPoint::from_degrees(lat, lon);
        let (dn, de) = (s * az.to_radians().cos(), s * az.to_radians().sin());
        let q = e.offset(p, dn, de).unwrap();
        let err = e.distance_m(q, GeoPoint::from_degrees(lat2, lon2));
        // North/south: meridian arcs agree to µm. East/west: a parallel vs a
        // geodesic over 500 m separate by d²·tanφ/(2N) ≈ 7 mm at 20°.
        let tol = if az == 0.0 || az == 180.0 { 1e-5 } else { 0.01 };
        assert!(err < tol, "az {az}: {err} m");
        // Across the antimeridian the longitude stays in (−180, 180].
        assert!(q.lon_deg() > -180.0 && q.lon_deg() <= 180.0);
    }
}

#[test]
fn poles_are_clear_errors() {
    let e = Ellipsoid::WGS84;
    let near = 89.999f64.to_radians();
    assert!(matches!(
        e.rho2_rad_per_m(near),
        Err(GeoError::NearPole { .. })
    ));
    assert!(matches!(
        e.ne_to_dlatlon(near, 1.0, 1.0),
        Err(GeoError::NearPole { .. })
    ));
    assert!(e.ne_to_dlatlon(f64::NAN, 1.0, 1.0).is_err());
    assert!(e
        .offset(GeoPoint::from_degrees(89.98, 0.0), 5000.0, 0.0)
        .is_err());
    let msg = e.rho2_rad_per_m(near).unwrap_err().to_string();
    assert!(msg.contains("pole"), "{msg}");
}

#[test]
fn local_approximation_error_is_bounded_over_10_km() {
    // The local tangent approximation used for baselines and NED output
    // against the geodesic: below 5 cm over 10 km at any latitude to ±80°.
    let e = Ellipsoid::WGS84;
    let mut worst: f64 = 0.0;
    for lat in (-80..=80).step_by(10) {
        for az in (0..360).step_by(15) {
            let o = GeoPoint::from_degrees(lat as f64, 179.95);
            let p = e.direct(o, az as f64, 10_000.0);
            let (n, en) = e.local_ne_m(o, p).unwrap();
            let err = (n.hypot(en) - 10_000.0).abs();
            worst = worst.max(err);
        }
    }
    assert!(worst < 0.05, "worst {worst} m");
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(256))]

    #[test]
    fn ne_latlon_round_trip(lat in -85.0f64..85.0, dn in -2000.0f64..2000.0, de in -2000.0f64..2000.0) {
        let e = Ellipsoid::WGS84;
        let phi = lat.to_radians();
        let (dlat, dlon) = e.ne_to_dlatlon(phi, dn, de).unwrap();
        let (n2, e2) = e.dlatlon_to_ne(phi, dlat, dlon).unwrap();
        prop_assert!((n2 - dn).abs() < 1e-6 && (e2 - de).abs() < 1e-6);
    }

    #[test]
    fn offset_then_local_ne_round_trip(lat in -80.0f64..80.0, lon in -180.0f64..180.0,
                                       dn in -5000.0f64..5000.0, de in -5000.0f64..5000.0) {
        let e = Ellipsoid::WGS84;
        let o = GeoPoint::from_degrees(lat, lon);
        let p = e.offset(o, dn, de).unwrap();
        let (n, en) = e.local_ne_m(o, p).unwrap();
        prop_assert!((n - dn).abs() < 1e-4 && (en - de).abs() < 1e-4);
        prop_assert!(p.lon_deg() > -180.0 && p.lon_deg() <= 180.0);
    }

    #[test]
    fn velocity_magnitude_is_k_times_measured(h in 0.0f64..360.0, b in -10.0f64..10.0,
                                              k in 0.9f64..1.1, vf in -3.0f64..3.0, vs in -3.0f64..3.0) {
        let (vn, ve) = velocity_ne_m_s([vf, vs, 0.0], h.to_radians(), k, b.to_radians());
        prop_assert!((vn.hypot(ve) - k * vf.hypot(vs)).abs() < 1e-9);
        // 0/360 wrap: H and H+360 give the same velocity.
        let (vn2, ve2) = velocity_ne_m_s([vf, vs, 0.0], (h + 360.0).to_radians(), k, b.to_radians());
        prop_assert!((vn - vn2).abs() < 1e-9 && (ve - ve2).abs() < 1e-9);
    }

    #[test]
    fn identification_recovers_any_k_beta(k in 0.9f64..1.1, beta in -20.0f64..20.0, head in 0.0f64..360.0) {
        // A noise-free 1 km baseline at any heading.
        let h = head.to_radians();
        let b = beta.to_radians();
        let vm = [b.cos() / k, -b.sin() / k, 0.0];
        let (vn, ve) = velocity_ne_m_s(vm, h, k, b);
        let (u1, u2) = reckon::nav::dr::regressors_u(vm, h);
        let bl = Baseline {
            kind: BaselineKind::Dive,
            start_time_us: 0,
            end_time_us: 1,
            u_ne_m: [u2 * 1000.0, u1 * 1000.0],
            u_basis_ne_m: [[0.0; 2]; 4],
            lever_ne_m: [0.0; 2],
            gps_ne_m: [vn * 1000.0, ve * 1000.0],
            sigma_m: 3.0,
        };
        let est = identify(&[bl], SolveOptions::default()).unwrap();
        prop_assert!((est.k - k).abs() < 1e-9);
        prop_assert!((est.beta_rad - b).abs() < 1e-9);
    }
}

/// The embedded reference values are exactly what GeographicLib computes:
/// re-run the generator script (needs the test venv's `geographiclib`).
#[test]
fn embedded_reference_values_match_geographiclib_script() {
    let manifest = env!("CARGO_MANIFEST_DIR");
    let python = common::python::python();
    let out = std::process::Command::new(&python)
        .arg(format!("{manifest}/tests/python/geodesy_reference.py"))
        .output()
        .unwrap_or_else(|e| {
            panic!(
                "cannot run {} (run scripts/test.sh to create the venv): {e}",
                python.display()
            )
        });
    assert!(
        out.status.success(),
        "geodesy_reference.py failed (geographiclib installed?): {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = String::from_utf8(out.stdout).unwrap();
    let rows: Vec<Vec<f64>> = text
        .lines()
        .filter(|l| l.starts_with('('))
        .map(|l| {
            l.trim_matches(|c| c == '(' || c == ')' || c == ',')
                .split(',')
                .map(|x| x.trim().parse::<f64>().unwrap())
                .collect()
        })
        .collect();
    let embedded: Vec<Vec<f64>> = RADII
        .iter()
        .map(|r| vec![r.0, r.1, r.2])
        .chain(DISTANCES.iter().map(|r| vec![r.0, r.1, r.2, r.3, r.4]))
        .chain(DIRECT.iter().map(|r| vec![r.0, r.1, r.2, r.3, r.4, r.5]))
        .collect();
    assert_eq!(rows.len(), embedded.len());
    for (a, b) in rows.iter().zip(&embedded) {
        assert_eq!(a.len(), b.len());
        for (x, y) in a.iter().zip(b) {
            assert!((x - y).abs() < 1e-6, "{a:?} vs {b:?}");
        }
    }
}
