//! Field faults: the real `reckon run` binary against `sim::autopilot` on an
//! ephemeral port with pseudo-terminal sensors (Water Linked `wrz`, NMEA
//! `$HEHDT`), one fault per test; a minute-long bottom-lock loss runs
//! in-process against `app::bridge::Bridge` on simulated time.
//!
//! In every test: reckon stays alive and keeps emitting, every GPS_INPUT the
//! autopilot received is within max(3 m, 3 × horiz_accuracy) of the truth
//! ([`assert_honest`]), and the flight recorder's tlog still reads and grew
//! across the fault. See docs/faults.md.

use crate::common;

use common::{frames::*, process::*, pty::*, rig::Rig, tlog::*, wire::*};
use reckon::geo::{EllipsoidName, GeoPoint};
use reckon::link::dialect::apm::{self, MavMessage};
use reckon::link::dialect::{encode_v2, AnyMessage};
use reckon::sim::autopilot::{
    Flavour, Received, SimAutopilot, SimAutopilotConfig, SimTransport, TruthState,
};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

const LAT0: f64 = -33.85;
const LON0: f64 = 151.25;
/// 2026-01-01T00:00:00Z: GPS week 2399.
const UNIX0_US: u64 = 1_767_225_600_000_000;
const SPEED_M_S: f64 = 1.0;
const HEADING_DEG: f64 = 30.0;
const DEPTH_M: f64 = 3.0;
/// The vehicle starts surfaced (origin from GPS) and dives at this time (s).
const DIVE_AT_S: f64 = 5.0;

const GPS_INPUT: u32 = 232;
const VISION_POSITION_DELTA: u32 = 11011;
const SET_GPS_GLOBAL_ORIGIN: u32 = 48;
const COMMAND_LONG: u32 = 76;
/// GPS_INPUT ignore flags for the velocities (VEL_HORIZ | VEL_VERT | SPEED_ACCURACY).
const IGNORE_VEL: u16 = 8 | 16 | 32;

// ---------------------------------------------------------------------------
// The world: truth, sensors, fault controls.

/// Fault controls read by the truth and the sensor writer.
#[derive(Debug, Clone)]
struct Ctl {
    dvl_on: bool,
    hdg_on: bool,
    bottom_lock: bool,
    /// Added to the heading written in $HEHDT (deg).
    hdg_offset_deg: f64,
    /// Random bytes at line rate (115200 baud) on both sensor ports.
    garbage: bool,
    /// Surfaced after the first dive (a resurfacing).
    resurfaced: bool,
    /// Added to the autopilot's UTC (SYSTEM_TIME).
    clock_step_us: i64,
    /// The vehicle dives at this time (s).
    dive_at_s: f64,
}

impl Default for Ctl {
    fn default() -> Self {
        Ctl {
            dvl_on: true,
            hdg_on: true,
            bottom_lock: true,
            hdg_offset_deg: 0.0,
            garbage: false,
            resurfaced: false,
            clock_step_us: 0,
            dive_at_s: DIVE_AT_S,
        }
    }
}

fn position(t_s: f64) -> GeoPoint {
    EllipsoidName::Wgs84.ellipsoid().direct(
        GeoPoint::from_degrees(LAT0, LON0),
        HEADING_DEG,
        SPEED_M_S * t_s,
    )
}

fn truth(t_s: f64, ctl: &Ctl) -> TruthState {
    let p = position(t_s);
    TruthState {
        lat_deg: p.lat_deg(),
        lon_deg: p.lon_deg(),
        depth_m: if t_s < ctl.dive_at_s || ctl.resurfaced {
            0.0
        } else {
            DEPTH_M
        },
        heading_deg: HEADING_DEG,
        roll_deg: 0.0,
        pitch_deg: 0.0,
        unix_time_us: (UNIX0_US as i64 + (t_s * 1e6) as i64 + ctl.clock_step_us) as u64,
    }
}

/// xorshift64: random garbage without a dependency.
struct Rng(u64);
impl Rng {
    fn next(&mut self) -> u64 {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        self.0
    }
}

type Slot = Arc<Mutex<Option<PtyDevice>>>;

/// Writes heading (10 Hz) and DVL (5 Hz) sentences paced by the truth clock,
/// as the controls say; with `garbage`, 1152 random bytes every 0.1 s on
/// each port (115200 baud, 8N1) around the valid sentences.
fn spawn_sensors(
    t0: Instant,
    ctl: Arc<Mutex<Ctl>>,
    dvl: Slot,
    hdg: Slot,
    stop: Arc<AtomicBool>,
) -> std::thread::JoinHandle<()> {
    std::thread::spawn(move || {
        let mut rng = Rng(0x9e37_79b9_7f4a_7c15);
        let mut i = 0u64;
        while !stop.load(Ordering::Relaxed) {
            let t = i as f64 * 0.1;
            if let Some(wait) = Duration::from_secs_f64(t).checked_sub(t0.elapsed()) {
                std::thread::sleep(wait); // pacing the simulated sensors, not synchronisation
            }
            let c = ctl.lock().unwrap().clone();
            if c.hdg_on {
                if let Some(d) = hdg.lock().unwrap().as_mut() {
                    if c.garbage {
                        let junk: Vec<u8> = (0..1152).map(|_| rng.next() as u8).collect();
                        d.send(&junk);
                        if rng.next().is_multiple_of(2) {
                            d.send(b"\r\n");
                        }
                    }
                    d.send(hehdt(HEADING_DEG + c.hdg_offset_deg).as_bytes());
                }
            }
            if let Some(d) = dvl.lock().unwrap().as_mut() {
                if c.garbage {
                    let junk: Vec<u8> = (0..1152).map(|_| rng.next() as u8).collect();
                    d.send(&junk);
                }
                if c.garbage && rng.next().is_multiple_of(2) {
                    // End the junk's partial line half of the time, as a
                    // pause on a noisy line would; otherwise the sentence
                    // follows the junk directly.
                    d.send(b"\n");
                }
                if c.dvl_on && i.is_multiple_of(2) {
                    let v = if c.bottom_lock {
                        [SPEED_M_S, 0.0, 0.0]
                    } else {
                        [0.0; 3]
                    };
                    let alt = if c.bottom_lock { 10.0 } else { -1.0 };
                    d.send(wrz(v, c.bottom_lock, alt, UNIX0_US + (t * 1e6) as u64).as_bytes());
                }
            }
            i += 1;
        }
    })
}

// ---------------------------------------------------------------------------
// The invariant and the recorder check.

/// The GPS_INPUT fields the tests look at, as plain numbers.
#[derive(Debug, Clone)]
struct Gi {
    fix_type: u8,
    ignore_flags: u16,
    lat: i32,
    lon: i32,
    horiz_accuracy: f32,
    vn: f32,
    ve: f32,
    vd: f32,
    yaw: u16,
    time_week: u16,
    time_week_ms: u32,
}

fn gi_of(d: &apm::GPS_INPUT_DATA) -> Gi {
    Gi {
        fix_type: d.fix_type as u8,
        ignore_flags: d.ignore_flags.bits(),
        lat: d.lat,
        lon: d.lon,
        horiz_accuracy: d.horiz_accuracy,
        vn: d.vn,
        ve: d.ve,
        vd: d.vd,
        yaw: d.yaw,
        time_week: d.time_week,
        time_week_ms: d.time_week_ms,
    }
}

fn gps_input(r: &Received) -> Option<Gi> {
    match &r.msg {
        AnyMessage::Apm(MavMessage::GPS_INPUT(d)) => Some(gi_of(d)),
        _ => None,
    }
}

