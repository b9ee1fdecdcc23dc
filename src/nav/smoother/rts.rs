//! The shared Rauch–Tung–Striebel machinery of (b), generic in the state's
//! size `N`: the forward pass, the end-fix closure with its χ² gate, the
//! backward pass and the smoothed track, for either heading model.

use super::integrate::Step;
use super::{
    ClosedBy, Dive, DiveRecord, SmoothRefusal, SmoothedDive, SmoothedPoint, SmootherConfig,
};
use crate::geo::{Ellipsoid, GeoPoint};
use crate::nav::deviation::DeviationModel;
use nalgebra::{Matrix2, SMatrix, SVector, Vector2};

/// The latest sample at or before `t` of a time-sorted series.
fn latest_at<T: Copy>(v: &[T], t: u64, time: impl Fn(&T) -> u64) -> Option<T> {
    let i = v.partition_point(|x| time(x) <= t);
    i.checked_sub(1).map(|i| v[i])
}

/// (b) The forward pass's predictions: point 0 is the start fix (`x0`,
/// `p0`), point i ≥ 1 ends step i−1; with each step's transition F.
/// `N` is the state's size: 2 position errors and the calibration errors.
struct Forward<const N: usize> {
    x_pred: Vec<SVector<f64, N>>,
    p_pred: Vec<SMatrix<f64, N, N>>,
    fs: Vec<SMatrix<f64, N, N>>,
}

/// Predict through every step; the random walk adds `q_d` per metre of
/// `step_len` on top of each step's fixed variance. `g_rows` are each
/// step's first two rows of F − I: how the calibration errors move the
/// position error (G_i in the columns after the position's).
fn forward_pass<const N: usize>(
    steps: &[Step],
    g_rows: &[SMatrix<f64, 2, N>],
    step_len: &[f64],
    q_d: f64,
    x0: SVector<f64, N>,
    p0: SMatrix<f64, N, N>,
) -> Forward<N> {
    let n = steps.len() + 1;
    let mut fw = Forward {
        x_pred: Vec::with_capacity(n),
        p_pred: Vec::with_capacity(n),
        fs: Vec::with_capacity(steps.len()),
    };
    let (mut x, mut p) = (x0, p0);
    fw.x_pred.push(x);
    fw.p_pred.push(p);
    for ((s, g), len) in steps.iter().zip(g_rows).zip(step_len) {
        let mut f = SMatrix::<f64, N, N>::identity();
        let mut top = f.fixed_view_mut::<2, N>(0, 0);
        top += g;
        let q = s.q_fixed_m2 + q_d * len;
        x = f * x;
        p = f * p * f.transpose();
        p[(0, 0)] += q;
        p[(1, 1)] += q;
        fw.fs.push(f);
        fw.x_pred.push(x);
        fw.p_pred.push(p);
    }
    fw
}

/// The end fix as a measurement of the last point's position error.
struct Closure<const N: usize> {
    x_upd: SVector<f64, N>,
    p_upd: SMatrix<f64, N, N>,
    chi2: f64,
    residual_closure_m: f64,
    closure_m: f64,
}

/// Update the last prediction with the end fix: z = e_N + v, `z` the fix
/// minus the dead reckoning about `a_new`; gated by χ² (`closure_m`, the
/// real-time track's closure, is reported with a refusal).
fn close<const N: usize>(
    fw: &Forward<N>,
    z: Vector2<f64>,
    sigma_end: f64,
    closure_m: f64,
    cfg: &SmootherConfig,
) -> Result<Closure<N>, SmoothRefusal> {
    let n = fw.x_pred.len();
    let p_end = fw.p_pred[n - 1];
    let s_mat =
        p_end.fixed_view::<2, 2>(0, 0).into_owned() + Matrix2::identity() * (sigma_end * sigma_end);
    let s_inv = s_mat
        .try_inverse()
        .ok_or_else(|| SmoothRefusal::Numerical("singular closure covariance".into()))?;
    let nu = z - fw.x_pred[n - 1].fixed_rows::<2>(0).into_owned();
    let chi2 = (nu.transpose() * s_inv * nu)[(0, 0)];
    if !chi2.is_finite() {
        return Err(SmoothRefusal::Numerical("closure χ² not finite".into()));
    }
    if chi2 > cfg.closure_gate_chi2 {
        return Err(SmoothRefusal::InconsistentClosure {
            closure_m,
            sigma_m: (0.5 * s_mat.trace()).sqrt(),
            chi2,
            gate: cfg.closure_gate_chi2,
        });
    }
    let h_t = p_end.fixed_view::<N, 2>(0, 0).into_owned(); // P·Hᵀ
    let gain = h_t * s_inv;
    Ok(Closure {
        x_upd: fw.x_pred[n - 1] + gain * nu,
        p_upd: p_end - gain * h_t.transpose(),
        chi2,
        residual_closure_m: z.norm(),
        closure_m,
    })
}

