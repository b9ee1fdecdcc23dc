//! `reckon calibrate LOG.tlog`: identify k and β (± σ) from all the
//! displacement baselines of a log (surface legs and dives, formed by the
//! navigator during a replay) with the batch identification of
//! [`crate::nav::calib::identify`], and print a `[nav.calibration]` snippet.

use crate::cli::replay::{options, parse_ids, progress_bar};
use crate::nav::calib::{identify, SolveOptions};
use crate::nav::CalibrationState;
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
