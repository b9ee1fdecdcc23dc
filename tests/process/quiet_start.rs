//! A normal start (issue 24): the real `reckon run` against the simulated
//! ArduSub, the vehicle at the surface with a GPS fix, the DVL (8 Hz, bottom
//! locked) talking a second before the heading sensor does. reckon must log
//! no WARN line (the first DVL samples wait for their heading, nothing is
//! "valid again") and send the ground station only what a user needs: the
//! version and configuration, the calibration in use, the origin set.

use crate::common;

use common::{rig::Rig, wire::*};
use reckon::link::dialect::apm::MavMessage;
use reckon::link::dialect::AnyMessage;
use reckon::link::outbound::StatustextJoiner;
use reckon::sim::autopilot::{Flavour, SimAutopilotConfig, SimTransport, TruthState};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Duration;

const UNIX0_US: u64 = 1_767_225_600_000_000;

fn truth(t: f64) -> TruthState {
    TruthState {
        lat_deg: -33.85,
        lon_deg: 151.25,
        depth_m: 0.0,
        heading_deg: 30.0,
        roll_deg: 0.0,
        pitch_deg: 0.0,
        unix_time_us: UNIX0_US + (t * 1e6) as u64,
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_normal_start_logs_no_warning_and_announces_only_what_a_user_needs() {
    let mut rig = Rig::builder()
        .autopilot(SimAutopilotConfig {
            flavour: Flavour::ArduSub,
            transport: SimTransport::Udp,
            default_interval_s: 0.1,
            ..Default::default()
        })
        .truth(truth)
        .dvl_pty()
        .heading_pty()
        .config(
            r#"
[mavlink]
url = "{url}"
stream_hz = 10.0
[nav.surfacing]
dwell_s = 2.0
[dvl]
path = "{dvl}"
protocol = "wl-serial"
[heading]
path = "{hdg}"
protocol = "nmea"
[outputs.gps_input]
enabled = true
gps_id = 1
"#,
        )
        .start()
        .await;
    let (dvl, hdg) = rig.take_ptys();
    let mut reckon = rig.reckon();
    let t0 = rig.t0;
    let stop = Arc::new(AtomicBool::new(false));
    let writer = {
        let stop = stop.clone();
        std::thread::spawn(move || {
            let mut i = 0u64;
            while !stop.load(Ordering::Relaxed) && i < 600 {
                let t = 1.0 + i as f64 / 40.0;
                if let Some(wait) = Duration::from_secs_f64(t).checked_sub(t0.elapsed()) {
                    std::thread::sleep(wait); // pacing the simulated sensors
                }
                // DVL at 8 Hz from t = 1 s; the heading at 10 Hz from t = 2 s.
                if i.is_multiple_of(5) {
                    let v = [1.0, 0.0, 0.0];
                    dvl.send(wrz(v, true, 10.0, UNIX0_US + (t * 1e6) as u64).as_bytes());
                }
                if t >= 2.0 && i.is_multiple_of(4) {
                    hdg.send(hehdt(30.0).as_bytes());
                }
                i += 1;
            }
            (dvl, hdg)
        })
    };
    // Synchronise on what the autopilot sees: reckon's origin, then GPS_INPUT
    // for a few seconds more.
    let sim = &rig.sim;
    let origin = sim
        .wait_for(Duration::from_secs(40), |rx| {
            rx.iter().any(|r| {
                matches!(&r.msg, AnyMessage::Apm(MavMessage::STATUSTEXT(s))
                    if s.text.to_str().unwrap_or("").contains("origin set"))
            })
        })
        .await;
    let origin_s = match &origin {
        Ok(rx) => rx.last().map_or(0.0, |r| r.time_s),
        Err(rx) => panic!(
            "no origin set ({} frames):\n{}",
            rx.len(),
            reckon.log_text()
        ),
    };
    let waited = sim
        .wait_for(Duration::from_secs(20), |rx| {
            rx.iter()
                .filter(|r| r.time_s > origin_s + 3.0 && r.msg_id() == 232)
                .count()
                >= 5
        })
        .await;
    stop.store(true, Ordering::Relaxed);
    let (status, log) = reckon.stop();
    let _devices = writer.join().unwrap();
    waited.unwrap_or_else(|rx| {
        panic!(
            "no GPS_INPUT after the origin ({} frames):\n{log}",
            rx.len()
        )
    });
    assert!(status.success(), "reckon exited with {status}:\n{log}");

    // No WARN line at all (nor ERROR).
    let warned: Vec<&str> = log
        .lines()
        .filter(|l| l.contains(" WARN ") || l.contains(" ERROR "))
        .collect();
    assert!(
        warned.is_empty(),
        "a normal start warned:\n{}\n\nlog:\n{log}",
        warned.join("\n")
    );
    assert!(
        !log.contains("no heading at the DVL time of validity"),
        "{log}"
    );

    // Only the listed announcements, each once, whole and ASCII.
    let (rx, _) = sim.snapshot();
    let mut joiner = StatustextJoiner::default();
    let texts: Vec<String> = rx
        .iter()
        .filter_map(|r| match &r.msg {
            AnyMessage::Apm(MavMessage::STATUSTEXT(s)) => joiner.push(s),
            _ => None,
        })
        .collect();
    let want = ["reckon: v", "reckon: cal configured", "reckon: origin set"];
    assert_eq!(texts.len(), want.len(), "{texts:#?}");
    for (t, w) in texts.iter().zip(want) {
        assert!(t.starts_with(w), "{t:?} is not {w:?}: {texts:#?}");
        assert!(t.is_ascii());
    }
    assert!(
        texts[0].contains("configuration loaded") && texts[0].contains("gps_input"),
        "{}",
        texts[0]
    );
    // The exit summary counts them.
    assert!(
        log.contains("announcements: 3 STATUSTEXT sent, 0 held back by the rate limit"),
        "{log}"
    );
}
