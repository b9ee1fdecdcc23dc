//! `reckon check --config FILE [--probe-s N]`: validate a configuration
//! (refusing it with one message naming the key, as `run` does), print what
//! it will do and which autopilot parameters its outputs need, and
//! optionally probe the autopilot link for a vehicle heartbeat.

use crate::app::config::Config;
use crate::link::protocol::{ProtocolConfig, ProtocolEvent};
use crate::link::task::{spawn_link, Clock, LinkEvent, LinkTaskConfig};
use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::Arc;
use std::time::{Duration, Instant};

#[derive(clap::Args, Debug)]
pub struct Args {
    /// The TOML configuration.
    #[arg(long, short)]
    pub config: PathBuf,
    /// Also connect to the autopilot and wait this long (s) for its heartbeat.
    #[arg(long, default_value_t = 0.0)]
    pub probe_s: f64,
    /// Do not require the serial devices to exist (checking a config for another machine).
    #[arg(long)]
    pub skip_devices: bool,
}

pub fn main(args: Args) -> anyhow::Result<ExitCode> {
    let cfg = Config::load_with(&args.config, !args.skip_devices)?;
    println!("{}: ok", args.config.display());
    println!(
        "  mavlink: {} (component {}, system id {})",
        cfg.mavlink.url,
        cfg.mavlink.component_id,
        cfg.mavlink
            .system_id
            .map_or("learned from the vehicle".to_string(), |s| s.to_string())
    );
    match (&cfg.dvl, &cfg.dvl_tcp) {
        (Some(d), _) => println!("  dvl: {} @ {} ({:?})", d.path, d.baud, d.protocol),
        (None, Some(t)) => println!("  dvl: tcp {} ({:?})", t.socket_address(), t.protocol),
        (None, None) => {}
    }
    match &cfg.heading {
        Some(h) => println!("  heading: {} @ {} ({:?})", h.path, h.baud, h.protocol),
        None => println!("  heading: ATTITUDE.yaw from the autopilot"),
    }
    let params = cfg.outputs.required_parameters();
    if params.is_empty() {
        println!("  outputs: none enabled (reckon will only listen and announce)");
    }
    for (output, p) in params {
        println!("  output {output}: {p}");
    }
    if let Some(s) = &cfg.state_file {
        println!("  state file: {}", s.display());
    }
    if args.probe_s <= 0.0 {
        return Ok(ExitCode::SUCCESS);
    }
    let url = cfg
        .validate(!args.skip_devices)
        .map_err(|(k, r)| anyhow::anyhow!("{k}: {r}"))?;
    let signing = match &cfg.mavlink.signing {
        Some(s) => Some(Arc::new(
            s.signing_data().map_err(|e| anyhow::anyhow!("{e}"))?,
        )),
        None => None,
    };
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()?;
    let found = rt.block_on(async move {
        let start = Instant::now();
        let clock: Clock = Arc::new(move || start.elapsed().as_micros() as u64);
        let (_stop_tx, stop) = tokio::sync::watch::channel(false);
        let mut link = spawn_link(
            LinkTaskConfig {
                url,
                protocol: ProtocolConfig {
                    system_id: cfg.mavlink.system_id,
                    component_id: cfg.mavlink.component_id,
                    heartbeat_period_us: (1e6 / cfg.mavlink.heartbeat_hz) as u64,
                    stream_interval_us: (1e6 / cfg.mavlink.stream_hz) as u64,
                },
                reconnect_max: Duration::from_secs_f64(cfg.mavlink.reconnect_max_s),
                signing: signing.clone(),
            },
            clock,
            stop,
        );
        let deadline = tokio::time::Instant::now() + Duration::from_secs_f64(args.probe_s);
        loop {
            match tokio::time::timeout_at(deadline, link.events.recv()).await {
                Ok(Some(LinkEvent::Protocol {
                    event: ProtocolEvent::VehicleFound(v),
                    ..
                })) => return Some(v),
                Ok(Some(_)) => {}
                Ok(None) | Err(_) => return None,
            }
        }
    });
    match found {
        Some(v) => {
            println!(
                "  autopilot: system {} component {} ({:?})",
                v.system_id, v.component_id, v.autopilot
            );
            Ok(ExitCode::SUCCESS)
        }
        None => {
            println!(
                "  autopilot: no vehicle heartbeat within {} s",
                args.probe_s
            );
            Ok(ExitCode::from(1))
        }
    }
}
