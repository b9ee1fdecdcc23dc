//! Re-integration of a dive's recorded samples, exactly as the navigator
//! integrated them live: heading and attitude buffers, levelling, the
//! trapezoid between valid DVL velocities, the lever arm, the deviation
//! model's basis regressors, and gaps bridged by `nav::bridge` (or held).

use super::{DiveFix, DiveRecord, SmootherConfig};
use crate::nav::bridge::bridge_nodes;
use crate::nav::deviation::harmonic_basis;
use crate::nav::dr::{frd_to_ne, lever_arm_velocity_frd, regressors_u, HeadingAt, HeadingBuffer};
use crate::nav::level::{level_frd, Attitude, AttitudeBuffer};
use crate::sample::DvlSample;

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
}

#[derive(Debug, Clone, Copy)]
struct ValidDvl {
    time_us: u64,
    u_ne: [f64; 2],
    lever_ne: [f64; 2],
    sigma_v: f64,
    v_level_frd_m_s: [f64; 3],
    /// cos H, sin H, cos 2H, sin 2H of the heading at the time of validity.
    basis: [f64; 4],
}

impl ValidDvl {
    /// A levelled velocity at time `t` with the heading there: the
    /// regressors, lever-arm part and deviation basis, as the navigator
    /// forms them (for a measured sample and for a bridge node alike).
    fn at(t: u64, v_lev: [f64; 3], h: HeadingAt, sigma_v: f64, cfg: &SmootherConfig) -> Self {
        let (u1, u2) = regressors_u(v_lev, h.heading_rad);
        let (ln, le) = frd_to_ne(
            lever_arm_velocity_frd(cfg.dvl_lever_arm_frd_m, h.yaw_rate_rad_s),
            h.heading_rad,
        );
        ValidDvl {
            time_us: t,
            u_ne: [u2, u1],
            lever_ne: [-ln, -le],
            sigma_v,
            v_level_frd_m_s: v_lev,
            basis: harmonic_basis(h.heading_rad),
        }
    }
}

/// Re-integrate the dive's samples: steps ending in (t_start, t_end].
/// The dive's headings and roll/pitch (heading sensor's, autopilot's)
/// as the navigator buffers them, with its staleness limit.
fn buffers(rec: &DiveRecord, max_age_us: u64) -> (HeadingBuffer, AttitudeBuffer, AttitudeBuffer) {
    let mut headings = HeadingBuffer::new(rec.heading.len() + 2, max_age_us);
    for h in &rec.heading {
        if h.valid && h.heading_deg.is_finite() {
            headings.push(h.time_us, h.heading_deg.to_radians());
        }
    }
    let mut att_sensor = AttitudeBuffer::new(rec.heading.len() + 2, max_age_us);
    for h in &rec.heading {
        if let (true, true, Some(r), Some(p)) =
            (h.valid, h.heading_deg.is_finite(), h.roll_deg, h.pitch_deg)
        {
            att_sensor.push(h.time_us, r, p);
        }
    }
    let mut att_autopilot = AttitudeBuffer::new(rec.attitude.len() + 2, max_age_us);
    for a in &rec.attitude {
        att_autopilot.push(a.time_us, a.roll_deg, a.pitch_deg);
    }
    (headings, att_sensor, att_autopilot)
}

/// A usable DVL sample at its time of validity `t`, with the heading and
/// attitude there: levelled, rotated, with its lever-arm part and σ, as the
/// navigator's measured step.
fn valid_dvl(d: &DvlSample, t: u64, h: HeadingAt, att: Attitude, cfg: &SmootherConfig) -> ValidDvl {
    let sigma_v = d
        .fom_m_s
        .filter(|f| f.is_finite() && *f > 0.0 && *f < 1.0)
        .unwrap_or(cfg.dvl_velocity_sigma_m_s);
    ValidDvl::at(t, level_frd(d.velocity_frd_m_s, att), h, sigma_v, cfg)
}

pub(super) fn integrate(rec: &DiveRecord, end: &DiveFix, cfg: &SmootherConfig) -> Vec<Step> {
    let max_age_us = (cfg.heading_max_age_ms.max(0.0) * 1000.0) as u64;
    let (headings, att_sensor, att_autopilot) = buffers(rec, max_age_us);
    let latency_us = (cfg.dvl_latency_ms.max(0.0) * 1000.0) as u64;
    let t0 = rec.start_fix.time_us;
    let mut steps = Vec::new();
    let mut prev: Option<ValidDvl> = None;
    let mut last_us: Option<u64> = None;
    for d in &rec.dvl {
        let t = d.time_us.saturating_sub(latency_us);
        if last_us.is_some_and(|x| t <= x) {
            continue;
        }
        last_us = Some(t);
        if t > end.time_us {
            break;
        }
        let v = d.velocity_frd_m_s;
        let plausible = v.iter().all(|x| x.is_finite()) && v[0].hypot(v[1]) <= cfg.max_speed_m_s;
        let Some(h) = headings.at(t).filter(|_| d.valid && plausible) else {
            continue;
        };
        // Levelled as the live navigator did (same source rule, same refusals).
        let Some((att, _)) =
            crate::nav::level::select(cfg.attitude_source, &att_sensor, &att_autopilot, t)
                .filter(|(a, _)| a.is_usable())
        else {
            continue;
        };
        let c = valid_dvl(d, t, h, att, cfg);
        if let Some(p) = prev.filter(|_| t > t0) {
            push_steps(&mut steps, &headings, p, c, cfg);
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
    headings: &HeadingBuffer,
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
        });
        return;
    }
    let gap = dt * 1000.0 > cfg.dvl_max_gap_ms;
    let sv = 0.5 * (p.sigma_v + c.sigma_v);
    let mut q_gap = (sv * dt).powi(2);
    let nodes = if gap {
        q_gap += (cfg.bridge_sigma_m_s * dt).powi(2);
        bridge_nodes(
            cfg.bridge_model,
            headings,
            p.time_us,
            p.v_level_frd_m_s,
            c.time_us,
            c.v_level_frd_m_s,
        )
    } else {
        Vec::new()
    };
    let n_nodes = nodes.len();
    let path = nodes
        .into_iter()
        .map(|n| ValidDvl::at(n.time_us, n.v_level_frd_m_s, n.heading, sv, cfg))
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
        let full = smooth_dive(&g.rec, &SmootherConfig::default()).unwrap();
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
            smooth_dive(&g.rec, &cfg).unwrap()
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
