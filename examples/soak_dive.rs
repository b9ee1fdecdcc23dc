//! Soak of one long dive (issue 25): the `app::bridge::Bridge` of
//! `reckon run`, collecting dives for the smoother as it does with the
//! recorder on, driven through a simulated dive of HOURS (default 24) in
//! simulated time at full speed: ATTITUDE at 50 Hz, heading at 20 Hz, DVL at
//! 8 Hz, SCALED_PRESSURE2 and GPS_RAW_INT at 5 Hz, HEARTBEAT / SYSTEM_TIME /
//! GPS_GLOBAL_ORIGIN at 1 Hz; 5 minutes at the surface with a GPS fix
//! before and after. Sensor samples go straight to the bridge (no serial
//! parsing, no recorder: what is measured is the bridge and its dive
//! collector).
//!
//! Reports the process's peak RSS (VmHWM) at the end of the dive, RSS at
//! 25/50/75/100 % of it, and the peak after resurfacing with the closed
//! dive's record in hand (before smoothing it); then smooths each closed
//! dive as the dive-file writer does and reports that pass's CPU and the
//! peak after it.
//!
//! `cargo run --release --example soak_dive -- [HOURS]`; before/after in one
//! run: `scripts/soak_dive.sh [BASE_REV] [HOURS]`.

use reckon::app::bridge::{Bridge, BridgeConfig};
use reckon::app::config::Config;
use reckon::link::dialect::apm::{self, MavMessage};
use reckon::link::dialect::AnyMessage;
use reckon::link::protocol::{ProtocolEvent, Vehicle};
use reckon::link::task::LinkEvent;
use reckon::sample::{DvlSample, HeadingSample};
use reckon::sensors::Decoded;
use std::time::Instant;

const LAT0: f64 = 47.0;
const LON0: f64 = 8.0;
const UNIX0_US: u64 = 1_767_225_600_000_000;
/// Base tick (µs): 100 Hz.
const TICK_US: u64 = 10_000;
const SURFACE_S: f64 = 300.0;
const SPEED_M_S: f64 = 1.0;

/// (VmRSS, VmHWM) in kB.
fn rss_kb() -> (u64, u64) {
    let s = std::fs::read_to_string("/proc/self/status").unwrap_or_default();
    let get = |k: &str| {
        s.lines()
            .find(|l| l.starts_with(k))
            .and_then(|l| l.split_whitespace().nth(1))
            .and_then(|v| v.parse().ok())
            .unwrap_or(0)
    };
    (get("VmRSS:"), get("VmHWM:"))
}

/// Process CPU time (s).
fn cpu_s() -> f64 {
    let stat = std::fs::read_to_string("/proc/self/stat").unwrap_or_default();
    let rest = stat.rsplit_once(')').map_or("", |(_, r)| r);
    let f: Vec<&str> = rest.split_whitespace().collect();
    let ticks = |i: usize| f.get(i).and_then(|v| v.parse::<f64>().ok()).unwrap_or(0.0);
    (ticks(11) + ticks(12)) / 100.0
}

/// Lawnmower legs of 200 m east/west, 20 m north between; heading (deg).
fn heading_deg(t_s: f64) -> f64 {
    let d = SPEED_M_S * t_s;
    let period = 220.0;
    let k = (d / period).floor();
    let r = d - k * period;
    if r >= 200.0 {
        0.0
    } else if (k as i64) % 2 == 0 {
        90.0
    } else {
        270.0
    }
}