/// The safety invariant, for every GPS_INPUT received: never a wrong position
/// with a good accuracy claim (distance to the truth at the receive time
/// ≤ max(3 m, 3 × horiz_accuracy)). `truth_at(time_s)` is the truth at a
/// receive time of this autopilot. Returns how many were checked.
fn assert_honest(rx: &[Received], truth_at: impl Fn(f64) -> TruthState) -> usize {
    let e = EllipsoidName::Wgs84.ellipsoid();
    let mut n = 0;
    for r in rx {
        let Some(g) = gps_input(r) else { continue };
        n += 1;
        let t = truth_at(r.time_s);
        let d = e.distance_m(
            GeoPoint::from_degrees(g.lat as f64 * 1e-7, g.lon as f64 * 1e-7),
            GeoPoint::from_degrees(t.lat_deg, t.lon_deg),
        );
        let limit = (3.0 * g.horiz_accuracy as f64).max(3.0);
        assert!(
            d <= limit,
            "t={:.2}: GPS_INPUT {d:.1} m from the truth with horiz_accuracy {} (fix {}): {g:?}",
            r.time_s,
            g.horiz_accuracy,
            g.fix_type
        );
    }
    n
}

// ---------------------------------------------------------------------------
// The harness.

struct Harness {
    dir: tempfile::TempDir,
    t0: Instant,
    ctl: Arc<Mutex<Ctl>>,
    sim_cfg: SimAutopilotConfig,
    sim: Option<SimAutopilot>,
    /// When the current sim started, on the t0 clock (s).
    sim_offset_s: f64,
    /// Earlier autopilots (link-loss tests): what they received, their offset.
    past: Vec<(Vec<Received>, f64)>,
    reckon: Reckon,
    dvl: Slot,
    _hdg: Slot,
    stop: Arc<AtomicBool>,
    writer: Option<std::thread::JoinHandle<()>>,
}

fn sim_config(transport: SimTransport) -> SimAutopilotConfig {
    SimAutopilotConfig {
        flavour: Flavour::ArduSub,
        transport,
        default_interval_s: 0.1,
        ..Default::default()
    }
}

impl Harness {
    async fn start(transport: SimTransport, extra_toml: &str) -> Harness {
        Harness::start_with(transport, extra_toml, "").await
    }

    /// [`Harness::start`], with `gps_input_toml` added to `[outputs.gps_input]`.
    async fn start_with(
        transport: SimTransport,
        extra_toml: &str,
        gps_input_toml: &str,
    ) -> Harness {
        let ctl = Arc::new(Mutex::new(Ctl::default()));
        let sim_cfg = sim_config(transport);
        let c = ctl.clone();
        let rig = Rig::builder()
            .autopilot(sim_cfg.clone())
            .truth(move |t| truth(t, &c.lock().unwrap()))
            .dvl_pty()
            .heading_pty()
            .linked()
            .var("gps_input_toml", gps_input_toml)
            .var("extra_toml", extra_toml)
            .config(
                r#"
state_file = "state.json"
[mavlink]
url = "{url}"
stream_hz = 10.0
reconnect_max_s = 1.0
[nav.surfacing]
dwell_s = 2.0
[dvl]
path = "{dvl}"
protocol = "wl-serial"
silent_after_s = 1.5
reopen_min_s = 0.2
reopen_max_s = 1.0
[heading]
path = "{hdg}"
protocol = "nmea"
silent_after_s = 1.5
reopen_min_s = 0.2
reopen_max_s = 1.0
[outputs.gps_input]
enabled = true
gps_id = 1
fix3_max_sigma_m = 5.0
# The fault tests read GPS_INPUT's fix type as reckon's own verdict; the
# default surface handover reports "no fix" while the vehicle's GPS has one
# (tests/handover.rs covers it).
handover = "off"
{gps_input_toml}
[outputs.vision_position_delta]
enabled = true
[outputs.set_gps_global_origin]
enabled = true
[recorder]
enabled = true
dir = "logs"
{extra_toml}
"#,
            )
            .start()
            .await;
        let reckon = rig.reckon();
        let Rig {
            t0,
            sim,
            dir,
            dvl,
            hdg,
            ..
        } = rig;
        let (dvl, hdg) = (Arc::new(Mutex::new(dvl)), Arc::new(Mutex::new(hdg)));
        let stop = Arc::new(AtomicBool::new(false));
        let writer = spawn_sensors(t0, ctl.clone(), dvl.clone(), hdg.clone(), stop.clone());
        Harness {
            dir,
            t0,
            ctl,
            sim_cfg,
            sim: Some(sim),
            sim_offset_s: 0.0,
            past: Vec::new(),
            reckon,
            dvl,
            _hdg: hdg,
            stop,
            writer: Some(writer),
        }
    }

    /// SIGKILL reckon (no clean shutdown: a crash, a watchdog, a brown-out).
    fn kill_reckon(&mut self) {
        self.reckon.kill();
    }

    /// Start reckon again with the same configuration (and state file),
    /// logging to `log_name`.
    fn restart_reckon(&mut self, log_name: &str) {
        self.reckon = Reckon::run(
            &self.dir.path().join("reckon.toml"),
            self.dir.path().join(log_name),
        );
    }

    fn sim(&self) -> &SimAutopilot {
        self.sim.as_ref().expect("an autopilot is running")
    }

    fn set(&self, f: impl FnOnce(&mut Ctl)) {
        f(&mut self.ctl.lock().unwrap());
    }

    /// Seconds on the current autopilot's clock.
    fn now_s(&self) -> f64 {
        self.sim().elapsed_s()
    }

    fn records(&self) -> u64 {
        tlog_records(&self.dir.path().join("logs"))
    }

    /// Wait (bounded) until `pred` holds over what the current autopilot received.
    async fn wait(
        &mut self,
        what: &str,
        timeout_s: f64,
        pred: impl FnMut(&[Received]) -> bool,
    ) -> Vec<Received> {
        let timeout = Duration::from_secs_f64(timeout_s);
        wait_frames(self.sim(), what, timeout, Some(&self.reckon), pred).await
    }

    /// Wait for a STATUSTEXT containing `text` received after `after_s`.
    async fn wait_text(&mut self, text: &str, after_s: f64, timeout_s: f64) -> f64 {
        let rx = self
            .wait(&format!("STATUSTEXT '{text}'"), timeout_s, |rx| {
                rx.iter()
                    .any(|r| r.time_s > after_s && statustext(r).is_some_and(|s| s.contains(text)))
            })
            .await;
        rx.iter()
            .find(|r| r.time_s > after_s && statustext(r).is_some_and(|s| s.contains(text)))
            .unwrap()
            .time_s
    }

    /// Wait for `n` GPS_INPUT after `after_s` satisfying `pred`.
    async fn wait_gps_input(
        &mut self,
        what: &str,
        after_s: f64,
        n: usize,
        timeout_s: f64,
        pred: impl Fn(&Gi) -> bool,
    ) -> Vec<Received> {
        self.wait(what, timeout_s, |rx| {
            rx.iter()
                .filter(|r| r.time_s > after_s && gps_input(r).is_some_and(|g| pred(&g)))
                .count()
                >= n
        })
        .await
    }

    /// Dived, bottom-locked, injecting a 3D fix.
    async fn steady(&mut self) {
        let after = DIVE_AT_S + 1.0;
        self.wait_gps_input("a 3D fix after the dive", after, 3, 40.0, |g| {
            g.fix_type == 3 && g.ignore_flags & IGNORE_VEL == 0
        })
        .await;
    }

