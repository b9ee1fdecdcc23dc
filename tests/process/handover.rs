//! The surface handover (`[outputs.gps_input] handover`, docs/link.md)
//! against ArduPilot's primary-GPS rule (`reckon::sim::gps_primary`, the
//! rule the simulated ArduSub applies).
//!
//! * Bridge level, deterministic: the synthetic mission (surface, dive,
//!   surface) with the vehicle's GPS reporting 9 satellites (fewer than
//!   reckon's `satellites_visible = 10`) drives the live run's `Bridge`;
//!   every GPS_INPUT it sends and every GPS_RAW_INT go through the rule at
//!   50 Hz, for each `GPS_AUTO_SWITCH` / `GPS_PRIMARY` pair.
//! * Process level: `reckon run` against `sim::autopilot` (ArduSub
//!   flavour, GPS_AUTO_SWITCH 1), which picks its primary GPS by the rule.
//! * `reckon check` reads GPS_AUTO_SWITCH / GPS_PRIMARY and says what the
//!   vehicle will do.

use crate::synth;

use crate::common;

use common::frames::{typed, wait_frames};
use common::mission::Straight;
use common::rig::Rig;
use reckon::app::bridge::{Action, Bridge, BridgeConfig};
use reckon::link::config::{GpsHandover, MavlinkConfig, OutputsConfig};
use reckon::link::dialect::{apm, encode_v2, AnyMessage};
use reckon::link::framing::frames_in;
use reckon::link::protocol::{LinkProtocol, ProtocolConfig};
use reckon::link::task::link_events_for;
use reckon::nav::NavConfig;
use reckon::sensors::Decoded;
use reckon::sim::autopilot::{SimAutopilotConfig, SimTransport};
use reckon::sim::gps_primary::{GpsInstance, GpsSelector, Primary};
use std::sync::atomic::AtomicBool;
use std::sync::Arc;
use std::time::Duration;
use synth::{Happening, Mission};

/// Satellites of the vehicle's GPS in these tests: fewer than reckon's 10.
const VEHICLE_SATS: u8 = 9;

/// What the autopilot's two GPS instances received, in mission time (ms).
#[derive(Default)]
struct Flight {
    /// GPS_RAW_INT of the vehicle (system 1): (ms, fix type, satellites).
    gps1: Vec<(u64, u8, u8)>,
    /// reckon's GPS_INPUT: (ms, fix type, satellites).
    gps2: Vec<(u64, u8, u8)>,
    texts: Vec<String>,
}

/// The synthetic mission (60 s surface, 120 s dive, 60 s surface) through
/// the Bridge, the vehicle's GPS_RAW_INT changed to report `VEHICLE_SATS`.
fn fly(handover: GpsHandover) -> (Mission, Flight) {
    let mission = Mission {
        dive_s: 120.0,
        dives: 1,
        foreign_traffic: true,
        ..Mission::default()
    };
    let mut outputs = OutputsConfig::default();
    outputs.gps_input.enabled = true;
    outputs.gps_input.gps_id = 1;
    outputs.gps_input.handover = handover;
    let cfg = BridgeConfig {
        // Solutions at the DVL's time of validity, 100 ms before it was
        // received: often before the latest GPS_RAW_INT.
        nav: NavConfig {
            dvl_latency_ms: 100.0,
            ..NavConfig::default()
        },
        mavlink: MavlinkConfig::default(),
        outputs,
    };
    let mut bridge = Bridge::new(&cfg, None).unwrap();
    let mut protocol = LinkProtocol::new(ProtocolConfig {
        system_id: None,
        component_id: 191,
        heartbeat_period_us: 1_000_000,
        stream_interval_us: 200_000,
        bind_window_us: reckon::link::protocol::BIND_WINDOW_US,
    });
    let ms = |t_us: u64| t_us.saturating_sub(mission.t0_us) / 1000;
    let mut f = Flight::default();
    let mut actions = Vec::new();
    for (t, h) in mission.happenings() {
        // The outputs' own clock, ticked up to this happening's time.
        while let Some(due) = bridge.next_output_due_us().filter(|d| *d <= t) {
            bridge.on_output_tick(due, &mut actions);
            take(&mut actions, ms(due), &mut f);
        }
        match h {
            Happening::Frame(bytes) => {
                for mut rf in frames_in(&bytes, None) {
                    if let AnyMessage::Apm(apm::MavMessage::GPS_RAW_INT(g)) = &mut rf.msg {
                        if rf.header.system_id == 1 {
                            if g.satellites_visible > 0 {
                                g.satellites_visible = VEHICLE_SATS;
                            }
                            f.gps1.push((ms(t), g.fix_type as u8, g.satellites_visible));
                        }
                    }
                    // As on the wire: re-encoded with the change.
                    let bytes = encode_v2(rf.header, &rf.msg);
                    for rf in frames_in(&bytes, None) {
                        for ev in link_events_for(&mut protocol, t, rf) {
                            bridge.on_link(ev, &mut actions);
                        }
                    }
                }
            }
            Happening::Dvl(s) => bridge.on_sensor(Decoded::Dvl(s), &mut actions),
            Happening::Heading(s) => bridge.on_sensor(Decoded::Heading(s), &mut actions),
        }
        take(&mut actions, ms(t), &mut f);
    }
    assert!(f.gps2.len() > 500, "{} GPS_INPUT", f.gps2.len());
    (mission, f)
}