/// The smoothed states and covariances, one per point.
type SmoothedStates<const N: usize> = (Vec<SVector<f64, N>>, Vec<SMatrix<f64, N, N>>);

/// Backward (RTS) pass from the updated last point. Filtered = predicted
/// before the end.
fn rts_backward<const N: usize>(
    fw: &Forward<N>,
    c: &Closure<N>,
) -> Result<SmoothedStates<N>, SmoothRefusal> {
    let n = fw.x_pred.len();
    let mut xs = vec![SVector::<f64, N>::zeros(); n];
    let mut ps = vec![SMatrix::<f64, N, N>::zeros(); n];
    xs[n - 1] = c.x_upd;
    ps[n - 1] = c.p_upd;
    for i in (0..n - 1).rev() {
        let f = &fw.fs[i];
        let pp_inv = fw.p_pred[i + 1]
            .try_inverse()
            .ok_or_else(|| SmoothRefusal::Numerical("singular predicted covariance".into()))?;
        let g = fw.p_pred[i] * f.transpose() * pp_inv;
        xs[i] = fw.x_pred[i] + g * (xs[i + 1] - fw.x_pred[i + 1]);
        ps[i] = fw.p_pred[i] + g * (ps[i + 1] - fw.p_pred[i + 1]) * g.transpose();
    }
    Ok((xs, ps))
}

/// The dead reckoning at every point (the start fix, then each step's
/// end), (N, E) from the start fix, with the calibration `at(step)` gives.
pub(super) fn track(steps: &[Step], at: impl Fn(&Step) -> Vector2<f64>) -> Vec<Vector2<f64>> {
    std::iter::once(Vector2::zeros())
        .chain(steps.iter().map(at))
        .collect()
}

