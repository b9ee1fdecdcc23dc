//! Body-frame outputs as the autopilots read them (issue 23.4), by Monte
//! Carlo: `reckon sim --monte-carlo N --body-frame`. Each seed runs the
//! scenario's calibrated navigator through reckon's outputs
//! (VISION_POSITION_DELTA, PX4 ODOMETRY) and reads every message as the
//! autopilot does, with the *true* attitude as the autopilot's own:
//!
//! * **frames** — ArduPilot's EKF3 takes VPD's delta as a body-frame
//!   displacement and PX4's EKF2 an ODOMETRY BODY_FRD velocity as a
//!   body-frame velocity; both rotate it by their attitude
//!   ([`crate::sim::px4_ev::Px4Ev::velocity_ned_m_s`]). *Before* is what
//!   reckon sent until the fix: the levelled (heading-frame) velocity
//!   under the same label; *after* is what the outputs send now. Figures:
//!   RMS of the NED velocity error while submerged (vertical and
//!   horizontal), and the scored dive dead-reckoned from VPD alone as
//!   EKF3 would integrate it (error at its end);
//! * **the PX4 surface handover** — at the surface before the first
//!   identification, while the vehicle's GPS is good, the same ODOMETRY
//!   with `handover = "off"` (*before*: the velocity, biased by the
//!   unidentified k/β) and `"yield"` (*after*: unknown) go into EKF2's
//!   position/velocity filter beside the GPS fixes
//!   ([`crate::sim::px4_ev::PosVelFilter`]); the figure is the filter's
//!   median horizontal position error there.

use crate::geo::Ellipsoid;
use crate::link::config::{
    GpsHandover, OdometryConfig, OdometryFlavour, OutputsConfig, VisionDeltaConfig,
};
use crate::link::dialect::apm::{MavMessage, ODOMETRY_DATA};
use crate::link::dialect::AnyMessage;
use crate::link::outbound::{AutopilotContext, Outputs};
use crate::nav::level::{frd_to_ned, Attitude};
use crate::nav::{NavEvent, NavSolution, Navigator};
use crate::sample::Input;
use crate::sim::decode::PortDecoder;
use crate::sim::px4_ev::{PosVelFilter, Px4Ev, GPS_P_NOISE_M};
use crate::sim::run::{dives, heading_model, truth_at, RunError};
use crate::sim::simulator::{Output, Port, Simulator};
use crate::sim::{Scenario, TruthState};

/// What was sent at one solution.
#[derive(Debug, Clone)]
struct Sent {
    time_us: u64,
    /// VPD: the body-frame velocity (delta / dt) and dt (s).
    vpd: Option<([f64; 3], f64)>,
    /// ODOMETRY (handover yield).
    odo: Option<ODOMETRY_DATA>,
    /// ODOMETRY with `handover = "off"`.
    odo_off: Option<ODOMETRY_DATA>,
    /// What reckon sent before the fix: the heading-frame velocity.
    levelled: [f64; 3],
    valid: bool,
}

/// One seed's record.
struct Record {
    truth: Vec<TruthState>,
    sent: Vec<Sent>,
    /// The GPS fixes: (time, lat, lon, h_acc).
    gps: Vec<(u64, f64, f64, f64)>,
    /// Time of the first identification (at least one baseline).
    identified_us: Option<u64>,
}

/// The figures of a comparison, before and after.
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize)]
pub struct BeforeAfter {
    pub before: f64,
    pub after: f64,
}

