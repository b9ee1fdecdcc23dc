//! Re-integration of a dive's resolved DVL samples ([`DvlAt`], heading
//! and attitude already taken at each time of validity by
//! `resolve::Resolver`), exactly as the navigator integrated them live:
//! the trapezoid between valid DVL velocities, the lever arm, the deviation
//! model's basis regressors, and gaps bridged through the heading bridge's
//! nodes (`nav::bridge`, kept in the record) or held.

use super::{DiveFix, DiveRecord, DvlAt, SmootherConfig};
use crate::nav::deviation::harmonic_basis;
use crate::nav::dr::{frd_to_ne, lever_arm_velocity_frd, regressors_u};

/// One integrated step of the dive (between consecutive valid DVL samples).
#[derive(Debug, Clone, Copy)]
pub(super) struct Step {
    pub(super) time_us: u64,
    /// Σ measured heading-rotated DVL displacement since the start (N, E).
    pub(super) u_ne: [f64; 2],
    /// This step's increment of `u_ne`.
    pub(super) du_ne: [f64; 2],
    /// Σ of the deviation model's regressors since the start: the DVL
    /// displacement weighted by cos H, sin H, cos 2H, sin 2H (N, E).
    pub(super) u_basis_ne: [[f64; 2]; 4],
    /// This step's increment of `u_basis_ne`.
    pub(super) du_basis_ne: [[f64; 2]; 4],
    /// Σ lever-arm displacement since the start (N, E).
    pub(super) lever_ne: [f64; 2],
    /// Process variance per axis of this step, without the distance term (m²).
    pub(super) q_fixed_m2: f64,
    /// Break: a gap too long to bridge (no displacement integrated).
    pub(super) held: bool,
    /// Ends at a bridge node (inside a gap, no DVL measurement here).
    pub(super) bridged: bool,
    /// The heading sensor's latest heading at the step's end (deg; NaN: none).
    pub(super) heading_deg: f64,
}

#[derive(Debug, Clone, Copy)]
struct ValidDvl {
    time_us: u64,
    u_ne: [f64; 2],
    lever_ne: [f64; 2],
    sigma_v: f64,
    /// cos H, sin H, cos 2H, sin 2H of the heading at the time of validity.
    basis: [f64; 4],
    heading_deg: f64,
}

impl ValidDvl {
    /// A levelled velocity with the heading at its time: the regressors,
    /// lever-arm part and deviation basis, as the navigator forms them (for
    /// a measured sample and for a bridge node alike).
    fn at(d: &DvlAt, sigma_v: f64, cfg: &SmootherConfig) -> Self {
        let v_lev = [d.v_level_fr_m_s[0], d.v_level_fr_m_s[1], 0.0];
        let (u1, u2) = regressors_u(v_lev, d.heading_rad);
        let (ln, le) = frd_to_ne(
            lever_arm_velocity_frd(cfg.dvl_lever_arm_frd_m, d.yaw_rate_rad_s),
            d.heading_rad,
        );
        ValidDvl {
            time_us: d.time_us,
            u_ne: [u2, u1],
            lever_ne: [-ln, -le],
            sigma_v,
            basis: harmonic_basis(d.heading_rad),
            heading_deg: d.heading_deg,
        }
    }
}

/// Re-integrate the dive: steps ending in (t_start, t_end].
pub(super) fn integrate(rec: &DiveRecord, end: &DiveFix, cfg: &SmootherConfig) -> Vec<Step> {
    let t0 = rec.start_fix.time_us;
    let mut steps = Vec::new();
    let mut prev: Option<ValidDvl> = None;
    let mut nodes = rec.bridge_nodes.as_slice();
    for d in &rec.dvl {
        let t = d.time_us;
        if t > end.time_us {
            break;
        }
        let c = ValidDvl::at(d, d.sigma_m_s, cfg);
        // The bridge's nodes of the gap ending here (strictly before t).
        let (gap_nodes, rest) = nodes.split_at(nodes.partition_point(|n| n.time_us < t));
        nodes = rest;
        if let Some(p) = prev.filter(|_| t > t0) {
            push_steps(&mut steps, gap_nodes, p, c, cfg);
        }
        prev = Some(c);
    }
    steps
}

