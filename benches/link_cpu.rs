//! CPU per received datagram of `reckon run` on a busy, shared network
//! (issue 25 item 2; docs/link.md, "CPU per datagram").
//!
//! ```text
//! cargo bench --bench link_cpu [-- [--seconds S] [--baseline OLD_RECKON]]
//! ```
//!
//! The bench is the autopilot: a UDP socket on loopback that `reckon run`
//! (the real binary, flight recorder on, GPS_INPUT on) reaches with
//! `udpout`. Once reckon has bound to it, the bench sends for S seconds
//! (default 10) the vehicle's streams that reckon uses at ArduSub's rates
//! (HEARTBEAT and SYSTEM_TIME 1 Hz, ATTITUDE 50 Hz — the heading, with
//! `attitude_heading = "always"` — SCALED_PRESSURE2 10 Hz, GPS_RAW_INT
//! 5 Hz, one frame a datagram) and a flood of what else a BlueOS network
//! carries as mavlink-router forwards it: the vehicle's streams reckon does
//! not use (RAW_IMU, SERVO_OUTPUT_RAW), another vehicle (system 2), a ground
//! station (255), a camera (component 100), MAVLink 1 frames, ids no
//! dialect knows and 1 % of frames with a bad CRC — at two loads: 2 000
//! datagrams/s of one frame, and 11 500 datagrams/s of eight. reckon's CPU time (user + system, all threads, from
//! /proc/PID/stat) over the sending window, divided by the datagrams and
//! frames sent, is the figure. With `--baseline`, another reckon binary
//! (e.g. an older commit's) is measured the same way in the same run, the
//! two alternating.
//!
//! Prints one line per measurement and one JSON line. Run by `cargo test
//! --all-targets` (no `--bench` argument) it does nothing.

use mavlink::MavHeader;
use reckon::link::dialect::apm::{self, MavMessage};
use reckon::link::dialect::{encode_v2, AnyMessage};
use std::io::Write;
use std::net::{SocketAddr, UdpSocket};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

fn arg<T: std::str::FromStr>(args: &[String], name: &str) -> Option<T> {
    let i = args.iter().position(|a| a == name)?;
    args.get(i + 1)?.parse().ok()
}

fn hdr(system_id: u32, component_id: u8, sequence: u8) -> MavHeader {
    MavHeader {
        system_id,
        component_id,
        sequence,
    }
}

fn heartbeat(autopilot: bool) -> MavMessage {
    MavMessage::HEARTBEAT(apm::HEARTBEAT_DATA {
        mavtype: if autopilot {
            apm::MavType::MAV_TYPE_SUBMARINE
        } else {
            apm::MavType::MAV_TYPE_GCS
        },
        autopilot: if autopilot {
            apm::MavAutopilot::MAV_AUTOPILOT_ARDUPILOTMEGA
        } else {
            apm::MavAutopilot::MAV_AUTOPILOT_INVALID
        },
        mavlink_version: 3,
        ..Default::default()
    })
}

/// The vehicle's streams that reckon uses, at the rates ArduSub sends them
/// on a BlueOS vehicle: (period, the frame at step `i`).
fn stream_frame(kind: usize, i: u64) -> Vec<u8> {
    let seq = i as u8;
    let boot_ms = (i * 20) as u32;
    let m = match kind {
        0 => MavMessage::ATTITUDE(apm::ATTITUDE_DATA {
            time_boot_ms: boot_ms,
            yaw: 1.0,
            ..Default::default()
        }),
        1 => MavMessage::SCALED_PRESSURE2(apm::SCALED_PRESSURE2_DATA {
            time_boot_ms: boot_ms,
            press_abs: 1013.25,
            ..Default::default()
        }),
        2 => MavMessage::GPS_RAW_INT(apm::GPS_RAW_INT_DATA {
            lat: 470_000_000,
            lon: 80_000_000,
            fix_type: apm::GpsFixType::GPS_FIX_TYPE_3D_FIX,
            eph: 80,
            satellites_visible: 14,
            ..Default::default()
        }),
        _ => MavMessage::SYSTEM_TIME(apm::SYSTEM_TIME_DATA {
            time_unix_usec: 1_767_225_600_000_000 + i * 20_000,
            time_boot_ms: boot_ms,
        }),
    };
    encode_v2(hdr(1, 1, seq), &AnyMessage::Apm(m))
}

/// The streams' periods (ms): ATTITUDE 50 Hz, SCALED_PRESSURE2 10 Hz,
/// GPS_RAW_INT 5 Hz, SYSTEM_TIME 1 Hz.
const STREAM_PERIOD_MS: [u64; 4] = [20, 100, 200, 1000];