/// The comparison over the runs.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct BodyFrameStats {
    pub runs: usize,
    /// RMS of the vertical NED velocity error, submerged (m/s): VPD as
    /// EKF3 reads it, ODOMETRY as EKF2 reads it.
    pub vpd_vertical_rms_m_s: BeforeAfter,
    pub odometry_vertical_rms_m_s: BeforeAfter,
    /// RMS of the horizontal NED velocity error, submerged (m/s).
    pub vpd_horizontal_rms_m_s: BeforeAfter,
    pub odometry_horizontal_rms_m_s: BeforeAfter,
    /// The scored dive dead-reckoned from VPD as EKF3 integrates it,
    /// against the truth integrated over the same intervals: median over
    /// the runs of the error at its end (m).
    pub dive_end_vertical_m: BeforeAfter,
    pub dive_end_horizontal_m: BeforeAfter,
    /// At the surface before the first identification with the GPS good:
    /// EKF2's position error, median over all points of all runs (m),
    /// before = the velocity sent, after = stepped aside.
    pub surface_ekf_error_m: BeforeAfter,
    /// ODOMETRY carrying a velocity in that window (count over the runs).
    pub surface_velocity_messages: BeforeAfter,
}

fn outputs(handover: GpsHandover) -> Outputs {
    Outputs::new(OutputsConfig {
        vision_position_delta: VisionDeltaConfig {
            enabled: true,
            ..Default::default()
        },
        odometry: OdometryConfig {
            enabled: true,
            flavour: OdometryFlavour::Px4,
            rate_hz: 10.0,
            handover,
        },
        ..Default::default()
    })
}

/// VPD's body velocity and dt, and the ODOMETRY, of one solution's messages.
fn velocity_of(msgs: &[AnyMessage]) -> (Option<([f64; 3], f64)>, Option<ODOMETRY_DATA>) {
    let (mut vpd, mut odo) = (None, None);
    for m in msgs {
        match m {
            AnyMessage::Apm(MavMessage::VISION_POSITION_DELTA(d)) => {
                let dt_s = d.time_delta_usec as f64 * 1e-6;
                vpd = Some((d.position_delta.map(|x| x as f64 / dt_s), dt_s));
            }
            AnyMessage::Apm(MavMessage::ODOMETRY(o)) => odo = Some(o.clone()),
            _ => {}
        }
    }
    (vpd, odo)
}

/// Run one seed, recording what was sent.
fn record(scenario: &Scenario, seed: u64) -> Result<Record, RunError> {
    let mut cfg = scenario.nav.clone();
    cfg.calibration.enabled = true;
    cfg.calibration.heading_model = Some(heading_model(scenario));
    let mut nav = Navigator::new(cfg)?;
    let mut sim = Simulator::new(scenario, seed)?;
    sim.record_truth();
    let mut decoders =
        [Port::Dvl, Port::Heading, Port::Gnss].map(|p| PortDecoder::new(scenario, p));
    let (mut yield_out, mut off_out) = (outputs(GpsHandover::Yield), outputs(GpsHandover::Off));
    let ap = AutopilotContext::default();
    let mut rec = Record {
        truth: Vec::new(),
        sent: Vec::new(),
        gps: Vec::new(),
        identified_us: None,
    };
    let mut inputs: Vec<Input> = Vec::new();
    let mut t_us = 0u64;
    while !sim.is_finished() {
        t_us += 10_000_000;
        for e in sim.step_until(t_us).emissions {
            match e.output {
                Output::Serial { port, bytes } => {
                    if let Some(d) = decoders.iter_mut().find(|d| d.port() == port) {
                        inputs.extend(d.push(&bytes, e.time_us));
                    }
                }
                Output::Autopilot(i) => inputs.push(i),
            }
            for input in inputs.drain(..) {
                if let Input::Gps(g) = &input {
                    // On a PX4 vehicle the GPS is the autopilot's own.
                    yield_out.on_vehicle_gps(g);
                    off_out.on_vehicle_gps(g);
                    rec.gps
                        .push((g.time_us, g.lat_deg, g.lon_deg, g.h_acc_m.unwrap_or(2.0)));
                }
                for event in nav.push(&input) {
                    let cal = nav.calibration();
                    if cal.baselines > 0 && rec.identified_us.is_none() {
                        rec.identified_us = Some(input.time_us());
                    }
                    yield_out.set_calibration(&cal);
                    off_out.set_calibration(&cal);
                    if let NavEvent::Solution(s) = event {
                        rec.sent.push(sent(&s, &mut yield_out, &mut off_out, &ap));
                    }
                }
            }
        }
    }
    rec.truth = sim.truth_history().to_vec();
    Ok(rec)
}