    /// Replace the autopilot: stop the current one (its port closes), wait
    /// `outage`, start a new one on the same address.
    async fn replace_autopilot(&mut self, outage: Duration) {
        let old = self.sim.take().expect("an autopilot is running");
        let addr = old.addr();
        self.past.push((old.received(), self.sim_offset_s));
        drop(old);
        tokio::time::sleep(outage).await; // the outage itself, not synchronisation
        let (t0, c) = (self.t0, self.ctl.clone());
        let mut tries = 0;
        let sim = loop {
            let c = c.clone();
            match SimAutopilot::start_at(
                self.sim_cfg.clone(),
                move |_t: f64| truth(t0.elapsed().as_secs_f64(), &c.lock().unwrap()),
                addr,
            )
            .await
            {
                Ok(s) => break s,
                // The old task may still hold the port for a moment.
                Err(e) if tries < 50 => {
                    tries += 1;
                    let _ = e;
                    tokio::time::sleep(Duration::from_millis(100)).await;
                }
                Err(e) => panic!("cannot rebind {addr}: {e}"),
            }
        };
        self.sim_offset_s = self.t0.elapsed().as_secs_f64() - sim.elapsed_s();
        self.sim = Some(sim);
    }

    /// Stop everything; check the invariant over every autopilot, a clean
    /// exit, and a readable tlog. Returns what the last autopilot received.
    async fn finish(mut self) -> Vec<Received> {
        self.reckon.assert_alive();
        self.stop.store(true, Ordering::Relaxed);
        let (status, log) = self.reckon.stop();
        if let Some(w) = self.writer.take() {
            w.join().unwrap();
        }
        assert!(status.success(), "reckon exited with {status}:\n{log}");
        if std::env::var_os("FAULTS_PRINT_LOG").is_some() {
            eprintln!("reckon log:\n{log}");
        }
        let (rx, _) = self.sim().snapshot();
        let ctl = self.ctl.clone();
        let mut checked = 0;
        let mut all = self.past.clone();
        all.push((rx.clone(), self.sim_offset_s));
        for (rx, off) in &all {
            // The controls at the end (clock step aside, the truth's position
            // depends on time only).
            let c = ctl.lock().unwrap().clone();
            let r = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
                assert_honest(rx, |t| truth(t + off, &c))
            }));
            match r {
                Ok(n) => checked += n,
                Err(e) => {
                    let texts: Vec<(String, String)> = rx
                        .iter()
                        .filter_map(|r| statustext(r).map(|s| (format!("{:.2}", r.time_s), s)))
                        .collect();
                    eprintln!("STATUSTEXT received: {texts:?}\nreckon log:\n{log}");
                    std::panic::resume_unwind(e);
                }
            }
        }
        assert!(checked > 10, "only {checked} GPS_INPUT checked");
        assert!(self.records() > 0, "no tlog records");
        rx
    }
}

fn after(rx: &[Received], t: f64) -> impl Iterator<Item = &Received> {
    rx.iter().filter(move |r| r.time_s > t)
}

fn between(rx: &[Received], a: f64, b: f64) -> impl Iterator<Item = &Received> {
    rx.iter().filter(move |r| r.time_s > a && r.time_s < b)
}

// ---------------------------------------------------------------------------
// 1. Serial device unplugged and back.

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn f01_serial_unplugged_and_back() {
    let mut h = Harness::start(SimTransport::Udp, "").await;
    h.steady().await;
    let rec0 = h.records();
    // Unplug: the pty goes away (reads fail), the symlink dangles.
    let t_unplug = h.now_s();
    *h.dvl.lock().unwrap() = None;
    let _ = std::fs::remove_file(h.dir.path().join("dvl"));
    h.wait_text("DVL disconnected", t_unplug, 15.0).await;
    h.reckon.assert_alive();
    // Replug on a new pty, the symlink re-pointed (as udev does).
    let t_plug = h.now_s();
    let dev = PtyDevice::new();
    dev.link_as(&h.dir.path().join("dvl"));
    *h.dvl.lock().unwrap() = Some(dev);
    h.wait_text("DVL receiving again", t_plug, 15.0).await;
    h.wait_gps_input(
        "bottom-locked GPS_INPUT after the replug",
        t_plug,
        5,
        15.0,
        |g| g.fix_type >= 2 && g.ignore_flags & IGNORE_VEL == 0,
    )
    .await;
    assert!(
        h.records() > rec0,
        "the tlog did not grow across the unplug"
    );
    h.finish().await;
}

// ---------------------------------------------------------------------------
// 2. DVL silent, then back; heading silent, then back.

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn f02_dvl_silent_then_heading_silent() {
    let mut h = Harness::start(SimTransport::Udp, "").await;
    h.steady().await;
    let rec0 = h.records();

    // DVL silent for ~4 s: announced; reckon injects nothing rather than a
    // made-up solution (the autopilot's GPS driver times the input out).
    let t_quiet = h.now_s();
    h.set(|c| c.dvl_on = false);
    let t_silent = h.wait_text("no valid DVL sample", t_quiet, 15.0).await;
    h.wait("3 s of DVL silence", 15.0, |rx| {
        rx.last().is_some_and(|r| r.time_s > t_silent + 2.5)
    })
    .await;
    let t_back = h.now_s();
    h.set(|c| c.dvl_on = true);
    h.wait_text("DVL receiving again", t_back, 15.0).await;
    let rx = h
        .wait_gps_input("GPS_INPUT after the DVL came back", t_back, 5, 15.0, |g| {
            g.fix_type >= 2 && g.ignore_flags & IGNORE_VEL == 0
        })
        .await;
    let during = between(&rx, t_silent + 0.5, t_back)
        .filter(|r| gps_input(r).is_some())
        .count();
    assert_eq!(during, 0, "GPS_INPUT made up while the DVL was silent");

    // Heading silent: the DVL velocity cannot be rotated; no velocity, the
    // fix degrades; one episode announced (the heading port's silence is
    // what the DVL's "no heading" says: not announced twice).
    let t_h = h.now_s();
    h.set(|c| c.hdg_on = false);
    h.wait_text("DVL velocity unusable: no heading for", t_h, 15.0)
        .await;
    h.wait_gps_input("degraded GPS_INPUT without heading", t_h, 3, 15.0, |g| {
        g.ignore_flags & IGNORE_VEL == IGNORE_VEL && g.fix_type <= 2
    })
    .await;
    let t_h_back = h.now_s();
    h.set(|c| c.hdg_on = true);
    h.wait_text("DVL velocity usable again after", t_h_back, 15.0)
        .await;
    h.wait_gps_input("velocity back with the heading", t_h_back, 3, 15.0, |g| {
        g.ignore_flags & IGNORE_VEL == 0 && g.fix_type >= 2
    })
    .await;
    // No velocity was sent while the heading was missing (heading_max_age
    // 0.5 s, silent after 1.5 s: from t_h + 2 s on).
    let rx = h.sim().received();
    for r in between(&rx, t_h + 2.0, t_h_back) {
        if let Some(g) = gps_input(r) {
            assert_eq!(
                (g.ignore_flags & IGNORE_VEL, g.vn, g.ve),
                (IGNORE_VEL, 0.0, 0.0),
                "velocity without heading: {g:?}"
            );
        }
        assert_ne!(r.msg_id(), VISION_POSITION_DELTA, "delta without heading");
    }
    assert!(h.records() > rec0);
    h.finish().await;
}

