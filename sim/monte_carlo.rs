//! `reckon sim --monte-carlo N`: many seeds of one scenario, summarised
//! (terminal-error CEP50 / R95, the calibration's efficiency against the
//! two-fix bound, the smoothed track against the real-time one). One run
//! is `sim::run`; this file only aggregates its reports.

use super::run::{percentile, run, RunError, Score, SimReport, SmoothedReport};
use super::scenario::Scenario;
use serde::{Deserialize, Serialize};

/// `per_seed` for each of the `runs` seeds from `first_seed`, in parallel on
/// the current rayon pool, returned in seed order; `progress` gets the count
/// of seeds done after each one.
pub(crate) fn in_parallel<T: Send>(
    first_seed: u64,
    runs: usize,
    progress: &(impl Fn(usize) + Sync),
    per_seed: impl Fn(u64) -> T + Sync,
) -> Vec<T> {
    use rayon::prelude::*;
    let done = std::sync::atomic::AtomicUsize::new(0);
    (0..runs as u64)
        .into_par_iter()
        .map(|i| {
            let out = per_seed(first_seed + i);
            progress(done.fetch_add(1, std::sync::atomic::Ordering::Relaxed) + 1);
            out
        })
        .collect()
}

fn mean_std(v: &[f64]) -> (f64, f64) {
    let n = v.len() as f64;
    let m = v.iter().sum::<f64>() / n;
    let var = if v.len() > 1 {
        v.iter().map(|x| (x - m) * (x - m)).sum::<f64>() / (n - 1.0)
    } else {
        f64::NAN
    };
    (m, var.sqrt())
}

/// Terminal error statistics over the Monte-Carlo runs (% of distance travelled).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ErrorStats {
    pub cep50_pct: f64,
    pub r95_pct: f64,
    pub mean_pct: f64,
    pub target_cep50_pct: f64,
    pub target_r95_pct: f64,
}

/// `reckon sim --monte-carlo N`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MonteCarloReport {
    pub scenario: String,
    pub first_seed: u64,
    pub runs: usize,
    pub failed: usize,
    pub uncalibrated: ErrorStats,
    pub calibrated: ErrorStats,
    /// With the deviation model: the constant k, β model on the same runs,
    /// and the runs whose scored dive used a deviation model (not refused).
    #[serde(default)]
    pub constant_model: Option<ErrorStats>,
    #[serde(default)]
    pub deviation_runs: usize,
    /// After calibration with attitude ignored (2-D), same runs; only for
    /// a truth vehicle that pitches and rolls.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub calibrated_2d: Option<ErrorStats>,
    pub k_true: f64,
    pub k_mean: f64,
    pub k_std: f64,
    pub beta_true_deg: f64,
    pub beta_mean_deg: f64,
    pub beta_std_deg: f64,
    /// Mean σ the navigator reported for its estimates.
    pub k_sigma_reported_mean: f64,
    pub beta_sigma_reported_mean_deg: f64,
    /// GPS σ per axis (Gauss–Markov part) and the calibration baseline's net length.
    pub gps_sigma_m: f64,
    pub baseline_net_m: f64,
    /// Two-fix bound √2·σ_GPS / L_net (σ_k/k, and σ_β in rad).
    pub bound: f64,
    /// Observed spread over the bound: (std(k)/k) / bound and std(β) [rad] / bound.
    pub k_efficiency_ratio: f64,
    pub beta_efficiency_ratio: f64,
    /// The smoothed track against the real-time (calibrated) one, over the
    /// runs whose scored dive was smoothed (means over those runs, m).
    pub smoothing: SmoothingStats,
}

/// Monte-Carlo summary of the smoothed track against the real-time one.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct SmoothingStats {
    /// Runs whose scored dive was smoothed, and refused.
    pub smoothed_runs: usize,
    pub refused_runs: usize,
    pub realtime_terminal_error_mean_m: f64,
    pub smoothed_terminal_error_mean_m: f64,
    pub realtime_max_error_mean_m: f64,
    pub smoothed_max_error_mean_m: f64,
    pub realtime_median_error_mean_m: f64,
    pub smoothed_median_error_mean_m: f64,
    /// Ratios smoothed / real-time of the means above.
    pub terminal_error_ratio: f64,
    pub max_error_ratio: f64,
    pub median_error_ratio: f64,
    /// Median over runs of the per-run ratios.
    pub max_error_ratio_median: f64,
    pub median_error_ratio_median: f64,
    /// Mean fraction of smoothed points within 2.45 σ (95 % circle).
    pub sigma_coverage_95_mean: f64,
    /// Mean two-fix floor (m, [`SmoothedReport::two_fix_floor_m`]) and its
    /// ratio to the real-time largest and median error means: the best
    /// ratios a smoother closed by the two fixes alone could reach.
    #[serde(default)]
    pub two_fix_floor_mean_m: f64,
    #[serde(default)]
    pub two_fix_floor_max_ratio: f64,
    #[serde(default)]
    pub two_fix_floor_median_ratio: f64,
}