/// The autopilot frames of tick `i` at `t_s`; `surfaced` with a GPS fix.
fn autopilot(i: u64, t_s: f64, surfaced: bool, out: &mut Vec<MavMessage>) {
    let boot_ms = (t_s * 1000.0) as u32;
    if i.is_multiple_of(100) {
        out.push(MavMessage::HEARTBEAT(apm::HEARTBEAT_DATA {
            autopilot: apm::MavAutopilot::MAV_AUTOPILOT_ARDUPILOTMEGA,
            mavtype: apm::MavType::MAV_TYPE_SUBMARINE,
            ..Default::default()
        }));
        out.push(MavMessage::SYSTEM_TIME(apm::SYSTEM_TIME_DATA {
            time_unix_usec: UNIX0_US + (t_s * 1e6) as u64,
            time_boot_ms: boot_ms,
        }));
        out.push(MavMessage::GPS_GLOBAL_ORIGIN(apm::GPS_GLOBAL_ORIGIN_DATA {
            latitude: (LAT0 * 1e7) as i32,
            longitude: (LON0 * 1e7) as i32,
            altitude: 0,
            time_usec: 0,
        }));
    }
    if i.is_multiple_of(2) {
        let h = heading_deg(t_s).to_radians() as f32;
        out.push(MavMessage::ATTITUDE(apm::ATTITUDE_DATA {
            time_boot_ms: boot_ms,
            roll: (0.02 * (t_s * 0.3).sin()) as f32,
            pitch: (0.03 * (t_s * 0.2).cos()) as f32,
            yaw: h,
            ..Default::default()
        }));
    }
    if i.is_multiple_of(20) {
        let depth_m = if surfaced { 0.0 } else { 10.0 };
        let press = 1013.25 + 1025.0 * 9.80665 * depth_m / 100.0;
        out.push(MavMessage::SCALED_PRESSURE2(apm::SCALED_PRESSURE2_DATA {
            time_boot_ms: boot_ms,
            press_abs: press as f32,
            ..Default::default()
        }));
        let fix = |v: i32| if surfaced { v } else { 0 };
        out.push(MavMessage::GPS_RAW_INT(apm::GPS_RAW_INT_DATA {
            time_usec: (t_s * 1e6) as u64,
            lat: fix((LAT0 * 1e7) as i32),
            lon: fix((LON0 * 1e7) as i32),
            fix_type: if surfaced {
                apm::GpsFixType::GPS_FIX_TYPE_3D_FIX
            } else {
                apm::GpsFixType::GPS_FIX_TYPE_NO_FIX
            },
            eph: if surfaced { 80 } else { u16::MAX },
            satellites_visible: if surfaced { 12 } else { 0 },
            h_acc: fix(800) as u32,
            ..Default::default()
        }));
    }
}

/// The sensor samples of tick `i` at `t_us`: heading at 20 Hz, DVL at 8 Hz.
fn sensors(i: u64, t_us: u64, out: &mut Vec<Decoded>) {
    let t_s = t_us as f64 * 1e-6;
    if i.is_multiple_of(5) {
        out.push(Decoded::Heading(HeadingSample {
            time_us: t_us,
            heading_deg: heading_deg(t_s),
            roll_deg: None,
            pitch_deg: None,
            valid: true,
        }));
    }
    if (i * 8) / 100 != ((i + 1) * 8) / 100 {
        let w = (i as f64 * 0.37).sin() * 0.01;
        out.push(Decoded::Dvl(DvlSample {
            time_us: t_us,
            velocity_frd_m_s: [SPEED_M_S + w, w * 0.5, 0.0],
            valid: true,
            fom_m_s: Some(0.005),
            covariance_frd: None,
            altitude_m: Some(5.0),
            device_time_of_validity_us: None,
        }));
    }
}

const CONFIG: &str = r#"
[mavlink]
url = "udpout:127.0.0.1:14550"
depth_source = "scaled_pressure2"
[dvl]
path = "/dev/null"
protocol = "wl-serial"
[heading]
path = "/dev/null"
protocol = "nmea"
[outputs.gps_input]
enabled = true
gps_id = 1
[outputs.vision_position_delta]
enabled = true
"#;

