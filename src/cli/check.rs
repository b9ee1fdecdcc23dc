//! `reckon check --config FILE [--probe-s N] [--devices-s N]`: validate a
//! configuration (refusing it with one message naming the key, as `run`
//! does), print what it will do and which autopilot parameters its outputs
//! need; optionally probe the autopilot link for a vehicle heartbeat and read
//! those parameters (PARAM_REQUEST_READ → PARAM_VALUE: set / wrong / no
//! answer), and open the sensor ports to report what each device says
//! (samples decoded, rejects, detected format).
//!
//! Exit status: 0 all good, 1 a probe failed (no heartbeat, a parameter
//! set wrong, a device that delivered no sample), 2 a bad configuration.

use crate::app::config::Config;
use crate::link::config::{GpsHandover, GpsInputConfig};
use crate::link::protocol::ProtocolConfig;
use crate::link::task::{link_task, Clock, LinkTaskConfig};
use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::Arc;
use std::time::{Duration, Instant};

mod autopilot;
mod devices;
mod params;
use autopilot::probe_autopilot;
pub use autopilot::AutopilotReport;
use devices::{magnetic_heading_advice, probe_devices};
pub use params::{wanted_params, ParamWant, Verdict, Want};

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
    /// Also open the sensor ports (serial / TCP) for this long (s) and report what each says.
    #[arg(long, default_value_t = 0.0)]
    pub devices_s: f64,
}

