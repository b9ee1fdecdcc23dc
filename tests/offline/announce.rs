//! Events, not samples (issue 24): the live run's `Bridge` driven through
//! the `lake` sensor model (its real wire bytes through the real parsers,
//! the outputs' own clock ticked as `reckon run` ticks it), then what the
//! ground station would have been sent is read back: STATUSTEXT reassembled
//! as a GCS does, GPS_INPUT's fix type.
//!
//! * 10 submerged minutes with 1 % of the pings dropped: at most one text a
//!   minute, every text counted, every dropout counted as a short episode,
//!   and no GPS_INPUT fix type changed by a dropped ping.
//! * A 10 s loss of bottom lock: exactly two texts, carrying its duration
//!   and the distance coasted.
//! * The dropout statistics of the `lake` model behind the default
//!   `[outputs.announce] short_gap_s` (docs/link.md "Episodes").

use reckon::app::bridge::{Action, Bridge, BridgeConfig};
use reckon::link::dialect::apm::{self, MavMessage};
use reckon::link::dialect::AnyMessage;
use reckon::link::outbound::StatustextJoiner;
use reckon::link::protocol::{ProtocolEvent, Vehicle};
use reckon::link::task::LinkEvent;
use reckon::nav::{NavEvent, SurfaceState};
use reckon::sample::Input;
use reckon::sensors::Decoded;
use reckon::sim::decode::PortDecoder;
use reckon::sim::{Output, Port, Scenario, Simulator};

/// What the ground station and the autopilot were sent, and what the DVL did.
#[derive(Default)]
struct Seen {
    /// Whole texts (chunks joined) with the time they were sent (µs).
    texts: Vec<(u64, String)>,
    /// GPS_INPUT: (time, fix type, horiz_accuracy, velocity ignored).
    gps_input: Vec<(u64, u8, f32, bool)>,
    /// Every DVL sample fed: (receive time, valid).
    dvl: Vec<(u64, bool)>,
    /// When the vehicle was first submerged (µs).
    submerged_us: Option<u64>,
    stats: reckon::app::bridge::BridgeStats,
}

fn fix_u8(f: apm::GpsFixType) -> u8 {
    f as u8
}

/// Run `scenario` (seed `seed`) through a `Bridge` until simulated time
/// `until_us`, GPS_INPUT on (5 Hz, GPS2), the vehicle found at start.
fn drive(scenario: &Scenario, seed: u64, until_us: u64) -> Seen {
    let mut cfg = BridgeConfig {
        nav: scenario.nav.clone(),
        ..Default::default()
    };
    cfg.nav.calibration.enabled = true;
    cfg.outputs.gps_input.enabled = true;
    cfg.outputs.gps_input.gps_id = 1;
    let mut bridge = Bridge::new(&cfg, None).unwrap();
    bridge.keep_events(true);
    let mut sim = Simulator::new(scenario, seed).unwrap();
    let mut decoders = [Port::Dvl, Port::Heading].map(|p| PortDecoder::new(scenario, p));
    let mut seen = Seen::default();
    let mut joiner = StatustextJoiner::default();
    let mut out = Vec::new();
    let mut inputs = Vec::new();
    let mut next_status_us = 1_000_000;
    let mut take = |t: u64, out: &mut Vec<Action>, seen: &mut Seen| {
        for a in out.drain(..) {
            match a {
                Action::Send(AnyMessage::Apm(MavMessage::STATUSTEXT(s))) => {
                    if let Some(text) = joiner.push(&s) {
                        seen.texts.push((t, text));
                    }
                }
                Action::Send(AnyMessage::Apm(MavMessage::GPS_INPUT(g))) => {
                    let vel_ignored = g
                        .ignore_flags
                        .contains(apm::GpsInputIgnoreFlags::GPS_INPUT_IGNORE_FLAG_VEL_HORIZ);
                    seen.gps_input
                        .push((t, fix_u8(g.fix_type), g.horiz_accuracy, vel_ignored));
                }
                _ => {}
            }
        }
    };
    bridge.on_link(
        LinkEvent::Protocol {
            time_us: 0,
            event: ProtocolEvent::VehicleFound(Vehicle {
                system_id: 1,
                component_id: 1,
                autopilot: apm::MavAutopilot::MAV_AUTOPILOT_ARDUPILOTMEGA,
            }),
        },
        &mut out,
    );
    take(0, &mut out, &mut seen);
    let mut t_step = 0;
    while t_step < until_us && !sim.is_finished() {
        t_step += 1_000_000;
        for e in sim.step_until(t_step).emissions {
            let t = e.time_us;
            while let Some(due) = bridge.next_output_due_us().filter(|d| *d <= t) {
                bridge.on_output_tick(due, &mut out);
                take(due, &mut out, &mut seen);
            }
            if t >= next_status_us {
                bridge.on_status_tick(&mut out);
                next_status_us += 1_000_000;
            }
            match e.output {
                Output::Serial { port, bytes } => {
                    if let Some(d) = decoders.iter_mut().find(|d| d.port() == port) {
                        d.push_into(&bytes, t, &mut inputs);
                    }
                }
                Output::Autopilot(i) => inputs.push(i),
            }
            for i in inputs.drain(..) {
                match i {
                    Input::Dvl(s) => {
                        seen.dvl.push((s.time_us, s.valid));
                        bridge.on_sensor(Decoded::Dvl(s), &mut out);
                    }
                    Input::Heading(s) => bridge.on_sensor(Decoded::Heading(s), &mut out),
                    other => bridge.push(&other, &mut out),
                }
            }
            take(t, &mut out, &mut seen);
            for ev in bridge.drain_events() {
                if let NavEvent::SurfaceState {
                    time_us,
                    state: SurfaceState::Submerged,
                } = ev
                {
                    seen.submerged_us.get_or_insert(time_us);
                }
            }
        }
    }
    seen.stats = bridge.stats;
    seen
}

