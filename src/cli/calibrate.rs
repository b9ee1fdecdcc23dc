//! `reckon calibrate LOG.tlog`: identify k and β (± σ) from a log's
//! surfacings and print a `[nav.calibration]` TOML snippet.

use crate::cli::replay::{options, parse_ids, progress_bar};
use crate::nav::CalibrationState;
use crate::replay::replay_file;
use std::path::PathBuf;
use std::process::ExitCode;

#[derive(clap::Args, Debug)]
pub struct Args {
    /// The tlog to calibrate from.
    #[arg(value_name = "LOG.tlog")]
    pub tlog: PathBuf,
    /// Configuration to start from (its `[nav]` table).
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
    // Identify from scratch, adopting every estimate.
    opts.nav.calibration.enabled = true;
    let pb = progress_bar();
    let report = replay_file(&args.tlog, &opts, None, |d, n| {
        pb.set_length(n);
        pb.set_position(d);
    })?;
    pb.finish_and_clear();
    let Some(last) = report.calibration.last() else {
        eprintln!(
            "reckon calibrate: no calibration could be identified ({} surfacings, {} GPS samples in the log)",
            report.surfacings.len(),
            report.inputs.gps
        );
        return Ok(ExitCode::from(1));
    };
    let c = CalibrationState {
        k: last.k,
        beta_deg: last.beta_deg,
        k_sigma: last.k_sigma,
        beta_sigma_deg: last.beta_sigma_deg,
        baselines: last.baselines,
    };
    print!("{}", snippet(&c));
    Ok(ExitCode::SUCCESS)
}
