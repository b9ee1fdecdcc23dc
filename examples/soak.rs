//! Soak: a long simulated lawnmower mission (default 4 h) pushed at full
//! speed through the real pipeline of `reckon run` without its sockets:
//! DVL `wrz` and NMEA `$HEHDT` bytes → sensor decoders → flight recorder →
//! `app::run::Bridge` (navigator + encoders + announcements) → MAVLink 2
//! signed frames of bytes; autopilot frames (HEARTBEAT, SYSTEM_TIME,
//! SCALED_PRESSURE2, GPS_RAW_INT, GPS_GLOBAL_ORIGIN) as bytes → the link's
//! frame decoder → recorder → Bridge.
//!
//! Reports CPU time per DVL sample against a baseline measured in the same
//! run (generating the same bytes and parsing them only), peak RSS (VmHWM)
//! and RSS at 25/50/75/100 % of the mission.
//!
//! `cargo run --release --example soak -- [HOURS]`

use reckon::app::bridge::{Action, Bridge, BridgeConfig};
use reckon::app::config::Config;
use reckon::link::dialect::apm::{self, MavMessage};
use reckon::link::dialect::{encode_v2, encode_v2_signed, AnyMessage};
use reckon::link::framing::FrameBuffer;
use reckon::link::protocol::{ProtocolEvent, Vehicle};
use reckon::link::task::FrameTap;
use reckon::link::task::LinkEvent;
use reckon::record::{LinkTap, Recorder, Tap, TimeBase};
use reckon::sensors::wl::crc8;
use reckon::sensors::{build_decoder, Decoded, DecoderOptions, Format};
use std::time::Instant;

const LAT0: f64 = 47.0;
const LON0: f64 = 8.0;
const UNIX0_US: u64 = 1_767_225_600_000_000;
const DVL_HZ: u64 = 8;
const HEADING_HZ: u64 = 10;
const K_TRUE: f64 = 1.02;
const SPEED_M_S: f64 = 1.0;
const LEG_M: f64 = 200.0;
const STEP_M: f64 = 20.0;

/// CPU time (user + system) in seconds from a /proc `stat` file:
/// `/proc/self/stat` (all threads) or `/proc/thread-self/stat` (this one).
fn cpu_of(path: &str) -> f64 {
    let stat = std::fs::read_to_string(path).unwrap_or_default();
    // Fields after the `(comm)`: state is field 3; utime 14, stime 15.
    let rest = stat.rsplit_once(')').map_or("", |(_, r)| r);
    let f: Vec<&str> = rest.split_whitespace().collect();
    let ticks = |i: usize| f.get(i).and_then(|v| v.parse::<f64>().ok()).unwrap_or(0.0);
    (ticks(11) + ticks(12)) / 100.0
}

/// Process CPU time (all threads, the recorder's included).
fn cpu_s() -> f64 {
    cpu_of("/proc/self/stat")
}

/// CPU time of the calling thread (the pipeline without the recorder's writer).
fn thread_cpu_s() -> f64 {
    cpu_of("/proc/thread-self/stat")
}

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

struct Truth {
    n_m: f64,
    e_m: f64,
    heading_deg: f64,
    depth_m: f64,
}

/// Lawnmower: east/west legs of 200 m, 20 m steps north, 1 m/s; at the
/// surface for the first 5 min and for 2 min every hour.
fn truth(t_s: f64) -> Truth {
    let d = SPEED_M_S * t_s;
    let period = LEG_M + STEP_M;
    let k = (d / period).floor();
    let r = d - k * period;
    let north_before = k * STEP_M;
    let east_dir = if (k as i64) % 2 == 0 { 1.0 } else { -1.0 };
    let east_start = if east_dir > 0.0 { 0.0 } else { LEG_M };
    let (n, e, hdg) = if r < LEG_M {
        (
            north_before,
            east_start + east_dir * r,
            if east_dir > 0.0 { 90.0 } else { 270.0 },
        )
    } else {
        (
            north_before + (r - LEG_M),
            east_start + east_dir * LEG_M,
            0.0,
        )
    };
    let in_hour = t_s % 3600.0;
    let surfaced = t_s < 300.0 || (t_s >= 3600.0 && in_hour < 120.0);
    Truth {
        n_m: n,
        e_m: e,
        heading_deg: hdg,
        depth_m: if surfaced { 0.0 } else { 10.0 },
    }
}