fn sent(
    s: &NavSolution,
    yield_out: &mut Outputs,
    off_out: &mut Outputs,
    ap: &AutopilotContext,
) -> Sent {
    let (vpd, odo) = velocity_of(&yield_out.on_solution(s, ap));
    let (_, odo_off) = velocity_of(&off_out.on_solution(s, ap));
    Sent {
        time_us: s.time_us,
        vpd,
        odo,
        odo_off,
        levelled: s.velocity_frd_m_s,
        valid: s.velocity_valid,
    }
}

/// Sum of squares and count.
#[derive(Debug, Clone, Copy, Default)]
struct Rms {
    sum: f64,
    n: usize,
}

impl Rms {
    fn add(&mut self, e: f64) {
        self.sum += e * e;
        self.n += 1;
    }
    fn value(&self) -> f64 {
        (self.sum / self.n.max(1) as f64).sqrt()
    }
}

/// The NED velocity EKF3 makes of a VPD body velocity: its own (the
/// true) attitude applied (FuseBodyVel: `prevTnb · v_state`).
fn as_ardupilot(v_body: [f64; 3], t: &TruthState) -> [f64; 3] {
    frd_to_ned(
        v_body,
        Attitude::from_degrees(t.roll_deg, t.pitch_deg),
        t.heading_deg.to_radians(),
    )
}

/// The NED velocity and variance EKF2 takes from an ODOMETRY with its own
/// (the true) attitude ([`Px4Ev::velocity_ned_m_s`]); with `v_body`, the
/// same message carrying that velocity instead (what reckon sent before).
fn as_px4(o: &ODOMETRY_DATA, v_body: Option<[f64; 3]>, t: &TruthState) -> Option<([f64; 3], f64)> {
    let mut ev = Px4Ev::new();
    ev.set_attitude_deg(t.roll_deg, t.pitch_deg, t.heading_deg);
    let mut o = o.clone();
    if let Some([x, y, z]) = v_body {
        (o.vx, o.vy, o.vz) = (x as f32, y as f32, z as f32);
    }
    ev.velocity_ned_m_s(&o)
}

/// One seed's velocity error accumulators: [vpd before, vpd after, odo
/// before, odo after] × (vertical, horizontal).
#[derive(Debug, Clone, Copy, Default)]
struct FrameTally {
    vertical: [Rms; 4],
    horizontal: [Rms; 4],
    dive_end_vertical_m: [f64; 2],
    dive_end_horizontal_m: [f64; 2],
}

fn frame_tally(r: &Record, scenario: &Scenario) -> FrameTally {
    let mut t = FrameTally::default();
    let surface = scenario.scoring.surface_depth_m;
    let ds = dives(&r.truth, surface);
    let scored = ds
        .last()
        .map(|&(a, b)| (r.truth[a].time_us, r.truth[b].time_us));
    // VPD integrated as EKF3 would, and the truth over the same intervals
    // (lost bottom lock sends nothing: the frame is what is measured).
    let mut dr = [[0.0f64; 3]; 3];
    for s in r.sent.iter().filter(|s| s.valid) {
        let tr = truth_at(&r.truth, s.time_us);
        if tr.depth_m <= surface {
            continue;
        }
        let truth_v = tr.velocity_ned_m_s;
        let mut add = |i: usize, v: [f64; 3]| {
            t.vertical[i].add(v[2] - truth_v[2]);
            t.horizontal[i].add((v[0] - truth_v[0]).hypot(v[1] - truth_v[1]));
        };
        if let Some((v, dt_s)) = s.vpd {
            let read = [as_ardupilot(s.levelled, &tr), as_ardupilot(v, &tr)];
            add(0, read[0]);
            add(1, read[1]);
            if scored.is_some_and(|(a, b)| (a..b).contains(&s.time_us)) {
                for (k, n) in read.into_iter().chain([truth_v]).enumerate() {
                    for (d, x) in dr[k].iter_mut().zip(n) {
                        *d += x * dt_s;
                    }
                }
            }
        }
        if let Some(o) = &s.odo {
            let before = as_px4(o, Some(s.levelled), &tr);
            if let (Some((b, _)), Some((a, var))) = (before, as_px4(o, None, &tr)) {
                if var < 1.0 {
                    add(2, b);
                    add(3, a);
                }
            }
        }
    }
    if scored.is_some() {
        let [n, e, d] = dr[2];
        for (k, p) in dr.iter().take(2).enumerate() {
            t.dive_end_vertical_m[k] = (p[2] - d).abs();
            t.dive_end_horizontal_m[k] = (p[0] - n).hypot(p[1] - e);
        }
    }
    t
}

