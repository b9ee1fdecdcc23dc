//! `reckon calibrate LOG.tlog`: identify k and β (± σ) from all the
//! displacement baselines of a log (surface legs and dives, formed by the
//! navigator during a replay) with the batch identification of
//! [`crate::nav::calib::identify`], and print a `[nav.calibration]` snippet.
//! With the heading-deviation model (`heading_model = "deviation"`, or the
//! autopilot's compass yaw as heading), the snippet also carries the
//! identified `deviation = { c0 = [re, im], … }`, or says why it was refused
//! and what to do (a compass swing).

use crate::cli::replay::{options, parse_ids, progress_bar};
use crate::nav::calib::{identify, Baseline, SolveOptions};
use crate::nav::deviation::{identify_deviation, DeviationModel, DeviationOptions};
use crate::nav::{CalibrationConfig, CalibrationState, HeadingModel};
use std::path::PathBuf;
use std::process::ExitCode;

#[derive(clap::Args, Debug)]
pub struct Args {
    /// The tlog(s) to calibrate from (files of one run, or a directory).
    #[arg(value_name = "LOG.tlog", required = true)]
    pub tlog: Vec<PathBuf>,
    /// Configuration to start from (its `[nav]` and `[mavlink]` tables).
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Autopilot identity SYS:COMP (default: the vehicle found from its HEARTBEAT).
    #[arg(long, value_parser = parse_ids)]
    pub autopilot: Option<(u8, u8)>,
}

/// The TOML snippet for a calibration.
pub fn snippet(c: &CalibrationState) -> String {
    format!(
        "[nav.calibration]\n# identified from {} baselines\nk = {:.6}\nbeta_deg = {:.4}\nk_sigma = {:.6}\nbeta_sigma_deg = {:.4}\n",
        c.baselines, c.k, c.beta_deg, c.k_sigma, c.beta_sigma_deg
    )
}

/// The snippet lines of a deviation model (after [`snippet`]).
pub fn deviation_snippet(m: &DeviationModel) -> String {
    let (max, mean) = m.departure_deg();
    let f = |c: [f64; 2]| format!("[{:.6}, {:.6}]", c[0], c[1]);
    let sigma = m
        .sigma
        .map(|s| {
            format!(
                "; 1σ c0 {:.5}, c1 {:.5}, s1 {:.5}, c2 {:.5}, s2 {:.5}",
                s[0], s[1], s[2], s[3], s[4]
            )
        })
        .unwrap_or_default();
    format!(
        "heading_model = \"deviation\"\n# heading deviation: {} harmonic(s) from {} baselines; β(H) departs from a constant by up to {max:.2}° (mean {mean:.2}°){sigma}\ndeviation = {{ c0 = {}, c1 = {}, s1 = {}, c2 = {}, s2 = {} }}\n",
        m.harmonics(),
        m.baselines,
        f(m.c0),
        f(m.c1),
        f(m.s1),
        f(m.c2),
        f(m.s2)
    )
}

/// The deviation model from a log's baselines, or why not (with what to do).
pub fn deviation_from(
    baselines: &[Baseline],
    cal: &CalibrationConfig,
) -> Result<DeviationModel, String> {
    identify_deviation(
        baselines,
        DeviationOptions {
            min_baseline_m: cal.min_baseline_m,
            huber_threshold: cal.huber_threshold,
            max_iterations: 20,
            harmonics: cal.deviation_harmonics,
            max_sigma_deg: cal.deviation_max_sigma_deg,
        },
    )
    .map_err(|e| format!("{e}; {}", e.advice()))
}

pub fn main(args: Args) -> anyhow::Result<ExitCode> {
    let mut opts = options(args.config.as_ref(), args.autopilot, None)?;
    // Baselines are formed only while calibration is enabled.
    opts.nav.calibration.enabled = true;
    let pb = progress_bar();
    let files = crate::replay::expand_logs(&args.tlog)?;
    let report = crate::replay::replay_files(&files, &opts, None, None, |d, n| {
        pb.set_length(n);
        pb.set_position(d);
    })?;
    pb.finish_and_clear();
    let cal = &opts.nav.calibration;
    let solve = SolveOptions {
        min_baseline_m: cal.min_baseline_m,
        huber_threshold: cal.huber_threshold,
        ..Default::default()
    };
    match identify(&report.baselines, solve) {
        Ok(e) => {
            let c = CalibrationState {
                k: e.k,
                beta_deg: e.beta_rad.to_degrees(),
                k_sigma: e.k_sigma,
                beta_sigma_deg: e.beta_sigma_rad.to_degrees(),
                baselines: e.used as u32,
            };
            eprintln!(
                "reckon calibrate: {} baselines in the log, {} used, {} down-weighted as outliers",
                report.baselines.len(),
                e.used,
                e.downweighted
            );
            print!("{}", snippet(&c));
            let model = crate::app::config::resolve_heading_model(&opts.nav, &opts.mavlink);
            match (deviation_from(&report.baselines, cal), model) {
                (Ok(m), HeadingModel::Deviation) => print!("{}", deviation_snippet(&m)),
                (Ok(m), HeadingModel::Constant) => eprintln!(
                    "reckon calibrate: the log also shows a heading deviation of up to {:.2}° ({} harmonic(s)); for a magnetic heading, set heading_model = \"deviation\":\n{}",
                    m.departure_deg().0,
                    m.harmonics(),
                    deviation_snippet(&m)
                ),
                (Err(why), HeadingModel::Deviation) => {
                    println!("heading_model = \"deviation\"\n# heading deviation not identified: {why}");
                    eprintln!("reckon calibrate: heading deviation not identified: {why}");
                }
                (Err(_), HeadingModel::Constant) => {}
            }
            Ok(ExitCode::SUCCESS)
        }
        Err(err) => {
            eprintln!(
                "reckon calibrate: no calibration could be identified from {} baselines ({} surfacings, {} GPS samples): {err}",
                report.baselines.len(),
                report.surfacings.len(),
                report.inputs.gps
            );
            Ok(ExitCode::from(1))
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_deviation_snippet_is_a_configuration_reckon_reads_back() {
        let m = DeviationModel {
            c0: [0.969, 0.0305],
            c1: [-0.0011, 0.0339],
            s1: [0.0012, -0.0372],
            c2: [-0.0004, 0.0118],
            s2: [-0.0003, 0.0101],
            sigma: Some([0.001, 0.002, 0.002, 0.003, 0.003]),
            baselines: 15,
        };
        let c = CalibrationState {
            k: 0.9695,
            beta_deg: 1.8,
            k_sigma: 0.002,
            beta_sigma_deg: 0.1,
            baselines: 15,
        };
        let text = format!("{}{}", snippet(&c), deviation_snippet(&m));
        assert!(text.contains("heading_model = \"deviation\""), "{text}");
        #[derive(serde::Deserialize)]
        struct Doc {
            nav: crate::nav::NavConfig,
        }
        let doc: Doc = toml::from_str(&text).unwrap_or_else(|e| panic!("{e}\n{text}"));
        doc.nav.validate().unwrap();
        let back = doc.nav.calibration.deviation.unwrap();
        for (a, b) in back.coefficients().iter().zip(m.coefficients()) {
            assert!((a[0] - b[0]).abs() < 1e-6 && (a[1] - b[1]).abs() < 1e-6);
        }
        assert_eq!(
            doc.nav.calibration.heading_model,
            Some(HeadingModel::Deviation)
        );
        // The navigator starts with it.
        let nav = crate::nav::Navigator::new(doc.nav).unwrap();
        assert_eq!(nav.deviation().map(|d| d.c1), Some(back.c1));
    }
}
