//! Lost bottom lock: the live position's policies compared by Monte Carlo
//! (`[nav] lost_lock_policy`, docs/sim.md). For each policy the same seeds
//! run the scenario; on the scored dive of each run the calibrated
//! navigator's largest along-dive error, its terminal error, how often its
//! reported σ covered the true error, and how often the published position
//! jumped (its error changed by more than σ from one solution to the next)
//! are collected. `reckon sim --monte-carlo N --lost-lock` prints them for
//! `hold`, `coast` with the bridge published at once, and `coast` with it
//! blended in over `bridge_blend_s`.

use crate::geo::Ellipsoid;
use crate::nav::solution::JUMP_FLOOR_M;
use crate::nav::LostLockPolicy;
use crate::sim::run::{error_series, run, scored_dive, truth_at, RunError};
use crate::sim::Scenario;

/// A 2-D error with per-axis σ lies within this many σ 95 % of the time
/// (√(−2 ln 0.05) for a circular Gaussian).
pub const R95_SIGMAS: f64 = 2.4477;

/// One policy's figures over the runs.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct PolicyStats {
    /// The variant's name in the table.
    pub label: String,
    pub policy: LostLockPolicy,
    /// `[nav] bridge_blend_s` of the variant (0: the bridge jumps at once).
    pub bridge_blend_s: f64,
    pub runs: usize,
    /// Median and maximum over the runs of the largest along-dive error (m).
    pub max_error_median_m: f64,
    pub max_error_worst_m: f64,
    /// Median over the runs of the terminal error in % of the distance.
    pub terminal_cep50_percent: f64,
    /// Fraction of scored-dive solutions whose error ≤ 2.45 σ (should be ≥ 0.95).
    pub sigma_coverage_95: f64,
    /// Fraction of solutions whose error ≤ σ·√(2 ln 2) (should be ≥ 0.5).
    pub sigma_coverage_50: f64,
    /// Scored-dive steps where the error vector changed by more than the
    /// new σ (a published jump), over all runs.
    pub jumps_over_sigma: usize,
    /// Largest change of the error vector between consecutive solutions (m).
    pub largest_step_change_m: f64,
}

/// One configuration compared by [`compare_variants`].
#[derive(Debug, Clone, PartialEq)]
pub struct Variant {
    pub label: String,
    pub policy: LostLockPolicy,
    pub bridge_blend_s: f64,
}

impl Variant {
    /// `hold`, `coast` published at once, and `coast` blended over
    /// `blend_s` (the scenario's `bridge_blend_s`).
    pub fn standard(blend_s: f64) -> Vec<Variant> {
        vec![
            Variant {
                label: "hold, bridge at once".into(),
                policy: LostLockPolicy::Hold,
                bridge_blend_s: 0.0,
            },
            Variant {
                label: "coast, bridge at once".into(),
                policy: LostLockPolicy::Coast,
                bridge_blend_s: 0.0,
            },
            Variant {
                label: format!("coast, bridge blended over {blend_s} s"),
                policy: LostLockPolicy::Coast,
                bridge_blend_s: blend_s,
            },
        ]
    }
}

/// The comparison as a Markdown table.
pub fn table(stats: &[PolicyStats]) -> String {
    let mut t = String::from("| variant (runs) | largest along-dive error: median / worst | terminal CEP50 | σ coverage (≤ 2.45σ; ≤ 1.18σ) | jumps > σ | largest step change |\n|---|---|---|---|---|---|\n");
    for s in stats {
        t += &format!(
            "| {} ({}) | {:.2} m / {:.2} m | {:.3} % | {:.1} %; {:.1} % | {} | {:.2} m |\n",
            s.label,
            s.runs,
            s.max_error_median_m,
            s.max_error_worst_m,
            s.terminal_cep50_percent,
            100.0 * s.sigma_coverage_95,
            100.0 * s.sigma_coverage_50,
            s.jumps_over_sigma,
            s.largest_step_change_m
        );
    }
    t
}

fn median(v: &mut [f64]) -> f64 {
    v.sort_by(f64::total_cmp);
    if v.is_empty() {
        return f64::NAN;
    }
    v[v.len() / 2]
}

/// Run `runs` seeds from `first_seed` with each policy (bridge blending as
/// the scenario configures it).
pub fn compare(
    scenario: &Scenario,
    first_seed: u64,
    runs: usize,
    policies: &[LostLockPolicy],
) -> Result<Vec<PolicyStats>, RunError> {
    let variants: Vec<Variant> = policies
        .iter()
        .map(|&policy| Variant {
            label: format!("{policy:?}").to_lowercase(),
            policy,
            bridge_blend_s: scenario.nav.bridge_blend_s,
        })
        .collect();
    compare_variants(scenario, first_seed, runs, &variants)
}

