//! `reckon sim --live`: the simulator's sensor models in real time, on
//! pseudo-terminals, for a `reckon run` to attach to as on a vehicle.
//!
//! * Own vehicle (default): the scenario's mission is flown in real time and
//!   `sim::autopilot` (ArduSub-like) serves MAVLink on `--mavlink`
//!   (`udpin:HOST:PORT` or `tcpin:HOST:PORT`).
//! * `--truth-from tcpout:HOST:PORT`: an ArduPilot SITL's true state
//!   (SIM_STATE, requested at 20 Hz with MAV_CMD_SET_MESSAGE_INTERVAL) drives
//!   the same sensor models ([`Simulator::step_external`]); the SITL's
//!   simulated GPS is switched off (`SIM_GPS1_ENABLE = 0`) below
//!   `--gps-off-depth-m` and on again above `--gps-on-depth-m` and at exit.
//!   A refused connection is retried with back-off; `--set-params` sets the
//!   experiment's parameters (`params`), `--fly` flies the scenario's
//!   mission on the SITL (`fly`), and the error of what the autopilot
//!   received and estimated is printed at the end (`report`).
//!
//! The DVL and heading sensor write their wire formats to the masters of
//! raw pseudo-terminals whose slave paths are printed (and written into
//! `--write-config`, a ready `reckon run` configuration). `--truth-csv`
//! records the truth as the fixture's `truth.csv`.

use crate::link::dialect::apm::MavMessage;
use crate::link::dialect::AnyMessage;
use crate::sim::autopilot::{self, SimAutopilot, SimAutopilotConfig, SimTransport};
use crate::sim::scenario::{DvlFormat, Scenario};
use crate::sim::{Port, Simulator, TruthState};
use anyhow::{bail, Context};
use std::fs::File;
use std::io::Write;
use std::net::SocketAddr;
use std::os::fd::{AsRawFd, OwnedFd};
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

mod fly;
mod params;
mod report;
mod sitl;
pub use params::{parm_file, Gps1};
use sitl::truth_from;
pub use sitl::truth_from_sim_state;

/// Options of the live mode (the `--live` flags of `reckon sim`).
#[derive(Debug, Clone)]
pub struct LiveOptions {
    pub mavlink: String,
    pub truth_from: Option<String>,
    pub duration_s: Option<f64>,
    pub write_config: Option<PathBuf>,
    pub truth_csv: Option<PathBuf>,
    pub gps_off_depth_m: f64,
    pub gps_on_depth_m: f64,
    pub surface_alt_m: f64,
    pub status_every_s: f64,
    /// With `truth_from`: the URL `reckon run` uses to reach the SITL (for `--write-config`).
    pub reckon_mavlink: String,
    /// With `truth_from`: set the experiment's parameters first (`--set-params`, `--fly`).
    pub set_params: bool,
    /// With `truth_from`: fly the scenario's mission on the SITL (`--fly`).
    pub fly: bool,
    /// The SITL's simulated GPS1 that `set_params` selects (`--gps1`).
    pub gps1: Gps1,
}

/// A simulated serial device: the master of a raw pseudo-terminal.
/// Non-blocking: bytes that do not fit (nobody reading) are dropped, as a
/// UART with nobody listening would. The slave is kept open so the port
/// exists (and keeps its raw mode) before and between `reckon run`s.
struct PtyPort {
    master: File,
    _slave: OwnedFd,
    slave_path: PathBuf,
    dropped_bytes: u64,
}

impl PtyPort {
    fn open() -> anyhow::Result<PtyPort> {
        use nix::fcntl::{fcntl, FcntlArg, FdFlag, OFlag};
        use nix::sys::termios;
        let pty = nix::pty::openpty(None, None).context("openpty")?;
        let mut t = termios::tcgetattr(&pty.slave).context("tcgetattr")?;
        termios::cfmakeraw(&mut t);
        termios::tcsetattr(&pty.slave, termios::SetArg::TCSANOW, &t).context("tcsetattr")?;
        let slave_path = nix::unistd::ttyname(&pty.slave).context("ttyname")?;
        let fl = fcntl(pty.master.as_raw_fd(), FcntlArg::F_GETFL).context("F_GETFL")?;
        fcntl(
            pty.master.as_raw_fd(),
            FcntlArg::F_SETFL(OFlag::from_bits_truncate(fl) | OFlag::O_NONBLOCK),
        )
        .context("F_SETFL")?;
        for fd in [pty.master.as_raw_fd(), pty.slave.as_raw_fd()] {
            fcntl(fd, FcntlArg::F_SETFD(FdFlag::FD_CLOEXEC)).context("F_SETFD")?;
        }
        Ok(PtyPort {
            master: File::from(pty.master),
            _slave: pty.slave,
            slave_path,
            dropped_bytes: 0,
        })
    }

