//! Issue 14, item 1: the outputs go on their own clock. Each enabled output
//! is sent at its configured `rate_hz` whatever the DVL rate (3, 8 and
//! 15 Hz here), from the latest solution propagated to the send time.
//!
//! * At the `Bridge` level with injected time: all six outputs at six
//!   different rates, the run loop's deadlines emulated with 0–3 ms of
//!   wake-up jitter, 24 s submerged; median interval and count of each
//!   within ±5 %, and GPS_INPUT's position at the send time against the
//!   truth (propagation removes the lag of a slow DVL).
//! * One process-level check: the real `reckon run` with a Water Linked
//!   DVL at 8 Hz on a pseudo-terminal against the simulated ArduSub, the
//!   receive times at the autopilot over 20 s (GPS_INPUT at 5 Hz,
//!   ODOMETRY at 10 Hz).

use crate::common;

use common::{frames::typed, mission::Straight, rig::Rig};
use reckon::app::bridge::{Action, Bridge, BridgeConfig};
use reckon::app::config::Config;
use reckon::geo::{EllipsoidName, GeoPoint};
use reckon::link::dialect::apm::MavMessage;
use reckon::link::dialect::AnyMessage;
use reckon::sample::{DepthSample, DvlSample, GpsSample, HeadingSample, Input, UtcSample};
use reckon::sensors::Decoded;
use reckon::sim::autopilot::{Flavour, SimAutopilotConfig, SimTransport};
use std::collections::BTreeMap;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Duration;

const LAT0: f64 = 47.6;
const LON0: f64 = -122.3;
const UNIX0_US: u64 = 1_767_225_600_000_000;
const SPEED_M_S: f64 = 1.5;
const HEADING_DEG: f64 = 40.0;

/// (message, rate_hz) of the six outputs in the Bridge-level test.
const RATES: [(&str, f64); 6] = [
    ("GPS_INPUT", 5.0),
    ("VISION_POSITION_DELTA", 4.0),
    ("VISION_SPEED_ESTIMATE", 10.0),
    ("VISION_POSITION_ESTIMATE", 5.0),
    ("GLOBAL_VISION_POSITION_ESTIMATE", 2.0),
    ("ODOMETRY", 20.0),
];

fn bridge_config() -> Config {
    Config::from_toml(
        &format!(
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
[outputs.ekf_origin]
lat_deg = {LAT0}
lon_deg = {LON0}
[outputs.gps_input]
enabled = true
gps_id = 1
rate_hz = {}
[outputs.vision_position_delta]
enabled = true
rate_hz = {}
[outputs.vision_speed_estimate]
enabled = true
rate_hz = {}
[outputs.vision_position_estimate]
enabled = true
rate_hz = {}
[outputs.global_vision_position_estimate]
enabled = true
rate_hz = {}
[outputs.odometry]
enabled = true
flavour = "ardupilot"
rate_hz = {}
"#,
            RATES[0].1, RATES[1].1, RATES[2].1, RATES[3].1, RATES[4].1, RATES[5].1
        ),
        "t.toml",
    )
    .unwrap()
}

/// Surfaced throughout; for the process-level check the DVL at 8 Hz and
/// the heading at 20 Hz.
const MISSION: Straight = Straight {
    lat0_deg: LAT0,
    lon0_deg: LON0,
    heading_deg: HEADING_DEG,
    speed_m_s: SPEED_M_S,
    k_true: 1.0,
    dive_from_s: f64::INFINITY,
    dive_until_s: f64::INFINITY,
    unix0_us: UNIX0_US,
    end_s: f64::INFINITY,
    dvl_hz: 8.0,
    heading_hz: 20.0,
};