fn lat_lon(t: &Truth) -> (f64, f64) {
    (
        LAT0 + t.n_m / 111_132.0,
        LON0 + t.e_m / (111_320.0 * LAT0.to_radians().cos()),
    )
}

fn wrz(v: [f64; 3], altitude_m: f64, unix_us: u64) -> String {
    let body = format!(
        "wrz,{:.4},{:.4},{:.4},y,{altitude_m:.2},0.0050,1e-05;0;0;0;1e-05;0;0;0;1e-05,{unix_us},{},200.00,0",
        v[0],
        v[1],
        v[2],
        unix_us + 2000
    );
    format!("{body}*{:02x}\n", crc8(body.as_bytes()))
}

fn hehdt(h: f64) -> String {
    let body = format!("HEHDT,{h:.2},T");
    let cs = body.bytes().fold(0u8, |a, b| a ^ b);
    format!("${body}*{cs:02X}\r\n")
}

/// Autopilot frames due at 10 Hz tick `i` (time `t_s`).
fn autopilot_frames(i: u64, t_s: f64, seq: &mut u8, out: &mut Vec<u8>) {
    let tr = truth(t_s);
    let boot_ms = (t_s * 1000.0) as u32;
    let mut msgs = Vec::new();
    if i.is_multiple_of(10) {
        msgs.push(MavMessage::HEARTBEAT(apm::HEARTBEAT_DATA {
            autopilot: apm::MavAutopilot::MAV_AUTOPILOT_ARDUPILOTMEGA,
            mavtype: apm::MavType::MAV_TYPE_SUBMARINE,
            ..Default::default()
        }));
        msgs.push(MavMessage::SYSTEM_TIME(apm::SYSTEM_TIME_DATA {
            time_unix_usec: UNIX0_US + (t_s * 1e6) as u64,
            time_boot_ms: boot_ms,
        }));
        msgs.push(MavMessage::GPS_GLOBAL_ORIGIN(apm::GPS_GLOBAL_ORIGIN_DATA {
            latitude: (LAT0 * 1e7) as i32,
            longitude: (LON0 * 1e7) as i32,
            altitude: 0,
            time_usec: 0,
        }));
    }
    if i.is_multiple_of(2) {
        let press = 1013.25 + 1025.0 * 9.80665 * tr.depth_m / 100.0;
        msgs.push(MavMessage::SCALED_PRESSURE2(apm::SCALED_PRESSURE2_DATA {
            time_boot_ms: boot_ms,
            press_abs: press as f32,
            ..Default::default()
        }));
        let (lat, lon) = lat_lon(&tr);
        let fix = tr.depth_m < 0.3;
        msgs.push(MavMessage::GPS_RAW_INT(apm::GPS_RAW_INT_DATA {
            time_usec: (t_s * 1e6) as u64,
            lat: if fix { (lat * 1e7) as i32 } else { 0 },
            lon: if fix { (lon * 1e7) as i32 } else { 0 },
            fix_type: if fix {
                apm::GpsFixType::GPS_FIX_TYPE_3D_FIX
            } else {
                apm::GpsFixType::GPS_FIX_TYPE_NO_FIX
            },
            eph: if fix { 80 } else { u16::MAX },
            satellites_visible: if fix { 12 } else { 0 },
            h_acc: if fix { 800 } else { 0 },
            ..Default::default()
        }));
    }
    for m in msgs {
        *seq = seq.wrapping_add(1);
        out.extend(encode_v2(
            mavlink::MavHeader {
                system_id: 1,
                component_id: 1,
                sequence: *seq,
            },
            &AnyMessage::Apm(m),
        ));
    }
}

/// One 10 Hz tick of sensor bytes: (DVL bytes, heading bytes).
fn sensor_bytes(i: u64, dvl: &mut String, hdg: &mut String) {
    dvl.clear();
    hdg.clear();
    let t_s = i as f64 / 10.0;
    let tr = truth(t_s);
    // DVL at 8 Hz: ticks whose 8 Hz slot changes.
    if (i * DVL_HZ) / 10 != ((i + 1) * DVL_HZ) / 10 {
        let w = (i as f64 * 0.37).sin() * 0.01;
        dvl.push_str(&wrz(
            [SPEED_M_S / K_TRUE + w, w * 0.5, 0.0],
            5.0,
            UNIX0_US + (t_s * 1e6) as u64,
        ));
    }
    if HEADING_HZ == 10 {
        hdg.push_str(&hehdt(tr.heading_deg));
    }
}