pub fn main(args: Args) -> anyhow::Result<ExitCode> {
    let cfg = Config::load_with(&args.config, !args.skip_devices)?;
    print_config(&args.config, &cfg);
    if args.probe_s <= 0.0 && args.devices_s <= 0.0 {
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
    let (devices, autopilot) = rt.block_on(async {
        let start = Instant::now();
        let clock: Clock = Arc::new(move || start.elapsed().as_micros() as u64);
        let devices = async {
            if args.devices_s > 0.0 {
                probe_devices(&cfg, Duration::from_secs_f64(args.devices_s), clock.clone()).await
            } else {
                Vec::new()
            }
        };
        let autopilot = async {
            if args.probe_s <= 0.0 {
                return None;
            }
            let (_stop_tx, stop) = tokio::sync::watch::channel(false);
            let (link, link_future) = link_task(
                LinkTaskConfig {
                    url,
                    protocol: ProtocolConfig {
                        system_id: cfg.mavlink.system_id,
                        component_id: cfg.mavlink.component_id,
                        heartbeat_period_us: (1e6 / cfg.mavlink.heartbeat_hz) as u64,
                        stream_interval_us: (1e6 / cfg.mavlink.stream_hz) as u64,
                        bind_window_us: crate::link::protocol::BIND_WINDOW_US,
                    },
                    reconnect_max: Duration::from_secs_f64(cfg.mavlink.reconnect_max_s),
                    signing: signing.clone(),
                    tap: None,
                },
                clock.clone(),
                stop,
            );
            let link_join = tokio::spawn(link_future);
            let window = Duration::from_secs_f64(args.probe_s);
            let report = probe_autopilot(link, &cfg.outputs, window).await;
            link_join.abort();
            Some(report)
        };
        tokio::join!(devices, autopilot)
    });
    let mut ok = true;
    let model = crate::app::config::resolve_heading_model(&cfg.nav, &cfg.mavlink);
    for d in &devices {
        println!("  {}", d.line());
        ok &= d.samples > 0;
        if let Some(advice) = magnetic_heading_advice(d, model) {
            println!("  {advice}");
        }
    }
    if let Some(report) = &autopilot {
        ok &= print_autopilot(report, args.probe_s, &cfg);
    }
    Ok(if ok {
        ExitCode::SUCCESS
    } else {
        ExitCode::from(1)
    })
}

/// What the configuration says, one line per part.
fn print_config(path: &std::path::Path, cfg: &Config) {
    println!("{}: ok", path.display());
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
    println!("  {}", heading_model_line(cfg));
    let params = cfg.outputs.required_parameters();
    if params.is_empty() {
        println!("  outputs: none enabled (reckon will only listen and announce)");
    }
    for (output, p) in params {
        println!("  output {output}: {p}");
    }
    let g = &cfg.outputs.gps_input;
    if g.enabled {
        match g.handover {
            GpsHandover::Yield => println!(
                "  gps_input handover: yield (fix_type 1 while the vehicle's GPS{} has held a 3D fix for {} s; reckon's fix again when it loses it or is silent {} s)",
                cfg.mavlink.gps_instance + 1,
                g.handover_settle_s,
                g.handover_max_age_s
            ),
            GpsHandover::Off => println!(
                "  gps_input handover: off (fix type by sigma, {} satellites, at the surface too)",
                g.satellites_visible
            ),
        }
    }
    if let Some(s) = &cfg.state_file {
        println!("  state file: {}", s.display());
    }
}

/// What heading model the navigator will use, and for the deviation
/// model what the user must do to get it identified.
pub fn heading_model_line(cfg: &Config) -> String {
    use crate::nav::HeadingModel;
    let model = crate::app::config::resolve_heading_model(&cfg.nav, &cfg.mavlink);
    let why = if cfg.nav.calibration.heading_model.is_some() {
        "configured"
    } else if model == HeadingModel::Deviation {
        "the autopilot's compass yaw is the heading"
    } else {
        "default for a serial heading sensor; set heading_model = \"deviation\" for a magnetic compass or AHRS"
    };
    match (model, &cfg.nav.calibration.deviation) {
        (HeadingModel::Constant, _) => format!("heading model: constant k, β ({why})"),
        (HeadingModel::Deviation, Some(m)) => format!(
            "heading model: deviation ({why}), starting from the configured {} harmonic(s) model (±{:.1}°)",
            m.harmonics(),
            m.departure_deg().0
        ),
        (HeadingModel::Deviation, None) => format!(
            "heading model: deviation ({why}); none identified yet: do a compass swing at the surface with GPS (a slow circle, or a box of 100–150 m sides) and survey at several headings, then `reckon calibrate` prints it"
        ),
    }
}

/// The autopilot probe's lines; false when something is wrong.
fn print_autopilot(report: &AutopilotReport, probe_s: f64, cfg: &Config) -> bool {
    println!("  {}", link_counters_line(&report.link));
    for o in &report.others {
        println!(
            "  another autopilot heard, ignored: {o} ({:?})",
            o.autopilot
        );
    }
    match report {
        AutopilotReport {
            vehicle: None,
            ambiguous,
            ..
        } if !ambiguous.is_empty() => {
            println!(
                "  autopilot: {} autopilots heard ({}): reckon binds to none; set [mavlink] system_id to the vehicle's",
                ambiguous.len(),
                crate::link::protocol::vehicles_text(ambiguous)
            );
            false
        }
        AutopilotReport { vehicle: None, .. } => {
            println!("  autopilot: no vehicle heartbeat within {} s", probe_s);
            false
        }
        AutopilotReport {
            vehicle: Some(v),
            params,
            ..
        } => {
            println!(
                "  autopilot: system {} component {} ({:?})",
                v.system_id, v.component_id, v.autopilot
            );
            let mut ok = true;
            for (want, value) in params {
                let verdict = want.judge(value.clone());
                ok &= verdict != Verdict::Wrong;
                println!("  param {}", want.line(value.clone(), verdict));
            }
            if let Some((verdict, line)) = handover_line(report, cfg) {
                ok &= verdict != Verdict::Wrong;
                println!("  handover: {line}");
            }
            ok
        }
    }
}

/// What the link met during the probe besides the vehicle's frames (the
/// link task's counters; docs/link.md, "Framing").
pub fn link_counters_line(s: &crate::link::task::LinkStats) -> String {
    format!(
        "link: {} frames; {} bytes skipped; rejected: {} CRC, {} unknown id, {} signature, \
         {} undecodable; ignored: {} of other systems, {} of other components, \
         {} before a vehicle was bound; {} other autopilots heard",
        s.frames,
        s.skipped_bytes,
        s.crc_failed,
        s.unknown_id,
        s.bad_signature,
        s.undecodable,
        s.other_system,
        s.other_component,
        s.unbound,
        s.other_autopilots
    )
}

/// The handover line of a probe that read GPS_AUTO_SWITCH (ArduSub with
/// GPS_INPUT on), else `None`.
fn handover_line(report: &AutopilotReport, cfg: &Config) -> Option<(Verdict, String)> {
    if !cfg.outputs.gps_input.enabled {
        return None;
    }
    let value = |name: &str| {
        report
            .params
            .iter()
            .find(|(w, _)| w.names.iter().any(|n| n == name))
            .map(|(_, v)| v.as_ref().map(|(_, x)| *x))
    };
    let auto_switch = value("GPS_AUTO_SWITCH")?;
    let primary = value("GPS_PRIMARY").flatten();
    Some(handover_advice(
        auto_switch,
        primary,
        &cfg.outputs.gps_input,
        cfg.mavlink.gps_instance,
    ))
}

/// What the vehicle will do with reckon's GPS_INPUT (instance `g.gps_id`)
/// and its own GPS (instance `vehicle`) under ArduPilot's
/// `GPS_AUTO_SWITCH` / `GPS_PRIMARY` (`AP_GPS::update_primary`; docs/link.md
/// "Surface handover"), and whether that works: `Wrong` when reckon's GPS
/// is never used, or the vehicle is left without a GPS fix at the surface,
/// or flies on reckon's filtered fix there whatever its own GPS has.
pub fn handover_advice(
    auto_switch: Option<f32>,
    primary: Option<f32>,
    g: &GpsInputConfig,
    vehicle: u8,
) -> (Verdict, String) {
    let (r, v) = (g.gps_id + 1, vehicle + 1);
    let Some(mode) = auto_switch.map(|x| x.round() as i64) else {
        return (
            Verdict::NoAnswer,
            "GPS_AUTO_SWITCH unknown: cannot say which GPS the vehicle will use".into(),
        );
    };
    // ArduPilot takes an out-of-range GPS_PRIMARY as 0.
    let (p, p_note) = match primary.map(|x| x.round() as i64) {
        Some(p @ 0..=1) => (p as u8, String::new()),
        Some(p) => (0, format!(" (GPS_PRIMARY {p} counts as 0)")),
        None => (0, " (GPS_PRIMARY unknown: 0 assumed)".to_string()),
    };
    let yields = g.handover == GpsHandover::Yield;
    let settle = g.handover_settle_s;
    let (verdict, what) = match mode {
        0 if p == vehicle => (
            Verdict::Wrong,
            format!("GPS_AUTO_SWITCH 0 (use primary), GPS_PRIMARY {p}: always GPS{v}, reckon's GPS{r} is never used; set GPS_AUTO_SWITCH 1 or 4"),
        ),
        0 if yields => (
            Verdict::Wrong,
            format!("GPS_AUTO_SWITCH 0 (use primary), GPS_PRIMARY {p}: always reckon's GPS{r}, which says no fix at the surface (handover = \"yield\"): no GPS at the surface; set GPS_AUTO_SWITCH 1 or 4"),
        ),
        0 => (
            Verdict::Ok,
            format!("GPS_AUTO_SWITCH 0 (use primary), GPS_PRIMARY {p}: always reckon's GPS{r}, at the surface its filtered GPS fix (GPS{v} is never used)"),
        ),
        1 if yields => (
            Verdict::Ok,
            format!("GPS_AUTO_SWITCH 1 (use best): GPS{v} once it has held a 3D fix for {settle} s (reckon then says no fix), reckon's GPS{r} at once when GPS{v} loses it"),
        ),
        1 => (
            Verdict::Ok,
            format!(
                "GPS_AUTO_SWITCH 1 (use best), handover = \"off\": after a dive GPS{v} takes over from reckon's GPS{r} only with a better fix than 3D, or with at least {} satellites (after 20 s) / {} (after 5 s); consider handover = \"yield\"",
                g.satellites_visible as u32 + 1,
                g.satellites_visible as u32 + 2
            ),
        ),
        2 if yields => (
            Verdict::Ok,
            format!("GPS_AUTO_SWITCH 2 (blend): reckon's GPS{r} underwater; at the surface blending stops once reckon says no fix ({settle} s after GPS{v} has a 3D fix) and GPS{v} is used"),
        ),
        2 => (
            Verdict::Ok,
            format!("GPS_AUTO_SWITCH 2 (blend), handover = \"off\": at the surface reckon's filtered GPS{r} is blended with GPS{v} by their accuracies; consider handover = \"yield\""),
        ),
        4 if p == vehicle => (
            Verdict::Ok,
            format!("GPS_AUTO_SWITCH 4 (primary if 3D), GPS_PRIMARY {p}: GPS{v} whenever it has a 3D fix, reckon's GPS{r} otherwise"),
        ),
        4 if yields => (
            Verdict::Ok,
            format!("GPS_AUTO_SWITCH 4 (primary if 3D), GPS_PRIMARY {p}: reckon's GPS{r} underwater; at the surface reckon says no fix ({settle} s after GPS{v} has a 3D fix) and GPS{v} is used"),
        ),
        4 => (
            Verdict::Wrong,
            format!("GPS_AUTO_SWITCH 4 (primary if 3D), GPS_PRIMARY {p}: reckon's GPS{r} whenever it reports a 3D fix, at the surface too; set handover = \"yield\" or GPS_PRIMARY {vehicle}"),
        ),
        m => (
            Verdict::Wrong,
            format!("GPS_AUTO_SWITCH {m} is not 0, 1, 2 or 4"),
        ),
    };
    (verdict, format!("{what}{p_note}"))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::link::config::OutputsConfig;

    #[test]
    fn heading_model_line_tells_what_to_do() {
        let text = std::fs::read_to_string(
            std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("config/sim-loopback.toml"),
        )
        .unwrap();
        let mut cfg = Config::from_toml(&text, "sim-loopback.toml").unwrap();
        cfg.nav.calibration.heading_model = None;
        cfg.mavlink.attitude_heading = crate::link::config::AttitudeHeading::Off;
        assert!(heading_model_line(&cfg).starts_with("heading model: constant"));
        cfg.mavlink.attitude_heading = crate::link::config::AttitudeHeading::Always;
        let line = heading_model_line(&cfg);
        assert!(
            line.contains("deviation") && line.contains("compass swing"),
            "{line}"
        );
    }

    #[test]
    fn wanted_parameters_follow_the_outputs_and_the_autopilot() {
        let mut o = OutputsConfig::default();
        o.gps_input.enabled = true;
        o.gps_input.gps_id = 1;
        let w = wanted_params(&o, false);
        assert_eq!(w[0].names, ["GPS2_TYPE", "GPS_TYPE2"]);
        assert_eq!(w[0].want, Want::OneOf(vec![14]));
        assert!(
            wanted_params(&o, true).is_empty(),
            "PX4 has no GPS_INPUT params here"
        );
        // GPS_INPUT and VISION_POSITION_DELTA together: velocity from either.
        o.vision_position_delta.enabled = true;
        let w = wanted_params(&o, false);
        let vel = w.iter().find(|p| p.names == ["EK3_SRC1_VELXY"]).unwrap();
        assert_eq!(vel.want, Want::OneOf(vec![3, 6]));
        assert_eq!(vel.judge(Some(("EK3_SRC1_VELXY".into(), 6.0))), Verdict::Ok);
        assert_eq!(
            vel.judge(Some(("EK3_SRC1_VELXY".into(), 0.0))),
            Verdict::Wrong
        );
        assert_eq!(vel.judge(None), Verdict::NoAnswer);
        let mut px4 = OutputsConfig::default();
        px4.odometry.enabled = true;
        let w = wanted_params(&px4, true);
        assert_eq!(w.len(), 1);
        assert_eq!(w[0].judge(Some(("EKF2_EV_CTRL".into(), 15.0))), Verdict::Ok);
        assert_eq!(
            w[0].judge(Some(("EKF2_EV_CTRL".into(), 4.0))),
            Verdict::Wrong
        );
        let line = w[0].line(Some(("EKF2_EV_CTRL".into(), 4.0)), Verdict::Wrong);
        assert!(line.contains("WRONG") && line.contains("0b101"), "{line}");
        // GPS_INPUT on ArduSub: the two handover parameters are read too.
        let w = wanted_params(&o, false);
        let names: Vec<_> = w.iter().map(|p| p.names[0].as_str()).collect();
        assert!(names.contains(&"GPS_AUTO_SWITCH") && names.contains(&"GPS_PRIMARY"));
    }

    /// Long by design: one table row per GPS_AUTO_SWITCH / GPS_PRIMARY /
    /// handover case, as docs/link.md lists them.
    #[test]
    fn handover_advice_per_gps_auto_switch_and_gps_primary() {
        let off = GpsInputConfig {
            enabled: true,
            gps_id: 1,
            handover: GpsHandover::Off,
            ..Default::default()
        };
        let yields = GpsInputConfig {
            handover: GpsHandover::Yield,
            ..off.clone()
        };
        let v = |a: Option<f32>, p: Option<f32>, g: &GpsInputConfig| handover_advice(a, p, g, 0);
        // (GPS_AUTO_SWITCH, GPS_PRIMARY, handover) → verdict, words.
        type Case<'a> = (
            Option<f32>,
            Option<f32>,
            &'a GpsInputConfig,
            Verdict,
            &'a str,
        );
        let cases: &[Case] = &[
            (
                Some(0.0),
                Some(0.0),
                &yields,
                Verdict::Wrong,
                "reckon's GPS2 is never used",
            ),
            (
                Some(0.0),
                Some(1.0),
                &yields,
                Verdict::Wrong,
                "no GPS at the surface",
            ),
            (
                Some(0.0),
                Some(1.0),
                &off,
                Verdict::Ok,
                "always reckon's GPS2",
            ),
            (
                Some(1.0),
                Some(0.0),
                &yields,
                Verdict::Ok,
                "held a 3D fix for 2 s",
            ),
            (
                Some(1.0),
                Some(0.0),
                &off,
                Verdict::Ok,
                "at least 11 satellites (after 20 s) / 12 (after 5 s)",
            ),
            (Some(2.0), Some(0.0), &yields, Verdict::Ok, "blending stops"),
            (Some(2.0), Some(0.0), &off, Verdict::Ok, "blended with GPS1"),
            (
                Some(4.0),
                Some(0.0),
                &off,
                Verdict::Ok,
                "GPS1 whenever it has a 3D fix",
            ),
            (
                Some(4.0),
                Some(1.0),
                &yields,
                Verdict::Ok,
                "reckon says no fix",
            ),
            (
                Some(4.0),
                Some(1.0),
                &off,
                Verdict::Wrong,
                "at the surface too",
            ),
            (
                Some(3.0),
                Some(0.0),
                &yields,
                Verdict::Wrong,
                "not 0, 1, 2 or 4",
            ),
            (
                None,
                None,
                &yields,
                Verdict::NoAnswer,
                "GPS_AUTO_SWITCH unknown",
            ),
        ];
        for (a, p, g, want, words) in cases {
            let (got, line) = v(*a, *p, g);
            assert_eq!(got, *want, "{a:?} {p:?} {:?}: {line}", g.handover);
            assert!(line.contains(words), "{a:?} {p:?}: {line}");
        }
        // GPS_PRIMARY unknown or out of range: ArduPilot's 0.
        let (got, line) = v(Some(4.0), None, &off);
        assert_eq!(got, Verdict::Ok);
        assert!(line.contains("GPS_PRIMARY unknown: 0 assumed"), "{line}");
        let (_, line) = v(Some(0.0), Some(5.0), &off);
        assert!(
            line.contains("GPS_PRIMARY 5 counts as 0") && line.contains("never used"),
            "{line}"
        );
        // reckon as GPS1 and the vehicle's GPS as GPS2: the roles swap.
        let first = GpsInputConfig {
            gps_id: 0,
            ..yields.clone()
        };
        let (got, line) = handover_advice(Some(4.0), Some(1.0), &first, 1);
        assert_eq!(got, Verdict::Ok);
        assert!(
            line.contains("GPS2 whenever it has a 3D fix, reckon's GPS1 otherwise"),
            "{line}"
        );
    }
}
