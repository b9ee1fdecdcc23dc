//! Latency from a DVL sample's arrival to the injected message's bytes being
//! ready: parse (`wrz` line) → navigator → encoders → MAVLink 2 serialisation,
//! as the live bridge does it (the same `Bridge` the run loop drives).
//!
//! The baseline, measured in the same run, is serialising one HEARTBEAT, so
//! the figure is also given as a ratio (machine-independent-ish).
//! Besides criterion's report, prints median and p99 of per-sample timings.

use criterion::{black_box, Criterion};
use reckon::app::bridge::{Action, Bridge, BridgeConfig};
use reckon::app::config::Config;
use reckon::link::dialect::{apm, encode_v2, AnyMessage};
use reckon::link::task::LinkEvent;
use reckon::sample::{DepthSample, GpsSample, HeadingSample, Input, UtcSample};
use reckon::sensors::{Decoded, Decoder};
use std::time::{Duration, Instant};

const CONFIG: &str = r#"
[mavlink]
url = "udpout:127.0.0.1:14550"
[nav.surfacing]
dwell_s = 1.0
[dvl]
path = "/dev/null"
protocol = "wl-serial"
[heading]
path = "/dev/null2"
protocol = "nmea"
[outputs.gps_input]
enabled = true
gps_id = 1
rate_hz = 100.0
[outputs.vision_position_delta]
enabled = true
"#;

fn crc8(bytes: &[u8]) -> u8 {
    reckon::sensors::wl::crc8(bytes)
}

fn wrz(vx: f64) -> Vec<u8> {
    let body = format!("wrz,{vx:.3},0.010,0.000,y,10.00,0.005,1e-05;0;0;0;1e-05;0;0;0;1e-05,1767225600000000,1767225600002000,200.00,0");
    format!("{body}*{:02x}\n", crc8(body.as_bytes())).into_bytes()
}

struct Rig {
    bridge: Bridge,
    decoder: Box<dyn Decoder>,
    t_us: u64,
    line: Vec<u8>,
    header: mavlink::MavHeader,
}

impl Rig {
    fn new() -> Rig {
        let cfg = Config::from_toml(CONFIG, "bench").expect("config");
        let mut bridge = Bridge::new(&BridgeConfig::from(&cfg), None).expect("bridge");
        let mut out = Vec::new();
        // The vehicle is known, UTC is known, a surface fix gives the origin, then it dives.
        bridge.on_link(
            LinkEvent::Protocol {
                time_us: 0,
                event: reckon::link::protocol::ProtocolEvent::VehicleFound(
                    reckon::link::protocol::Vehicle {
                        system_id: 1,
                        component_id: 1,
                        autopilot: apm::MavAutopilot::MAV_AUTOPILOT_ARDUPILOTMEGA,
                    },
                ),
            },
            &mut out,
        );
        bridge.push(
            &Input::Utc(UtcSample {
                time_us: 0,
                unix_time_us: 1_767_225_600_000_000,
            }),
            &mut out,
        );
        let mut t = 0u64;
        let mut decoder =
            reckon::sensors::build_decoder(reckon::sensors::Format::WlSerial, &Default::default());
        for i in 0..50u64 {
            t = i * 100_000;
            bridge.push(
                &Input::Depth(DepthSample {
                    time_us: t,
                    depth_m: 0.0,
                }),
                &mut out,
            );
            bridge.push(
                &Input::Heading(HeadingSample {
                    time_us: t,
                    heading_deg: 30.0,
                    roll_deg: None,
                    pitch_deg: None,
                    valid: true,
                }),
                &mut out,
            );
            bridge.push(
                &Input::Gps(GpsSample {
                    time_us: t,
                    lat_deg: -33.85 + i as f64 * 1e-6,
                    lon_deg: 151.25,
                    alt_m: 0.0,
                    fix_type: 3,
                    h_acc_m: Some(0.8),
                    hdop: Some(0.8),
                    satellites: Some(12),
                }),
                &mut out,
            );
            for d in decoder.push(&wrz(1.0), t) {
                bridge.on_sensor(d, &mut out);
            }
        }
        bridge.push(
            &Input::Depth(DepthSample {
                time_us: t + 1,
                depth_m: 5.0,
            }),
            &mut out,
        );
        assert!(
            bridge.navigator().solution().is_some(),
            "no solution after the surface phase"
        );
        Rig {
            bridge,
            decoder,
            t_us: t,
            line: wrz(1.0),
            header: mavlink::MavHeader {
                system_id: 1,
                component_id: 191,
                sequence: 0,
            },
        }
    }