fn smoothing_stats(reports: &[SimReport]) -> SmoothingStats {
    let ok: Vec<(&Score, &Score, &SmoothedReport)> = reports
        .iter()
        .filter_map(|r| {
            r.smoothed
                .score
                .as_ref()
                .map(|s| (&r.calibrated, s, &r.smoothed))
        })
        .collect();
    let mean = |f: &dyn Fn(&(&Score, &Score, &SmoothedReport)) -> f64| {
        if ok.is_empty() {
            f64::NAN
        } else {
            ok.iter().map(f).sum::<f64>() / ok.len() as f64
        }
    };
    let rt_term = mean(&|x| x.0.terminal_error_m);
    let sm_term = mean(&|x| x.1.terminal_error_m);
    let rt_max = mean(&|x| x.0.max_error_m);
    let sm_max = mean(&|x| x.1.max_error_m);
    let rt_med = mean(&|x| x.0.median_error_m);
    let sm_med = mean(&|x| x.1.median_error_m);
    let floor = mean(&|x| x.2.two_fix_floor_m.unwrap_or(f64::NAN));
    let per_run = |f: &dyn Fn(&SmoothedReport) -> Option<f64>| {
        percentile(&ok.iter().filter_map(|x| f(x.2)).collect::<Vec<_>>(), 50.0)
    };
    SmoothingStats {
        smoothed_runs: ok.len(),
        refused_runs: reports.len() - ok.len(),
        realtime_terminal_error_mean_m: rt_term,
        smoothed_terminal_error_mean_m: sm_term,
        realtime_max_error_mean_m: rt_max,
        smoothed_max_error_mean_m: sm_max,
        realtime_median_error_mean_m: rt_med,
        smoothed_median_error_mean_m: sm_med,
        terminal_error_ratio: sm_term / rt_term,
        max_error_ratio: sm_max / rt_max,
        median_error_ratio: sm_med / rt_med,
        max_error_ratio_median: per_run(&|s| s.max_error_ratio),
        median_error_ratio_median: per_run(&|s| s.median_error_ratio),
        sigma_coverage_95_mean: mean(&|x| x.2.sigma_coverage_95.unwrap_or(f64::NAN)),
        two_fix_floor_mean_m: floor,
        two_fix_floor_max_ratio: floor / rt_max,
        two_fix_floor_median_ratio: floor / rt_med,
    }
}