/// Run `runs` seeds from `first_seed` with each variant.
pub fn compare_variants(
    scenario: &Scenario,
    first_seed: u64,
    runs: usize,
    variants: &[Variant],
) -> Result<Vec<PolicyStats>, RunError> {
    variants
        .iter()
        .map(|v| {
            let mut sc = scenario.clone();
            sc.nav.lost_lock_policy = v.policy;
            sc.nav.bridge_blend_s = v.bridge_blend_s;
            stats(&sc, v, first_seed, runs)
        })
        .collect()
}

/// What one run contributes to a variant's statistics.
struct RunTally {
    worst_m: f64,
    terminal_pct: Option<f64>,
    points: usize,
    in95: usize,
    in50: usize,
    jumps: usize,
    largest_step_m: f64,
}

/// One seed's tally, `None` when the run cannot be scored.
fn tally(sc: &Scenario, seed: u64) -> Result<Option<RunTally>, RunError> {
    let ell = Ellipsoid::WGS84;
    let r = run(sc, seed)?;
    let (t0, t1, ..) = match scored_dive(&r) {
        Ok(d) => d,
        Err(RunError::NotScorable { .. }) => return Ok(None),
        Err(e) => return Err(e),
    };
    let series = error_series(&r.truth, &r.calibrated, t0, t1);
    let a = r.calibrated.partition_point(|f| f.time_us < t0);
    let fixes = &r.calibrated[a..a + series.len()];
    let mut t = RunTally {
        worst_m: 0.0,
        terminal_pct: series.last().map(|(_, d, e)| 100.0 * e / d.max(1e-9)),
        points: 0,
        in95: 0,
        in50: 0,
        jumps: 0,
        largest_step_m: 0.0,
    };
    let mut prev_err: Option<(f64, f64)> = None;
    for ((_, _, e), f) in series.iter().zip(fixes) {
        t.worst_m = t.worst_m.max(*e);
        t.points += 1;
        t.in95 += (*e <= R95_SIGMAS * f.sigma_m) as usize;
        t.in50 += (*e <= 1.1774 * f.sigma_m) as usize;
        let truth = truth_at(&r.truth, f.time_us).position();
        if let Ok(err) = ell.local_ne_m(truth, f.position()) {
            if let Some(p) = prev_err {
                let change_m = (err.0 - p.0).hypot(err.1 - p.1);
                t.largest_step_m = t.largest_step_m.max(change_m);
                t.jumps += (change_m > f.sigma_m.max(JUMP_FLOOR_M)) as usize;
            }
            prev_err = Some(err);
        }
    }
    Ok(Some(t))
}

/// The seeds run in parallel (see [`super::monte_carlo::in_parallel`]) and
/// are summed in seed order: the same figures however many threads.
fn stats(
    sc: &Scenario,
    v: &Variant,
    first_seed: u64,
    runs: usize,
) -> Result<PolicyStats, RunError> {
    let tallies =
        super::monte_carlo::in_parallel(first_seed, runs, &|_| {}, |seed| tally(sc, seed));
    let (mut max_err, mut term) = (Vec::new(), Vec::new());
    let (mut n, mut in95, mut in50, mut jumps) = (0usize, 0usize, 0usize, 0usize);
    let mut largest_step: f64 = 0.0;
    for t in tallies {
        let Some(t) = t? else { continue };
        max_err.push(t.worst_m);
        term.extend(t.terminal_pct);
        n += t.points;
        in95 += t.in95;
        in50 += t.in50;
        jumps += t.jumps;
        largest_step = largest_step.max(t.largest_step_m);
    }
    let worst = max_err.iter().copied().fold(0.0, f64::max);
    Ok(PolicyStats {
        label: v.label.clone(),
        policy: v.policy,
        bridge_blend_s: v.bridge_blend_s,
        runs: max_err.len(),
        max_error_median_m: median(&mut max_err),
        max_error_worst_m: worst,
        terminal_cep50_percent: median(&mut term),
        sigma_coverage_95: in95 as f64 / n.max(1) as f64,
        sigma_coverage_50: in50 as f64 / n.max(1) as f64,
        jumps_over_sigma: jumps,
        largest_step_change_m: largest_step,
    })
}