    fn send(&mut self, bytes: &[u8]) {
        if bytes.is_empty() {
            return;
        }
        match (&self.master).write(bytes) {
            Ok(n) => self.dropped_bytes += (bytes.len() - n) as u64,
            Err(_) => self.dropped_bytes += bytes.len() as u64,
        }
    }
}

fn unix_now_us() -> u64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map(|d| d.as_micros() as u64)
        .unwrap_or(0)
}

/// `udpin:HOST:PORT` / `tcpin:HOST:PORT` → where the simulated autopilot listens.
fn parse_listen(url: &str) -> anyhow::Result<(SimTransport, SocketAddr)> {
    let (transport, rest) = if let Some(r) = url.strip_prefix("udpin:") {
        (SimTransport::Udp, r)
    } else if let Some(r) = url.strip_prefix("tcpin:") {
        (SimTransport::Tcp, r)
    } else {
        bail!("--mavlink {url}: expected udpin:HOST:PORT or tcpin:HOST:PORT");
    };
    let addr = rest
        .parse()
        .with_context(|| format!("--mavlink {url}: not an address HOST:PORT"))?;
    Ok((transport, addr))
}

/// The `reckon run` configuration for these ports (config/sim-loopback.toml
/// with the real paths and URL).
fn reckon_config(
    scenario: &Scenario,
    url: &str,
    dvl: &Path,
    heading: &Path,
    surface_depth_m: f64,
) -> String {
    let dvl_protocol = match scenario.dvl.format {
        DvlFormat::Wrz => "wl-serial",
        DvlFormat::Pd6 => "pd6",
    };
    format!(
        "# Written by `reckon sim --live` (scenario {name}): run\n\
         #   reckon run --config THIS_FILE\n\
         state_file = \"sim-state.json\"\n\n\
         [mavlink]\nurl = \"{url}\"\ndepth_source = \"scaled_pressure2\"\nstream_hz = 10.0\nreconnect_max_s = 2.0\n\n\
         [nav]\ndvl_latency_ms = {lat}\n\n\
         [nav.surfacing]\ndwell_s = 2.0\nsurface_depth_m = {surface_depth_m}\n\n\
         [nav.calibration]\nmin_baseline_m = 20.0\n{heading_model}\n\
         [dvl]\npath = \"{dvl}\"\nprotocol = \"{dvl_protocol}\"\n\n\
         [heading]\npath = \"{heading}\"\nprotocol = \"nmea\"\n\n\
         [outputs.gps_input]\nenabled = true\ngps_id = 1\nhandover = \"yield\"\n\n\
         [recorder]\nenabled = true\ndir = \"logs\"\n",
        name = scenario.name,
        lat = scenario.nav.dvl_latency_ms,
        // The scenario's heading class decides the model, as in the fast run.
        heading_model = match crate::sim::run::heading_model(scenario) {
            crate::nav::HeadingModel::Deviation => "heading_model = \"deviation\"\n",
            crate::nav::HeadingModel::Constant => "",
        },
        dvl = dvl.display(),
        heading = heading.display(),
    )
}

/// One truth.csv row (the fixture's columns).
fn truth_row(unix_us: u64, t: &TruthState, roll_deg: f64, pitch_deg: f64) -> String {
    format!(
        "{:.6},{},{},{:.3},{:.4},{:.4},{:.4},{:.3},{:.3},{:.3}\n",
        unix_us as f64 * 1e-6,
        (t.lat_deg * 1e7).round() as i64,
        (t.lon_deg * 1e7).round() as i64,
        -t.depth_m,
        t.velocity_ned_m_s[0],
        t.velocity_ned_m_s[1],
        t.velocity_ned_m_s[2],
        t.heading_deg,
        roll_deg,
        pitch_deg
    )
}