/// `on_dvl_silent = "degrade"`: with the DVL silent GPS_INPUT goes on with
/// the held position, no velocity, σ growing at 1 m/s and the fix type
/// falling; navigation resumes when the DVL returns.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn f02c_dvl_silent_with_degrade_keeps_sending_an_honest_held_fix() {
    let mut h = Harness::start_with(SimTransport::Udp, "", "on_dvl_silent = \"degrade\"").await;
    h.steady().await;
    let t_quiet = h.now_s();
    h.set(|c| c.dvl_on = false);
    h.wait_text("no valid DVL sample", t_quiet, 15.0).await;
    let rx = h
        .wait_gps_input("held GPS_INPUT with σ past 5 m", t_quiet, 1, 20.0, |g| {
            g.horiz_accuracy > 5.0
        })
        .await;
    let t_back = h.now_s();
    h.set(|c| c.dvl_on = true);
    h.wait_text("DVL receiving again", t_back, 15.0).await;
    h.wait_gps_input(
        "bottom-locked GPS_INPUT after the DVL came back",
        t_back,
        5,
        15.0,
        |g| g.ignore_flags & IGNORE_VEL == 0,
    )
    .await;
    // While silent (from 2.5 s on: the 2 s gap tolerance and a tick): held
    // fixes, velocity ignored, σ never shrinking, fix falling with σ.
    let held: Vec<(f64, Gi)> = between(&rx, t_quiet + 2.5, t_back)
        .filter_map(|r| gps_input(r).map(|g| (r.time_s, g)))
        .collect();
    assert!(held.len() >= 5, "{} held GPS_INPUT", held.len());
    let mut last_acc = 0.0f32;
    for (t, g) in &held {
        assert_eq!(
            g.ignore_flags & IGNORE_VEL,
            IGNORE_VEL,
            "velocity while silent at {t:.2}"
        );
        assert!(g.fix_type <= 2, "3D fix claimed while silent: {g:?}");
        assert!(g.horiz_accuracy >= last_acc, "σ shrank at {t:.2}: {g:?}");
        last_acc = g.horiz_accuracy;
    }
    eprintln!(
        "degrade: {} held GPS_INPUT in {:.1} s, horiz_accuracy {:.1} → {:.1} m",
        held.len(),
        held.last().unwrap().0 - held[0].0,
        held[0].1.horiz_accuracy,
        last_acc
    );
    h.finish().await;
}

