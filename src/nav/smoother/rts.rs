//! The shared Rauch–Tung–Striebel machinery of (b), generic in the state's
//! size `N`: the forward pass, the end-fix closure with its χ² gate, the
//! backward pass and the smoothed track, for either heading model.
//!
//! The state is the position error e (2) and the calibration errors θ
//! (N − 2). Every step's transition is F = [[I, G], [0, I]] and only e
//! takes process noise, so two facts make the pass O(N) per point instead
//! of O(N³):
//!
//! * the forward covariance changes only in its first two rows (and
//!   columns): θ's block stays the prior's, so each point keeps just those
//!   two rows;
//! * the only measurement is the end fix (H = [I 0]), so the RTS gains
//!   telescope: smoothing point i is conditioning it on the end point,
//!   x̂ᵢ = xᵢ + Cov(xᵢ, x_end) Hᵀ S⁻¹ ν and P̂ᵢ = Pᵢ − Cov(xᵢ, x_end) Hᵀ
//!   S⁻¹ H Cov(xᵢ, x_end)ᵀ, with Cov(xᵢ, x_end) = Pᵢ (I + E Σⱼ≥ᵢ Gⱼ)ᵀ.
//!   No N×N matrix is inverted; the test below checks the result against
//!   the textbook recursion.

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
/// `p0`), point i ≥ 1 ends step i−1. Per point, the predicted position
/// error and the first two rows of its covariance; θ's part of the state
/// is the prior's at every point. `N` is the state's size.
struct Forward<const N: usize> {
    e_pred: Vec<Vector2<f64>>,
    p_top: Vec<SMatrix<f64, 2, N>>,
    x0: SVector<f64, N>,
    p0: SMatrix<f64, N, N>,
    /// The last point's full predicted state and covariance.
    x_last: SVector<f64, N>,
    p_last: SMatrix<f64, N, N>,
}

/// Predict through every step, `q_m2[i]` the variance per axis step i
/// adds to the position error. `g_rows` are each step's first two rows of
/// F − I: how the calibration errors move the position error (Gᵢ in the
/// columns after the position's, zeros in the first two).
fn forward_pass<const N: usize>(
    q_m2: &[f64],
    g_rows: &[SMatrix<f64, 2, N>],
    x0: SVector<f64, N>,
    p0: SMatrix<f64, N, N>,
) -> Forward<N> {
    let n = q_m2.len() + 1;
    let (mut e_pred, mut p_top) = (Vec::with_capacity(n), Vec::with_capacity(n));
    let (mut x, mut p) = (x0, p0);
    e_pred.push(x.fixed_rows::<2>(0).into_owned());
    p_top.push(p.fixed_rows::<2>(0).into_owned());
    for (g, q) in g_rows.iter().zip(q_m2) {
        // e ← e + G θ; P ← F P Fᵀ + Q, of which only the first two rows
        // and columns change: with W = G P, rows ← rows + W, then the
        // 2×2 corner also takes Wᵀ's corner, W Gᵀ and Q.
        let dx = g * x;
        let w = g * p;
        let corner = w.fixed_columns::<2>(0).transpose() + w * g.transpose();
        let mut rows = p.fixed_rows::<2>(0) + w;
        let mut c = rows.fixed_columns_mut::<2>(0);
        c += corner;
        c[(0, 0)] += q;
        c[(1, 1)] += q;
        let off = 0.5 * (c[(0, 1)] + c[(1, 0)]);
        (c[(0, 1)], c[(1, 0)]) = (off, off);
        p.fixed_rows_mut::<2>(0).copy_from(&rows);
        p.fixed_columns_mut::<2>(0).copy_from(&rows.transpose());
        let mut e = x.fixed_rows_mut::<2>(0);
        e += dx;
        e_pred.push(x.fixed_rows::<2>(0).into_owned());
        p_top.push(rows);
    }
    Forward {
        e_pred,
        p_top,
        x0,
        p0,
        x_last: x,
        p_last: p,
    }
}