/// The GPS_INPUTs and texts among `actions`, at `t_ms`.
fn take(actions: &mut Vec<Action>, t_ms: u64, f: &mut Flight) {
    for a in actions.drain(..) {
        if let Action::Send(AnyMessage::Apm(m)) = a {
            match m {
                apm::MavMessage::GPS_INPUT(g) => {
                    assert_eq!(g.gps_id, 1);
                    f.gps2.push((t_ms, g.fix_type as u8, g.satellites_visible));
                }
                apm::MavMessage::STATUSTEXT(s) => {
                    f.texts.push(s.text.to_str().unwrap_or("").to_string())
                }
                _ => {}
            }
        }
    }
}

/// ArduPilot's `update_primary` at 50 Hz over the flight: every primary
/// change as (ms, primary).
fn select(f: &Flight, auto_switch: i32, primary: i32, end_ms: u64) -> Vec<(u64, Primary)> {
    let mut sel = GpsSelector::default();
    let mut g = [GpsInstance::default(); 2];
    let (mut i1, mut i2) = (0, 0);
    let mut out = Vec::new();
    let mut last = sel.primary();
    for now in (0..=end_ms).step_by(20) {
        while i1 < f.gps1.len() && f.gps1[i1].0 <= now {
            let (t, fix, sats) = f.gps1[i1];
            g[0] = GpsInstance {
                fix_type: fix,
                satellites: sats,
                h_acc_m: (fix >= 3).then_some(0.8),
                last_ms: Some(t),
            };
            i1 += 1;
        }
        while i2 < f.gps2.len() && f.gps2[i2].0 <= now {
            let (t, fix, sats) = f.gps2[i2];
            g[1] = GpsInstance {
                fix_type: fix,
                satellites: sats,
                h_acc_m: Some(1.0),
                last_ms: Some(t),
            };
            i2 += 1;
        }
        let p = sel.update(now, auto_switch, primary, g);
        if p != last {
            out.push((now, p));
            last = p;
        }
    }
    out
}

/// The primary at `t_ms` given the changes.
fn primary_at(changes: &[(u64, Primary)], t_ms: u64) -> Primary {
    changes
        .iter()
        .take_while(|(t, _)| *t <= t_ms)
        .last()
        .map_or(Primary::Gps1, |(_, p)| *p)
}

/// When the vehicle's GPS lost its fix (the dive) and got it back.
fn fix_lost_and_back(f: &Flight) -> (u64, u64) {
    let lost = f
        .gps1
        .iter()
        .find(|(_, fix, _)| *fix < 3)
        .expect("the dive")
        .0;
    let back = f
        .gps1
        .iter()
        .find(|(t, fix, _)| *t > lost && *fix >= 3)
        .expect("resurfaced")
        .0;
    (lost, back)
}