/// EKF2's position error at the surface before the first identification
/// with the velocity sent (`before`) and stepped aside (`after`): every
/// GPS fix and ODOMETRY of that window, in time order, into two
/// [`PosVelFilter`] pairs (north, east). Returns the errors at each fix
/// after the first 20 s of the window, and the velocity-bearing ODOMETRY.
fn surface_tally(r: &Record, scenario: &Scenario) -> ([Vec<f64>; 2], [usize; 2]) {
    let surface = scenario.scoring.surface_depth_m;
    let end_us = r.identified_us.unwrap_or(u64::MAX);
    let ell = Ellipsoid::WGS84;
    let mut filters = [[PosVelFilter::default(); 2]; 2];
    let mut errors = [Vec::new(), Vec::new()];
    let mut counts = [0usize; 2];
    let (mut gi, mut si) = (0usize, 0usize);
    let mut last_us: Option<u64> = None;
    let start_us = r.gps.first().map(|g| g.0).unwrap_or(0);
    loop {
        let tg = r.gps.get(gi).map(|g| g.0).unwrap_or(u64::MAX);
        let ts = r.sent.get(si).map(|s| s.time_us).unwrap_or(u64::MAX);
        let now = tg.min(ts);
        if now == u64::MAX || now >= end_us {
            break;
        }
        let tr = truth_at(&r.truth, now);
        let dt_s = last_us
            .map(|l| now.saturating_sub(l) as f64 * 1e-6)
            .unwrap_or(0.0);
        last_us = Some(now);
        for f in filters.iter_mut().flatten() {
            f.predict(dt_s);
        }
        if tg <= ts {
            let (_, lat, lon, h_acc) = r.gps[gi];
            gi += 1;
            if tr.depth_m > surface {
                continue;
            }
            let p = crate::geo::GeoPoint::from_degrees(lat, lon);
            let Ok((n, e)) = ell.local_ne_m(tr.position(), p) else {
                continue;
            };
            let var = h_acc.max(GPS_P_NOISE_M).powi(2);
            for (k, pair) in filters.iter_mut().enumerate() {
                pair[0].fuse(0, n, var);
                pair[1].fuse(0, e, var);
                if now >= start_us + 20_000_000 {
                    errors[k].push(pair[0].error[0].hypot(pair[1].error[0]));
                }
            }
        } else {
            let s = &r.sent[si];
            si += 1;
            for (k, odo) in [&s.odo_off, &s.odo].into_iter().enumerate() {
                let Some((vn, var)) = odo.as_ref().and_then(|o| as_px4(o, None, &tr)) else {
                    continue;
                };
                let var = var.max(crate::sim::px4_ev::EVV_NOISE_M_S.powi(2));
                counts[k] += (var < 1.0) as usize;
                filters[k][0].fuse(1, vn[0] - tr.velocity_ned_m_s[0], var);
                filters[k][1].fuse(1, vn[1] - tr.velocity_ned_m_s[1], var);
            }
        }
    }
    (errors, counts)
}

fn median(v: &mut [f64]) -> f64 {
    v.sort_by(f64::total_cmp);
    v.get(v.len() / 2).copied().unwrap_or(f64::NAN)
}