/// The smoothed track: each point's re-integrated dead reckoning `dr`
/// corrected by the smoothed error, on the ellipsoid from `origin`, with
/// its correction from the real-time track `rt` (the calibration in use
/// during the dive); and the largest correction.
#[allow(clippy::too_many_arguments)] // the pieces of one dive, named
fn smoothed_points<const N: usize>(
    rec: &DiveRecord,
    steps: &[Step],
    xs: &[SVector<f64, N>],
    ps: &[SMatrix<f64, N, N>],
    p_pred: &[SMatrix<f64, N, N>],
    dr: &[Vector2<f64>],
    rt: &[Vector2<f64>],
    origin: GeoPoint,
    ell: Ellipsoid,
) -> Result<(Vec<SmoothedPoint>, f64), SmoothRefusal> {
    let n = xs.len();
    let mut points: Vec<SmoothedPoint> = Vec::with_capacity(n);
    let mut max_correction_m: f64 = 0.0;
    for i in 0..n {
        let t = if i == 0 {
            rec.start_fix.time_us
        } else {
            steps[i - 1].time_us
        };
        let sm = Vector2::new(dr[i][0] + xs[i][0], dr[i][1] + xs[i][1]);
        let correction_m = (sm - rt[i]).norm();
        let sigma_m = (0.5 * (ps[i][(0, 0)] + ps[i][(1, 1)])).max(0.0).sqrt();
        let geo = ell
            .offset(origin, sm[0], sm[1])
            .map_err(|e| SmoothRefusal::Numerical(e.to_string()))?;
        if !(sm.iter().all(|v| v.is_finite()) && sigma_m.is_finite()) {
            return Err(SmoothRefusal::Numerical("smoothed track not finite".into()));
        }
        max_correction_m = max_correction_m.max(correction_m);
        let forward_sigma_m = (0.5 * (p_pred[i][(0, 0)] + p_pred[i][(1, 1)]))
            .max(0.0)
            .sqrt();
        let (velocity_ne_m_s, step_m) = match points.last() {
            Some(prev) if t > prev.time_us => {
                let (dn, de) = (sm[0] - prev.north_m, sm[1] - prev.east_m);
                let dt_s = (t - prev.time_us) as f64 * 1e-6;
                ([dn / dt_s, de / dt_s], dn.hypot(de))
            }
            _ => ([0.0; 2], 0.0),
        };
        points.push(SmoothedPoint {
            time_us: t,
            lat_deg: geo.lat_deg(),
            lon_deg: geo.lon_deg(),
            north_m: sm[0],
            east_m: sm[1],
            sigma_m,
            correction_m,
            forward_sigma_m,
            velocity_ne_m_s,
            heading_deg: if i == 0 {
                rec.start_heading_deg
            } else {
                steps[i - 1].heading_deg
            },
            depth_m: latest_at(&rec.depth, t, |d| d.time_us).map(|d| d.depth_m),
            bottom_lock: i == 0 || !(steps[i - 1].held || steps[i - 1].bridged),
            distance_m: points.last().map_or(0.0, |p| p.distance_m) + step_m,
        });
    }
    if let [first, second, ..] = points.as_mut_slice() {
        first.velocity_ne_m_s = second.velocity_ne_m_s;
    }
    Ok((points, max_correction_m))
}

/// The forward pass closed by the end fix and smoothed backwards.
pub(super) struct Pass<const N: usize> {
    closure: Closure<N>,
    pub(super) xs: Vec<SVector<f64, N>>,
    pub(super) ps: Vec<SMatrix<f64, N, N>>,
    points: Vec<SmoothedPoint>,
    max_correction_m: f64,
    distance_m: f64,
}

/// (b) for either heading model: the random walk from each step's length
/// (`step_len`; `g_rows` how the calibration errors act on the step), the
/// forward pass from the prior, the closure against the re-integrated
/// track `dr`, the RTS pass and the smoothed points (`rt` the real-time
/// track).
pub(super) fn smooth_pass<const N: usize>(
    d: &Dive,
    cfg: &SmootherConfig,
    (g_rows, step_len): (&[SMatrix<f64, 2, N>], &[f64]),
    (x0, p0): (SVector<f64, N>, SMatrix<f64, N, N>),
    (dr, rt): (&[Vector2<f64>], &[Vector2<f64>]),
) -> Result<Pass<N>, SmoothRefusal> {
    // The random-walk density q_d = f²·D.
    let distance_m: f64 = step_len.iter().sum();
    let q_d = cfg.unmodelled_error_fraction.powi(2) * distance_m;
    let fw = forward_pass(&d.steps, g_rows, step_len, q_d, x0, p0);
    let (dr_end, rt_end) = (dr[dr.len() - 1], rt[rt.len() - 1]);
    let [zn, ze] = d.z_ne;
    let z = Vector2::new(zn - dr_end[0], ze - dr_end[1]);
    let closure_m = (zn - rt_end[0]).hypot(ze - rt_end[1]);
    let closure = close(&fw, z, d.sigma_end, closure_m, cfg)?;
    let (xs, ps) = rts_backward(&fw, &closure)?;
    let (points, max_correction_m) = smoothed_points(
        d.rec,
        &d.steps,
        &xs,
        &ps,
        &fw.p_pred,
        dr,
        rt,
        d.origin,
        cfg.ellipsoid,
    )?;
    Ok(Pass {
        closure,
        xs,
        ps,
        points,
        max_correction_m,
        distance_m,
    })
}

