//! The status page (`[web]`): its JSON API while the real `reckon run`
//! runs against `sim::autopilot` with pseudo-terminal sensors, log
//! downloads byte for byte, hostile requests refused with clear HTTP
//! errors, and the page itself rendered by a real headless Chromium.

use crate::common;

use common::{mission::Straight, rig::Rig};
use reckon::nav::{CalibrationState, NavEvent};
use reckon::sim::autopilot::{Flavour, SimAutopilotConfig, SimTransport};
use reckon::web::board::{StatusBoard, StatusView};
use reckon::web::{WebConfig, WebServer, WebState};
use serde_json::Value;
use std::io::{Read, Write};
use std::net::{SocketAddr, TcpStream};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

// ---------------------------------------------------------------- HTTP client

struct Resp {
    status: u16,
    head: String,
    body: Vec<u8>,
}

impl Resp {
    fn json(&self) -> Value {
        serde_json::from_slice(&self.body).unwrap_or_else(|e| {
            panic!(
                "not JSON ({e}): {} {}",
                self.status,
                String::from_utf8_lossy(&self.body)
            )
        })
    }
    fn header(&self, name: &str) -> Option<String> {
        self.head.lines().find_map(|l| {
            let (k, v) = l.split_once(':')?;
            k.trim()
                .eq_ignore_ascii_case(name)
                .then(|| v.trim().to_string())
        })
    }
}

/// Send raw request bytes, read the whole answer (the server closes or we time out).
fn raw(addr: SocketAddr, request: &[u8]) -> Resp {
    let mut s = TcpStream::connect(addr).expect("connect");
    s.set_read_timeout(Some(Duration::from_secs(15))).unwrap();
    let _ = s.write_all(request);
    let mut buf = Vec::new();
    let _ = s.read_to_end(&mut buf);
    let split = buf
        .windows(4)
        .position(|w| w == b"\r\n\r\n")
        .unwrap_or_else(|| panic!("no HTTP head in {:?}", String::from_utf8_lossy(&buf)));
    let head = String::from_utf8_lossy(&buf[..split]).to_string();
    let status = head
        .split_whitespace()
        .nth(1)
        .and_then(|s| s.parse().ok())
        .unwrap_or_else(|| panic!("bad status line: {head}"));
    Resp {
        status,
        head,
        body: buf[split + 4..].to_vec(),
    }
}

fn get(addr: SocketAddr, path: &str) -> Resp {
    raw(
        addr,
        format!("GET {path} HTTP/1.1\r\nHost: reckon\r\nConnection: close\r\n\r\n").as_bytes(),
    )
}

// ------------------------------------------------ in-process server, bad input

fn cal() -> CalibrationState {
    CalibrationState {
        k: 1.0,
        beta_deg: 0.0,
        k_sigma: 0.01,
        beta_sigma_deg: 1.0,
        baselines: 0,
    }
}

async fn serve(
    view: StatusView,
    logs: Option<PathBuf>,
    max_connections: usize,
) -> (SocketAddr, tokio::sync::watch::Sender<bool>) {
    serve_with(view, logs, max_connections, max_connections, "127.0.0.1:0").await
}

async fn serve_with(
    view: StatusView,
    logs: Option<PathBuf>,
    max_connections: usize,
    max_connections_per_address: usize,
    listen: &str,
) -> (SocketAddr, tokio::sync::watch::Sender<bool>) {
    let cfg = WebConfig {
        listen: Some(listen.into()),
        max_connections,
        max_connections_per_address,
    };
    let server = WebServer::bind(listen.parse().unwrap(), &cfg)
        .await
        .unwrap();
    let addr = server.local_addr().unwrap();
    let (_tx, rx) = tokio::sync::watch::channel(Arc::new(view));
    let (stop_tx, stop_rx) = tokio::sync::watch::channel(false);
    std::mem::forget(_tx); // the view stays published for the test's lifetime
    server
        .spawn(
            WebState {
                view: rx,
                logs_dir: logs,
            },
            stop_rx,
        )
        .expect("web thread");
    (addr, stop_tx)
}