#[test]
fn yield_hands_over_both_ways_in_every_switching_mode() {
    let (mission, f) = fly(GpsHandover::Yield);
    let end_ms = (mission.duration_s() * 1000.0) as u64 - 200;
    let (lost, back) = fix_lost_and_back(&f);
    assert!((59_000..62_000).contains(&lost), "dive at {lost} ms");
    assert!((178_000..182_000).contains(&back), "surfaced at {back} ms");
    // reckon: no fix while the vehicle's GPS has held its fix 2 s, its own
    // 3D fix (10 satellites) underwater.
    for &(t, fix, sats) in &f.gps2 {
        if (lost + 500..back).contains(&t) {
            assert_eq!((fix, sats), (3, 10), "underwater at {t} ms");
        }
        if t >= back + 2_500 || (t + 500 < lost && t > 5_000 + f.gps2[0].0) {
            assert_eq!((fix, sats), (1, 0), "surfaced at {t} ms");
        }
    }
    // Announced once per change, no flapping: reckon's fix at the dive,
    // yield again after resurfacing (the yield on the first leg, at start,
    // is logged only: a normal start says nothing of it).
    let handovers: Vec<_> = f
        .texts
        .iter()
        .filter(|t| t.contains("GPS handover"))
        .collect();
    assert_eq!(
        handovers,
        [
            "reckon: GPS handover: reckon's fix",
            "reckon: GPS handover: vehicle GPS (3D fix)"
        ],
        "{:?}",
        f.texts
    );
    for (mode, primary) in [(1, 0), (1, 1), (2, 0), (4, 0), (4, 1)] {
        let ch = select(&f, mode, primary, end_ms);
        let to_gps2 = ch
            .iter()
            .find(|(t, p)| *t >= lost && *p == Primary::Gps2)
            .unwrap_or_else(|| panic!("mode {mode}/{primary}: never GPS2 after the dive {ch:?}"))
            .0;
        assert!(
            to_gps2 - lost <= 1_000,
            "mode {mode}/{primary}: GPS2 {} ms after the fix was lost",
            to_gps2 - lost
        );
        let to_gps1 = ch
            .iter()
            .find(|(t, p)| *t >= back && *p == Primary::Gps1)
            .unwrap_or_else(|| panic!("mode {mode}/{primary}: never GPS1 after resurfacing {ch:?}"))
            .0;
        // docs/link.md: 2.24 s (modes 1, 4/1), 2.32 s (2), 0 (4/0): the
        // 2 s handover_settle_s, then reckon's next GPS_INPUT.
        assert!(
            to_gps1 - back <= 2_500,
            "mode {mode}/{primary}: GPS1 {} ms after resurfacing",
            to_gps1 - back
        );
        // And it stays: GPS2 underwater only, GPS1 to the end.
        assert_eq!(primary_at(&ch, back - 1_000), Primary::Gps2, "{ch:?}");
        assert_eq!(primary_at(&ch, end_ms), Primary::Gps1, "{ch:?}");
        eprintln!(
            "GPS_AUTO_SWITCH {mode} GPS_PRIMARY {primary}: GPS2 {} ms after the fix was lost, GPS1 {} ms after it came back",
            to_gps2 - lost,
            to_gps1 - back
        );
    }
}

#[test]
fn without_the_handover_a_receiver_with_fewer_satellites_never_takes_over() {
    let (mission, f) = fly(GpsHandover::Off);
    let end_ms = (mission.duration_s() * 1000.0) as u64 - 200;
    let (lost, back) = fix_lost_and_back(&f);
    assert!(f.gps2.iter().all(|g| g.1 != 1 || g.2 == 0));
    // Use best: reckon (3D, 10) beats the vehicle's GPS (3D, 9) after 20 s
    // even on the first surface leg, and keeps the vehicle after resurfacing.
    let ch = select(&f, 1, 0, end_ms);
    assert!(
        ch.iter().all(|(t, p)| *t < back || *p != Primary::Gps1),
        "{ch:?}"
    );
    assert_eq!(primary_at(&ch, end_ms), Primary::Gps2, "{ch:?}");
    assert_eq!(primary_at(&ch, lost - 1_000), Primary::Gps2, "{ch:?}");
    // Use primary if 3D with GPS_PRIMARY = 1: always reckon.
    let ch = select(&f, 4, 1, end_ms);
    assert_eq!(primary_at(&ch, end_ms), Primary::Gps2, "{ch:?}");
}