fn main() -> anyhow::Result<()> {
    let hours: f64 = std::env::args()
        .nth(1)
        .map_or(Ok(24.0), |a| a.parse())
        .map_err(|e| anyhow::anyhow!("HOURS: {e}"))?;
    let cfg = Config::from_toml(CONFIG, "soak_dive.toml")?;
    let mut bridge =
        Bridge::new(&BridgeConfig::from(&cfg), None).map_err(|e| anyhow::anyhow!("{e}"))?;
    bridge.collect_dives(true);
    let mut actions = Vec::new();
    bridge.on_link(
        LinkEvent::Protocol {
            time_us: 0,
            event: ProtocolEvent::VehicleFound(Vehicle {
                system_id: 1,
                component_id: 1,
                autopilot: apm::MavAutopilot::MAV_AUTOPILOT_ARDUPILOTMEGA,
            }),
        },
        &mut actions,
    );
    let dive_end_s = SURFACE_S + hours * 3600.0;
    let ticks = ((dive_end_s + SURFACE_S) * 1e6) as u64 / TICK_US;
    let dive_ticks = (dive_end_s * 1e6) as u64 / TICK_US;
    let (rss_start, _) = rss_kb();
    let (mut frames, mut samples) = (Vec::new(), Vec::new());
    let mut quarters = Vec::new();
    let mut hwm_dive = 0;
    let mut dives = Vec::new();
    let (c0, w0) = (cpu_s(), Instant::now());
    for i in 0..ticks {
        let t_us = i * TICK_US;
        let t_s = t_us as f64 * 1e-6;
        let surfaced = t_s < SURFACE_S || t_s >= dive_end_s;
        autopilot(i, t_s, surfaced, &mut frames);
        for m in frames.drain(..) {
            bridge.on_autopilot_frame(t_us, &AnyMessage::Apm(m), &mut actions);
        }
        sensors(i, t_us, &mut samples);
        for d in samples.drain(..) {
            bridge.on_sensor(d, &mut actions);
        }
        if i.is_multiple_of(100) {
            bridge.on_status_tick(&mut actions);
        }
        actions.clear();
        dives.extend(bridge.take_dives());
        let since = i.saturating_sub((SURFACE_S * 1e6) as u64 / TICK_US);
        let span = dive_ticks - (SURFACE_S * 1e6) as u64 / TICK_US;
        if !surfaced && (since + 1) * 4 % span < 4 && since + 1 >= span / 4 {
            quarters.push(((since + 1) * 100 / span, rss_kb().0));
        }
        if i + 1 == dive_ticks {
            hwm_dive = rss_kb().1;
        }
    }
    let (cpu, wall) = (cpu_s() - c0, w0.elapsed().as_secs_f64());
    let (_, hwm_end) = rss_kb();
    let s = bridge.stats;
    println!("soak_dive: {hours} h dive, {SURFACE_S} s at the surface before and after");
    println!(
        "  inputs: {} DVL, {} heading, {} autopilot frames; {} solutions; {cpu:.1} s CPU, {wall:.1} s wall",
        s.dvl_samples, s.heading_samples, s.autopilot_frames, s.solutions
    );
    let points: Vec<String> = dives.iter().map(|d| d.dvl.len().to_string()).collect();
    println!(
        "  dives closed: {} (DVL entries per record: {})",
        dives.len(),
        points.join(", ")
    );
    println!("  RSS before the dive: {rss_start} kB");
    for (pct, kb) in &quarters {
        println!("  RSS at {pct:>3} % of the dive: {kb} kB");
    }
    println!("  peak RSS (VmHWM) at the end of the dive: {hwm_dive} kB");
    println!("  peak RSS (VmHWM) after resurfacing, the dive's record in hand: {hwm_end} kB");
    // Then smooth each closed dive, as the dive-file writer does, and
    // measure what that transient pass costs.
    let (c1, w1) = (cpu_s(), Instant::now());
    let cfg_s = reckon::nav::smoother::SmootherConfig::default();
    let mut smoothed_points = 0;
    for d in &dives {
        match reckon::nav::smoother::smooth_dive(d, &cfg_s) {
            Ok(s) => smoothed_points += s.points.len(),
            Err(e) => println!("  dive refused by the smoother: {e}"),
        }
    }
    let (smooth_cpu, smooth_wall) = (cpu_s() - c1, w1.elapsed().as_secs_f64());
    let (_, hwm_smooth) = rss_kb();
    println!(
        "  smoothed: {smoothed_points} points, {smooth_cpu:.1} s CPU, {smooth_wall:.1} s wall; peak RSS (VmHWM) after smoothing: {hwm_smooth} kB"
    );
    println!(
        "SOAK_DIVE hours={hours} hwm_dive_kb={hwm_dive} hwm_end_kb={hwm_end} hwm_smooth_kb={hwm_smooth} smooth_cpu_s={smooth_cpu:.2} dives={}",
        dives.len()
    );
    Ok(())
}