    /// Not timed: the heading that precedes a DVL sample.
    fn prepare(&mut self) {
        self.t_us += 200_000;
        let h = Input::Heading(HeadingSample {
            time_us: self.t_us - 10_000,
            heading_deg: 30.0,
            roll_deg: None,
            pitch_deg: None,
            valid: true,
        });
        let mut out = Vec::new();
        self.bridge.push(&h, &mut out);
    }

    /// Timed: one DVL line from bytes to the output frames' bytes.
    fn dvl_to_bytes(&mut self, actions: &mut Vec<Action>, frames: &mut Vec<Vec<u8>>) -> usize {
        let decoded: Vec<Decoded> = self.decoder.push(&self.line, self.t_us);
        for d in decoded {
            self.bridge.on_sensor(d, actions);
        }
        // The outputs' own clock, due at the sample (5 Hz DVL, 5 Hz outputs).
        self.bridge.on_output_tick(self.t_us, actions);
        let mut n = 0;
        for a in actions.drain(..) {
            if let Action::Send(m) = a {
                let b = encode_v2(self.header, &m);
                n += b.len();
                frames.push(b);
            }
        }
        n
    }
}

fn heartbeat_bytes(h: mavlink::MavHeader) -> usize {
    encode_v2(
        h,
        &AnyMessage::Apm(apm::MavMessage::HEARTBEAT(apm::HEARTBEAT_DATA::default())),
    )
    .len()
}

fn percentiles(mut v: Vec<Duration>) -> (Duration, Duration) {
    v.sort_unstable();
    (v[v.len() / 2], v[(v.len() * 99) / 100])
}

fn main() {
    let mut c = Criterion::default().configure_from_args();
    let mut rig = Rig::new();
    let mut actions = Vec::new();
    let mut frames = Vec::new();
    c.bench_function("dvl_sample_to_injected_bytes", |b| {
        b.iter_custom(|iters| {
            let mut total = Duration::ZERO;
            for _ in 0..iters {
                rig.prepare();
                frames.clear();
                let t = Instant::now();
                black_box(rig.dvl_to_bytes(&mut actions, &mut frames));
                total += t.elapsed();
            }
            total
        })
    });
    let h = rig.header;
    c.bench_function("baseline_heartbeat_serialise", |b| {
        b.iter(|| black_box(heartbeat_bytes(black_box(h))))
    });
    // The distributions below belong to the first benchmark: not when
    // nextest lists the benchmarks (`--list`) or runs only the baseline.
    let args: Vec<String> = std::env::args().collect();
    if args
        .iter()
        .any(|a| a == "--list" || a == "baseline_heartbeat_serialise")
    {
        c.final_summary();
        return;
    }

    // Per-sample distribution (median, p99), same run; as a test (each
    // bench run once, no `--bench`), a tenth of the samples: the same
    // assertions, less time.
    let measuring = args.iter().any(|a| a == "--bench");
    let n = if measuring { 20_000 } else { 2_000 };
    let mut dvl = Vec::with_capacity(n);
    let mut base = Vec::with_capacity(n);
    let mut out_frames = 0;
    for _ in 0..n {
        rig.prepare();
        frames.clear();
        let t = Instant::now();
        black_box(rig.dvl_to_bytes(&mut actions, &mut frames));
        dvl.push(t.elapsed());
        out_frames = out_frames.max(frames.len());
        let t = Instant::now();
        black_box(heartbeat_bytes(black_box(h)));
        base.push(t.elapsed());
    }
    assert!(
        out_frames >= 2,
        "expected GPS_INPUT and VISION_POSITION_DELTA per DVL sample"
    );
    let (dm, d99) = percentiles(dvl);
    let (bm, b99) = percentiles(base);
    println!(
        "latency dvl→bytes ({out_frames} frames): median {:.2} µs, p99 {:.2} µs | baseline HEARTBEAT serialise: median {:.3} µs, p99 {:.3} µs | ratio median {:.0}×, p99 {:.0}×",
        dm.as_secs_f64() * 1e6,
        d99.as_secs_f64() * 1e6,
        bm.as_secs_f64() * 1e6,
        b99.as_secs_f64() * 1e6,
        dm.as_secs_f64() / bm.as_secs_f64(),
        d99.as_secs_f64() / b99.as_secs_f64(),
    );
    let web_samples = if measuring { 4000 } else { 1000 };
    web_clients_do_not_slow_navigation(&mut rig, &mut actions, &mut frames, web_samples);
    c.final_summary();
}