// ---------------------------------------------------------------------------
// 3. Autopilot link lost and restored: UDP and TCP.

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn f03_udp_link_lost_and_restored() {
    let mut h = Harness::start(SimTransport::Udp, "").await;
    h.steady().await;
    let rec0 = h.records();
    // The endpoint closes; 3 s later a new one binds the same port.
    h.replace_autopilot(Duration::from_secs(3)).await;
    h.reckon.assert_alive();
    h.wait_gps_input("GPS_INPUT on the new endpoint", 0.0, 5, 20.0, |g| {
        g.fix_type == 3
    })
    .await;
    h.wait(
        "HEARTBEAT, stream requests, origin on the new endpoint (a new boot)",
        15.0,
        |rx| {
            rx.iter().any(|r| r.msg_id() == 0)
                && rx.iter().any(|r| r.msg_id() == COMMAND_LONG)
                && rx.iter().any(|r| r.msg_id() == SET_GPS_GLOBAL_ORIGIN)
        },
    )
    .await;
    assert!(h.records() > rec0);
    h.finish().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn f03_tcp_link_dropped_and_restored() {
    let mut h = Harness::start(SimTransport::Tcp, "").await;
    h.steady().await;
    let rec0 = h.records();
    // The connection drops (listener still there): reckon reconnects.
    let n_before = h.sim().received().len();
    let t_drop = h.now_s();
    h.sim().drop_connection();
    h.wait_gps_input("GPS_INPUT after the drop", t_drop + 0.2, 5, 20.0, |g| {
        g.fix_type == 3
    })
    .await;
    assert!(h.sim().received().len() > n_before);
    // The autopilot goes away entirely (connection refused for 3 s), then back.
    h.replace_autopilot(Duration::from_secs(3)).await;
    h.wait_gps_input("GPS_INPUT on the new listener", 0.0, 5, 20.0, |g| {
        g.fix_type == 3
    })
    .await;
    let log = h.reckon.log_text();
    assert!(
        log.matches("autopilot link up").count() >= 3,
        "expected 3 connections:\n{log}"
    );
    assert!(h.records() > rec0);
    h.finish().await;
}

// ---------------------------------------------------------------------------
// 4. Autopilot reboot.

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn f04_autopilot_reboot() {
    let mut h = Harness::start(SimTransport::Udp, "").await;
    h.steady().await;
    assert!(
        h.sim().ekf_origin().is_some(),
        "origin set in the first boot"
    );
    let rec0 = h.records();
    let t_reboot = h.now_s();
    let quiet = h
        .sim()
        .received()
        .iter()
        .filter(|r| r.time_s > DIVE_AT_S + 1.0 && r.msg_id() == COMMAND_LONG)
        .count();
    assert_eq!(quiet, 0, "streams re-requested without a reboot");
    h.sim().reboot();
    // Streams requested again and the origin sent again, once.
    let rx = h
        .wait(
            "streams requested and origin set after the reboot",
            20.0,
            |rx| {
                after(rx, t_reboot).any(|r| r.msg_id() == COMMAND_LONG)
                    && after(rx, t_reboot).any(|r| r.msg_id() == SET_GPS_GLOBAL_ORIGIN)
            },
        )
        .await;
    let _ = rx;
    h.wait_gps_input("GPS_INPUT after the reboot", t_reboot + 1.0, 5, 20.0, |g| {
        g.fix_type == 3
    })
    .await;
    // Let a few more seconds pass: no second origin in the same boot.
    let t = h.now_s();
    h.wait("3 s after the reboot", 15.0, |rx| {
        rx.last().is_some_and(|r| r.time_s > t + 3.0)
    })
    .await;
    assert!(h.sim().ekf_origin().is_some(), "origin set in the new boot");
    assert_eq!(
        h.sim().origin_attempts_refused(),
        0,
        "origin resent within a boot"
    );
    assert!(h.records() > rec0);
    let rx = h.finish().await;
    let origins = rx
        .iter()
        .filter(|r| r.msg_id() == SET_GPS_GLOBAL_ORIGIN)
        .count();
    assert_eq!(origins, 2, "origin once per boot (2 boots)");
}

// ---------------------------------------------------------------------------
// 5. Bottom lock lost for a minute: in-process (Bridge on simulated time).

mod bridge_lock_loss {
    use super::*;
    use reckon::app::bridge::{Action, Bridge, BridgeConfig};
    use reckon::app::config::Config;
    use reckon::sample::{DepthSample, DvlSample, GpsSample, HeadingSample, Input, UtcSample};

    fn gps_inputs(out: &[Action]) -> Vec<Gi> {
        out.iter()
            .filter_map(|a| match a {
                Action::Send(AnyMessage::Apm(MavMessage::GPS_INPUT(g))) => Some(gi_of(g)),
                _ => None,
            })
            .collect()
    }

    #[test]
    fn f05_bottom_lock_lost_for_a_minute() {
        let cfg = Config::from_toml(
            r#"
[mavlink]
url = "udpout:127.0.0.1:14550"
[nav.surfacing]
dwell_s = 2.0
[dvl]
path = "/dev/null"
protocol = "wl-serial"
[heading]
path = "/dev/null"
protocol = "nmea"
[outputs.gps_input]
enabled = true
gps_id = 1
fix3_max_sigma_m = 5.0
# The fault tests read GPS_INPUT's fix type as reckon's own verdict; the
# default surface handover reports "no fix" while the vehicle's GPS has one
# (tests/handover.rs covers it).
handover = "off"
[outputs.vision_position_delta]
enabled = true
"#,
            "t",
        )
        .unwrap();
        let mut b = Bridge::new(&BridgeConfig::from(&cfg), None).unwrap();
        let e = EllipsoidName::Wgs84.ellipsoid();
        let (lost_from, lost_to, end) = (40.0, 100.0, 130.0);
        let mut out = Vec::new();
        let mut phases: Vec<(f64, Gi)> = Vec::new();
        let mut texts = Vec::new();
        let mut deltas = Vec::new();
        for i in 0..(end * 10.0) as u64 {
            let t = i as f64 * 0.1;
            let us = (t * 1e6) as u64;
            let p = position(t);
            let surfaced = t < 10.0;
            out.clear();
            b.push(
                &Input::Utc(UtcSample {
                    time_us: us,
                    unix_time_us: UNIX0_US + us,
                }),
                &mut out,
            );
            b.push(
                &Input::Depth(DepthSample {
                    time_us: us,
                    depth_m: if surfaced { 0.0 } else { DEPTH_M },
                }),
                &mut out,
            );
            b.push(
                &Input::Heading(HeadingSample {
                    time_us: us,
                    heading_deg: HEADING_DEG,
                    roll_deg: None,
                    pitch_deg: None,
                    valid: true,
                }),
                &mut out,
            );
            if surfaced && i % 2 == 0 {
                b.push(
                    &Input::Gps(GpsSample {
                        time_us: us,
                        lat_deg: p.lat_deg(),
                        lon_deg: p.lon_deg(),
                        alt_m: 0.0,
                        fix_type: 3,
                        h_acc_m: Some(0.8),
                        hdop: Some(0.8),
                        satellites: Some(12),
                    }),
                    &mut out,
                );
            }
            if i % 2 == 0 {
                let lock = !(lost_from..lost_to).contains(&t);
                b.push(
                    &Input::Dvl(DvlSample {
                        time_us: us,
                        velocity_frd_m_s: if lock {
                            [SPEED_M_S, 0.0, 0.0]
                        } else {
                            [0.0; 3]
                        },
                        valid: lock,
                        fom_m_s: Some(if lock { 0.005 } else { 10.0 }),
                        covariance_frd: None,
                        altitude_m: if lock { Some(10.0) } else { None },
                        device_time_of_validity_us: None,
                    }),
                    &mut out,
                );
            }
            // The outputs' own clock, ticked every 0.1 s of this loop.
            b.on_output_tick(us, &mut out);
            for a in &out {
                match a {
                    Action::Send(AnyMessage::Apm(MavMessage::STATUSTEXT(s))) => {
                        texts.push((t, s.text.to_str().unwrap_or("").to_string()))
                    }
                    Action::Send(AnyMessage::Apm(MavMessage::VISION_POSITION_DELTA(_))) => {
                        deltas.push(t)
                    }
                    _ => {}
                }
            }
            for g in gps_inputs(&out) {
                // The invariant.
                let d = e.distance_m(
                    GeoPoint::from_degrees(g.lat as f64 * 1e-7, g.lon as f64 * 1e-7),
                    p,
                );
                assert!(
                    d <= (3.0 * g.horiz_accuracy as f64).max(3.0),
                    "t={t:.1}: {d:.1} m off with horiz_accuracy {}",
                    g.horiz_accuracy
                );
                phases.push((t, g));
            }
        }
        let window = |a: f64, b: f64| phases.iter().filter(move |(t, _)| *t >= a && *t < b);
        // Before: 3D fix with velocity.
        assert!(window(20.0, lost_from)
            .all(|(_, g)| g.fix_type == 3 && g.ignore_flags & IGNORE_VEL == 0));
        // During: velocity ignored and zero, fix ≤ 2, accuracy growing, finally no fix.
        // (From `short_gap_s`, 2 s, on: a shorter loss keeps the fix type.)
        let lost: Vec<_> = window(lost_from + 2.5, lost_to).collect();
        assert!(lost.len() > 200, "{} GPS_INPUT while lost", lost.len());
        for (t, g) in &lost {
            assert_eq!(g.ignore_flags & IGNORE_VEL, IGNORE_VEL, "t={t}: {g:?}");
            assert_eq!((g.vn, g.ve, g.vd), (0.0, 0.0, 0.0));
            assert!(g.fix_type <= 2, "t={t}: {g:?}");
        }
        for w in lost.windows(2) {
            assert!(
                w[1].1.horiz_accuracy >= w[0].1.horiz_accuracy,
                "σ must not shrink"
            );
        }
        let last = lost.last().unwrap().1.clone();
        assert!(
            last.fix_type <= 1,
            "σ {} past fix2_max_sigma_m: no fix (GPS_FIX_TYPE_NO_FIX = 1), got {}",
            last.horiz_accuracy,
            last.fix_type
        );
        assert!(
            lost.iter().any(|(_, g)| g.fix_type == 2),
            "fix 2 on the way down"
        );
        assert!(
            !deltas
                .iter()
                .any(|t| (lost_from + 0.5..lost_to).contains(t)),
            "VISION_POSITION_DELTA without bottom lock"
        );
        assert!(texts
            .iter()
            .any(|(t, s)| *t >= lost_from && s.contains("bottom lock lost")));
        // After: lock back, velocity sent again, deltas again.
        assert!(texts
            .iter()
            .any(|(t, s)| *t >= lost_to && s.contains("bottom lock back after")));
        let back: Vec<_> = window(lost_to + 1.0, end).collect();
        assert!(!back.is_empty() && back.iter().all(|(_, g)| g.ignore_flags & IGNORE_VEL == 0));
        assert!(deltas.iter().any(|t| *t > lost_to + 1.0));
    }
}

// ---------------------------------------------------------------------------
// 6. GPS glitches while surfaced: a 50 m jump; the fix lost mid-surfacing.

/// Dive, resurface, wait for a good fix.
async fn resurfaced(h: &mut Harness) {
    h.steady().await;
    let t_up = h.now_s();
    h.set(|c| c.resurfaced = true);
    h.wait_text("surfaced with a good GPS fix", t_up, 20.0)
        .await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn f06_gps_glitches_while_surfaced() {
    let mut h = Harness::start(SimTransport::Udp, "").await;
    resurfaced(&mut h).await;
    let rec0 = h.records();
    // A 50 m jump in 3 consecutive fixes (0.3 s at 10 Hz): rejected.
    let t_jump = h.now_s();
    h.sim().gps_glitch((50.0, 0.0), 3);
    h.wait_text("glitch", t_jump, 10.0).await;
    let deadline = Instant::now() + Duration::from_secs(10);
    while h.sim().glitch_fixes_left() > 0 {
        assert!(Instant::now() < deadline, "the glitch never went out");
        tokio::time::sleep(Duration::from_millis(50)).await; // polling, bounded
    }
    let t_over = h.now_s();
    h.wait_gps_input("GPS_INPUT after the glitch", t_over, 5, 10.0, |g| {
        g.fix_type == 3
    })
    .await;
    // The fix lost mid-surfacing for 3 s: state leaves "good fix", comes back.
    let t_nofix = h.now_s();
    h.sim().set_gps_fault((0.0, 0.0), true);
    h.wait_text("surfaced, waiting for a good GPS fix", t_nofix, 15.0)
        .await;
    h.wait("3 s without a fix", 10.0, |rx| {
        rx.last().is_some_and(|r| r.time_s > t_nofix + 3.0)
    })
    .await;
    let t_fix = h.now_s();
    h.sim().set_gps_fault((0.0, 0.0), false);
    h.wait_text("surfaced with a good GPS fix", t_fix, 15.0)
        .await;
    h.wait_gps_input("GPS_INPUT after the fix came back", t_fix, 5, 10.0, |g| {
        g.fix_type == 3
    })
    .await;
    let log = h.reckon.log_text();
    assert!(
        !log.contains("from the dead-reckoned position"),
        "true fixes rejected after the glitch:\n{log}"
    );
    assert!(h.records() > rec0);
    // The invariant (in finish) shows the 50 m jump never reached GPS_INPUT.
    h.finish().await;
}

/// A 50 m GPS offset persisting 2 s while surfaced with a good fix: refused
/// as a glitch throughout (the filter restarts only after 30 s of refused
/// fixes), the reported accuracy covers the disagreement while it lasts, and
/// the true fixes are accepted again afterwards.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn f06_persistent_gps_jump_while_surfaced() {
    let mut h = Harness::start(SimTransport::Udp, "").await;
    resurfaced(&mut h).await;
    let t_jump = h.now_s();
    h.sim().set_gps_fault((50.0, 0.0), false);
    h.wait_text("glitch", t_jump, 10.0).await;
    h.wait("2 s of jumped GPS", 10.0, |rx| {
        rx.last().is_some_and(|r| r.time_s > t_jump + 2.0)
    })
    .await;
    h.sim().set_gps_fault((0.0, 0.0), false);
    let t = h.now_s();
    h.wait("3 s of true GPS", 10.0, |rx| {
        rx.last().is_some_and(|r| r.time_s > t + 3.0)
    })
    .await;
    h.finish().await;
}

// ---------------------------------------------------------------------------
// 7. A heading jump.

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn f07_heading_jump() {
    let mut h = Harness::start(SimTransport::Udp, "").await;
    h.steady().await;
    let rec0 = h.records();
    // HDT jumps by 40° for 1 s (10 samples), then returns.
    let t_jump = h.now_s();
    h.set(|c| c.hdg_offset_deg = 40.0);
    h.wait_gps_input("GPS_INPUT with the jumped yaw", t_jump, 1, 10.0, |g| {
        (g.yaw as f64 - (HEADING_DEG + 40.0) * 100.0).abs() < 50.0
    })
    .await;
    h.wait("1 s of jumped heading", 10.0, |rx| {
        rx.last().is_some_and(|r| r.time_s > t_jump + 1.0)
    })
    .await;
    let t_back = h.now_s();
    h.set(|c| c.hdg_offset_deg = 0.0);
    h.wait_gps_input("GPS_INPUT with the yaw back", t_back, 5, 10.0, |g| {
        (g.yaw as f64 - HEADING_DEG * 100.0).abs() < 50.0 && g.fix_type == 3
    })
    .await;
    assert!(h.records() > rec0);
    // The wrong heading moved the DR sideways by at most ~0.7 m (1 s at 1 m/s,
    // 40°): the invariant holds throughout.
    h.finish().await;
}

// ---------------------------------------------------------------------------
// 8. The clock stepping (the autopilot's SYSTEM_TIME jumps by +1 h).

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn f08_utc_step() {
    let mut h = Harness::start(SimTransport::Udp, "").await;
    h.steady().await;
    let rec0 = h.records();
    let t_step = h.now_s();
    h.set(|c| c.clock_step_us = 3_600_000_000);
    let rx = h
        .wait_gps_input("GPS_INPUT with the stepped time", t_step, 5, 15.0, |g| {
            g.time_week_ms as f64 > (4 * 86_400 + 18 + 3600) as f64 * 1000.0
        })
        .await;
    // Week ms follow UTC (+1 h at the step), the position does not jump.
    let gi: Vec<(f64, Gi)> = rx
        .iter()
        .filter_map(|r| gps_input(r).map(|g| (r.time_s, g)))
        .filter(|(t, _)| *t > DIVE_AT_S + 1.0)
        .collect();
    let e = EllipsoidName::Wgs84.ellipsoid();
    let mut stepped = false;
    for w in gi.windows(2) {
        let ((ta, a), (tb, b)) = (&w[0], &w[1]);
        let dt = tb - ta;
        let dms = b.time_week_ms as f64 - a.time_week_ms as f64;
        if dms > 3_000_000.0 {
            stepped = true;
            assert!(
                (dms - 3_600_000.0 - dt * 1000.0).abs() < 1500.0,
                "step {dms} ms"
            );
        } else {
            assert!(
                (dms - dt * 1000.0).abs() < 1500.0,
                "week ms {dms} in {dt:.2} s"
            );
        }
        assert_eq!(a.time_week, 2399);
        let d = e.distance_m(
            GeoPoint::from_degrees(a.lat as f64 * 1e-7, a.lon as f64 * 1e-7),
            GeoPoint::from_degrees(b.lat as f64 * 1e-7, b.lon as f64 * 1e-7),
        );
        assert!(
            d < SPEED_M_S * dt + 1.0,
            "position jumped {d:.1} m in {dt:.2} s"
        );
    }
    assert!(stepped, "the step was not seen");
    assert!(h.records() > rec0);
    h.finish().await;
}

// ---------------------------------------------------------------------------
// 9. Garbage at line rate on the DVL port.

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn f09_garbage_flood_on_the_sensor_ports() {
    let mut h = Harness::start(SimTransport::Udp, "").await;
    h.steady().await;
    let rec0 = h.records();
    let rss0 = h.reckon.rss_kb();
    let t_flood = h.now_s();
    h.set(|c| c.garbage = true);
    let rx = h
        .wait("8 s of flood", 20.0, |rx| {
            rx.last().is_some_and(|r| r.time_s > t_flood + 8.0)
        })
        .await;
    let rss1 = h.reckon.rss_kb();
    h.set(|c| c.garbage = false);
    // The valid sentences still decode: bottom-locked GPS_INPUT keeps coming
    // (DVL at 5 Hz; at least a third of them get through the junk).
    let good = between(&rx, t_flood + 1.0, t_flood + 8.0)
        .filter(|r| gps_input(r).is_some_and(|g| g.ignore_flags & IGNORE_VEL == 0))
        .count();
    eprintln!(
        "flood: {good} bottom-locked GPS_INPUT in 7 s (35 without junk); RSS {rss0} → {rss1} kB"
    );
    assert!(good >= 8, "{good} bottom-locked GPS_INPUT in 7 s of flood");
    assert!(
        rss1 < rss0 + 20_000,
        "memory grew from {rss0} kB to {rss1} kB under the flood"
    );
    let log = h.reckon.log_text();
    assert!(!log.contains("panicked"), "{log}");
    assert!(h.records() > rec0);
    h.finish().await;
}

// ---------------------------------------------------------------------------
// 10. A message storm on the MAVLink link.

fn storm_frames() -> Vec<Vec<u8>> {
    // Irrelevant messages from the autopilot, and a different system (an
    // autopilot HEARTBEAT) claiming a GPS fix 1 km away and a UTC in 2030
    // (must not be taken).
    let hdr = |sys: u32, seq: u8| mavlink::MavHeader {
        system_id: sys,
        component_id: 1,
        sequence: seq,
    };
    let far =
        EllipsoidName::Wgs84
            .ellipsoid()
            .direct(GeoPoint::from_degrees(LAT0, LON0), 90.0, 1000.0);
    let mut frames = Vec::new();
    for i in 0..20u8 {
        let mut blob = Vec::new();
        for j in 0..20u8 {
            let seq = i.wrapping_mul(20).wrapping_add(j);
            let m = match j % 5 {
                0 => (1, MavMessage::SERVO_OUTPUT_RAW(Default::default())),
                1 => (1, MavMessage::RAW_IMU(Default::default())),
                2 => (
                    7,
                    MavMessage::GPS_RAW_INT(apm::GPS_RAW_INT_DATA {
                        lat: (far.lat_deg() * 1e7) as i32,
                        lon: (far.lon_deg() * 1e7) as i32,
                        fix_type: apm::GpsFixType::GPS_FIX_TYPE_3D_FIX,
                        eph: 80,
                        satellites_visible: 12,
                        h_acc: 500,
                        ..Default::default()
                    }),
                ),
                3 => (
                    7,
                    MavMessage::HEARTBEAT(apm::HEARTBEAT_DATA {
                        mavtype: apm::MavType::MAV_TYPE_SUBMARINE,
                        autopilot: apm::MavAutopilot::MAV_AUTOPILOT_ARDUPILOTMEGA,
                        mavlink_version: 3,
                        ..Default::default()
                    }),
                ),
                _ => (
                    7,
                    MavMessage::SYSTEM_TIME(apm::SYSTEM_TIME_DATA {
                        time_unix_usec: 1_900_000_000_000_000,
                        time_boot_ms: 1,
                    }),
                ),
            };
            blob.extend(encode_v2(hdr(m.0, seq), &AnyMessage::Apm(m.1)));
        }
        frames.push(blob);
    }
    frames
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn f10_mavlink_message_storm() {
    let mut h = Harness::start(SimTransport::Udp, "").await;
    // Surfaced with a good fix: a GPS_RAW_INT taken from system 7 would move
    // the injected position 1 km (caught by the invariant).
    resurfaced(&mut h).await;
    let rec0 = h.records();
    let rss0 = h.reckon.rss_kb();
    let t_before = h.now_s();
    h.wait("3 s before the storm", 10.0, |rx| {
        rx.last().is_some_and(|r| r.time_s > t_before + 3.0)
    })
    .await;
    let t_storm = h.now_s();
    // 1000 datagrams/s of 20 frames each: 20 000 frames/s.
    h.sim().set_storm(1000.0, storm_frames());
    let rx = h
        .wait("5 s of storm", 20.0, |rx| {
            rx.last().is_some_and(|r| r.time_s > t_storm + 5.0)
        })
        .await;
    let t_end = h.now_s();
    h.sim().set_storm(0.0, Vec::new());
    let sent_frames = h.sim().storm_sent() * 20;
    let rss1 = h.reckon.rss_kb();
    let rate = |a: f64, b: f64| {
        between(&rx, a, b)
            .filter(|r| r.msg_id() == GPS_INPUT)
            .count() as f64
            / (b - a)
    };
    let (before, during) = (rate(t_before, t_storm), rate(t_storm + 0.5, t_end));
    eprintln!(
        "storm: {sent_frames} frames in {:.1} s ({:.0}/s); GPS_INPUT {before:.1} Hz before, {during:.1} Hz during; RSS {rss0} → {rss1} kB",
        t_end - t_storm,
        sent_frames as f64 / (t_end - t_storm)
    );
    assert!(
        sent_frames as f64 / (t_end - t_storm) > 5000.0,
        "the storm was too weak to mean anything"
    );
    assert!(
        during > 0.7 * before && during > 3.0,
        "GPS_INPUT {during:.1} Hz in the storm vs {before:.1} Hz before"
    );
    assert!(rss1 < rss0 + 20_000, "memory grew {rss0} → {rss1} kB");
    // Nothing from system 7 was taken: UTC stayed in 2026 (GPS week 2399).
    for r in after(&rx, t_storm) {
        if let Some(g) = gps_input(r) {
            assert_eq!(g.time_week, 2399, "another system's SYSTEM_TIME taken");
        }
    }
    h.reckon.assert_alive();
    assert!(h.records() > rec0);
    h.finish().await;
}

// ---------------------------------------------------------------------------
// 11. Line noise without line breaks on both sensor ports.

/// 1 kB of random bytes without a line end every 0.1 s on each port, for
/// 10 s, the valid `$HEHDT` (10 Hz) and `wrz` (5 Hz) sentences written right
/// after the junk, on the same line: the resynchronising line framer finds
/// them, and GPS_INPUT keeps ≥ 90 % of its clean rate.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn f11_line_noise_without_line_breaks() {
    const NOISE_S: f64 = 10.0;
    const JUNK_BYTES: usize = 1024;
    let mut h = Harness::start(SimTransport::Udp, "").await;
    h.steady().await;
    let rec0 = h.records();
    let rss0 = h.reckon.rss_kb();
    let t_before = h.now_s();
    h.wait("5 s of clean input", 15.0, |rx| {
        rx.last().is_some_and(|r| r.time_s > t_before + 5.0)
    })
    .await;
    // The harness's writer stops writing sentences; this test's writer takes
    // over both ports with the same rates and contents, plus the junk.
    let t_noise = h.now_s();
    h.set(|c| {
        c.dvl_on = false;
        c.hdg_on = false;
    });
    let stop = Arc::new(AtomicBool::new(false));
    let writer = {
        let (dvl, hdg, stop, t0) = (h.dvl.clone(), h._hdg.clone(), stop.clone(), h.t0);
        std::thread::spawn(move || {
            let mut rng = Rng(0x0123_4567_89ab_cdef);
            let junk = |rng: &mut Rng| -> Vec<u8> {
                let mut v = Vec::with_capacity(JUNK_BYTES);
                while v.len() < JUNK_BYTES {
                    let b = rng.next() as u8;
                    if b != b'\n' && b != b'\r' {
                        v.push(b);
                    }
                }
                v
            };
            let start = t0.elapsed().as_secs_f64();
            let (mut i, mut junk_sent, mut sentences) = (0u64, 0usize, 0usize);
            while !stop.load(Ordering::Relaxed) {
                let t = start + i as f64 * 0.1;
                if let Some(wait) = Duration::from_secs_f64(t).checked_sub(t0.elapsed()) {
                    std::thread::sleep(wait); // pacing the simulated sensors
                }
                if let Some(d) = hdg.lock().unwrap().as_mut() {
                    d.send(&junk(&mut rng));
                    d.send(hehdt(HEADING_DEG).as_bytes());
                    junk_sent += JUNK_BYTES;
                    sentences += 1;
                }
                if let Some(d) = dvl.lock().unwrap().as_mut() {
                    d.send(&junk(&mut rng));
                    junk_sent += JUNK_BYTES;
                    if i.is_multiple_of(2) {
                        let v = [SPEED_M_S, 0.0, 0.0];
                        d.send(wrz(v, true, 10.0, UNIX0_US + (t * 1e6) as u64).as_bytes());
                        sentences += 1;
                    }
                }
                i += 1;
            }
            (junk_sent, sentences)
        })
    };
    let rx = h
        .wait("10 s of line noise", 30.0, |rx| {
            rx.last().is_some_and(|r| r.time_s > t_noise + NOISE_S)
        })
        .await;
    stop.store(true, Ordering::Relaxed);
    let (junk_sent, sentences) = writer.join().unwrap();
    h.set(|c| {
        c.dvl_on = true;
        c.hdg_on = true;
    });
    let rss1 = h.reckon.rss_kb();
    let rate = |a: f64, b: f64, locked_only: bool| {
        between(&rx, a, b)
            .filter(|r| {
                gps_input(r).is_some_and(|g| !locked_only || g.ignore_flags & IGNORE_VEL == 0)
            })
            .count() as f64
            / (b - a)
    };
    let clean = rate(t_before, t_noise, false);
    let clean_locked = rate(t_before, t_noise, true);
    // From 0.5 s in (the hand-over between the writers) to the end.
    let (a, b) = (t_noise + 0.5, t_noise + NOISE_S);
    let (noisy, noisy_locked) = (rate(a, b, false), rate(a, b, true));
    eprintln!(
        "line noise: {junk_sent} junk bytes and {sentences} sentences in {NOISE_S} s; \
         GPS_INPUT {clean:.2} Hz clean, {noisy:.2} Hz in the noise \
         (bottom-locked {clean_locked:.2} → {noisy_locked:.2} Hz); RSS {rss0} → {rss1} kB"
    );
    assert!(
        clean >= 3.0,
        "GPS_INPUT only {clean:.2} Hz before the noise"
    );
    assert!(
        noisy >= 0.9 * clean,
        "GPS_INPUT {noisy:.2} Hz in the noise vs {clean:.2} Hz clean"
    );
    assert!(
        noisy_locked >= 0.9 * clean_locked,
        "bottom-locked GPS_INPUT {noisy_locked:.2} Hz in the noise vs {clean_locked:.2} Hz clean"
    );
    assert!(
        rss1 < rss0 + 20_000,
        "memory grew from {rss0} kB to {rss1} kB in the noise"
    );
    let log = h.reckon.log_text();
    assert!(!log.contains("panicked"), "{log}");
    assert!(h.records() > rec0);
    h.finish().await;
}

// ---------------------------------------------------------------------------
// 12. A restart under water (issue 15.2, 15.3).

/// The first GPS_INPUT after `t`, with its receive time.
fn first_gps_input_after(rx: &[Received], t: f64) -> Option<(f64, Gi)> {
    after(rx, t).find_map(|r| gps_input(r).map(|g| (r.time_s, g)))
}

/// SIGKILL mid-dive, 3 s down, restart: GPS_INPUT resumes within 5 s of the
/// restart, σ grown by the outage (lost-lock speed 1 m/s), within the
/// invariant; the calibration in use and the resume are announced.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn f11_sigkill_mid_dive_resumes_dead_reckoning() {
    let mut h = Harness::start(SimTransport::Udp, "").await;
    h.steady().await;
    // A few 1 Hz state writes while submerged.
    let t = h.now_s();
    h.wait("3 s of the dive", 10.0, |rx| {
        rx.last().is_some_and(|r| r.time_s > t + 3.0)
    })
    .await;
    let t_kill = h.now_s();
    h.kill_reckon();
    tokio::time::sleep(Duration::from_secs(3)).await; // the outage itself
    let t_restart = h.now_s();
    h.restart_reckon("reckon-2.log");
    h.wait_text("cal configured k=", t_restart, 15.0).await;
    let t_text = h.wait_text("position resumed after", t_restart, 15.0).await;
    let rx = h
        .wait_gps_input("GPS_INPUT after the restart", t_restart, 3, 15.0, |_| true)
        .await;
    let (t_first, g) = first_gps_input_after(&rx, t_restart).unwrap();
    assert!(
        t_first - t_restart <= 5.0,
        "first GPS_INPUT {:.2} s after the restart",
        t_first - t_restart
    );
    let outage_s = t_restart - t_kill;
    eprintln!(
        "resume: first GPS_INPUT {:.2} s after the restart, horiz_accuracy {:.1} m, fix {}, kill→restart {outage_s:.1} s",
        t_first - t_restart,
        g.horiz_accuracy,
        g.fix_type
    );
    assert!(
        g.horiz_accuracy as f64 >= outage_s,
        "σ {} not grown by the {outage_s:.1} s outage",
        g.horiz_accuracy
    );
    let text = after(&rx, t_restart)
        .filter_map(statustext)
        .find(|s| s.contains("position resumed"))
        .unwrap();
    assert!(t_text <= t_first + 1.0, "{text}");
    // Degraded honestly: no 3D fix claim with a σ above fix3_max_sigma_m.
    assert!(g.fix_type <= 2 || g.horiz_accuracy <= 5.0, "{g:?}");
    // The state file now carries the resumed solution (reset counter bumped).
    let state = std::fs::read_to_string(h.dir.path().join("state.json")).unwrap();
    assert!(
        state.contains("\"version\": 2") && state.contains("\"submerged\""),
        "{state}"
    );
    // The restarted run's log replays identically, resume included.
    let logs = h.dir.path().join("logs");
    h.wait("1 s more for the recorder's flush", 10.0, |rx| {
        rx.last().is_some_and(|r| r.time_s > t_first + 1.5)
    })
    .await;
    let mut tlogs: Vec<_> = std::fs::read_dir(&logs)
        .unwrap()
        .flatten()
        .map(|e| e.path())
        .filter(|p| p.extension().is_some_and(|x| x == "tlog"))
        .collect();
    tlogs.sort();
    assert_eq!(tlogs.len(), 2, "{tlogs:?}");
    let json = h.dir.path().join("replay.json");
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_reckon"))
        .arg("replay")
        .arg(&tlogs[1])
        .arg("--check")
        .arg("--config")
        .arg(h.dir.path().join("reckon.toml"))
        .arg("--json")
        .arg(&json)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "replay --check of the restarted run: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&std::fs::read(&json).unwrap()).unwrap();
    assert_eq!(v["resumes"], 1, "{v}");
    assert!(
        v["determinism"]["nav_status_matched"].as_u64().unwrap() >= 1,
        "{v}"
    );
    h.finish().await;
}