/// The steps from valid sample `p` to valid `c`: one trapezoid; across a
/// gap longer than `dvl_max_gap_ms`, the trapezoids through the bridge's
/// nodes (`nav::bridge`, the navigator's rule), the gap's variance shared
/// among them by duration; past `bridge_max_s`, one held step.
fn push_steps(
    steps: &mut Vec<Step>,
    gap_nodes: &[DvlAt],
    p: ValidDvl,
    c: ValidDvl,
    cfg: &SmootherConfig,
) {
    let (u0, ub0, l0) = steps
        .last()
        .map_or(([0.0; 2], [[0.0; 2]; 4], [0.0; 2]), |s| {
            (s.u_ne, s.u_basis_ne, s.lever_ne)
        });
    let dt = (c.time_us - p.time_us) as f64 * 1e-6;
    if dt > cfg.bridge_max_s {
        steps.push(Step {
            time_us: c.time_us,
            u_ne: u0,
            du_ne: [0.0; 2],
            u_basis_ne: ub0,
            du_basis_ne: [[0.0; 2]; 4],
            lever_ne: l0,
            q_fixed_m2: (cfg.lost_lock_speed_m_s * dt).powi(2),
            held: true,
            bridged: false,
            heading_deg: c.heading_deg,
        });
        return;
    }
    let gap = dt * 1000.0 > cfg.dvl_max_gap_ms;
    let sv = 0.5 * (p.sigma_v + c.sigma_v);
    let mut q_gap = (sv * dt).powi(2);
    let nodes = if gap {
        q_gap += (cfg.bridge_sigma_m_s * dt).powi(2);
        gap_nodes
    } else {
        &[]
    };
    let n_nodes = nodes.len();
    let path = nodes
        .iter()
        .map(|n| ValidDvl::at(n, sv, cfg))
        .chain(std::iter::once(c));
    let (mut a, mut u, mut ub, mut l) = (p, u0, ub0, l0);
    for (i, b) in path.enumerate() {
        let dts = (b.time_us - a.time_us) as f64 * 1e-6;
        let du = [
            0.5 * (a.u_ne[0] + b.u_ne[0]) * dts,
            0.5 * (a.u_ne[1] + b.u_ne[1]) * dts,
        ];
        u = [u[0] + du[0], u[1] + du[1]];
        let dub = basis_trapezoid(&a, &b, dts);
        for (acc, d) in ub.iter_mut().zip(&dub) {
            acc[0] += d[0];
            acc[1] += d[1];
        }
        l[0] += 0.5 * (a.lever_ne[0] + b.lever_ne[0]) * dts;
        l[1] += 0.5 * (a.lever_ne[1] + b.lever_ne[1]) * dts;
        steps.push(Step {
            time_us: b.time_us,
            u_ne: u,
            du_ne: du,
            u_basis_ne: ub,
            du_basis_ne: dub,
            lever_ne: l,
            q_fixed_m2: q_gap * dts / dt,
            held: false,
            bridged: i < n_nodes,
            heading_deg: b.heading_deg,
        });
        a = b;
    }
}

/// The deviation model's regressors of one step, as the navigator
/// accumulates them: the trapezoid of f_j(H)·u between `p` and `c`.
fn basis_trapezoid(p: &ValidDvl, c: &ValidDvl, dt: f64) -> [[f64; 2]; 4] {
    let mut d = [[0.0; 2]; 4];
    for (j, dj) in d.iter_mut().enumerate() {
        for (x, dx) in dj.iter_mut().enumerate() {
            *dx = 0.5 * (p.basis[j] * p.u_ne[x] + c.basis[j] * c.u_ne[x]) * dt;
        }
    }
    d
}

#[cfg(test)]
mod tests {
    use crate::nav::smoother::test_dives::*;
    use crate::nav::smoother::*;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    #[test]
    fn a_gap_across_a_turn_is_bridged_along_the_heading_as_live() {
        // Given: an honestly calibrated dive, and the same dive with the DVL
        // losing lock for the 50 s around its first turn (30° → 100° at
        // 3°/s, at ~700 s).
        let mut rng = ChaCha8Rng::seed_from_u64(11);
        let (cal, bs) = earlier_calibration(&mut rng);
        let mut g = generate(11, cal);
        g.rec.earlier_baselines = bs;
        let full = smooth(&g.rec, &SmootherConfig::default()).unwrap();
        let t0 = g.rec.start_fix.time_us;
        let gap = (t0 + 690_000_000)..(t0 + 740_000_000);
        for d in g.rec.dvl.iter_mut().filter(|d| gap.contains(&d.time_us)) {
            d.valid = false;
        }
        // When: the gapped dive is smoothed with the heading bridge (the
        // default) and with the chord (`trapezoid`).
        let smooth = |bridge_model| {
            let cfg = SmootherConfig {
                bridge_model,
                ..SmootherConfig::default()
            };
            smooth(&g.rec, &cfg).unwrap()
        };
        let heading = smooth(BridgeModel::Heading);
        let chord = smooth(BridgeModel::Trapezoid);
        // Then: the heading bridge follows the turn, so the re-integrated
        // dive closes as it does without the gap (50 m of track, 70° of turn);
        // the chord cuts the turn and leaves metres more closure.
        let closure_shift_m = |s: &SmoothedDive| (s.closure_m - full.closure_m).abs();
        assert!(
            closure_shift_m(&heading) < 0.5,
            "{}",
            closure_shift_m(&heading)
        );
        assert!(closure_shift_m(&chord) > 2.0, "{}", closure_shift_m(&chord));
        // And the bridged points say so.
        let in_gap: Vec<&SmoothedPoint> = heading
            .points
            .iter()
            .filter(|p| gap.contains(&p.time_us))
            .collect();
        assert!(in_gap.len() > 400, "{} nodes", in_gap.len());
        assert!(in_gap.iter().all(|p| !p.bottom_lock));
    }
}