// ---- [web] navigation latency with the status page and ten polling clients ----

/// One client of the status page: what app.js fetches (status and track each
/// period, calibration every 2nd, logs every 10th), until `stop`.
fn poll_page(
    addr: std::net::SocketAddr,
    period: Duration,
    stop: std::sync::Arc<std::sync::atomic::AtomicBool>,
) -> u64 {
    use std::io::{Read, Write};
    let mut n = 0u64;
    let mut i = 0u64;
    while !stop.load(std::sync::atomic::Ordering::Relaxed) {
        let t = Instant::now();
        let mut paths = vec!["/api/status", "/api/track?since=0"];
        if i.is_multiple_of(2) {
            paths.push("/api/calibration");
        }
        if i.is_multiple_of(10) {
            paths.push("/api/logs");
        }
        for p in paths {
            let Ok(mut s) = std::net::TcpStream::connect(addr) else {
                continue;
            };
            let _ = write!(
                s,
                "GET {p} HTTP/1.1\r\nHost: b\r\nConnection: close\r\n\r\n"
            );
            let mut buf = Vec::new();
            if s.read_to_end(&mut buf).is_ok() && buf.starts_with(b"HTTP/1.1 200") {
                n += 1;
            }
        }
        i += 1;
        if let Some(w) = period.checked_sub(t.elapsed()) {
            std::thread::sleep(w); // the page's poll period
        }
    }
    n
}