async fn blocking<T: Send + 'static>(f: impl FnOnce() -> T + Send + 'static) -> T {
    tokio::task::spawn_blocking(f).await.unwrap()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn hostile_requests_get_clear_errors_and_logs_download_exactly() {
    let dir = tempfile::tempdir().unwrap();
    let logs = dir.path().join("logs");
    std::fs::create_dir(&logs).unwrap();
    let tlog: Vec<u8> = (0..200_000u32).map(|i| (i * 7 % 251) as u8).collect();
    std::fs::write(logs.join("reckon-20260101-000000.tlog"), &tlog).unwrap();
    std::fs::write(dir.path().join("secret.tlog"), b"outside the log dir").unwrap();
    std::os::unix::fs::symlink(dir.path().join("secret.tlog"), logs.join("link.tlog")).unwrap();
    std::fs::write(logs.join("notes.txt"), b"not a log").unwrap();
    let mut board = StatusBoard::new(0, cal());
    board.on_nav_event(&NavEvent::Warning {
        time_us: 1,
        warning: reckon::nav::NavWarning::DvlVelocityValidAgain,
    });
    let (addr, _stop) = serve(board.publish(1_000_000), Some(logs.clone()), 4).await;

    blocking(move || {
        // The listing has the log, not the link out of the directory nor other files.
        let l = get(addr, "/api/logs");
        assert_eq!(l.status, 200);
        let l = l.json();
        assert_eq!(l["enabled"], true);
        let names: Vec<&str> = l["logs"]
            .as_array()
            .unwrap()
            .iter()
            .map(|e| e["name"].as_str().unwrap())
            .collect();
        assert_eq!(names, ["reckon-20260101-000000.tlog"], "{l}");
        assert_eq!(l["logs"][0]["bytes"], tlog.len() as u64);
        assert_eq!(
            l["logs"][0]["url"],
            "/api/logs/reckon-20260101-000000.tlog"
        );
        // Download: exactly the file's bytes.
        let d = get(addr, "/api/logs/reckon-20260101-000000.tlog");
        assert_eq!(d.status, 200);
        assert_eq!(d.header("content-length"), Some(tlog.len().to_string()));
        assert!(d
            .header("content-disposition")
            .unwrap()
            .contains("attachment"));
        assert!(d.body == tlog, "downloaded bytes differ from the file");

        // Traversal, absolute paths, hidden files, links, other files, unknown logs.
        for (path, want) in [
            ("/api/logs/..%2Fsecret.tlog", 400),
            ("/api/logs/%2E%2E%2F%2E%2E%2Fetc%2Fpasswd", 400),
            ("/api/logs/%2Fetc%2Fpasswd", 400),
            ("/api/logs/..", 400),
            ("/api/logs/.hidden.tlog", 400),
            ("/api/logs/a%5Cb.tlog", 400),
            ("/api/logs/../secret.tlog", 404),
            ("/api/logs//etc/passwd", 404),
            ("/api/logs/link.tlog", 404),
            ("/api/logs/notes.txt", 404),
            ("/api/logs/reckon-19700101-000000.tlog", 404),
            ("/nothing/here", 404),
            ("/api/track?since=abc", 400),
            ("/api/track?since=-1", 400),
            ("/api/track?until=3", 400),
        ] {
            let r = get(addr, path);
            assert_eq!(r.status, want, "{path}: {}", String::from_utf8_lossy(&r.body));
            let e = r.json();
            assert!(e["error"].as_str().is_some_and(|s| !s.is_empty()), "{path}: {e}");
        }
        // Read-only.
        let r = raw(
            addr,
            b"POST /api/status HTTP/1.1\r\nHost: x\r\nContent-Length: 2\r\nConnection: close\r\n\r\n{}",
        );
        assert_eq!(r.status, 405);
        assert_eq!(r.header("allow").as_deref(), Some("GET, HEAD"));

        // Over-long URL: 414 from the guard; far too long for the head buffer: 431 from hyper.
        let long = format!("/api/status?x={}", "a".repeat(3000));
        assert_eq!(get(addr, &long).status, 414);
        let huge = format!("/api/status?x={}", "a".repeat(40_000));
        let r = get(addr, &huge);
        assert_eq!(r.status, 431);
        // Over-long header.
        let req = format!(
            "GET /api/status HTTP/1.1\r\nHost: x\r\nX-Big: {}\r\nConnection: close\r\n\r\n",
            "b".repeat(40_000)
        );
        assert_eq!(raw(addr, req.as_bytes()).status, 431);
        // Malformed request line.
        assert_eq!(raw(addr, b"NOT HTTP AT ALL\r\n\r\n").status, 400);

        // A slow client (half a request line) is dropped after the header timeout,
        // and meanwhile the others are served at once.
        let t0 = Instant::now();
        let mut slow = TcpStream::connect(addr).unwrap();
        slow.write_all(b"GET /api/status HT").unwrap();
        slow.set_read_timeout(Some(Duration::from_secs(15))).unwrap();
        let t = Instant::now();
        assert_eq!(get(addr, "/api/status").status, 200);
        assert!(t.elapsed() < Duration::from_secs(2), "{:?}", t.elapsed());
        let mut buf = Vec::new();
        let _ = slow.read_to_end(&mut buf);
        let waited = t0.elapsed();
        assert!(
            waited >= Duration::from_millis(1500) && waited < Duration::from_secs(6),
            "slow client dropped after {waited:?}"
        );
        let answer = String::from_utf8_lossy(&buf);
        assert!(answer.starts_with("HTTP/1.1 408 "), "{answer:?}");
        assert!(answer.ends_with("{\"error\":\"request head not received in time\"}"), "{answer:?}");

        // Many clients at once: beyond max_connections (4) a clear 503, at once.
        let idle: Vec<TcpStream> = (0..4)
            .map(|_| TcpStream::connect(addr).unwrap())
            .collect();
        // Once the server holds them (the next client is refused), bounded.
        wait_until(Duration::from_secs(10), "the idle connections held", || {
            (get(addr, "/api/status").status == 503).then_some(())
        });
        let t = Instant::now();
        let r = get(addr, "/api/status");
        assert_eq!(r.status, 503, "{}", String::from_utf8_lossy(&r.body));
        assert_eq!(r.json()["error"], "too many connections");
        assert!(t.elapsed() < Duration::from_secs(2));
        drop(idle);
        // Once the server has let them go (a client is served again), bounded.
        wait_until(Duration::from_secs(10), "the idle connections released", || {
            (get(addr, "/api/status").status == 200).then_some(())
        });
        assert_eq!(get(addr, "/api/status").status, 200);
    })
    .await;
}

/// A TCP connection to `addr` from the local address `from` (any of
/// 127.0.0.0/8 reaches a server on loopback), as a blocking std stream.
async fn connect_from(from: &str, addr: SocketAddr) -> TcpStream {
    let s = tokio::net::TcpSocket::new_v4().unwrap();
    s.bind(from.parse().unwrap()).unwrap();
    let s = s.connect(addr).await.unwrap().into_std().unwrap();
    s.set_nonblocking(false).unwrap();
    s
}

/// GET `path` on a connection from `from`.
async fn get_from(from: &str, addr: SocketAddr, path: &str) -> Resp {
    let mut s = connect_from(from, addr).await;
    let req = format!("GET {path} HTTP/1.1\r\nHost: reckon\r\nConnection: close\r\n\r\n");
    let text = blocking(move || {
        s.set_read_timeout(Some(Duration::from_secs(15))).unwrap();
        s.write_all(req.as_bytes()).unwrap();
        let mut buf = Vec::new();
        let _ = s.read_to_end(&mut buf);
        String::from_utf8_lossy(&buf).to_string()
    })
    .await;
    let status = text
        .split_whitespace()
        .nth(1)
        .and_then(|s| s.parse().ok())
        .unwrap_or_else(|| panic!("bad answer: {text:?}"));
    let body = text.split_once("\r\n\r\n").map_or("", |(_, b)| b);
    Resp {
        status,
        head: text.clone(),
        body: body.as_bytes().to_vec(),
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn one_address_with_100_idle_connections_cannot_starve_another_client() {
    // Given: the page with its default limits (32 connections, 8 per
    // address), listening on every address.
    let d = WebConfig::default();
    let view = StatusBoard::new(0, cal()).publish(1_000_000);
    let (addr, _stop) = serve_with(
        view,
        None,
        d.max_connections,
        d.max_connections_per_address,
        "0.0.0.0:0",
    )
    .await;
    let addr: SocketAddr = format!("127.0.0.1:{}", addr.port()).parse().unwrap();
    // When: one client (127.0.0.1) opens 100 connections and sends nothing.
    let mut idle = Vec::new();
    for _ in 0..100 {
        idle.push(connect_from("127.0.0.1:0", addr).await);
    }
    for s in &idle {
        s.set_nonblocking(true).unwrap();
    }
    // The server takes them all at once: the address's 8 are held (until
    // the head timeout), the 92 others are refused with a 503 saying why.
    let peeked = |s: &TcpStream| {
        let mut b = [0u8; 512];
        let n = s.peek(&mut b).unwrap_or(0);
        String::from_utf8_lossy(&b[..n]).to_string()
    };
    let t = Instant::now();
    loop {
        let answers: Vec<String> = idle.iter().map(peeked).collect();
        let refused = answers
            .iter()
            .filter(|a| a.starts_with("HTTP/1.1 503 "))
            .count();
        if refused == 92 {
            assert!(answers
                .iter()
                .filter(|a| a.starts_with("HTTP/1.1 503 "))
                .all(|a| a.contains("too many connections from this address")));
            // The 8 held ones were not answered (or, much later, 408).
            assert!(answers.iter().all(|a| a.is_empty()
                || a.starts_with("HTTP/1.1 503 ")
                || a.starts_with("HTTP/1.1 408 ")));
            break;
        }
        assert!(
            t.elapsed() < Duration::from_secs(10),
            "refused {refused} of 100"
        );
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    // Then: another client (127.0.0.2) is answered 200 within 1 s, each time.
    for _ in 0..5 {
        let t = Instant::now();
        let r = get_from("127.0.0.2:0", addr, "/api/status").await;
        assert_eq!(r.status, 200, "{}", String::from_utf8_lossy(&r.body));
        assert!(t.elapsed() < Duration::from_secs(1), "{:?}", t.elapsed());
        assert!(r.json().is_object());
    }
    drop(idle);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn recorder_off_lists_no_logs_and_blueos_metadata_is_served() {
    let board = StatusBoard::new(0, cal());
    let mut b = board;
    let (addr, _stop) = serve(b.publish(0), None, 8).await;
    blocking(move || {
        let l = get(addr, "/api/logs").json();
        assert_eq!(l["enabled"], false);
        assert_eq!(l["logs"].as_array().unwrap().len(), 0);
        assert_eq!(get(addr, "/api/logs/reckon-1.tlog").status, 404);
        let m = get(addr, "/register_service");
        assert_eq!(m.status, 200);
        let m = m.json();
        for k in [
            "name",
            "description",
            "icon",
            "company",
            "version",
            "webpage",
            "api",
        ] {
            assert!(m[k].as_str().is_some_and(|s| !s.is_empty()), "{k}: {m}");
        }
        assert_eq!(m["version"], env!("CARGO_PKG_VERSION"));
        // The page and its assets are embedded; the API contract is served at /api.
        for (p, ct) in [
            ("/", "text/html"),
            ("/app.js", "text/javascript"),
            ("/style.css", "text/css"),
            ("/icon.svg", "image/svg+xml"),
            ("/api", "text/markdown"),
        ] {
            let r = get(addr, p);
            assert_eq!(r.status, 200, "{p}");
            assert!(r.header("content-type").unwrap().starts_with(ct), "{p}");
            assert!(r.body.len() > 100, "{p}");
        }
        let page = String::from_utf8(get(addr, "/").body).unwrap();
        assert!(
            !page.contains("http://") && !page.contains("https://"),
            "the page must load nothing from outside"
        );
        let js = String::from_utf8(get(addr, "/app.js").body).unwrap();
        for api in [
            "api/status",
            "api/track?since=",
            "api/calibration",
            "api/logs",
        ] {
            assert!(js.contains(api), "the page does not use {api}");
        }
    })
    .await;
}

// ------------------------------------------------ end to end with reckon run

const LAT0: f64 = -33.85;
const LON0: f64 = 151.25;
const UNIX0_US: u64 = 1_767_225_600_000_000;
const K_TRUE: f64 = 1.03;
const SPEED_M_S: f64 = 2.0;
const HEADING_DEG: f64 = 30.0;
/// Surfaced until DIVE_S, submerged until UP_S, surfaced after.
const DIVE_S: f64 = 14.0;
const UP_S: f64 = 26.0;

const MISSION: Straight = Straight {
    lat0_deg: LAT0,
    lon0_deg: LON0,
    heading_deg: HEADING_DEG,
    speed_m_s: SPEED_M_S,
    k_true: K_TRUE,
    dive_from_s: DIVE_S,
    dive_until_s: UP_S,
    unix0_us: UNIX0_US,
    end_s: 120.0,
    dvl_hz: 5.0,
    heading_hz: 10.0,
};

fn wait_until<T>(limit: Duration, what: &str, mut f: impl FnMut() -> Option<T>) -> T {
    let t = Instant::now();
    loop {
        if let Some(v) = f() {
            return v;
        }
        assert!(t.elapsed() < limit, "timed out waiting for {what}");
        std::thread::sleep(Duration::from_millis(250));
    }
}

/// Assert `v[key]` exists and has the JSON type `t` ("number", "string",
/// "bool", "array", "object", "number|null", …).
fn has(v: &Value, path: &str, t: &str) {
    let mut x = v;
    for k in path.split('.') {
        x = x
            .get(k)
            .unwrap_or_else(|| panic!("missing key {path} in {v}"));
    }
    let ok = t.split('|').any(|t| match t {
        "number" => x.is_number(),
        "string" => x.is_string(),
        "bool" => x.is_boolean(),
        "array" => x.is_array(),
        "object" => x.is_object(),
        "null" => x.is_null(),
        _ => panic!("bad type {t}"),
    });
    assert!(ok, "{path}: expected {t}, got {x}");
}

/// The documented keys of `/api/status` (docs/web.md), with their types.
fn check_status_keys(s: &Value) {
    for (k, t) in [
        ("version", "string"),
        ("time_us", "number"),
        ("uptime_s", "number"),
        ("state", "string"),
        ("bottom_lock", "bool"),
        ("horizontal_sigma_m", "number"),
        ("distance_since_reset_m", "number"),
        ("reset_counter", "number"),
        ("solution_age_s", "number"),
        ("solutions_per_s", "number"),
        ("outputs_per_s", "number"),
        ("position.lat_deg", "number"),
        ("position.lon_deg", "number"),
        ("position.north_m", "number"),
        ("position.east_m", "number"),
        ("position.depth_m", "number|null"),
        ("position.heading_deg", "number"),
        ("position.speed_m_s", "number|null"),
        ("calibration.k", "number"),
        ("calibration.beta_deg", "number"),
        ("calibration.k_sigma", "number"),
        ("calibration.beta_sigma_deg", "number"),
        ("calibration.baselines", "number"),
        ("surfacings", "array"),
        ("sensors", "array"),
        ("link.connected", "bool"),
        ("link.peer", "string|null"),
        ("link.system_id", "number"),
        ("link.heartbeat_age_s", "number"),
        ("link.reboots", "number"),
        ("link.frames", "number"),
        ("link.rates_hz", "object"),
        ("link.last_disconnect", "string|null"),
        ("recorder.enabled", "bool"),
        ("recorder.dropped", "number"),
        ("recorder.current_file", "string"),
        ("recorder.bytes", "number"),
        ("messages", "array"),
    ] {
        has(s, k, t);
    }
    for p in s["sensors"].as_array().unwrap() {
        for (k, t) in [
            ("name", "string"),
            ("device", "string"),
            ("protocol", "string"),
            ("detected", "string|null"),
            ("state", "string"),
            ("samples", "number"),
            ("samples_per_s", "number"),
            ("rejects", "number"),
            ("rejects_by_reason", "object"),
            ("bytes", "number"),
            ("opens", "number"),
            ("last_sample_age_s", "number|null"),
            ("last_error", "string|null"),
        ] {
            has(p, k, t);
        }
    }
    for r in s["surfacings"].as_array().unwrap() {
        for (k, t) in [
            ("index", "number"),
            ("time_us", "number"),
            ("lat_deg", "number"),
            ("lon_deg", "number"),
            ("north_m", "number"),
            ("east_m", "number"),
            ("reset_counter", "number"),
            ("dr_error_m", "number|null"),
            ("distance_m", "number"),
        ] {
            has(r, k, t);
        }
    }
    for m in s["messages"].as_array().unwrap() {
        for (k, t) in [
            ("time_us", "number"),
            ("age_s", "number"),
            ("kind", "string"),
            ("severity", "string"),
            ("text", "string"),
            ("count", "number"),
        ] {
            has(m, k, t);
        }
    }
}

/// Chromium: `chromium` on PATH or `$RECKON_CHROMIUM`; the test fails (never skips) without it.
fn chromium() -> PathBuf {
    if let Some(p) = std::env::var_os("RECKON_CHROMIUM") {
        return PathBuf::from(p);
    }
    for c in ["chromium", "chromium-browser", "google-chrome"] {
        if Command::new(c)
            .arg("--version")
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .status()
            .is_ok_and(|s| s.success())
        {
            return PathBuf::from(c);
        }
    }
    panic!("headless Chromium is required by this test: apt-get install -y chromium (scripts/test.sh installs it), or set RECKON_CHROMIUM");
}

fn chromium_run(url: &str, extra: &[&str]) -> std::process::Output {
    let profile = tempfile::tempdir().unwrap();
    let mut cmd = Command::new(chromium());
    cmd.args([
        "--headless",
        "--no-sandbox",
        "--disable-gpu",
        "--disable-quic",
        "--no-first-run",
        "--disable-background-networking",
        "--disable-component-update",
        "--disable-sync",
        "--disable-dev-shm-usage",
        "--hide-scrollbars",
        "--window-size=1400,1560",
    ])
    .arg(format!("--user-data-dir={}", profile.path().display()))
    .args(extra)
    .arg(url)
    .stdin(Stdio::null());
    let out = cmd.output().expect("run chromium");
    assert!(
        out.status.success(),
        "chromium failed ({}): {}",
        out.status,
        String::from_utf8_lossy(&out.stderr)
    );
    out
}

/// The value of `data-value` and the text of the element with `id` in a dumped DOM.
fn dom_value(dom: &str, id: &str) -> (String, String) {
    let start = dom
        .find(&format!("id=\"{id}\""))
        .unwrap_or_else(|| panic!("no #{id} in the DOM"));
    let tag_end = start + dom[start..].find('>').unwrap();
    let tag = &dom[start..tag_end];
    let dv = tag
        .split("data-value=\"")
        .nth(1)
        .and_then(|s| s.split('"').next())
        .unwrap_or("")
        .to_string();
    let text_end = tag_end + dom[tag_end..].find('<').unwrap();
    (dv, dom[tag_end + 1..text_end].to_string())
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn live_api_and_the_page_in_a_real_browser() {
    let browser = chromium();
    let mut rig = Rig::builder()
        .autopilot(SimAutopilotConfig {
            flavour: Flavour::ArduSub,
            transport: SimTransport::Udp,
            default_interval_s: 0.1,
            ..Default::default()
        })
        .truth(|t| MISSION.truth(t))
        .dvl_pty()
        .heading_pty()
        .config(
            r#"
[mavlink]
url = "{url}"
stream_hz = 10.0
[nav.surfacing]
dwell_s = 2.0
[nav.calibration]
min_baseline_m = 15.0
[dvl]
path = "{dvl}"
protocol = "wl-serial"
[heading]
path = "{hdg}"
protocol = "nmea"
[outputs.gps_input]
enabled = true
gps_id = 1
[recorder]
dir = "logs"
[web]
listen = "127.0.0.1:0"
"#,
        )
        .start()
        .await;
    let (dvl, hdg) = rig.take_ptys();
    let (dir, t0) = (&rig.dir, rig.t0);
    let logs = dir.path().join("logs");
    std::fs::create_dir(&logs).unwrap();
    // A finished log from an earlier run, to download byte for byte.
    let old: Vec<u8> = (0..70_000u32).map(|i| (i % 241) as u8).collect();
    std::fs::write(logs.join("reckon-20250101-000000.tlog"), &old).unwrap();
    let mut reckon = rig.reckon();
    let stop = Arc::new(AtomicBool::new(false));
    let writer = MISSION.spawn_sensors(t0, dvl, hdg, stop.clone());
    let log_path = dir.path().join("reckon.log");
    let log = move || std::fs::read_to_string(&log_path).unwrap_or_default();
    // Port 0: reckon binds a free port and logs which (a port picked here
    // could be taken before reckon binds it).
    let addr: SocketAddr = {
        let log = log.clone();
        tokio::task::spawn_blocking(move || {
            wait_until(Duration::from_secs(20), "the status page's address", || {
                let text = log();
                let rest = text.split("status page on http://").nth(1)?;
                rest.split('/').next()?.parse().ok()
            })
        })
        .await
        .unwrap()
    };

    let result = tokio::task::spawn_blocking(move || {
        // Up: the page answers while navigation runs.
        wait_until(Duration::from_secs(20), "the status page", || {
            TcpStream::connect(addr).ok()
        });
        // The second surfacing (after the dive) resets the origin with a DR error.
        let s = wait_until(Duration::from_secs(60), "two surfacings", || {
            let s = get(addr, "/api/status").json();
            (s["surfacings"].as_array()?.len() >= 2
                && s["state"] == "good_fix"
                && s["link"]["heartbeat_age_s"].is_number())
            .then_some(s)
        });
        check_status_keys(&s);
        let surf = s["surfacings"].as_array().unwrap();
        assert!(
            surf[0]["dr_error_m"].is_null(),
            "the first origin has no DR error"
        );
        let e = surf[1]["dr_error_m"].as_f64().unwrap();
        let d = surf[1]["distance_m"].as_f64().unwrap();
        assert!(d > 15.0 && d < 80.0, "distance over the dive {d}");
        assert!(e < 10.0, "DR error {e} m after a calibrated dive");
        assert_eq!(s["bottom_lock"], true);
        assert!(s["horizontal_sigma_m"].as_f64().unwrap() > 0.0);
        assert!(
            s["outputs_per_s"].as_f64().unwrap() > 1.0,
            "{}",
            s["outputs_per_s"]
        );
        assert!(s["solutions_per_s"].as_f64().unwrap() > 2.0);
        let k = s["calibration"]["k"].as_f64().unwrap();
        assert!((k - K_TRUE).abs() < 0.02, "k {k}");
        let sensors = s["sensors"].as_array().unwrap();
        assert_eq!(sensors.len(), 2);
        assert_eq!(sensors[0]["name"], "DVL");
        assert_eq!(sensors[0]["protocol"], "wl-serial");
        // Receiving: the format being read is known.
        assert_eq!(sensors[0]["detected"], "wl-serial");
        assert_eq!(sensors[1]["detected"], "nmea");
        assert_eq!(sensors[0]["state"], "receiving");
        assert!(sensors[0]["samples_per_s"].as_f64().unwrap() > 2.0);
        assert_eq!(sensors[1]["name"], "heading");
        assert_eq!(sensors[1]["protocol"], "nmea");
        assert_eq!(s["link"]["connected"], true);
        assert_eq!(s["link"]["system_id"], 1);
        assert!(
            s["link"]["rates_hz"]["GLOBAL_POSITION_INT"]
                .as_f64()
                .unwrap()
                > 2.0
        );
        assert_eq!(s["recorder"]["enabled"], true);
        let current = s["recorder"]["current_file"].as_str().unwrap().to_string();
        assert_ne!(current, "reckon-20250101-000000.tlog");
        assert!(s["messages"]
            .as_array()
            .unwrap()
            .iter()
            .any(|m| m["kind"] == "statustext"
                && m["text"].as_str().unwrap().contains("origin reset")));

        // Track: points in local metres, incremental with since=next.
        let t = get(addr, "/api/track").json();
        has(&t, "next", "number");
        has(&t, "sigma_m", "number");
        has(&t, "surfacings", "array");
        let pts = t["points"].as_array().unwrap();
        assert!(pts.len() > 20, "{} track points", pts.len());
        for (k, ty) in [
            ("seq", "number"),
            ("time_us", "number"),
            ("north_m", "number"),
            ("east_m", "number"),
            ("sigma_m", "number|null"),
            ("state", "string"),
            ("bottom_lock", "bool"),
        ] {
            has(&pts[0], k, ty);
        }
        let last = pts.last().unwrap();
        let run_m = last["north_m"]
            .as_f64()
            .unwrap()
            .hypot(last["east_m"].as_f64().unwrap());
        assert!(run_m > 30.0, "the track covers {run_m} m");
        let next = t["next"].as_u64().unwrap();
        let t2 = get(addr, &format!("/api/track?since={next}")).json();
        assert!(t2["points"]
            .as_array()
            .unwrap()
            .iter()
            .all(|p| p["seq"].as_u64().unwrap() >= next));

        // Calibration: now and per surfacing.
        let c = get(addr, "/api/calibration").json();
        has(&c, "current.k", "number");
        has(&c, "current.beta_sigma_deg", "number");
        let h = c["history"].as_array().unwrap();
        assert!(!h.is_empty());
        for (k, ty) in [
            ("time_us", "number"),
            ("surfacing", "number"),
            ("k", "number"),
            ("beta_deg", "number"),
            ("k_sigma", "number"),
            ("beta_sigma_deg", "number"),
            ("baselines", "number"),
            ("adopted", "bool"),
            ("reason", "string"),
        ] {
            has(&h[0], k, ty);
        }

        // Logs: the old one byte for byte; the live one a prefix of the file.
        let l = get(addr, "/api/logs").json();
        let names: Vec<String> = l["logs"]
            .as_array()
            .unwrap()
            .iter()
            .map(|e| e["name"].as_str().unwrap().to_string())
            .collect();
        assert!(names.contains(&"reckon-20250101-000000.tlog".to_string()));
        assert!(names.contains(&current), "{names:?}");
        let d = get(addr, "/api/logs/reckon-20250101-000000.tlog");
        assert_eq!(d.status, 200);
        assert!(d.body == old, "the downloaded log differs from the file");
        let live = get(addr, &format!("/api/logs/{current}"));
        assert_eq!(live.status, 200);
        let on_disk = std::fs::read(logs.join(&current)).unwrap();
        assert!(!live.body.is_empty() && on_disk.starts_with(&live.body));
        assert_eq!(get(addr, "/api/logs/..%2Freckon.toml").status, 400);

        // A real browser renders the page from the live API.
        let dom = chromium_run(
            &format!("http://{addr}/"),
            &["--dump-dom", "--virtual-time-budget=8000"],
        );
        let dom = String::from_utf8_lossy(&dom.stdout).to_string();
        let now = get(addr, "/api/status").json();
        assert!(
            !dom.contains("data-loaded=\"0\""),
            "the page's scripts did not run:\n{dom}"
        );
        let (state, state_text) = dom_value(&dom, "state");
        assert_eq!(state, now["state"].as_str().unwrap());
        assert_eq!(state_text, "surfaced, good GPS fix");
        let (k_dom, k_text) = dom_value(&dom, "k");
        let k_api = now["calibration"]["k"].as_f64().unwrap();
        // Same number (serde_json's default parser may be 1 ulp off the shortest form JS prints).
        let same = |a: f64, b: f64| (a - b).abs() <= 4.0 * f64::EPSILON * b.abs().max(1.0);
        assert!(
            same(k_dom.parse().unwrap(), k_api),
            "k in the DOM {k_dom}, API {k_api}"
        );
        assert_eq!(k_text, format!("{k_api:.4}"));
        let (b_dom, b_text) = dom_value(&dom, "beta");
        let b_api = now["calibration"]["beta_deg"].as_f64().unwrap();
        assert!(
            same(b_dom.parse().unwrap(), b_api),
            "β in the DOM {b_dom}, API {b_api}"
        );
        assert_eq!(b_text, format!("{b_api:.2}"));
        let (lock, _) = dom_value(&dom, "lock");
        assert_eq!(lock, "true");
        // The surfacing table: one row per origin reset, with the DR error.
        let table = dom.split("id=\"surfacings\"").nth(1).unwrap();
        let tbody = table.split("</tbody>").next().unwrap();
        let tbody = tbody.split("<tbody>").nth(1).unwrap();
        let rows = tbody.matches("<tr>").count();
        let surf_now = now["surfacings"].as_array().unwrap();
        assert_eq!(rows, surf_now.len(), "{tbody}");
        let e_api = surf_now[1]["dr_error_m"].as_f64().unwrap();
        assert!(
            tbody.contains(&format!("{e_api:.2} m")),
            "DR error {e_api:.2} m not in the table: {tbody}"
        );
        assert!(tbody.contains("first origin"));
        // The track was drawn with the surfacings and the σ circle.
        assert!(dom.contains("id=\"sigma-circle\""));
        assert_eq!(dom.matches("class=\"surfacing\"").count(), surf_now.len());
        assert!(dom.contains(&current), "the log list shows the current log");

        let shot = Path::new(env!("CARGO_TARGET_TMPDIR")).join("status-page.png");
        let _ = std::fs::remove_file(&shot);
        chromium_run(
            &format!("http://{addr}/"),
            &[
                &format!("--screenshot={}", shot.display()),
                "--virtual-time-budget=8000",
            ],
        );
        let png = std::fs::read(&shot).expect("screenshot written");
        assert!(png.starts_with(b"\x89PNG") && png.len() > 20_000);
        eprintln!("screenshot: {}", shot.display());
    })
    .await;
    stop.store(true, Ordering::Relaxed);
    let _ = writer.join();
    if let Err(e) = result {
        panic!("{e}\n--- reckon's log ({}):\n{}", browser.display(), log());
    }
    // SIGTERM: reckon (and its web thread) shut down cleanly.
    let (status, text) = reckon.stop();
    assert!(status.success(), "{status}:\n{text}");
    assert!(
        TcpStream::connect(addr).is_err(),
        "the page still answers after reckon exited"
    );
}

#[test]
fn a_bad_or_busy_listen_address_stops_reckon_at_start_naming_the_key() {
    let busy = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
    let port = busy.local_addr().unwrap().port();
    let dir = tempfile::tempdir().unwrap();
    for (listen, want) in [
        (format!("127.0.0.1:{port}"), "web.listen: cannot listen on"),
        ("localhost:8765".to_string(), "web.listen"),
    ] {
        let config = dir.path().join("reckon.toml");
        std::fs::write(
            &config,
            format!(
                r#"
[mavlink]
url = "udpout:127.0.0.1:9"
attitude_heading = "always"
[dvl]
path = "/dev/null"
protocol = "wl-serial"
[recorder]
enabled = false
[web]
listen = "{listen}"
"#
            ),
        )
        .unwrap();
        let out = Command::new(env!("CARGO_BIN_EXE_reckon"))
            .args(["run", "--config"])
            .arg(&config)
            .stdin(Stdio::null())
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{listen}: {err}");
        assert!(err.contains(want), "{listen}: {err}");
    }
    drop(busy);
}