/// The lake scenario with its single dropped pings only (no bursts).
fn lake_pings_only() -> Scenario {
    let mut s = Scenario::load("lake").unwrap();
    assert_eq!(
        s.dvl.ping_dropout_probability, 0.01,
        "the lake model drops 1 %"
    );
    s.dvl.burst_rate_per_hour = 0.0;
    s
}

/// Runs of invalid DVL samples after the first valid one: (first invalid
/// receive time, first valid again receive time).
fn dropout_runs(dvl: &[(u64, bool)]) -> Vec<(u64, u64)> {
    let mut runs = Vec::new();
    let mut started = false;
    let mut open: Option<u64> = None;
    for &(t, valid) in dvl {
        match (valid, open) {
            (true, Some(t0)) => {
                runs.push((t0, t));
                open = None;
            }
            (false, None) if started => open = Some(t),
            _ => {}
        }
        started |= valid;
    }
    runs
}

/// The fix type GPS_INPUT gives by σ alone (`fix3_max_sigma_m` 5 m,
/// `fix2_max_sigma_m` 25 m, the defaults).
fn fix_by_sigma(sigma_m: f32) -> u8 {
    if sigma_m <= 5.0 {
        3
    } else if sigma_m <= 25.0 {
        2
    } else {
        0
    }
}

