//! Command-line front ends. Each subcommand lives in its own file with its
//! clap `Args` and a `main(args) -> anyhow::Result<ExitCode>`.

pub mod calibrate;
pub mod check;
pub mod decode;
pub mod replay;
pub mod run;
pub mod sim;

/// Logs go to stderr so that stdout stays machine-readable (JSON, tables).
pub fn init_logging(filter: &str, json: bool) {
    use tracing_subscriber::EnvFilter;
    let filter = EnvFilter::try_new(filter).unwrap_or_else(|_| EnvFilter::new("info"));
    let builder = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr);
    let _ = if json {
        builder.json().try_init()
    } else {
        builder.try_init()
    };
}