/// The end fix as a measurement of the last point's position error.
struct Closure {
    /// S⁻¹ ν: the innovation weighted by its inverse covariance.
    s_inv_nu: Vector2<f64>,
    s_inv: Matrix2<f64>,
    chi2: f64,
    residual_closure_m: f64,
    closure_m: f64,
}

/// Test the end fix against the last prediction: z = e_N + v, `z` the fix
/// minus the dead reckoning about `a_new`; gated by χ² (`closure_m`, the
/// real-time track's closure, is reported with a refusal).
fn close<const N: usize>(
    fw: &Forward<N>,
    z: Vector2<f64>,
    sigma_end: f64,
    closure_m: f64,
    cfg: &SmootherConfig,
) -> Result<Closure, SmoothRefusal> {
    let s_mat = fw.p_last.fixed_view::<2, 2>(0, 0).into_owned()
        + Matrix2::identity() * (sigma_end * sigma_end);
    let s_inv = s_mat
        .try_inverse()
        .ok_or_else(|| SmoothRefusal::Numerical("singular closure covariance".into()))?;
    let nu = z - fw.x_last.fixed_rows::<2>(0).into_owned();
    let s_inv_nu = s_inv * nu;
    let chi2 = nu.dot(&s_inv_nu);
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
    Ok(Closure {
        s_inv_nu,
        s_inv,
        chi2,
        residual_closure_m: z.norm(),
        closure_m,
    })
}

/// One point of the smoothed pass: the smoothed position error (N, E),
/// its per-axis σ and the forward (unsmoothed) σ.
#[derive(Debug, Clone, Copy)]
struct SmoothedError {
    e_ne_m: Vector2<f64>,
    sigma_m: f64,
    forward_sigma_m: f64,
}

/// Half the trace of a position covariance: the per-axis σ².
fn half_trace(p: &Matrix2<f64>) -> f64 {
    0.5 * (p[(0, 0)] + p[(1, 1)])
}

