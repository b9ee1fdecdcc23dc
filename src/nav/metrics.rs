//! Accuracy metrics: the paper's Table 1 measures (absolute error at the
//! farthest point and at the end, relative error = error / distance
//! travelled), error-versus-distance series, CEP50 and R95 over runs.

use crate::geo::{Ellipsoid, GeoPoint};
use serde::{Deserialize, Serialize};

/// One time-aligned pair of a dead-reckoned and a true (or reference) position.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrackPoint {
    pub time_us: u64,
    pub estimate: GeoPoint,
    pub truth: GeoPoint,
}

/// Error along a run.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ErrorPoint {
    pub time_us: u64,
    /// Distance travelled by the truth since the start (m).
    pub distance_m: f64,
    /// Horizontal error (m).
    pub error_m: f64,
}

/// The paper's terminal errors of one run.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct RunErrors {
    /// Distance travelled (m).
    pub distance_m: f64,
    /// Error at the end (m) and relative to distance travelled (fraction).
    pub end_error_m: f64,
    pub end_relative: f64,
    /// Error at the point farthest from the start (the paper's target point)
    /// and relative to the distance travelled up to it.
    pub farthest_error_m: f64,
    pub farthest_relative: f64,
    pub max_error_m: f64,
}

/// Error versus distance travelled (truth path length).
pub fn error_series(ell: &Ellipsoid, track: &[TrackPoint]) -> Vec<ErrorPoint> {
    let mut out = Vec::with_capacity(track.len());
    let mut dist = 0.0;
    for (i, p) in track.iter().enumerate() {
        if i > 0 {
            dist += ell.distance_m(track[i - 1].truth, p.truth);
        }
        out.push(ErrorPoint {
            time_us: p.time_us,
            distance_m: dist,
            error_m: ell.distance_m(p.estimate, p.truth),
        });
    }
    out
}

/// Terminal errors of a run; `None` for an empty track or zero distance.
pub fn run_errors(ell: &Ellipsoid, track: &[TrackPoint]) -> Option<RunErrors> {
    let series = error_series(ell, track);
    let last = series.last()?;
    if last.distance_m <= 0.0 {
        return None;
    }
    let start = track.first()?.truth;
    let (far_idx, _) = track
        .iter()
        .enumerate()
        .map(|(i, p)| (i, ell.distance_m(start, p.truth)))
        .fold((0, -1.0), |best, x| if x.1 > best.1 { x } else { best });
    let far = series[far_idx];
    Some(RunErrors {
        distance_m: last.distance_m,
        end_error_m: last.error_m,
        end_relative: last.error_m / last.distance_m,
        farthest_error_m: far.error_m,
        farthest_relative: if far.distance_m > 0.0 {
            far.error_m / far.distance_m
        } else {
            0.0
        },
        max_error_m: series.iter().map(|p| p.error_m).fold(0.0, f64::max),
    })
}

/// Empirical quantile (linear interpolation between order statistics).
pub fn quantile(values: &[f64], q: f64) -> Option<f64> {
    let mut v: Vec<f64> = values.iter().copied().filter(|x| x.is_finite()).collect();
    if v.is_empty() || !(0.0..=1.0).contains(&q) {
        return None;
    }
    v.sort_by(|a, b| a.total_cmp(b));
    let pos = q * (v.len() - 1) as f64;
    let lo = pos.floor() as usize;
    let hi = pos.ceil() as usize;
    Some(v[lo] + (v[hi] - v[lo]) * (pos - lo as f64))
}

/// Circular error probable: the median radial error.
pub fn cep50(radial_errors: &[f64]) -> Option<f64> {
    quantile(radial_errors, 0.5)
}

/// Radius containing 95 % of the radial errors.
pub fn r95(radial_errors: &[f64]) -> Option<f64> {
    quantile(radial_errors, 0.95)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quantiles() {
        let v: Vec<f64> = (1..=100).map(|x| x as f64).collect();
        assert!((cep50(&v).unwrap() - 50.5).abs() < 1e-9);
        assert!((r95(&v).unwrap() - 95.05).abs() < 1e-9);
        assert_eq!(cep50(&[]), None);
        assert_eq!(cep50(&[f64::NAN, 2.0]), Some(2.0));
    }

    #[test]
    fn out_and_back_scores_farthest_point_and_end() {
        let ell = Ellipsoid::WGS84;
        let o = GeoPoint::from_degrees(30.0, 114.0);
        let mut track = Vec::new();
        // 1 km east and back; the estimate drifts 1 m north per 100 m travelled.
        for i in 0..=200 {
            let d = if i <= 100 {
                i as f64 * 10.0
            } else {
                (200 - i) as f64 * 10.0
            };
            let truth = ell.offset(o, 0.0, d).unwrap();
            let est = ell.offset(truth, i as f64 * 0.1, 0.0).unwrap();
            track.push(TrackPoint {
                time_us: i * 1_000_000,
                estimate: est,
                truth,
            });
        }
        let e = run_errors(&ell, &track).unwrap();
        assert!((e.distance_m - 2000.0).abs() < 0.01);
        assert!((e.farthest_error_m - 10.0).abs() < 0.01);
        assert!((e.farthest_relative - 0.01).abs() < 1e-5);
        assert!((e.end_error_m - 20.0).abs() < 0.01);
        assert!((e.end_relative - 0.01).abs() < 1e-5);
    }
}