struct Outputs {
    dvl: PtyPort,
    heading: PtyPort,
    csv: Option<std::io::BufWriter<File>>,
}

impl Outputs {
    fn open(scenario: &Scenario, opts: &LiveOptions, reckon_url: &str) -> anyhow::Result<Outputs> {
        let dvl = PtyPort::open()?;
        let heading = PtyPort::open()?;
        // stdout: the ports (a user or a script reads them from here).
        println!("dvl: {}", dvl.slave_path.display());
        println!("heading: {}", heading.slave_path.display());
        println!("mavlink: {reckon_url}");
        if let Some(p) = &opts.write_config {
            std::fs::write(
                p,
                reckon_config(
                    scenario,
                    reckon_url,
                    &dvl.slave_path,
                    &heading.slave_path,
                    // ArduSub SITL boots at 0.48 m, sits at ~0.19 m in
                    // ALT_HOLD at the surface, and its SCALED_PRESSURE2 reads
                    // up to 0.4 m there (docs/sitl.md).
                    if opts.truth_from.is_some() { 1.0 } else { 0.5 },
                ),
            )
            .with_context(|| format!("writing {}", p.display()))?;
            println!("config: {}", p.display());
        }
        let csv = match &opts.truth_csv {
            Some(p) => {
                let mut w = std::io::BufWriter::new(
                    File::create(p).with_context(|| format!("creating {}", p.display()))?,
                );
                w.write_all(b"t_unix,lat_e7,lon_e7,alt_m,vn,ve,vd,yaw_deg,roll_deg,pitch_deg\n")?;
                Some(w)
            }
            None => None,
        };
        println!("ready");
        let _ = std::io::stdout().flush();
        Ok(Outputs { dvl, heading, csv })
    }

    fn write_step(&mut self, step: &crate::sim::Step) {
        self.dvl.send(&step.bytes_for(Port::Dvl));
        self.heading.send(&step.bytes_for(Port::Heading));
    }
}

/// Run the live mode until `--duration-s`, the end of the mission (own
/// vehicle), or Ctrl-C / SIGTERM.
pub fn main(mut scenario: Scenario, seed: u64, opts: LiveOptions) -> anyhow::Result<()> {
    anyhow::ensure!(
        opts.duration_s.is_none_or(|d| d > 0.0 && d.is_finite()),
        "--duration-s must be a positive number of seconds"
    );
    anyhow::ensure!(
        opts.gps_on_depth_m < opts.gps_off_depth_m,
        "--gps-on-depth-m must be shallower than --gps-off-depth-m"
    );
    // The sensors' timestamps (wrz time of validity) are real UTC.
    scenario.start.unix_time_s = unix_now_us() as f64 * 1e-6;
    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()?;
    rt.block_on(async move {
        let (tx, stop) = tokio::sync::watch::channel(false);
        tokio::spawn(async move {
            super::run::wait_for_signal().await;
            tracing::info!("signal received: shutting down");
            let _ = tx.send(true);
        });
        match opts.truth_from.clone() {
            None => own_vehicle(scenario, seed, opts, stop).await,
            Some(url) => truth_from(scenario, seed, opts, &url, stop).await,
        }
    })
}