#[test]
fn ten_submerged_minutes_of_dropped_pings_make_no_text_and_no_fix_change() {
    // Given: the lake model, 1 % of the pings dropped, through the first dive.
    let s = lake_pings_only();
    let seen = drive(&s, 1, 1_000_000_000);
    let dive_us = seen.submerged_us.expect("the vehicle dived");
    let window = dive_us..dive_us + 600_000_000;
    let end_us = seen.dvl.last().unwrap().0;
    assert!(
        end_us > window.end,
        "the run ends at {end_us} µs, before 10 submerged minutes"
    );
    // The DVL did drop pings in those 10 minutes (about 48 at 8 Hz).
    let runs = dropout_runs(&seen.dvl);
    let in_window = runs.iter().filter(|(t, _)| window.contains(t)).count();
    assert!(in_window >= 25, "{in_window} dropouts in the window");

    // Then: at most one text a minute on average (in practice: "submerged").
    let texts: Vec<&(u64, String)> = seen
        .texts
        .iter()
        .filter(|(t, _)| window.contains(t))
        .collect();
    eprintln!(
        "10 submerged minutes: {in_window} dropouts, {} texts ({:.1} a minute): {texts:?}",
        texts.len(),
        texts.len() as f64 / 10.0
    );
    assert!(
        texts.len() <= 10,
        "{} texts in 10 min: {texts:?}",
        texts.len()
    );
    assert!(
        !texts.iter().any(|(_, t)| t.contains("DVL")),
        "a dropped ping was announced: {texts:?}"
    );
    // Every text counted, none held back; every dropout one short episode.
    let a = seen.stats.announce;
    assert_eq!(a.statustext_sent as usize, seen.texts.len());
    assert_eq!(a.statustext_held_back, 0);
    assert_eq!(a.episodes.bottom_lock.not_announced as usize, runs.len());
    assert_eq!(a.episodes.bottom_lock.announced, 0);

    // GPS_INPUT during the dropouts: velocity ignored (none made up) but
    // the fix type σ's, never lowered by the dropped ping.
    let submerged: Vec<_> = seen
        .gps_input
        .iter()
        .filter(|(t, ..)| window.contains(t))
        .collect();
    assert!(submerged.len() > 2900, "{} GPS_INPUT", submerged.len());
    let in_dropout = submerged.iter().filter(|g| g.3).count();
    eprintln!(
        "{} GPS_INPUT, {in_dropout} of them during a dropout",
        submerged.len()
    );
    assert!(in_dropout >= 10, "{in_dropout} GPS_INPUT during a dropout");
    for (t, fix, sigma, _) in &submerged {
        assert_eq!(
            *fix,
            fix_by_sigma(*sigma),
            "t={t}: fix {fix} with σ {sigma}"
        );
    }
    for w in submerged.windows(2) {
        let (a, b) = (w[0], w[1]);
        if a.1 != b.1 {
            assert_ne!(
                fix_by_sigma(a.2),
                fix_by_sigma(b.2),
                "fix type changed {}→{} at t={} without σ crossing a threshold",
                a.1,
                b.1,
                b.0
            );
        }
    }
}

#[test]
fn a_ten_second_loss_of_bottom_lock_is_two_texts_with_its_duration_and_distance() {
    // Given: the same lake dive with bottom lock lost for 10 s, 400 s in
    // (submerged, at cruise speed 1.5 m/s).
    let mut s = lake_pings_only();
    s.dvl.ping_dropout_probability = 0.0;
    s.dvl.dropout_windows_s = vec![[400.0, 410.0]];
    let seen = drive(&s, 1, 480_000_000);
    assert!(seen.submerged_us.is_some_and(|t| t < 380_000_000));
    // Then: exactly two texts from the loss on.
    let texts: Vec<&(u64, String)> = seen
        .texts
        .iter()
        .filter(|(t, _)| (399_000_000..470_000_000).contains(t))
        .collect();
    assert_eq!(texts.len(), 2, "{texts:?}");
    let (t_start, start) = texts[0];
    let (t_end, end) = texts[1];
    assert!(start.starts_with("reckon: DVL bottom lock lost"), "{start}");
    assert!(
        start.contains("coasting"),
        "the default policy coasts: {start}"
    );
    // The start goes when the loss reaches short_gap_s (2 s).
    let lost_for_s = (*t_start as f64 - 400e6) * 1e-6;
    assert!(
        (2.0..2.5).contains(&lost_for_s),
        "start after {lost_for_s} s"
    );
    assert!((*t_end as f64 * 1e-6 - 410.0).abs() < 0.5, "end at {t_end}");
    // The end carries what happened: ~10 s, ~15 m coasted at 1.5 m/s, σ added.
    let number_after = |text: &str, key: &str| -> f64 {
        let rest = &text[text
            .find(key)
            .unwrap_or_else(|| panic!("{key:?} in {text}"))
            + key.len()..];
        let n: String = rest
            .chars()
            .take_while(|c| c.is_ascii_digit() || *c == '.')
            .collect();
        n.parse()
            .unwrap_or_else(|_| panic!("no number after {key:?} in {text}"))
    };
    assert!(
        end.starts_with("reckon: DVL bottom lock back after"),
        "{end}"
    );
    let d_s = number_after(end, "after ");
    assert!((d_s - 10.0).abs() <= 0.2, "duration {d_s} in {end}");
    let coasted_m = number_after(end, "coasted ");
    assert!(
        (coasted_m - 15.0).abs() <= 1.5,
        "coasted {coasted_m} in {end}"
    );
    let sigma_m = number_after(end, "sigma +");
    assert!(sigma_m > 0.0, "{end}");
    assert!(end.is_ascii() && start.is_ascii());
    let a = seen.stats.announce;
    assert_eq!(a.episodes.bottom_lock.announced, 1);
    // GPS_INPUT: the fix type holds for the first 2 s, then degrades.
    let fix_at = |from_s: f64, to_s: f64| -> Vec<u8> {
        seen.gps_input
            .iter()
            .filter(|(t, ..)| (from_s * 1e6..to_s * 1e6).contains(&(*t as f64)))
            .map(|g| g.1)
            .collect()
    };
    let early = fix_at(400.1, 401.8);
    assert!(
        !early.is_empty() && early.iter().all(|f| *f == 3),
        "{early:?}"
    );
    let late = fix_at(402.5, 409.9);
    assert!(!late.is_empty() && late.iter().all(|f| *f <= 2), "{late:?}");
}