/// DVL samples paced at 1 kHz (real time, so the clients overlap them):
/// per-sample latency without the page, with the page fed (board + 1 Hz
/// publish) and ten clients polling, and without again; the ratio of the
/// medians and p99s with / without, same run.
fn web_clients_do_not_slow_navigation(
    rig: &mut Rig,
    actions: &mut Vec<Action>,
    frames: &mut Vec<Vec<u8>>,
    n_samples: usize,
) {
    use reckon::web::board::StatusBoard;
    use std::sync::atomic::{AtomicBool, Ordering};
    use std::sync::Arc;
    let pace = Duration::from_millis(1);

    let run_phase =
        |rig: &mut Rig,
         actions: &mut Vec<Action>,
         frames: &mut Vec<Vec<u8>>,
         web: Option<&tokio::sync::watch::Sender<Arc<reckon::web::board::StatusView>>>,
         board: &mut Option<StatusBoard>,
         publish: &mut Vec<Duration>| {
            rig.bridge.keep_events(board.is_some());
            let mut v = Vec::with_capacity(n_samples);
            let start = Instant::now();
            for i in 0..n_samples {
                rig.prepare();
                frames.clear();
                let t = Instant::now();
                let decoded: Vec<Decoded> = rig.decoder.push(&rig.line, rig.t_us);
                for d in decoded {
                    rig.bridge.on_sensor(d, actions);
                }
                rig.bridge.on_output_tick(rig.t_us, actions);
                if let Some(b) = board.as_mut() {
                    for ev in rig.bridge.drain_events() {
                        b.on_nav_event(&ev);
                    }
                }
                for a in actions.drain(..) {
                    if let Action::Send(m) = a {
                        if let Some(b) = board.as_mut() {
                            b.on_sent(rig.t_us, &m);
                        }
                        frames.push(encode_v2(rig.header, &m));
                    }
                }
                v.push(t.elapsed());
                if let (Some(tx), Some(b)) = (web, board.as_mut()) {
                    if i % 1000 == 999 {
                        let t = Instant::now();
                        tx.send_replace(Arc::new(b.publish(rig.t_us)));
                        publish.push(t.elapsed());
                    }
                }
                if let Some(w) = (pace * (i as u32 + 1)).checked_sub(start.elapsed()) {
                    std::thread::sleep(w); // pacing the DVL
                }
            }
            black_box(frames.len());
            percentiles(v)
        };

    let mut publish = Vec::new();
    let mut no_board = None;
    let (a_med, a_p99) = run_phase(rig, actions, frames, None, &mut no_board, &mut publish);

    // The page: the same server `reckon run` spawns, on its own runtime thread.
    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(1)
        .enable_all()
        .build()
        .expect("runtime");
    let mut board = StatusBoard::new(rig.t_us, rig.bridge.navigator().calibration());
    board.add_port("DVL", "/dev/null", "wl-serial");
    let (tx, rx) = tokio::sync::watch::channel(Arc::new(board.publish(rig.t_us)));
    let mut board = Some(board);
    let (_stop_tx, stop_rx) = tokio::sync::watch::channel(false);
    let addr = rt.block_on(async {
        let cfg = reckon::web::WebConfig::default();
        let server = reckon::web::WebServer::bind("127.0.0.1:0".parse().unwrap(), &cfg)
            .await
            .expect("bind");
        let addr = server.local_addr().unwrap();
        server
            .spawn(
                reckon::web::WebState {
                    view: rx,
                    logs_dir: None,
                },
                stop_rx,
            )
            .expect("web thread");
        addr
    });
    let mut results = Vec::new();
    for (label, period) in [
        ("page rate, 1 s", Duration::from_secs(1)),
        ("10x the page rate, 100 ms", Duration::from_millis(100)),
    ] {
        let stop = Arc::new(AtomicBool::new(false));
        let clients: Vec<_> = (0..10)
            .map(|_| {
                let stop = stop.clone();
                std::thread::spawn(move || poll_page(addr, period, stop))
            })
            .collect();
        std::thread::sleep(Duration::from_millis(200));
        let (b_med, b_p99) = run_phase(rig, actions, frames, Some(&tx), &mut board, &mut publish);
        stop.store(true, Ordering::Relaxed);
        let answered: u64 = clients.into_iter().map(|c| c.join().unwrap()).sum();
        results.push((label, b_med, b_p99, answered));
    }
    let (c_med, c_p99) = run_phase(rig, actions, frames, None, &mut no_board, &mut publish);
    let base_med = (a_med + c_med) / 2;
    let base_p99 = (a_p99 + c_p99) / 2;
    println!(
        "[web] dvl→bytes without the page (before/after): median {:.2}/{:.2} µs, p99 {:.2}/{:.2} µs",
        a_med.as_secs_f64() * 1e6,
        c_med.as_secs_f64() * 1e6,
        a_p99.as_secs_f64() * 1e6,
        c_p99.as_secs_f64() * 1e6
    );
    for (label, med, p99, answered) in results {
        assert!(answered > 0, "no client was answered");
        println!(
            "[web] with the page and ten clients polling ({label}; {answered} answers): median {:.2} µs, p99 {:.2} µs | ratio to without: median {:.2}×, p99 {:.2}×",
            med.as_secs_f64() * 1e6,
            p99.as_secs_f64() * 1e6,
            med.as_secs_f64() / base_med.as_secs_f64(),
            p99.as_secs_f64() / base_p99.as_secs_f64()
        );
    }
    let (pm, p99) = percentiles(publish);
    println!(
        "[web] StatusBoard::publish + watch send, once a second in the run loop: median {:.1} µs, p99 {:.1} µs",
        pm.as_secs_f64() * 1e6,
        p99.as_secs_f64() * 1e6
    );
}