async fn own_vehicle(
    scenario: Scenario,
    seed: u64,
    opts: LiveOptions,
    mut stop: tokio::sync::watch::Receiver<bool>,
) -> anyhow::Result<()> {
    let (transport, bind) = parse_listen(&opts.mavlink)?;
    let mut sim = Simulator::new(&scenario, seed)?;
    let first = sim.step_until(0);
    let shared = Arc::new(Mutex::new(first.autopilot_truth(true)));
    let truth_src = shared.clone();
    let cfg = SimAutopilotConfig {
        transport,
        surface_depth_m: scenario.gps.antenna_depth_m,
        ..Default::default()
    };
    let ap = SimAutopilot::start_at(
        cfg,
        move |_t: f64| *truth_src.lock().unwrap_or_else(|p| p.into_inner()),
        bind,
    )
    .await
    .with_context(|| format!("binding {}", opts.mavlink))?;
    // The parameters of the fixture's ArduSub SITL (tests/fixtures/ardusub-sitl/ardusub.parm),
    // so `reckon check --probe-s` reads what a real one would answer.
    for (name, value) in ARDUSUB_PARAMS {
        ap.set_param(name, *value);
    }
    let reckon_url = ap.url();
    let mut out = Outputs::open(&scenario, &opts, &reckon_url)?;
    tracing::info!(
        scenario = %scenario.name, seed, autopilot = %ap.addr(),
        dvl = %out.dvl.slave_path.display(), heading = %out.heading.slave_path.display(),
        "live simulation: point `reckon run` at these ports and at {reckon_url}"
    );
    let t0 = Instant::now();
    let mut tick = tokio::time::interval(Duration::from_millis(10));
    tick.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Skip);
    let mut next_status_s = 0.0;
    let mut next_csv_us = 0u64;
    loop {
        tokio::select! {
            _ = stop.changed() => break,
            _ = tick.tick() => {}
        }
        let elapsed = t0.elapsed();
        if opts.duration_s.is_some_and(|d| elapsed.as_secs_f64() >= d) {
            tracing::info!("--duration-s reached");
            break;
        }
        let step = sim.step_until(elapsed.as_micros() as u64);
        out.write_step(&step);
        *shared.lock().unwrap_or_else(|p| p.into_inner()) = step.autopilot_truth(true);
        if let Some(w) = out.csv.as_mut() {
            if step.truth.time_us >= next_csv_us {
                // A 20 Hz grid: a late tick must not stretch later intervals.
                next_csv_us = (step.truth.time_us / 50_000 + 1) * 50_000;
                let _ = w.write_all(truth_row(unix_now_us(), &step.truth, 0.0, 0.0).as_bytes());
            }
        }
        let t_s = elapsed.as_secs_f64();
        if t_s >= next_status_s {
            next_status_s += opts.status_every_s;
            status_line(t_s, &step, &ap);
        }
        if sim.is_finished() {
            tracing::info!("mission finished");
            break;
        }
    }
    if let Some(mut w) = out.csv.take() {
        w.flush()?;
    }
    tracing::info!(
        dvl_dropped_bytes = out.dvl.dropped_bytes,
        heading_dropped_bytes = out.heading.dropped_bytes,
        "live simulation stopped"
    );
    Ok(())
}

/// ArduSub parameters for reckon's GPS_INPUT as GPS2 (docs/sitl.md).
const ARDUSUB_PARAMS: &[(&str, f32)] = &[
    ("GPS1_TYPE", 1.0),
    ("GPS2_TYPE", 14.0),
    ("GPS_AUTO_SWITCH", 1.0),
    ("GPS_PRIMARY", 0.0),
    ("EK3_SRC1_POSXY", 3.0),
    ("EK3_SRC1_VELXY", 3.0),
    ("EK3_SRC1_POSZ", 1.0),
];

/// The simulated ArduSub's primary GPS, as a ground station would name it.
fn primary_name(p: crate::sim::gps_primary::Primary) -> &'static str {
    use crate::sim::gps_primary::Primary;
    match p {
        Primary::Gps1 => "GPS1",
        Primary::Gps2 => "GPS2 (reckon)",
        Primary::Blended => "blended",
    }
}

