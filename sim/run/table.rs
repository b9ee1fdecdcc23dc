//! The Table-1 text of a [`SimReport`] (`reckon sim` without `--json`).

use super::SimReport;
use crate::nav::HeadingModel;

impl SimReport {
    /// The paper's Table 1, as text.
    pub fn table(&self) -> String {
        let mut s = String::new();
        s.push_str(&format!(
            "reckon sim — scenario `{}`, seed {}\nscored dive {} of {}: {:.0}–{:.0} s, {:.1} m travelled (target point at {:.1} m, {:.1} m from the dive start)\n\n",
            self.scenario,
            self.seed,
            self.scored_dive,
            self.dives,
            self.dive_start_s,
            self.dive_end_s,
            self.distance_m,
            self.target_distance_m,
            self.target_net_m
        ));
        s.push_str("| dead reckoning | end: abs. error | end: rel. | target point: abs. error | target point: rel. |\n");
        s.push_str("|---|---|---|---|---|\n");
        let after = match (self.heading_model, &self.deviation) {
            (HeadingModel::Deviation, Some(_)) => "after calibration (deviation model)",
            (HeadingModel::Deviation, None) => {
                "after calibration (deviation refused: constant k, β)"
            }
            (HeadingModel::Constant, _) => "after calibration",
        };
        let mut rows = vec![
            ("before calibration", &self.uncalibrated),
            (after, &self.calibrated),
        ];
        if let Some(c) = &self.constant_model {
            rows.push(("after calibration, constant k, β (same samples)", c));
        }
        for (name, sc) in rows {
            s.push_str(&format!(
                "| {name} | {:.2} m | {:.2} % | {:.2} m | {:.2} % |\n",
                sc.terminal_error_m,
                100.0 * sc.relative_error,
                sc.target_error_m,
                100.0 * sc.target_relative_error
            ));
        }
        if let Some(sc) = &self.calibrated_2d {
            s.push_str(&format!(
                "| after calibration, attitude ignored (2-D) | {:.2} m | {:.2} % | {:.2} m | {:.2} % |\n",
                sc.terminal_error_m,
                100.0 * sc.relative_error,
                sc.target_error_m,
                100.0 * sc.target_relative_error
            ));
        }
        match &self.smoothed.score {
            Some(sc) => s.push_str(&format!(
                "| smoothed after resurfacing | {:.2} m | {:.2} % | {:.2} m | {:.2} % |\n\nlargest / median error on the dive: real-time {:.2} m / {:.2} m, smoothed {:.2} m / {:.2} m (ratios {:.2} / {:.2}); closure {:.2} m, largest correction {:.2} m; smoothed σ covers {:.1} % of points (2.45 σ)\n",
                sc.terminal_error_m,
                100.0 * sc.relative_error,
                sc.target_error_m,
                100.0 * sc.target_relative_error,
                self.calibrated.max_error_m,
                self.calibrated.median_error_m,
                sc.max_error_m,
                sc.median_error_m,
                self.smoothed.max_error_ratio.unwrap_or(f64::NAN),
                self.smoothed.median_error_ratio.unwrap_or(f64::NAN),
                self.smoothed.closure_m.unwrap_or(f64::NAN),
                self.smoothed.max_correction_m.unwrap_or(f64::NAN),
                100.0 * self.smoothed.sigma_coverage_95.unwrap_or(f64::NAN),
            )),
            None => s.push_str(&format!(
                "\nsmoothed: not smoothed ({})\n",
                self.smoothed.reason.as_deref().unwrap_or("unknown")
            )),
        }
        s.push_str(&format!(
            "\nk: true {:.4}, identified {:.4} ± {:.4}\nβ: true {:.3}°, identified {:.3}° ± {:.3}° (heading bias {:+.3}° is absorbed as −bias)\ncalibration learnt before the dive from {} baseline(s){}; longest earlier dive {:.0} m net\n",
            self.k_true,
            self.k_est,
            self.k_sigma,
            self.beta_true_deg,
            self.beta_est_deg,
            self.beta_sigma_deg,
            self.heading_bias_deg,
            self.calibration_baselines,
            if self.calibration_fixed_during_dive {
                ", unchanged during it"
            } else {
                ", CHANGED during it (not out of sample)"
            },
            self.calibration_dive_net_m
        ));
        if let Some(m) = &self.deviation_message {
            s.push_str(&format!("last deviation message before the dive: {m}\n"));
        }
        if let Some(d) = &self.deviation {
            let (max, mean) = d.departure_deg();
            s.push_str(&format!(
                "heading deviation model: {} harmonic(s) from {} baselines; β(H) departs from a constant by up to {max:.2}° (mean {mean:.2}°)\n",
                d.harmonics(),
                d.baselines
            ));
        } else if self.heading_model == HeadingModel::Deviation {
            s.push_str("heading deviation model: refused before the scored dive (the constant k, β was used)\n");
        }
        s
    }
}