/// The result from a pass and the smoothed calibration `a_s` (the
/// constant term for a deviation model) with its covariance.
pub(super) fn smoothed_dive<const N: usize>(
    d: &Dive,
    pass: Pass<N>,
    a_s: Vector2<f64>,
    cov_s: Matrix2<f64>,
    recalibrated: bool,
    deviation: Option<DeviationModel>,
) -> Result<SmoothedDive, SmoothRefusal> {
    let (k, beta_rad, k_sigma, beta_sigma_rad) =
        crate::nav::calib::to_k_beta(a_s, cov_s, crate::nav::calib::Interpretation::Exact)
            .ok_or_else(|| SmoothRefusal::Numerical("smoothed calibration not finite".into()))?;
    Ok(SmoothedDive {
        points: pass.points,
        closure_m: pass.closure.closure_m,
        residual_closure_m: pass.closure.residual_closure_m,
        closure_chi2: pass.closure.chi2,
        max_correction_m: pass.max_correction_m,
        k,
        beta_deg: beta_rad.to_degrees(),
        k_sigma,
        beta_sigma_deg: beta_sigma_rad.to_degrees(),
        recalibrated,
        distance_m: pass.distance_m,
        closed_by: ClosedBy {
            start: d.rec.start_fix,
            end: d.end,
        },
        deviation,
    })
}

#[cfg(test)]
mod tests {
    use crate::nav::smoother::test_dives::*;
    use crate::nav::smoother::*;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    #[test]
    fn sigma_covers_the_actual_error_on_at_least_90_percent_of_points() {
        let mut rng = ChaCha8Rng::seed_from_u64(99);
        let (mut inside95, mut inside1, mut total) = (0usize, 0usize, 0usize);
        for seed in 0..60 {
            let (cal, bs) = earlier_calibration(&mut rng);
            let mut g = generate(100 + seed, cal);
            g.rec.earlier_baselines = bs;
            let s = smooth(&g.rec, &SmootherConfig::default()).unwrap();
            for (r, sig, en) in errors(&g, &s).into_iter().step_by(25) {
                total += 1;
                // 2.45 σ is the 95 % circle of a per-axis σ.
                if r <= 2.45 * sig {
                    inside95 += 1;
                }
                if en <= sig {
                    inside1 += 1;
                }
            }
        }
        let f95 = inside95 as f64 / total as f64;
        let f1 = inside1 as f64 / total as f64;
        assert!(f95 >= 0.90, "2.45σ circle covers {f95:.3}");
        // Honest, not merely huge: the per-axis 1σ covers about 68 %.
        eprintln!("coverage: 2.45σ circle {f95:.3}, per-axis 1σ {f1:.3}");
        assert!((0.55..=0.85).contains(&f1), "per-axis 1σ covers {f1:.3}");
    }

    #[test]
    fn a_glitched_resurfacing_fix_is_refused_with_the_reason() {
        let mut rng = ChaCha8Rng::seed_from_u64(6);
        let (cal, bs) = earlier_calibration(&mut rng);
        let mut g = generate(8, cal);
        g.rec.earlier_baselines = bs;
        assert!(smooth(&g.rec, &SmootherConfig::default()).is_ok());
        let mut end = g.rec.end_fix.unwrap();
        let p = Ellipsoid::WGS84
            .offset(
                GeoPoint::from_degrees(end.lat_deg, end.lon_deg),
                60.0,
                -40.0,
            )
            .unwrap();
        (end.lat_deg, end.lon_deg) = (p.lat_deg(), p.lon_deg());
        g.rec.end_fix = Some(end);
        match smooth(&g.rec, &SmootherConfig::default()) {
            Err(SmoothRefusal::InconsistentClosure {
                closure_m, chi2, ..
            }) => {
                assert!(closure_m > 60.0 && chi2 > DEFAULT_CLOSURE_GATE_CHI2);
            }
            other => panic!("expected a refusal, got {other:?}"),
        }
    }
}
