//! `reckon run --config FILE`: the live bridge (sensors in, MAVLink out).

use crate::app::config::Config;
use std::path::PathBuf;
use std::process::ExitCode;

#[derive(clap::Args, Debug)]
pub struct Args {
    /// The TOML configuration (see config/*.toml).
    #[arg(long, short)]
    pub config: PathBuf,
}

pub fn main(args: Args) -> anyhow::Result<ExitCode> {
    let cfg = Config::load(&args.config)?;
    tracing::info!(
        version = env!("CARGO_PKG_VERSION"),
        config = %args.config.display(),
        url = %cfg.mavlink.url,
        dvl = ?cfg.dvl.as_ref().map(|d| d.path.clone()).or(cfg.dvl_tcp.as_ref().map(|t| t.socket_address())),
        heading = ?cfg.heading.as_ref().map(|h| h.path.clone()),
        outputs = ?cfg.outputs,
        "reckon run starting"
    );
    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()?;
    rt.block_on(async move {
        let (tx, rx) = tokio::sync::watch::channel(false);
        let signal = shutdown_signal();
        tokio::spawn(async move {
            signal.await;
            tracing::info!("signal received: shutting down");
            let _ = tx.send(true);
        });
        crate::app::run::run(cfg, rx).await
    })?;
    Ok(ExitCode::SUCCESS)
}

/// The first SIGTERM or SIGINT. The handlers are registered when this is
/// called, not when the future is first polled: a signal that comes before
/// the task awaiting it has run (a loaded machine, a supervisor stopping
/// reckon right after it started) still shuts down cleanly instead of
/// taking the default action.
pub(crate) fn shutdown_signal() -> impl std::future::Future<Output = ()> {
    #[cfg(unix)]
    {
        use tokio::signal::unix::{signal, SignalKind};
        let handlers = (
            signal(SignalKind::terminate()),
            signal(SignalKind::interrupt()),
        );
        async move {
            match handlers {
                (Ok(mut term), Ok(mut int)) => {
                    tokio::select! {
                        _ = term.recv() => {}
                        _ = int.recv() => {}
                    }
                }
                _ => {
                    let _ = tokio::signal::ctrl_c().await;
                }
            }
        }
    }
    #[cfg(not(unix))]
    {
        async {
            let _ = tokio::signal::ctrl_c().await;
        }
    }
}

/// [`shutdown_signal`], registered at the first poll.
pub(crate) async fn wait_for_signal() {
    shutdown_signal().await
}