/// No resume from a state older than `nav.resume_max_age_s` (here 2 s, the
/// outage 4 s), nor from one saved at the surface: a STATUSTEXT says why;
/// after the surface restart the origin comes from GPS again.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn f11_no_resume_when_the_state_is_too_old_or_was_saved_at_the_surface() {
    let mut h = Harness::start(SimTransport::Udp, "[nav]\nresume_max_age_s = 2.0\n").await;
    h.steady().await;
    let t = h.now_s();
    h.wait("2 s of the dive", 10.0, |rx| {
        rx.last().is_some_and(|r| r.time_s > t + 2.0)
    })
    .await;
    h.kill_reckon();
    tokio::time::sleep(Duration::from_secs(4)).await; // the outage itself
    let t_restart = h.now_s();
    h.restart_reckon("reckon-2.log");
    let t_why = h.wait_text("no resume: state", t_restart, 15.0).await;
    h.wait_text("cal configured k=", t_restart, 15.0).await;
    h.wait("3 s after the restart", 15.0, |rx| {
        rx.last().is_some_and(|r| r.time_s > t_why + 3.0)
    })
    .await;
    let rx = h.sim().received();
    assert_eq!(
        after(&rx, t_restart)
            .filter(|r| gps_input(r).is_some())
            .count(),
        0,
        "a position sent from a state too old"
    );
    // Surface, a good fix, crash, restart at once: no resume, GPS origin.
    // (The restarted reckon has no origin yet: its first good fix is
    // announced as the origin, not as a surface state.)
    let t_up = h.now_s();
    h.set(|c| c.resurfaced = true);
    h.wait_text("origin set", t_up, 20.0).await;
    let t = h.now_s();
    h.wait("2 s at the surface", 10.0, |rx| {
        rx.last().is_some_and(|r| r.time_s > t + 2.0)
    })
    .await;
    h.kill_reckon();
    let t_restart = h.now_s();
    h.restart_reckon("reckon-3.log");
    h.wait_text("no resume: saved at the surface", t_restart, 15.0)
        .await;
    h.wait_text("origin set", t_restart, 20.0).await;
    h.wait_gps_input("GPS_INPUT from the GPS origin", t_restart, 3, 15.0, |g| {
        g.fix_type == 3
    })
    .await;
    h.finish().await;
}

