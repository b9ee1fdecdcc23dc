//! Lost bottom lock: the live position's policies compared by Monte Carlo
//! (`[nav] lost_lock_policy`, docs/sim.md). For each policy the same seeds
//! run the scenario; on the scored dive of each run the calibrated
//! navigator's largest along-dive error, its terminal error, and how often
//! its reported σ covered the true error are collected.

use crate::nav::LostLockPolicy;
use crate::sim::run::{error_series, run, scored_dive, RunError};
use crate::sim::Scenario;

/// A 2-D error with per-axis σ lies within this many σ 95 % of the time
/// (√(−2 ln 0.05) for a circular Gaussian).
pub const R95_SIGMAS: f64 = 2.4477;

/// One policy's figures over the runs.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct PolicyStats {
    pub policy: LostLockPolicy,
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
}

fn median(v: &mut [f64]) -> f64 {
    v.sort_by(f64::total_cmp);
    if v.is_empty() {
        return f64::NAN;
    }
    v[v.len() / 2]
}

/// Run `runs` seeds from `first_seed` with each policy.
pub fn compare(
    scenario: &Scenario,
    first_seed: u64,
    runs: usize,
    policies: &[LostLockPolicy],
) -> Result<Vec<PolicyStats>, RunError> {
    let mut out = Vec::new();
    for &policy in policies {
        let mut sc = scenario.clone();
        sc.nav.lost_lock_policy = policy;
        let (mut max_err, mut term) = (Vec::new(), Vec::new());
        let (mut n, mut in95, mut in50) = (0usize, 0usize, 0usize);
        for i in 0..runs {
            let r = run(&sc, first_seed + i as u64)?;
            let (t0, t1, ..) = match scored_dive(&r) {
                Ok(d) => d,
                Err(RunError::NotScorable { .. }) => continue,
                Err(e) => return Err(e),
            };
            let series = error_series(&r.truth, &r.calibrated, t0, t1);
            let a = r.calibrated.partition_point(|f| f.time_us < t0);
            let fixes = &r.calibrated[a..a + series.len()];
            let mut worst: f64 = 0.0;
            for ((_, _, e), f) in series.iter().zip(fixes) {
                worst = worst.max(*e);
                n += 1;
                in95 += (*e <= R95_SIGMAS * f.sigma_m) as usize;
                in50 += (*e <= 1.1774 * f.sigma_m) as usize;
            }
            max_err.push(worst);
            if let Some((_, d, e)) = series.last() {
                term.push(100.0 * e / d.max(1e-9));
            }
        }
        let worst = max_err.iter().copied().fold(0.0, f64::max);
        out.push(PolicyStats {
            policy,
            runs: max_err.len(),
            max_error_median_m: median(&mut max_err),
            max_error_worst_m: worst,
            terminal_cep50_percent: median(&mut term),
            sigma_coverage_95: in95 as f64 / n.max(1) as f64,
            sigma_coverage_50: in50 as f64 / n.max(1) as f64,
        });
    }
    Ok(out)
}