/// Run `runs` seeds starting at `first_seed` and summarise.
///
/// The seeds run in parallel on the current rayon pool (every core, or the
/// pool a caller [`rayon::ThreadPool::install`]s, as `--jobs` does); each run
/// depends on its seed alone and the results are gathered in seed order, so
/// the report is the same, bit for bit, however many threads ran it.
/// `progress` is called with the number of runs done so far, from whichever
/// thread finished one.
pub fn monte_carlo(
    scenario: &Scenario,
    first_seed: u64,
    runs: usize,
    progress: impl Fn(usize) + Sync,
) -> Result<(MonteCarloReport, Vec<SimReport>), RunError> {
    let outcomes = in_parallel(first_seed, runs, &progress, |seed| {
        run(scenario, seed).and_then(|r| r.report())
    });
    let mut reports = Vec::new();
    let mut failed = 0;
    for outcome in outcomes {
        match outcome {
            Ok(r) => reports.push(r),
            Err(RunError::NotScorable { .. }) => failed += 1,
            Err(e) => return Err(e),
        }
    }
    if reports.is_empty() {
        return Err(RunError::NotScorable {
            scenario: scenario.name.clone(),
            reason: format!("none of the {runs} runs could be scored"),
        });
    }
    let stats = |f: &dyn Fn(&SimReport) -> &Score| {
        let rel: Vec<f64> = reports
            .iter()
            .map(|r| 100.0 * f(r).relative_error)
            .collect();
        let tgt: Vec<f64> = reports
            .iter()
            .map(|r| 100.0 * f(r).target_relative_error)
            .collect();
        ErrorStats {
            cep50_pct: crate::nav::metrics::cep50(&rel).unwrap_or(f64::NAN),
            r95_pct: crate::nav::metrics::r95(&rel).unwrap_or(f64::NAN),
            mean_pct: mean_std(&rel).0,
            target_cep50_pct: crate::nav::metrics::cep50(&tgt).unwrap_or(f64::NAN),
            target_r95_pct: crate::nav::metrics::r95(&tgt).unwrap_or(f64::NAN),
        }
    };
    let ks: Vec<f64> = reports.iter().map(|r| r.k_est).collect();
    let bs: Vec<f64> = reports.iter().map(|r| r.beta_est_deg).collect();
    let (k_mean, k_std) = mean_std(&ks);
    let (beta_mean_deg, beta_std_deg) = mean_std(&bs);
    let baseline_net_m = mean_std(
        &reports
            .iter()
            .map(|r| r.calibration_dive_net_m)
            .collect::<Vec<_>>(),
    )
    .0;
    let gps_sigma_m = scenario.gps.sigma_m;
    let bound = std::f64::consts::SQRT_2 * gps_sigma_m / baseline_net_m;
    let k_true = scenario.dvl.k;
    Ok((
        MonteCarloReport {
            scenario: scenario.name.clone(),
            first_seed,
            runs,
            failed,
            uncalibrated: stats(&|r| &r.uncalibrated),
            calibrated: stats(&|r| &r.calibrated),
            constant_model: reports
                .iter()
                .all(|r| r.constant_model.is_some())
                .then(|| stats(&|r| r.constant_model.as_ref().expect("checked"))),
            deviation_runs: reports.iter().filter(|r| r.deviation.is_some()).count(),
            calibrated_2d: reports
                .iter()
                .all(|r| r.calibrated_2d.is_some())
                .then(|| stats(&|r| r.calibrated_2d.as_ref().unwrap_or(&r.calibrated))),
            k_true,
            k_mean,
            k_std,
            beta_true_deg: scenario.dvl.beta_deg,
            beta_mean_deg,
            beta_std_deg,
            k_sigma_reported_mean: mean_std(&reports.iter().map(|r| r.k_sigma).collect::<Vec<_>>())
                .0,
            beta_sigma_reported_mean_deg: mean_std(
                &reports.iter().map(|r| r.beta_sigma_deg).collect::<Vec<_>>(),
            )
            .0,
            gps_sigma_m,
            baseline_net_m,
            bound,
            k_efficiency_ratio: (k_std / k_true) / bound,
            beta_efficiency_ratio: beta_std_deg.to_radians() / bound,
            smoothing: smoothing_stats(&reports),
        },
        reports,
    ))
}