/// Backward pass: every point conditioned on the end fix through its
/// covariance with the end point (the module's note), and the full
/// smoothed state and covariance at the start.
fn rts_backward<const N: usize>(
    fw: &Forward<N>,
    g_rows: &[SMatrix<f64, 2, N>],
    c: &Closure,
) -> (Vec<SmoothedError>, SVector<f64, N>, SMatrix<f64, N, N>) {
    let n = fw.e_pred.len();
    let mut out = Vec::with_capacity(n);
    // Σⱼ≥ᵢ Gⱼ, the transition from point i to the end being I + E·sum.
    let mut g_sum = SMatrix::<f64, 2, N>::zeros();
    for i in (0..n).rev() {
        if i < n - 1 {
            g_sum += g_rows[i];
        }
        let top = &fw.p_top[i];
        let a = top.fixed_columns::<2>(0).into_owned();
        // Cov(eᵢ, e_end) = Aᵢ + (Pᵢ's first rows)·sumᵀ.
        let u = a + top * g_sum.transpose();
        let e_ne_m = fw.e_pred[i] + u * c.s_inv_nu;
        let p_s = a - u * c.s_inv * u.transpose();
        out.push(SmoothedError {
            e_ne_m,
            sigma_m: half_trace(&p_s).max(0.0).sqrt(),
            forward_sigma_m: half_trace(&a).max(0.0).sqrt(),
        });
    }
    out.reverse();
    // Cov(x₀, e_end) = P₀ (Hᵀ + sumᵀ).
    let cross = fw.p0.fixed_columns::<2>(0).into_owned() + fw.p0 * g_sum.transpose();
    let x0_s = fw.x0 + cross * c.s_inv_nu;
    let p0_s = fw.p0 - cross * c.s_inv * cross.transpose();
    (out, x0_s, p0_s)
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
fn smoothed_points(
    rec: &DiveRecord,
    steps: &[Step],
    errors: &[SmoothedError],
    (dr, rt): (&[Vector2<f64>], &[Vector2<f64>]),
    origin: GeoPoint,
    ell: Ellipsoid,
) -> Result<(Vec<SmoothedPoint>, f64), SmoothRefusal> {
    let n = errors.len();
    let mut points: Vec<SmoothedPoint> = Vec::with_capacity(n);
    let mut max_correction_m: f64 = 0.0;
    for (i, err) in errors.iter().enumerate() {
        let t = if i == 0 {
            rec.start_fix.time_us
        } else {
            steps[i - 1].time_us
        };
        let sm = dr[i] + err.e_ne_m;
        let correction_m = (sm - rt[i]).norm();
        let sigma_m = err.sigma_m;
        let geo = ell
            .offset(origin, sm[0], sm[1])
            .map_err(|e| SmoothRefusal::Numerical(e.to_string()))?;
        if !(sm.iter().all(|v| v.is_finite()) && sigma_m.is_finite()) {
            return Err(SmoothRefusal::Numerical("smoothed track not finite".into()));
        }
        max_correction_m = max_correction_m.max(correction_m);
        let forward_sigma_m = err.forward_sigma_m;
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
    closure: Closure,
    /// The smoothed state and covariance at the start (θ is constant
    /// through the dive: this is the smoothed calibration error).
    pub(super) x0_s: SVector<f64, N>,
    pub(super) p0_s: SMatrix<f64, N, N>,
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
    let q_m2: Vec<f64> = d
        .steps
        .iter()
        .zip(step_len)
        .map(|(s, len)| s.q_fixed_m2 + q_d * len)
        .collect();
    let fw = forward_pass(&q_m2, g_rows, x0, p0);
    let (dr_end, rt_end) = (dr[dr.len() - 1], rt[rt.len() - 1]);
    let [zn, ze] = d.z_ne;
    let z = Vector2::new(zn - dr_end[0], ze - dr_end[1]);
    let closure_m = (zn - rt_end[0]).hypot(ze - rt_end[1]);
    let closure = close(&fw, z, d.sigma_end, closure_m, cfg)?;
    let (errors, x0_s, p0_s) = rts_backward(&fw, g_rows, &closure);
    let (points, max_correction_m) =
        smoothed_points(d.rec, &d.steps, &errors, (dr, rt), d.origin, cfg.ellipsoid)?;
    Ok(Pass {
        closure,
        x0_s,
        p0_s,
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
    use super::*;
    use crate::nav::smoother::test_dives::*;
    use crate::nav::smoother::*;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    /// The smoothed states and covariances, and the predicted covariances.
    type Textbook<const N: usize> = (
        Vec<SVector<f64, N>>,
        Vec<SMatrix<f64, N, N>>,
        Vec<SMatrix<f64, N, N>>,
    );

    /// The textbook recursion (full N×N covariances, an inverse per
    /// point), for the structured pass to be checked against.
    fn textbook<const N: usize>(
        q_m2: &[f64],
        g_rows: &[SMatrix<f64, 2, N>],
        (x0, p0): (SVector<f64, N>, SMatrix<f64, N, N>),
        z: Vector2<f64>,
        sigma_end: f64,
    ) -> Textbook<N> {
        let (mut x, mut p) = (x0, p0);
        let (mut xp, mut pp, mut fs) = (vec![x], vec![p], Vec::new());
        for (g, q) in g_rows.iter().zip(q_m2) {
            let mut f = SMatrix::<f64, N, N>::identity();
            let mut top = f.fixed_view_mut::<2, N>(0, 0);
            top += g;
            x = f * x;
            p = f * p * f.transpose();
            p[(0, 0)] += q;
            p[(1, 1)] += q;
            fs.push(f);
            xp.push(x);
            pp.push(p);
        }
        let n = xp.len();
        let h_t = pp[n - 1].fixed_view::<N, 2>(0, 0).into_owned();
        let s_mat = pp[n - 1].fixed_view::<2, 2>(0, 0) + Matrix2::identity() * sigma_end.powi(2);
        let gain = h_t * s_mat.try_inverse().unwrap();
        let nu = z - xp[n - 1].fixed_rows::<2>(0);
        let (mut xs, mut ps) = (xp.clone(), pp.clone());
        xs[n - 1] = xp[n - 1] + gain * nu;
        ps[n - 1] = pp[n - 1] - gain * h_t.transpose();
        for i in (0..n - 1).rev() {
            let c = pp[i] * fs[i].transpose() * pp[i + 1].try_inverse().unwrap();
            xs[i] = xp[i] + c * (xs[i + 1] - xp[i + 1]);
            ps[i] = pp[i] + c * (ps[i + 1] - pp[i + 1]) * c.transpose();
        }
        (xs, ps, pp)
    }

    /// A random problem: steps that move the position error by random G,
    /// a correlated prior, an end fix a couple of σ off.
    fn structured_equals_textbook<const N: usize>(seed: u64, steps: usize) {
        use rand::Rng;
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let mut g_rows = Vec::new();
        let mut q_m2 = Vec::new();
        for _ in 0..steps {
            let mut g = SMatrix::<f64, 2, N>::zeros();
            for r in 0..2 {
                for c in 2..N {
                    g[(r, c)] = rng.gen_range(-0.5..0.5);
                }
            }
            g_rows.push(g);
            q_m2.push(rng.gen_range(0.0..0.02));
        }
        let l = SMatrix::<f64, N, N>::from_fn(|_, _| rng.gen_range(-0.1..0.1));
        let p0 = l * l.transpose() + SMatrix::<f64, N, N>::identity() * 1e-3;
        let x0 = SVector::<f64, N>::from_fn(|_, _| rng.gen_range(-0.01..0.01));
        let fw = forward_pass(&q_m2, &g_rows, x0, p0);
        let sigma_end = 1.5;
        let spread = (0.5 * fw.p_last.fixed_view::<2, 2>(0, 0).trace()).sqrt() + sigma_end;
        let z = fw.x_last.fixed_rows::<2>(0) + Vector2::new(spread, -0.5 * spread);
        let c = close(&fw, z, sigma_end, 0.0, &SmootherConfig::default()).unwrap();
        let (errors, x0_s, p0_s) = rts_backward(&fw, &g_rows, &c);
        let (xs, ps, pp) = textbook(&q_m2, &g_rows, (x0, p0), z, sigma_end);
        let close_to = |a: f64, b: f64, what: &str| {
            assert!(
                (a - b).abs() <= 1e-9 * (1.0 + b.abs()),
                "{what}: {a} vs {b}"
            );
        };
        assert_eq!(errors.len(), steps + 1);
        for (i, e) in errors.iter().enumerate() {
            close_to(e.e_ne_m[0], xs[i][0], "north");
            close_to(e.e_ne_m[1], xs[i][1], "east");
            let sig = (0.5 * (ps[i][(0, 0)] + ps[i][(1, 1)])).sqrt();
            close_to(e.sigma_m, sig, "σ");
            let fsig = (0.5 * (pp[i][(0, 0)] + pp[i][(1, 1)])).sqrt();
            close_to(e.forward_sigma_m, fsig, "forward σ");
        }
        for r in 0..N {
            close_to(x0_s[r], xs[0][r], "start state");
            for k in 0..N {
                close_to(p0_s[(r, k)], ps[0][(r, k)], "start covariance");
            }
        }
        // Smoothing pulled the track towards the fix: not a vacuous check.
        assert!((errors[steps].e_ne_m - fw.e_pred[steps]).norm() > 0.1 * spread);
    }

    #[test]
    fn the_structured_pass_equals_the_textbook_rts_recursion() {
        structured_equals_textbook::<4>(1, 300);
        structured_equals_textbook::<12>(2, 300);
        structured_equals_textbook::<12>(3, 7);
    }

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