/// One frame of the flood, the `i`-th (cycled), as bytes: what else a
/// shared network carries — the vehicle's streams reckon does not use,
/// another vehicle, a ground station, a camera, MAVLink 1, unknown ids,
/// 1 % bad CRC.
fn flood_frame(i: u64) -> Vec<u8> {
    let seq = i as u8;
    let v2 = |sys, comp, m: MavMessage| encode_v2(hdr(sys, comp, seq), &AnyMessage::Apm(m));
    let mut f = match i % 10 {
        0..=2 => v2(1, 1, MavMessage::RAW_IMU(Default::default())),
        3 => v2(1, 1, MavMessage::SERVO_OUTPUT_RAW(Default::default())),
        4 => v2(2, 1, MavMessage::ATTITUDE(Default::default())),
        5 => v2(255, 190, heartbeat(false)),
        6 => v2(1, 100, MavMessage::RAW_IMU(Default::default())),
        7 => {
            let mut b = Vec::new();
            let m = AnyMessage::Apm(MavMessage::RAW_IMU(Default::default()));
            mavlink::write_v1_msg(&mut b, hdr(1, 1, seq), &m).expect("v1 frame");
            b
        }
        // An id no dialect knows (a MAVLink 2 frame of id 60 000).
        8 => vec![
            0xFD, 4, 0, 0, seq, 1, 1, 0x60, 0xEA, 0x00, 1, 2, 3, 4, 0x12, 0x34,
        ],
        _ => v2(2, 1, MavMessage::GPS_RAW_INT(Default::default())),
    };
    if i % 100 == 37 {
        let n = f.len();
        f[n - 1] ^= 0x5A;
    }
    f
}

struct Load {
    datagrams_per_s: u64,
    frames_per_datagram: u64,
}

const LOADS: [Load; 2] = [
    Load {
        datagrams_per_s: 2_000,
        frames_per_datagram: 1,
    },
    Load {
        datagrams_per_s: 11_500,
        frames_per_datagram: 8,
    },
];

/// reckon's CPU time so far (user + system, every thread), seconds.
fn cpu_s(pid: u32) -> f64 {
    let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).expect("/proc/PID/stat");
    // Fields after the command's closing parenthesis; utime, stime are 14, 15.
    let rest = &stat[stat.rfind(')').expect("stat") + 2..];
    let f: Vec<&str> = rest.split_whitespace().collect();
    let ticks: f64 = f[11].parse::<f64>().unwrap() + f[12].parse::<f64>().unwrap();
    // /proc counts in USER_HZ, 100 on Linux whatever the kernel's HZ.
    ticks / 100.0
}

struct Run {
    child: Child,
    sock: UdpSocket,
    peer: SocketAddr,
    log: PathBuf,
    _dir: tempfile::TempDir,
}

/// Start `bin run` against a fresh autopilot socket, wait until it bound
/// to the vehicle (its log says "vehicle found"), heartbeating at 1 Hz.
fn start(bin: &Path) -> Run {
    let dir = tempfile::tempdir().expect("tempdir");
    let sock = UdpSocket::bind("127.0.0.1:0").expect("bind");
    sock.set_read_timeout(Some(Duration::from_millis(100)))
        .expect("timeout");
    let cfg = dir.path().join("reckon.toml");
    std::fs::write(
        &cfg,
        format!(
            "[mavlink]\nurl = \"udpout:{}\"\nattitude_heading = \"always\"\n[dvl_tcp]\naddress = \"127.0.0.1:1\"\nprotocol = \"wl-json\"\n\
             [outputs.gps_input]\nenabled = true\n[recorder]\nenabled = true\ndir = \"{}\"\n",
            sock.local_addr().expect("addr"),
            dir.path().join("logs").display()
        ),
    )
    .expect("config");
    let log = dir.path().join("reckon.log");
    let child = Command::new(bin)
        .args(["--log", "info", "run", "--config"])
        .arg(&cfg)
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(std::fs::File::create(&log).expect("log"))
        .spawn()
        .expect("spawn reckon");
    let mut buf = [0u8; 2048];
    let deadline = Instant::now() + Duration::from_secs(30);
    let peer = loop {
        assert!(
            Instant::now() < deadline,
            "no heartbeat from reckon:\n{}",
            std::fs::read_to_string(&log).unwrap_or_default()
        );
        if let Ok((_, from)) = sock.recv_from(&mut buf) {
            break from;
        }
    };
    sock.set_nonblocking(true).expect("nonblocking");
    let hb = encode_v2(hdr(1, 1, 0), &AnyMessage::Apm(heartbeat(true)));
    let mut next_hb = Instant::now();
    while !std::fs::read_to_string(&log)
        .unwrap_or_default()
        .contains("vehicle found")
    {
        assert!(Instant::now() < deadline, "reckon did not bind");
        if Instant::now() >= next_hb {
            sock.send_to(&hb, peer).expect("send");
            next_hb += Duration::from_secs(1);
        }
        while sock.recv_from(&mut buf).is_ok() {}
        std::thread::sleep(Duration::from_millis(20));
    }
    Run {
        child,
        sock,
        peer,
        log,
        _dir: dir,
    }
}

