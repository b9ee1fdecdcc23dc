//! The `reckon` binary: a thin shell over the library (see `reckon::cli`).

use clap::{Parser, Subcommand};
use reckon::cli;
use std::process::ExitCode;

#[derive(Parser)]
#[command(
    name = "reckon",
    version,
    about = "Calibrated DVL dead reckoning for ArduSub / PX4"
)]
struct Cli {
    /// Log filter (tracing EnvFilter syntax), e.g. `info`, `reckon=debug`.
    #[arg(long, global = true, default_value = "info", env = "RECKON_LOG")]
    log: String,
    /// Emit logs as JSON lines (structured) instead of text.
    #[arg(long, global = true)]
    log_json: bool,
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Run a simulated mission and print the paper's Table 1 (no hardware).
    Sim(cli::sim::Args),
    /// The live bridge: sensors in, MAVLink to the autopilot.
    Run(cli::run::Args),
    /// Re-run the estimator over a recorded tlog.
    Replay(cli::replay::Args),
    /// Identify k and β from a recorded tlog and print a config snippet.
    Calibrate(cli::calibrate::Args),
    /// Decode a sensor byte stream and print one JSON object per sample.
    Decode(cli::decode::Args),
    /// Validate a configuration, probe devices and the autopilot.
    Check(cli::check::Args),
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    cli::init_logging(&cli.log, cli.log_json);
    let result = match cli.command {
        Command::Sim(a) => cli::sim::main(a),
        Command::Run(a) => cli::run::main(a),
        Command::Replay(a) => cli::replay::main(a),
        Command::Calibrate(a) => cli::calibrate::main(a),
        Command::Decode(a) => cli::decode::main(a),
        Command::Check(a) => cli::check::main(a),
    };
    match result {
        Ok(code) => code,
        Err(e) => {
            eprintln!("reckon: error: {e:#}");
            ExitCode::from(2)
        }
    }
}