// ---- process level: `reckon run` against the simulated ArduSub ----

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn reckon_run_hands_over_with_the_simulated_ardusub() {
    let m = Straight {
        lat0_deg: 43.0,
        lon0_deg: 5.0,
        heading_deg: 30.0,
        speed_m_s: 1.0,
        k_true: 1.0,
        dive_from_s: 20.0,
        dive_until_s: 35.0,
        unix0_us: 1_767_225_600_000_000,
        end_s: 90.0,
        dvl_hz: 5.0,
        heading_hz: 10.0,
    };
    let mut rig = Rig::builder()
        .autopilot(SimAutopilotConfig {
            transport: SimTransport::Udp,
            gps_satellites: VEHICLE_SATS,
            ..Default::default()
        })
        .truth(move |t| m.truth(t))
        .param("GPS_AUTO_SWITCH", 1.0)
        .param("GPS_PRIMARY", 0.0)
        .dvl_pty()
        .heading_pty()
        .config(
            "[mavlink]\nurl = \"{url}\"\nstream_hz = 5.0\n\n\
             [nav.surfacing]\ndwell_s = 1.0\n\n\
             [dvl]\npath = \"{dvl}\"\nprotocol = \"wl-serial\"\n\n\
             [heading]\npath = \"{hdg}\"\nprotocol = \"nmea\"\n\n\
             [outputs.gps_input]\nenabled = true\ngps_id = 1\nhandover = \"yield\"\n",
        )
        .start()
        .await;
    let (dvl, hdg) = rig.take_ptys();
    let (sim, t0) = (&rig.sim, rig.t0);
    let stop = Arc::new(AtomicBool::new(false));
    let sensors = m.spawn_sensors(t0, dvl, hdg, stop.clone());
    let mut run = rig.reckon();
    // Underwater: GPS2 (reckon) within 1 s of the fix being lost.
    let sim_ref = &sim;
    let after = |t0: f64, want: Primary| {
        move |_: &[reckon::sim::autopilot::Received]| {
            sim_ref
                .gps_primary_switches()
                .iter()
                .any(|(t, p)| *t >= t0 && *p == want)
        }
    };
    let wait = Duration::from_secs(60);
    wait_frames(
        sim,
        "GPS2 primary after the dive",
        wait,
        Some(&run),
        after(m.dive_from_s, Primary::Gps2),
    )
    .await;
    // Back at the surface: GPS1 within 25 s.
    wait_frames(
        sim,
        "GPS1 primary after resurfacing",
        wait,
        Some(&run),
        after(m.dive_until_s, Primary::Gps1),
    )
    .await;
    stop.store(true, std::sync::atomic::Ordering::Relaxed);
    let switches = sim.gps_primary_switches();
    let (st, log) = run.stop();
    drop(sensors.join());
    assert!(st.success(), "{st}\n{log}");
    eprintln!("primary GPS switches (s since start): {switches:?}");
    // Both surfaced legs on GPS1, the dive on GPS2, each switch in time.
    let to_gps2 = switches
        .iter()
        .find(|(t, p)| *t >= m.dive_from_s && *p == Primary::Gps2)
        .unwrap()
        .0;
    assert!(
        to_gps2 - m.dive_from_s <= 1.0,
        "GPS2 {:.2} s after the dive",
        to_gps2 - m.dive_from_s
    );
    assert!(
        switches
            .iter()
            .all(|(t, p)| *p != Primary::Gps2 || *t >= m.dive_from_s),
        "reckon primary before the dive: {switches:?}"
    );
    let to_gps1 = switches
        .iter()
        .find(|(t, p)| *t >= m.dive_until_s && *p == Primary::Gps1)
        .unwrap()
        .0;
    // docs/link.md: 2.2 s (handover_settle_s 2 s, then the next GPS_INPUT;
    // a 3D GPS1 with 9 satellites against reckon's 3D with 10 can only win
    // by reckon's yield); 4 s allows for a loaded machine.
    eprintln!(
        "GPS1 primary {:.2} s after resurfacing",
        to_gps1 - m.dive_until_s
    );
    assert!(
        to_gps1 - m.dive_until_s <= 4.0,
        "GPS1 {:.2} s after resurfacing",
        to_gps1 - m.dive_until_s
    );
    // One log line per change (yield, reckon's fix at the dive, yield): no
    // flapping at the surface (a little slack for a loaded machine).
    let changes = log.matches("GPS handover").count();
    assert!(
        (3..=5).contains(&changes),
        "{changes} handover changes:\n{log}"
    );
    // What the autopilot received: no fix while yielding, 3D underwater.
    let gi = typed(&sim.received(), |m| match m {
        apm::MavMessage::GPS_INPUT(g) => Some((g.fix_type as u8, g.satellites_visible)),
        _ => None,
    });
    assert!(
        gi.iter().any(|(t, g)| *t < m.dive_from_s && *g == (1, 0)),
        "{gi:?}"
    );
    assert!(
        gi.iter()
            .filter(|(t, _)| (m.dive_from_s + 1.0..m.dive_until_s).contains(t))
            .all(|(_, g)| *g == (3, 10)),
        "{gi:?}"
    );
}