/// Send `load` for `seconds`; reckon's CPU seconds over that window and
/// the datagrams and frames sent.
fn measure(run: &mut Run, load: &Load, seconds: f64) -> (f64, u64, u64) {
    let pid = run.child.id();
    let pool: Vec<Vec<u8>> = (0..2000).map(flood_frame).collect();
    let hb = encode_v2(hdr(1, 1, 0), &AnyMessage::Apm(heartbeat(true)));
    let mut buf = [0u8; 2048];
    let (mut datagrams, mut frames, mut k) = (0u64, 0u64, 0usize);
    let mut dgram = Vec::with_capacity(4096);
    let c0 = cpu_s(pid);
    let t0 = Instant::now();
    let mut next_hb = t0;
    let mut streams = [0u64; 4];
    loop {
        let elapsed = t0.elapsed().as_secs_f64();
        if elapsed >= seconds {
            break;
        }
        if Instant::now() >= next_hb {
            run.sock.send_to(&hb, run.peer).expect("send");
            next_hb += Duration::from_secs(1);
        }
        let ms = (elapsed * 1e3) as u64;
        for (kind, period) in STREAM_PERIOD_MS.iter().enumerate() {
            while streams[kind] * period <= ms {
                let _ = run
                    .sock
                    .send_to(&stream_frame(kind, streams[kind]), run.peer);
                streams[kind] += 1;
            }
        }
        // Catch up to the schedule, then sleep about a millisecond.
        let due = (elapsed * load.datagrams_per_s as f64) as u64;
        while datagrams < due {
            dgram.clear();
            for _ in 0..load.frames_per_datagram {
                dgram.extend_from_slice(&pool[k % pool.len()]);
                k += 1;
            }
            match run.sock.send_to(&dgram, run.peer) {
                Ok(_) => {
                    datagrams += 1;
                    frames += load.frames_per_datagram;
                }
                Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => break,
                Err(e) => panic!("send: {e}"),
            }
        }
        while run.sock.recv_from(&mut buf).is_ok() {}
        std::thread::sleep(Duration::from_micros(500));
    }
    let cpu = cpu_s(pid) - c0;
    let stream_datagrams: u64 = streams.iter().sum::<u64>() + seconds.ceil() as u64;
    (cpu, datagrams + stream_datagrams, frames + stream_datagrams)
}

fn stop(mut run: Run) {
    let pid = nix::unistd::Pid::from_raw(run.child.id() as i32);
    let _ = nix::sys::signal::kill(pid, nix::sys::signal::Signal::SIGTERM);
    let st = run.child.wait().expect("wait");
    let log = std::fs::read_to_string(&run.log).unwrap_or_default();
    assert!(
        st.success() && !log.contains("panicked"),
        "reckon ended {st}:\n{log}"
    );
}

/// Long by design: the bench's steps in order, as the opening comment lists them.
fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    if !args.iter().any(|a| a == "--bench") {
        return; // `cargo test --all-targets`: not a benchmark run
    }
    let seconds: f64 = arg(&args, "--seconds").unwrap_or(10.0);
    let baseline: Option<PathBuf> = arg(&args, "--baseline");
    let bin = PathBuf::from(env!("CARGO_BIN_EXE_reckon"));
    let mut bins = vec![("reckon", bin)];
    if let Some(b) = baseline {
        bins.push(("baseline", b));
    }
    let mut results = Vec::new();
    for load in &LOADS {
        for (name, bin) in &bins {
            let mut run = start(bin);
            // One second of the load first: the link and recorder settle.
            measure(&mut run, load, 1.0);
            let (cpu, datagrams, frames) = measure(&mut run, load, seconds);
            stop(run);
            let us_dgram = cpu * 1e6 / datagrams as f64;
            let us_frame = cpu * 1e6 / frames as f64;
            println!(
                "{name:>8}: {} datagrams/s × {} frames: {datagrams} datagrams in {seconds} s, CPU {:.2} s ({:.1} % of a core): {us_dgram:.1} µs per datagram, {us_frame:.2} µs per frame",
                load.datagrams_per_s,
                load.frames_per_datagram,
                cpu,
                100.0 * cpu / seconds
            );
            results.push(serde_json::json!({
                "binary": name,
                "datagrams_per_s": load.datagrams_per_s,
                "frames_per_datagram": load.frames_per_datagram,
                "datagrams": datagrams,
                "cpu_s": cpu,
                "us_per_datagram": us_dgram,
                "us_per_frame": us_frame,
            }));
        }
    }
    let mut out = std::io::stdout();
    let _ = writeln!(out, "{}", serde_json::Value::Array(results));
}