// ---------------------------------------------------------------------------
// 12. A GPS glitch in the first seconds at the surface (issue 15.4).

/// A 60 m jump for 9 s from 1 s after reckon bound to the vehicle (its
/// stream requests), inside the first dwell (2 s), no trusted position
/// yet: the jumped fixes are refused, and the origin comes from the true
/// fixes within dwell + 5 s of their return. (The jump used to start at a
/// fixed time after start: on a loaded machine the injection once came
/// 60 ms after reckon had set its origin, and since reckon binds after its
/// start window a fixed time can come before it hears any true fix.)
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn f12_gps_glitch_in_the_first_seconds_still_gives_an_origin() {
    let mut h = Harness::start(SimTransport::Udp, "").await;
    h.set(|c| c.dive_at_s = 1e9);
    let rx = h
        .wait("reckon's stream requests", 15.0, |rx| {
            rx.iter().any(|r| r.msg_id() == 76)
        })
        .await;
    let t_bound = rx.iter().find(|r| r.msg_id() == 76).unwrap().time_s;
    h.wait("1 s of true fixes", 10.0, |rx| {
        rx.last().is_some_and(|r| r.time_s > t_bound + 1.0)
    })
    .await;
    h.sim().set_gps_fault((60.0, 0.0), false);
    h.wait("9 s of jumped GPS", 15.0, |rx| {
        rx.last().is_some_and(|r| r.time_s > t_bound + 10.0)
    })
    .await;
    h.sim().set_gps_fault((0.0, 0.0), false);
    let t_back = h.now_s();
    let t_origin = h.wait_text("origin set", 0.0, 20.0).await;
    assert!(
        t_origin >= t_back && t_origin - t_back <= 2.0 + 5.0,
        "origin at {t_origin:.2}, true fixes back at {t_back:.2}"
    );
    h.wait_gps_input("GPS_INPUT from the origin", t_back, 15, 15.0, |g| {
        g.fix_type == 3
    })
    .await;
    // The invariant (in finish) shows no jumped fix reached GPS_INPUT.
    h.finish().await;
}