// ---- `reckon check`: what the vehicle will do ----

/// `reckon check --probe-s 5` against the simulated ArduSub with these
/// GPS_AUTO_SWITCH / GPS_PRIMARY: (success, stdout).
async fn check_with(auto_switch: f32, primary: f32, handover: &str) -> (bool, String) {
    let rig = Rig::builder()
        .truth(|_t| reckon::sim::autopilot::TruthState {
            lat_deg: 43.0,
            lon_deg: 5.0,
            depth_m: 0.0,
            heading_deg: 0.0,
            roll_deg: 0.0,
            pitch_deg: 0.0,
            unix_time_us: 1_767_225_600_000_000,
        })
        .param("GPS2_TYPE", 14.0)
        .param("EK3_SRC1_POSXY", 3.0)
        .param("EK3_SRC1_VELXY", 3.0)
        .param("GPS_AUTO_SWITCH", auto_switch)
        .param("GPS_PRIMARY", primary)
        .var("handover", handover)
        .config_file(
            "check.toml",
            "[mavlink]\nurl = \"{url}\"\n[dvl]\npath = \"/dev/reckon-test-dvl\"\nprotocol = \"wl-serial\"\n[heading]\npath = \"/dev/reckon-test-heading\"\nprotocol = \"nmea\"\n[outputs.gps_input]\nenabled = true\ngps_id = 1\nhandover = \"{handover}\"\n",
        )
        .start()
        .await;
    let path = rig.config.clone();
    let out = tokio::task::spawn_blocking(move || {
        common::process::reckon()
            .args(["check", "--probe-s", "5", "--skip-devices", "--config"])
            .arg(&path)
            .output()
            .unwrap()
    })
    .await
    .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout).to_string();
    eprintln!("{stdout}{}", String::from_utf8_lossy(&out.stderr));
    (out.status.success(), stdout)
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn check_says_what_the_vehicle_will_do() {
    let (ok, stdout) = check_with(1.0, 0.0, "yield").await;
    assert!(ok, "{stdout}");
    assert!(stdout.contains("gps_input handover: yield (fix_type 1 while the vehicle's GPS1 has held a 3D fix for 2 s"), "{stdout}");
    assert!(
        stdout.contains("param GPS_AUTO_SWITCH = 1: ok (the surface handover)"),
        "{stdout}"
    );
    assert!(
        stdout.contains("handover: GPS_AUTO_SWITCH 1 (use best): GPS1 once it has held a 3D fix for 2 s (reckon then says no fix), reckon's GPS2 at once when GPS1 loses it"),
        "{stdout}"
    );
    // Use primary with the vehicle's GPS as primary: reckon is never used.
    let (ok, stdout) = check_with(0.0, 0.0, "yield").await;
    assert!(!ok, "exit status 1: {stdout}");
    assert!(
        stdout.contains("handover: GPS_AUTO_SWITCH 0 (use primary), GPS_PRIMARY 0: always GPS1, reckon's GPS2 is never used"),
        "{stdout}"
    );
}