const CONFIG: &str = r#"
[mavlink]
url = "udpout:127.0.0.1:14550"
depth_source = "scaled_pressure2"
[mavlink.signing]
key_hex = "5a5a5a5a5a5a5a5a5a5a5a5a5a5a5a5a5a5a5a5a5a5a5a5a5a5a5a5a5a5a5a5a"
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
[outputs.vision_position_estimate]
enabled = true
[outputs.odometry]
enabled = true
flavour = "ardupilot"
"#;

fn main() -> anyhow::Result<()> {
    let hours: f64 = std::env::args()
        .nth(1)
        .map_or(Ok(4.0), |a| a.parse())
        .map_err(|e| anyhow::anyhow!("HOURS: {e}"))?;
    let ticks = (hours * 36_000.0) as u64;
    let rec_dir = tempfile::tempdir()?;
    let mut cfg = Config::from_toml(CONFIG, "soak.toml")?;
    cfg.recorder.dir = rec_dir.path().to_path_buf();
    cfg.recorder.max_file_bytes = 8 * 1024 * 1024;
    cfg.recorder.max_total_bytes = 32 * 1024 * 1024;
    let signing = cfg.mavlink.signing.as_ref().unwrap().signing_data()?;
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()?;

    // Baseline: the same bytes generated and parsed, nothing else.
    let (mut dvl_txt, mut hdg_txt) = (String::new(), String::new());
    let mut ap_bytes = Vec::new();
    let c0 = cpu_s();
    let w0 = Instant::now();
    let (mut dec_dvl, mut dec_hdg) = (
        build_decoder(Format::WlSerial, &DecoderOptions::default()),
        build_decoder(Format::Nmea, &DecoderOptions::default()),
    );
    let mut frames_in = FrameBuffer::new();
    let mut items = Vec::new();
    let mut base_dvl = 0u64;
    let mut seq = 0u8;
    for i in 0..ticks {
        let t_us = i * 100_000;
        sensor_bytes(i, &mut dvl_txt, &mut hdg_txt);
        ap_bytes.clear();
        autopilot_frames(i, i as f64 / 10.0, &mut seq, &mut ap_bytes);
        items.clear();
        dec_dvl.push_into(dvl_txt.as_bytes(), t_us, &mut items);
        dec_hdg.push_into(hdg_txt.as_bytes(), t_us, &mut items);
        base_dvl += items
            .iter()
            .filter(|d| matches!(d, Decoded::Dvl(_)))
            .count() as u64;
        std::hint::black_box(frames_in.push(&ap_bytes));
    }
    let base_cpu = cpu_s() - c0;
    let base_wall = w0.elapsed().as_secs_f64();

    // The full pipeline.
    let (rss_start, _) = rss_kb();
    let recorder = Recorder::spawn(cfg.recorder.clone())?;
    let time_base = TimeBase::from_wall_clock(0);
    let link_tap = LinkTap::new(recorder.clone(), time_base);
    let mut tap = Tap::new(
        recorder.clone(),
        time_base,
        Some(1),
        1,
        cfg.mavlink.component_id,
    );
    let mut bridge =
        Bridge::new(&BridgeConfig::from(&cfg), None).map_err(|e| anyhow::anyhow!("{e}"))?;
    let (mut dec_dvl, mut dec_hdg) = (
        build_decoder(Format::WlSerial, &DecoderOptions::default()),
        build_decoder(Format::Nmea, &DecoderOptions::default()),
    );
    let mut frames_in = FrameBuffer::new();
    let mut actions = Vec::new();
    let mut out_bytes = 0u64;
    let mut messages_out = 0u64;
    let mut out_seq = 0u8;
    let mut quarters = Vec::new();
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
    let c1 = cpu_s();
    let t1 = thread_cpu_s();
    let w1 = Instant::now();
    let mut seq = 0u8;
    for i in 0..ticks {
        let t_us = i * 100_000;
        sensor_bytes(i, &mut dvl_txt, &mut hdg_txt);
        ap_bytes.clear();
        autopilot_frames(i, i as f64 / 10.0, &mut seq, &mut ap_bytes);
        items.clear();
        dec_dvl.push_into(dvl_txt.as_bytes(), t_us, &mut items);
        dec_hdg.push_into(hdg_txt.as_bytes(), t_us, &mut items);
        for d in items.drain(..) {
            match &d {
                Decoded::Dvl(s) => tap.dvl(s),
                Decoded::Heading(s) => tap.heading(s),
                _ => {}
            }
            bridge.on_sensor(d, &mut actions);
        }
        for f in frames_in.push(&ap_bytes) {
            tap.frame(t_us, &f.raw);
            let ev = LinkEvent::Frame {
                time_us: t_us,
                header: f.header,
                msg: f.msg,
                raw: f.raw,
            };
            bridge.on_link(ev, &mut actions);
        }
        if i % 10 == 0 {
            bridge.on_status_tick(&mut actions);
        }
        for a in actions.drain(..) {
            match a {
                Action::Send(m) => {
                    messages_out += 1;
                    out_seq = out_seq.wrapping_add(1);
                    let h = mavlink::MavHeader {
                        system_id: 1,
                        component_id: 191,
                        sequence: out_seq,
                    };
                    let f = encode_v2_signed(h, &m, &signing);
                    link_tap.sent(t_us, &f);
                    out_bytes += f.len() as u64;
                }
                Action::Log { time_us, msg } => tap.log(time_us, &msg),
                Action::PersistCalibration(_) => {}
            }
        }
        // At thousands of times real time the recorder thread (bounded queue,
        // drops rather than blocks) needs the odd pause to keep up; paused
        // time is wall time, not CPU time, so the CPU figures are unaffected.
        if i % 10 == 9 {
            std::thread::sleep(std::time::Duration::from_millis(1));
        }
        if (i + 1) * 4 % ticks < 4 && i + 1 >= ticks / 4 {
            quarters.push(((i + 1) * 100 / ticks, rss_kb().0));
        }
    }
    let full_cpu = cpu_s() - c1;
    let main_cpu = thread_cpu_s() - t1;
    let full_wall = w1.elapsed().as_secs_f64();
    let dropped = recorder.dropped();
    drop((tap, link_tap));
    let summary = rt.block_on(recorder.flush_and_close())?;
    let (_, hwm) = rss_kb();
    let s = bridge.stats;
    let disk: u64 = std::fs::read_dir(rec_dir.path())?
        .flatten()
        .filter_map(|e| e.metadata().ok())
        .map(|m| m.len())
        .sum();

    println!("soak: {hours} h lawnmower mission, {ticks} ticks at 10 Hz");
    println!(
        "  inputs: {} DVL, {} heading, {} autopilot frames; {} solutions; {} messages out ({} bytes signed)",
        s.dvl_samples, s.heading_samples, s.autopilot_frames, s.solutions, messages_out, out_bytes
    );
    let cal = bridge.navigator().calibration();
    println!(
        "  calibration at the end: k = {:.4} (true {K_TRUE}), baselines {}",
        cal.k, cal.baselines
    );
    println!(
        "  recorder: {} records, {} files opened, {} dropped, {} kB on disk (budget 32 MB)",
        summary.writer.records,
        summary.writer.files_opened,
        dropped,
        disk / 1024
    );
    let per = |cpu: f64, n: u64| cpu * 1e6 / n.max(1) as f64;
    println!(
        "  baseline (generate + parse only): {base_cpu:.2} s CPU, {base_wall:.2} s wall, {:.2} µs CPU per DVL sample",
        per(base_cpu, base_dvl)
    );
    println!(
        "  full pipeline: {full_cpu:.2} s CPU, {full_wall:.2} s wall, {:.2} µs CPU per DVL sample ({:.1}× the baseline; {:.0}× faster than real time)",
        per(full_cpu, s.dvl_samples),
        full_cpu / base_cpu.max(0.01),
        hours * 3600.0 / full_wall
    );
    println!(
        "  of which the pipeline thread: {main_cpu:.2} s CPU, {:.2} µs per DVL sample ({:.1}× the baseline); the recorder's writer thread the rest",
        per(main_cpu, s.dvl_samples),
        main_cpu / base_cpu.max(0.01)
    );
    println!("  RSS before the pipeline: {rss_start} kB; peak (VmHWM): {hwm} kB");
    for (pct, kb) in &quarters {
        println!("  RSS at {pct:>3} % of the mission: {kb} kB");
    }
    Ok(())
}