impl MonteCarloReport {
    pub fn table(&self) -> String {
        let mut s = format!(
            "reckon sim --monte-carlo — scenario `{}`, {} runs (seeds {}–{}), {} not scorable\n\n",
            self.scenario,
            self.runs,
            self.first_seed,
            self.first_seed + self.runs as u64 - 1,
            self.failed
        );
        s.push_str("| dead reckoning | end CEP50 | end R95 | end mean | target CEP50 | target R95 |\n|---|---|---|---|---|---|\n");
        let mut rows = vec![
            ("before calibration", &self.uncalibrated),
            (
                match (self.constant_model.is_some(), self.deviation_runs) {
                    (false, _) => "after calibration",
                    (true, 0) => "after calibration (deviation refused: constant k, β)",
                    (true, n) if n == self.runs - self.failed => {
                        "after calibration (deviation model)"
                    }
                    (true, _) => "after calibration (deviation model where identified)",
                },
                &self.calibrated,
            ),
        ];
        if let Some(c) = &self.constant_model {
            rows.push(("after calibration, constant k, β (same runs)", c));
        }
        for (n, e) in rows {
            s.push_str(&format!(
                "| {n} | {:.3} % | {:.3} % | {:.3} % | {:.3} % | {:.3} % |\n",
                e.cep50_pct, e.r95_pct, e.mean_pct, e.target_cep50_pct, e.target_r95_pct
            ));
        }
        if let Some(e) = &self.calibrated_2d {
            s.push_str(&format!(
                "| after calibration, attitude ignored (2-D) | {:.3} % | {:.3} % | {:.3} % | {:.3} % | {:.3} % |\n",
                e.cep50_pct, e.r95_pct, e.mean_pct, e.target_cep50_pct, e.target_r95_pct
            ));
        }
        s.push_str(&format!(
            "\nk: true {:.4}, mean estimate {:.5}, spread σ {:.5} (σ_k/k = {:.5}; navigator's σ {:.5})\nβ: true {:.3}°, mean estimate {:.4}°, spread σ {:.4}° (navigator's σ {:.4}°)\ntwo-fix bound √2·σ_GPS/L_net = √2·{:.2} m / {:.0} m = {:.5} ({:.4}°)\nefficiency (observed spread / bound): k {:.2}, β {:.2}\n",
            self.k_true,
            self.k_mean,
            self.k_std,
            self.k_std / self.k_true,
            self.k_sigma_reported_mean,
            self.beta_true_deg,
            self.beta_mean_deg,
            self.beta_std_deg,
            self.beta_sigma_reported_mean_deg,
            self.gps_sigma_m,
            self.baseline_net_m,
            self.bound,
            self.bound.to_degrees(),
            self.k_efficiency_ratio,
            self.beta_efficiency_ratio
        ));
        if self.constant_model.is_some() {
            s.push_str(&format!(
                "heading deviation model in use on the scored dive in {} of {} runs (refused in the others: constant k, β)\n",
                self.deviation_runs,
                self.runs - self.failed
            ));
        }
        let m = &self.smoothing;
        if m.smoothed_runs == 0 {
            s.push_str(&format!(
                "\nsmoothed: none of the {} scored dives was smoothed (a single run's table says why)\n",
                m.refused_runs
            ));
            return s;
        }
        s.push_str(&format!(
            "\nsmoothed vs real-time (after calibration) on the scored dive, {} runs smoothed, {} refused (means):\n\n| track | end error | largest error | median error |\n|---|---|---|---|\n| real-time | {:.2} m | {:.2} m | {:.2} m |\n| smoothed | {:.2} m | {:.2} m | {:.2} m |\n| ratio | {:.2} | {:.2} | {:.2} |\n\nper-run ratios (median over runs): largest {:.2}, median {:.2}; smoothed σ covers {:.1} % of points (2.45 σ)\n",
            m.smoothed_runs,
            m.refused_runs,
            m.realtime_terminal_error_mean_m,
            m.realtime_max_error_mean_m,
            m.realtime_median_error_mean_m,
            m.smoothed_terminal_error_mean_m,
            m.smoothed_max_error_mean_m,
            m.smoothed_median_error_mean_m,
            m.terminal_error_ratio,
            m.max_error_ratio,
            m.median_error_ratio,
            m.max_error_ratio_median,
            m.median_error_ratio_median,
            100.0 * m.sigma_coverage_95_mean
        ));
        s.push_str(&format!(
            "two-fix floor |e_start + e_end| / 2 (a perfect dead reckoning closed by the same two fixes): {:.2} m, i.e. {:.2} of the real-time largest and {:.2} of its median error\n",
            m.two_fix_floor_mean_m, m.two_fix_floor_max_ratio, m.two_fix_floor_median_ratio
        ));
        s
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn on_threads<T: Send>(threads: usize, f: impl FnOnce() -> T + Send) -> T {
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap()
            .install(f)
    }

    #[test]
    fn parallel_runs_match_a_single_threaded_run_bit_for_bit() {
        let lake = Scenario::load("lake").unwrap();
        let one = on_threads(1, || monte_carlo(&lake, 3, 4, |_| {}).unwrap());
        let two = on_threads(2, || monte_carlo(&lake, 3, 4, |_| {}).unwrap());
        // The JSON carries every figure of the summary and of each run.
        let json = |r: &(MonteCarloReport, Vec<SimReport>)| {
            (
                serde_json::to_string(&r.0).unwrap(),
                serde_json::to_string(&r.1).unwrap(),
            )
        };
        assert_eq!(json(&one), json(&two));
        // Seed order is kept: the second report is seed 4's own run.
        let alone = run(&lake, 4).unwrap().report().unwrap();
        assert_eq!(
            serde_json::to_string(&two.1[1]).unwrap(),
            serde_json::to_string(&alone).unwrap()
        );
        let policies = [crate::nav::LostLockPolicy::Hold];
        let a = on_threads(1, || {
            super::super::lost_lock::compare(&lake, 3, 3, &policies).unwrap()
        });
        let b = on_threads(2, || {
            super::super::lost_lock::compare(&lake, 3, 3, &policies).unwrap()
        });
        assert_eq!(
            serde_json::to_string(&a).unwrap(),
            serde_json::to_string(&b).unwrap()
        );
    }

    #[test]
    fn seeds_come_back_in_order_and_progress_counts_each_once() {
        let calls = std::sync::Mutex::new(Vec::new());
        let out = on_threads(2, || {
            in_parallel(1, 5, &|i| calls.lock().unwrap().push(i), |s| s * 2)
        });
        assert_eq!(out, [2, 4, 6, 8, 10]);
        let mut seen = calls.into_inner().unwrap();
        seen.sort_unstable();
        assert_eq!(seen, [1, 2, 3, 4, 5]);
    }
}