/// Run `runs` seeds from `first_seed` (in parallel, summed in seed order).
pub fn compare(
    scenario: &Scenario,
    first_seed: u64,
    runs: usize,
) -> Result<BodyFrameStats, RunError> {
    let per_seed = super::monte_carlo::in_parallel(first_seed, runs, &|_| {}, |seed| {
        record(scenario, seed).map(|r| (frame_tally(&r, scenario), surface_tally(&r, scenario)))
    });
    let mut vertical = [Rms::default(); 4];
    let mut horizontal = [Rms::default(); 4];
    let mut dive_v = [Vec::new(), Vec::new()];
    let mut dive_h = [Vec::new(), Vec::new()];
    let mut surf = [Vec::new(), Vec::new()];
    let mut counts = [0usize; 2];
    for r in per_seed {
        let (f, (e, c)) = r?;
        for i in 0..4 {
            vertical[i].sum += f.vertical[i].sum;
            vertical[i].n += f.vertical[i].n;
            horizontal[i].sum += f.horizontal[i].sum;
            horizontal[i].n += f.horizontal[i].n;
        }
        for k in 0..2 {
            dive_v[k].push(f.dive_end_vertical_m[k]);
            dive_h[k].push(f.dive_end_horizontal_m[k]);
            surf[k].extend(e[k].iter().copied());
            counts[k] += c[k];
        }
    }
    let ba = |a: f64, b: f64| BeforeAfter {
        before: a,
        after: b,
    };
    let [mut v0, mut v1] = dive_v;
    let [mut h0, mut h1] = dive_h;
    let [mut s0, mut s1] = surf;
    Ok(BodyFrameStats {
        runs,
        vpd_vertical_rms_m_s: ba(vertical[0].value(), vertical[1].value()),
        odometry_vertical_rms_m_s: ba(vertical[2].value(), vertical[3].value()),
        vpd_horizontal_rms_m_s: ba(horizontal[0].value(), horizontal[1].value()),
        odometry_horizontal_rms_m_s: ba(horizontal[2].value(), horizontal[3].value()),
        dive_end_vertical_m: ba(median(&mut v0), median(&mut v1)),
        dive_end_horizontal_m: ba(median(&mut h0), median(&mut h1)),
        surface_ekf_error_m: ba(median(&mut s0), median(&mut s1)),
        surface_velocity_messages: ba(counts[0] as f64, counts[1] as f64),
    })
}

/// The comparison as a Markdown table, with after/before ratios.
pub fn table(s: &BodyFrameStats) -> String {
    let rows = [
        ("VPD as EKF3 reads it: vertical velocity error, RMS submerged (m/s)", s.vpd_vertical_rms_m_s),
        ("VPD as EKF3 reads it: horizontal velocity error, RMS submerged (m/s)", s.vpd_horizontal_rms_m_s),
        ("ODOMETRY as EKF2 reads it: vertical velocity error, RMS submerged (m/s)", s.odometry_vertical_rms_m_s),
        ("ODOMETRY as EKF2 reads it: horizontal velocity error, RMS submerged (m/s)", s.odometry_horizontal_rms_m_s),
        ("scored dive from VPD alone, EKF3's integration: vertical error at the end, median (m)", s.dive_end_vertical_m),
        ("scored dive from VPD alone, EKF3's integration: horizontal error at the end, median (m)", s.dive_end_horizontal_m),
        ("surface, GPS good, k/β unknown: EKF2 position error, median (m)", s.surface_ekf_error_m),
        ("surface, GPS good, k/β unknown: ODOMETRY with a velocity (count)", s.surface_velocity_messages),
    ];
    let mut t = format!(
        "| figure ({} runs) | before | after | after / before |\n|---|---|---|---|\n",
        s.runs
    );
    for (label, v) in rows {
        t += &format!(
            "| {label} | {:.4} | {:.4} | {:.3} |\n",
            v.before,
            v.after,
            v.after / v.before
        );
    }
    t
}