#[test]
fn the_lake_models_dropouts_are_far_shorter_or_far_longer_than_the_default_threshold() {
    // The figures behind `short_gap_s = 2` (docs/link.md "Episodes"):
    // three whole lake missions (seeds 1–3), single dropped pings and
    // bursts (1 an hour, 5–30 s) as the model has them.
    let s = Scenario::load("lake").unwrap();
    let (mut gaps_s, mut mission_s) = (Vec::new(), 0.0);
    for seed in 1..=3 {
        let mut sim = Simulator::new(&s, seed).unwrap();
        let mut dec = PortDecoder::new(&s, Port::Dvl);
        let mut inputs = Vec::new();
        for e in sim.run_to_end() {
            if let Output::Serial {
                port: Port::Dvl,
                bytes,
            } = e.output
            {
                dec.push_into(&bytes, e.time_us, &mut inputs);
            }
        }
        let dvl: Vec<(u64, bool)> = inputs
            .iter()
            .filter_map(|i| match i {
                Input::Dvl(d) => Some((d.time_us, d.valid)),
                _ => None,
            })
            .collect();
        mission_s += dvl.last().unwrap().0 as f64 * 1e-6;
        let runs = dropout_runs(&dvl);
        gaps_s.extend(runs.iter().map(|(a, b)| (b - a) as f64 * 1e-6));
    }
    let short: Vec<f64> = gaps_s.iter().copied().filter(|g| *g < 2.0).collect();
    let long: Vec<f64> = gaps_s.iter().copied().filter(|g| *g >= 2.0).collect();
    let longest_short = short.iter().copied().fold(0.0, f64::max);
    let shortest_long = long.iter().copied().fold(f64::INFINITY, f64::min);
    eprintln!(
        "lake, 3 missions, {mission_s:.0} s: {} dropouts, {} under 2 s (longest {longest_short:.3} s, {} of one ping), {} bursts (shortest {shortest_long:.1} s)",
        gaps_s.len(),
        short.len(),
        short.iter().filter(|g| **g < 0.2).count(),
        long.len()
    );
    // A dropped ping is a 0.125 s gap at 8 Hz; three in a row (1e-6) would
    // still be 0.375 s: every short gap is far below 2 s ...
    assert!(short.len() > 100, "{} short gaps", short.len());
    assert!(longest_short <= 0.4, "longest short gap {longest_short} s");
    // ... and a burst (5–30 s) far above it.
    assert!(long.iter().all(|g| (4.8..=30.5).contains(g)), "{long:?}");
}