fn truth_at(t_s: f64) -> GeoPoint {
    let s = MISSION.truth(t_s);
    GeoPoint::from_degrees(s.lat_deg, s.lon_deg)
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

/// The send times (s) of each message by name, and the largest distance
/// (m) of a GPS_INPUT from the truth at its send time, over a flight of
/// 10 s surfaced (GPS at 5 Hz) and 26 s submerged with the DVL at `dvl_hz`.
fn fly_bridge(dvl_hz: f64) -> (BTreeMap<String, Vec<f64>>, f64) {
    let cfg = bridge_config();
    let mut b = Bridge::new(&BridgeConfig::from(&cfg), None).unwrap();
    let e = EllipsoidName::Wgs84.ellipsoid();
    let mut out = Vec::new();
    let mut sent: BTreeMap<String, Vec<f64>> = BTreeMap::new();
    let mut worst_gps_m: f64 = 0.0;
    let dvl_period_us = (1e6 / dvl_hz).round() as u64;
    let mut next_dvl_us = 0u64;
    let mut next_ms_event = 0u64;
    let end_us = 36_000_000u64;
    // 1 ms resolution: sensors when they are due; the outputs' ticks at
    // their deadlines plus a 0–3 ms wake-up jitter (a loaded machine).
    let mut pending_tick: Option<u64> = None;
    for now_us in (0..=end_us).step_by(1000) {
        let t_s = now_us as f64 * 1e-6;
        let submerged = t_s >= 10.0;
        out.clear();
        if now_us >= next_ms_event {
            // Heading, depth and UTC at 10 Hz; GPS at 5 Hz at the surface.
            next_ms_event += 100_000;
            b.push(
                &Input::Utc(UtcSample {
                    time_us: now_us,
                    unix_time_us: UNIX0_US + now_us,
                }),
                &mut out,
            );
            b.push(
                &Input::Depth(DepthSample {
                    time_us: now_us,
                    depth_m: if submerged { 4.0 } else { 0.0 },
                }),
                &mut out,
            );
            b.on_sensor(
                Decoded::Heading(HeadingSample {
                    time_us: now_us,
                    heading_deg: HEADING_DEG,
                    roll_deg: None,
                    pitch_deg: None,
                    valid: true,
                }),
                &mut out,
            );
            if !submerged && (now_us / 100_000).is_multiple_of(2) {
                let p = truth_at(t_s);
                b.push(
                    &Input::Gps(GpsSample {
                        time_us: now_us,
                        lat_deg: p.lat_deg(),
                        lon_deg: p.lon_deg(),
                        alt_m: 0.0,
                        fix_type: 3,
                        h_acc_m: Some(0.5),
                        hdop: Some(0.7),
                        satellites: Some(12),
                    }),
                    &mut out,
                );
            }
        }
        if now_us >= next_dvl_us {
            next_dvl_us += dvl_period_us;
            b.on_sensor(
                Decoded::Dvl(DvlSample {
                    time_us: now_us,
                    velocity_frd_m_s: [SPEED_M_S, 0.0, 0.0],
                    valid: true,
                    fom_m_s: Some(0.005),
                    covariance_frd: None,
                    altitude_m: Some(10.0),
                    device_time_of_validity_us: None,
                }),
                &mut out,
            );
        }
        if pending_tick.is_none() {
            // Woken 0–3 ms after the deadline (deterministic pseudo-jitter).
            pending_tick = b
                .next_output_due_us()
                .map(|due| due + (due / 1000 * 7919) % 4 * 1000);
        }
        if pending_tick.is_some_and(|at| now_us >= at) {
            pending_tick = None;
            b.on_output_tick(now_us, &mut out);
        }
        for a in &out {
            let Action::Send(m) = a else { continue };
            let name = reckon::link::protocol::name(m).to_string();
            if let AnyMessage::Apm(MavMessage::GPS_INPUT(g)) = m {
                if submerged {
                    let d = e.distance_m(
                        GeoPoint::from_degrees(g.lat as f64 * 1e-7, g.lon as f64 * 1e-7),
                        truth_at(t_s),
                    );
                    worst_gps_m = worst_gps_m.max(d);
                }
            }
            sent.entry(name).or_default().push(t_s);
        }
    }
    (sent, worst_gps_m)
}

#[test]
fn each_output_goes_at_its_configured_rate_whatever_the_dvl_rate() {
    // 24 s of the dive, after 2 s of settling.
    let (from_s, to_s) = (12.0, 36.0);
    for dvl_hz in [3.0, 8.0, 15.0] {
        let (sent, worst_gps_m) = fly_bridge(dvl_hz);
        for (name, rate_hz) in RATES {
            let times: Vec<f64> = sent
                .get(name)
                .unwrap_or_else(|| panic!("DVL {dvl_hz} Hz: no {name} sent"))
                .iter()
                .copied()
                .filter(|t| (from_s..to_s).contains(t))
                .collect();
            let intervals: Vec<f64> = times.windows(2).map(|w| w[1] - w[0]).collect();
            let med = median(intervals);
            let want_s = 1.0 / rate_hz;
            let count = times.len() as f64;
            let want_n = rate_hz * (to_s - from_s);
            eprintln!(
                "DVL {dvl_hz:>4} Hz: {name:<32} {count:>4} in {:.0} s (expected {want_n:.0}), median interval {:.1} ms (expected {:.1} ms)",
                to_s - from_s,
                med * 1e3,
                want_s * 1e3
            );
            assert!(
                (med - want_s).abs() <= 0.05 * want_s,
                "DVL {dvl_hz} Hz: {name} median interval {med} s, expected {want_s} s"
            );
            assert!(
                (count - want_n).abs() <= 0.05 * want_n,
                "DVL {dvl_hz} Hz: {name} {count} sent, expected {want_n}"
            );
        }
        // Propagated to the send time: no lag of the DVL period (at 3 Hz
        // the latest solution is up to 0.33 s × 1.5 m/s = 0.5 m behind).
        eprintln!("DVL {dvl_hz:>4} Hz: GPS_INPUT at most {worst_gps_m:.3} m from the truth at its send time");
        assert!(
            worst_gps_m < 0.1,
            "DVL {dvl_hz} Hz: GPS_INPUT {worst_gps_m} m from the truth at its send time"
        );
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn reckon_run_sends_at_the_configured_rates_with_an_8_hz_dvl() {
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
[dvl]
path = "{dvl}"
protocol = "wl-serial"
[heading]
path = "{hdg}"
protocol = "nmea"
[outputs.gps_input]
enabled = true
gps_id = 1
rate_hz = 5.0
[outputs.odometry]
enabled = true
flavour = "ardupilot"
rate_hz = 10.0
[recorder]
enabled = false
"#,
        )
        .start()
        .await;
    let (dvl, hdg) = rig.take_ptys();
    let (sim, t0) = (&rig.sim, rig.t0);
    let mut reckon = rig.reckon();
    let stop = Arc::new(AtomicBool::new(false));
    let writer = MISSION.spawn_sensors(t0, dvl, hdg, stop.clone());
    // 20 s of outputs after the first GPS_INPUT.
    let first = sim
        .wait_for(Duration::from_secs(40), |rx| {
            rx.iter().any(|r| r.msg_id() == 232)
        })
        .await
        .unwrap_or_else(|rx| panic!("no GPS_INPUT ({} frames):\n{}", rx.len(), reckon.log_text()));
    let t_first = first.iter().find(|r| r.msg_id() == 232).unwrap().time_s;
    let (from_s, to_s) = (t_first + 1.0, t_first + 21.0);
    let rx = sim
        .wait_for(Duration::from_secs(40), |rx| {
            rx.last().is_some_and(|r| r.time_s > to_s + 0.5)
        })
        .await
        .unwrap_or_else(|rx| panic!("autopilot silent ({} frames)", rx.len()));
    stop.store(true, Ordering::Relaxed);
    let (status, log) = reckon.stop();
    let _devices = writer.join().unwrap();
    assert!(status.success(), "{log}");
    for (name, rate_hz, times) in [
        (
            "GPS_INPUT",
            5.0,
            typed(&rx, |m| matches!(m, MavMessage::GPS_INPUT(_)).then_some(())),
        ),
        (
            "ODOMETRY",
            10.0,
            typed(&rx, |m| matches!(m, MavMessage::ODOMETRY(_)).then_some(())),
        ),
    ] {
        let t: Vec<f64> = times
            .iter()
            .map(|(t, _)| *t)
            .filter(|t| (from_s..to_s).contains(t))
            .collect();
        let med = median(t.windows(2).map(|w| w[1] - w[0]).collect());
        let (want_s, want_n) = (1.0 / rate_hz, rate_hz * (to_s - from_s));
        eprintln!(
            "reckon run, DVL 8 Hz: {name} {} in 20 s (expected {want_n:.0}), median interval {:.1} ms (expected {:.1} ms)",
            t.len(),
            med * 1e3,
            want_s * 1e3
        );
        assert!(
            (med - want_s).abs() <= 0.05 * want_s,
            "{name}: median interval {med} s, expected {want_s} s\n{log}"
        );
        assert!(
            (t.len() as f64 - want_n).abs() <= 0.05 * want_n,
            "{name}: {} in 20 s, expected {want_n}\n{log}",
            t.len()
        );
    }
}