/// One log line: where the vehicle is, what reckon's last GPS_INPUT said
/// and which GPS the simulated ArduSub navigates on.
fn status_line(t_s: f64, step: &crate::sim::Step, ap: &SimAutopilot) {
    let rx = ap.received();
    let gps_inputs = autopilot::count(&rx, 232);
    let last = rx.iter().rev().find_map(|r| match &r.msg {
        AnyMessage::Apm(MavMessage::GPS_INPUT(g)) => Some(g.clone()),
        _ => None,
    });
    let truth = step.truth.position();
    match last {
        Some(g) => {
            let p = crate::geo::GeoPoint::from_degrees(g.lat as f64 * 1e-7, g.lon as f64 * 1e-7);
            let err_m = crate::geo::EllipsoidName::Wgs84
                .ellipsoid()
                .distance_m(p, truth);
            tracing::info!(
                t_s = format!("{t_s:.1}"),
                depth_m = format!("{:.2}", step.truth.depth_m),
                surfaced = step.at_surface,
                gps_inputs,
                gps_input_error_m = format!("{err_m:.2}"),
                horiz_accuracy_m = g.horiz_accuracy,
                fix_type = g.fix_type as u8,
                gps_primary = ap.gps_primary().map_or("-", primary_name),
                "live"
            );
        }
        None => tracing::info!(
            t_s = format!("{t_s:.1}"),
            depth_m = format!("{:.2}", step.truth.depth_m),
            surfaced = step.at_surface,
            "live: no GPS_INPUT from reckon yet"
        ),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::link::dialect::apm;

    #[test]
    fn listen_urls_parse_and_bad_ones_are_refused() {
        let (t, a) = parse_listen("udpin:127.0.0.1:14551").unwrap();
        assert_eq!(t, SimTransport::Udp);
        assert_eq!(a.port(), 14551);
        assert_eq!(
            parse_listen("tcpin:0.0.0.0:5760").unwrap().0,
            SimTransport::Tcp
        );
        assert!(parse_listen("udpout:127.0.0.1:1").is_err());
        assert!(parse_listen("tcpin:localhost").is_err());
    }

    #[test]
    fn sim_state_becomes_truth_with_depth_and_heading() {
        let s = apm::SIM_STATE_DATA {
            lat: 47.6,
            lon: -122.3,
            lat_int: 476_000_100,
            lon_int: -1_223_000_000,
            alt: -4.5,
            vn: 1.0,
            ve: -1.0,
            vd: 0.2,
            yaw: -std::f32::consts::FRAC_PI_2,
            ..Default::default()
        };
        let (t, _, _) = truth_from_sim_state(&s, 7, 0.0).unwrap();
        assert_eq!(t.time_us, 7);
        assert!((t.lat_deg - 47.60001).abs() < 1e-9);
        assert!((t.depth_m - 4.5).abs() < 1e-6);
        assert!((t.heading_deg - 270.0).abs() < 1e-4);
        assert_eq!(t.velocity_ned_m_s, [1.0, -1.0, 0.2f32 as f64]);
        let bad = apm::SIM_STATE_DATA {
            vn: f32::NAN,
            ..s.clone()
        };
        assert!(truth_from_sim_state(&bad, 0, 0.0).is_none());
        let old = apm::SIM_STATE_DATA {
            lat_int: 0,
            lon_int: 0,
            ..s
        };
        let (t, _, _) = truth_from_sim_state(&old, 0, 0.0).unwrap();
        assert!(
            (t.lat_deg - 47.6).abs() < 1e-5,
            "float lat used without lat_int"
        );
    }

    #[test]
    fn the_written_config_loads() {
        let s = Scenario::load("lake").unwrap();
        let d = tempfile::tempdir().unwrap();
        let p = d.path().join("reckon.toml");
        let (dvl, hdg) = (PtyPort::open().unwrap(), PtyPort::open().unwrap());
        std::fs::write(
            &p,
            reckon_config(
                &s,
                "udpout:127.0.0.1:14551",
                &dvl.slave_path,
                &hdg.slave_path,
                0.5,
            ),
        )
        .unwrap();
        let cfg = crate::app::config::Config::load(&p).unwrap();
        assert_eq!(cfg.mavlink.url, "udpout:127.0.0.1:14551");
        assert_eq!(cfg.nav.dvl_latency_ms, 20.0);
        assert_eq!(cfg.dvl.unwrap().path, dvl.slave_path);
        assert_eq!(cfg.nav.calibration.heading_model, None);
        // A magnetic scenario's config asks for the deviation model.
        let m = Scenario::load("magnetic").unwrap();
        let text = reckon_config(
            &m,
            "udpout:127.0.0.1:14551",
            &dvl.slave_path,
            &hdg.slave_path,
            0.5,
        );
        std::fs::write(&p, text).unwrap();
        let cfg = crate::app::config::Config::load(&p).unwrap();
        assert_eq!(
            cfg.nav.calibration.heading_model,
            Some(crate::nav::HeadingModel::Deviation)
        );
    }
}
