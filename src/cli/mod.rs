//! Command-line front ends. Each subcommand lives in its own file with its
//! clap `Args` and a `main(args) -> anyhow::Result<ExitCode>`.

pub mod calibrate;
pub mod check;
pub mod decode;
pub mod replay;
pub mod run;
pub mod sim;
pub mod sim_live;

/// Logs go to stderr so that stdout stays machine-readable (JSON, tables).
/// Human-readable logs are coloured only when stderr is a terminal and
/// `NO_COLOR` is unset or empty (<https://no-color.org>), so `reckon sim 2>&1
/// | less` or a log file never carries escape codes. `--log-json` is as it
/// was (JSON lines have no colour).
pub fn init_logging(filter: &str, json: bool) {
    use std::io::IsTerminal;
    use tracing_subscriber::EnvFilter;
    let filter = EnvFilter::try_new(filter).unwrap_or_else(|_| EnvFilter::new("info"));
    let ansi = use_colour(
        std::io::stderr().is_terminal(),
        std::env::var_os("NO_COLOR").as_deref(),
    );
    let builder = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr);
    let _ = if json {
        builder.json().try_init()
    } else {
        builder.with_ansi(ansi).try_init()
    };
}

/// Whether human-readable logs get ANSI colour: only on a terminal, and not
/// when `NO_COLOR` is set to a non-empty value.
pub fn use_colour(stderr_is_terminal: bool, no_color: Option<&std::ffi::OsStr>) -> bool {
    stderr_is_terminal && no_color.is_none_or(|v| v.is_empty())
}

#[cfg(test)]
mod tests {
    use super::use_colour;
    use std::ffi::OsStr;

    #[test]
    fn colour_only_on_a_terminal_without_no_color() {
        assert!(use_colour(true, None));
        assert!(
            use_colour(true, Some(OsStr::new(""))),
            "empty NO_COLOR is unset"
        );
        assert!(!use_colour(true, Some(OsStr::new("1"))));
        assert!(!use_colour(false, None));
        assert!(!use_colour(false, Some(OsStr::new(""))));
    }
}
