//! The simulator: truth plus sensor error models, stepped by the caller.
//!
//! [`Simulator::step_until`] advances simulated time and returns, in time
//! order, what the world emitted up to then: serial byte chunks per port
//! (DVL, heading, serial GNSS) exactly as the devices write them, and the
//! samples an autopilot would forward over MAVLink (GPS, depth, UTC).
//! It never reads a clock; the same scenario and seed give the same bytes.

mod sensors;

use super::scenario::{Scenario, ScenarioError};
use super::truth::{interpolate, Truth, TruthState};
use crate::geo::GeoPoint;
use crate::sample::{GpsSample, Input};
use geographiclib_rs::Geodesic;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use sensors::{exp_time_s, gauss, period_us, DepthModel, DvlModel, GpsModel, HeadingModel};
use serde::{Deserialize, Serialize};

/// A simulated serial port.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Port {
    /// The DVL (`wrz` or PD6).
    Dvl,
    /// The heading sensor (`$HEHDT` / `$HETHS`).
    Heading,
    /// A serial NMEA GNSS (`$GNGGA`), only with `gps.output = "nmea"`.
    Gnss,
}

/// What the world emitted.
#[derive(Debug, Clone, PartialEq)]
pub enum Output {
    /// Bytes written by a device on a serial port.
    Serial { port: Port, bytes: Vec<u8> },
    /// A sample the autopilot forwards (GPS, depth, UTC): in a loopback run
    /// these become MAVLink messages.
    Autopilot(Input),
}

/// One emission with the simulated time at which it leaves the device (µs).
#[derive(Debug, Clone, PartialEq)]
pub struct Emission {
    pub time_us: u64,
    pub output: Output,
}

/// The result of one [`Simulator::step_until`].
#[derive(Debug, Clone, PartialEq)]
pub struct Step {
    /// Everything emitted in (previous time, time], in time order.
    pub emissions: Vec<Emission>,
    /// The truth at the requested time.
    pub truth: TruthState,
    /// True when the vehicle's GPS antenna is out of the water.
    pub at_surface: bool,
    /// The latest GPS fix while it is current (None submerged / no fix).
    pub gps_fix: Option<GpsSample>,
    /// UTC at the requested time (µs since the Unix epoch).
    pub unix_time_us: u64,
}

impl Step {
    /// The bytes due on `port` in this step, concatenated in time order
    /// (what a loopback driver writes to that port's pseudo-terminal).
    pub fn bytes_for(&self, port: Port) -> Vec<u8> {
        let mut out = Vec::new();
        for e in &self.emissions {
            if let Output::Serial { port: p, bytes } = &e.output {
                if *p == port {
                    out.extend_from_slice(bytes);
                }
            }
        }
        out
    }

    /// The state for the simulated autopilot ([`super::autopilot`]) at this
    /// step. With `gps_errors`, the position is the simulated GPS fix while
    /// there is one (so the autopilot's GPS carries the modelled errors),
    /// the truth otherwise. Roll and pitch are the truth's (`[attitude]`;
    /// 0 for a level vehicle), carried by the autopilot's ATTITUDE.
    pub fn autopilot_truth(&self, gps_errors: bool) -> super::autopilot::TruthState {
        let (lat_deg, lon_deg) = match self.gps_fix.filter(|_| gps_errors) {
            Some(f) => (f.lat_deg, f.lon_deg),
            None => (self.truth.lat_deg, self.truth.lon_deg),
        };
        super::autopilot::TruthState {
            lat_deg,
            lon_deg,
            depth_m: self.truth.depth_m,
            heading_deg: self.truth.heading_deg,
            roll_deg: self.truth.roll_deg,
            pitch_deg: self.truth.pitch_deg,
            unix_time_us: self.unix_time_us,
        }
    }

    /// The autopilot samples (GPS, depth, UTC) due in this step, in time order.
    pub fn autopilot_samples(&self) -> impl Iterator<Item = &Input> {
        self.emissions.iter().filter_map(|e| match &e.output {
            Output::Autopilot(i) => Some(i),
            _ => None,
        })
    }
}

/// Error-free values behind one DVL ping (for tests of the error model).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct DvlTruthRecord {
    pub time_us: u64,
    pub true_velocity_frd_m_s: [f64; 3],
    pub measured_velocity_frd_m_s: [f64; 3],
    pub valid: bool,
    pub outlier: bool,
}

/// Error-free value behind one heading report.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct HeadingTruthRecord {
    pub time_us: u64,
    pub true_heading_deg: f64,
    pub reported_heading_deg: f64,
}

/// A velocity over ground (NED) in the body frame of a level vehicle heading `heading_deg`.
pub fn frd_from_ned_level(heading_deg: f64, v_ned_m_s: [f64; 3]) -> [f64; 3] {
    let (s, c) = heading_deg.to_radians().sin_cos();
    let [vn, ve, vd] = v_ned_m_s;
    [vn * c + ve * s, -vn * s + ve * c, vd]
}

/// The simulated world.
pub struct Simulator {
    scenario: Scenario,
    seed: u64,
    truth: Truth,
    prev: TruthState,
    geod: Geodesic,
    unix_start_us: u64,
    dvl: DvlModel,
    heading: HeadingModel,
    gps: GpsModel,
    depth: DepthModel,
    pending: Vec<(u64, u64, Output)>,
    seq: u64,
    now_us: u64,
    history: Option<Vec<TruthState>>,
    dvl_records: Option<Vec<DvlTruthRecord>>,
    heading_records: Option<Vec<HeadingTruthRecord>>,
    /// The latest external truth ([`Simulator::step_external`]); when set,
    /// the scenario's mission is no longer flown and the DVL sees the
    /// external velocity over ground.
    external: Option<TruthState>,
}

impl Simulator {
    /// A simulator for `scenario` with `seed`. The scenario is validated
    /// (a scenario built in code may hold values a file would be refused for).
    pub fn new(scenario: &Scenario, seed: u64) -> Result<Simulator, ScenarioError> {
        scenario
            .validate()
            .map_err(|(key, reason)| ScenarioError::Invalid {
                source_name: scenario.name.clone(),
                key,
                reason,
            })?;
        Ok(Simulator::new_validated(scenario, seed))
    }

    fn new_validated(scenario: &Scenario, seed: u64) -> Simulator {
        let stream = |n: u64| {
            let mut r = ChaCha8Rng::seed_from_u64(seed);
            r.set_stream(n);
            r
        };
        let mut dvl_rng = stream(1);
        let next_burst_s = exp_time_s(&mut dvl_rng, scenario.dvl.burst_rate_per_hour);
        let mut gps_rng = stream(3);
        let g = &scenario.gps;
        let gm_ne_m = [
            g.sigma_m * gauss(&mut gps_rng),
            g.sigma_m * gauss(&mut gps_rng),
        ];
        let next_outage_s = exp_time_s(&mut gps_rng, g.outage_rate_per_hour);
        let mut heading_rng = stream(2);
        let errors = scenario.heading.errors();
        let _ = &mut heading_rng;
        let truth = Truth::new(scenario);
        let prev = *truth.state();
        let to_us = |s: f64| {
            if s.is_finite() {
                (s * 1e6) as u64
            } else {
                u64::MAX
            }
        };
        Simulator {
            seed,
            geod: Geodesic::wgs84(),
            unix_start_us: (scenario.start.unix_time_s * 1e6).round() as u64,
            dvl: DvlModel {
                rng: dvl_rng,
                next_us: 0,
                period_us: period_us(scenario.dvl.rate_hz),
                burst_until_us: 0,
                next_burst_us: to_us(next_burst_s),
                last_good_us: 0,
                last_emit_us: None,
            },
            heading: HeadingModel {
                rng: heading_rng,
                next_us: 3_000,
                period_us: period_us(scenario.heading.rate_hz),
                errors,
                random_walk_deg: 0.0,
            },
            gps: GpsModel {
                rng: gps_rng,
                next_us: 7_000,
                period_us: period_us(g.rate_hz),
                gm_ne_m,
                surfaced_since_us: None,
                outage_until_us: 0,
                next_outage_us: to_us(next_outage_s),
                multipath_until_us: 0,
                multipath_ne_m: [0.0; 2],
                last_fix: None,
            },
            depth: DepthModel {
                rng: stream(4),
                next_us: 11_000,
                period_us: period_us(scenario.depth.rate_hz),
                next_utc_us: 13_000,
                utc_period_us: period_us(scenario.depth.utc_rate_hz),
            },
            truth,
            prev,
            pending: Vec::new(),
            seq: 0,
            now_us: 0,
            history: None,
            dvl_records: None,
            heading_records: None,
            external: None,
            scenario: scenario.clone(),
        }
    }

    /// Keep every truth state (one per truth step) for scoring and plots.
    pub fn record_truth(&mut self) {
        if self.history.is_none() {
            self.history = Some(vec![*self.truth.state()]);
        }
    }

    /// Keep the error-free value behind every DVL ping and heading report.
    pub fn record_sensor_truth(&mut self) {
        self.dvl_records.get_or_insert_with(Vec::new);
        self.heading_records.get_or_insert_with(Vec::new);
    }

    pub fn truth_history(&self) -> &[TruthState] {
        self.history.as_deref().unwrap_or(&[])
    }
    /// The truth recorded so far, moved out (no copy); recording goes on
    /// from empty.
    pub fn take_truth_history(&mut self) -> Vec<TruthState> {
        self.history
            .as_mut()
            .map(std::mem::take)
            .unwrap_or_default()
    }
    pub fn dvl_records(&self) -> &[DvlTruthRecord] {
        self.dvl_records.as_deref().unwrap_or(&[])
    }
    pub fn heading_records(&self) -> &[HeadingTruthRecord] {
        self.heading_records.as_deref().unwrap_or(&[])
    }

    pub fn scenario(&self) -> &Scenario {
        &self.scenario
    }
    pub fn seed(&self) -> u64 {
        self.seed
    }
    /// Simulated time reached so far (µs).
    pub fn time_us(&self) -> u64 {
        self.now_us
    }
    /// Simulated UTC at simulated time `time_us` (Unix µs).
    pub fn unix_time_us(&self, time_us: u64) -> u64 {
        self.unix_start_us + time_us
    }
    /// True when the mission is over and every emission has been returned.
    pub fn is_finished(&self) -> bool {
        self.truth.state().finished
            && self.pending.is_empty()
            && self.now_us >= self.truth.state().time_us
    }

    /// The truth at the latest truth step.
    pub fn truth(&self) -> &TruthState {
        self.truth.state()
    }

    /// Run until the mission ends; returns every emission in time order.
    pub fn run_to_end(&mut self) -> Vec<Emission> {
        let mut out = Vec::new();
        while !self.is_finished() {
            let t = self.now_us + 10_000_000;
            out.extend(self.step_until(t).emissions);
        }
        out
    }

    /// Advance simulated time to `time_us` and return what was emitted since
    /// the previous call. Times earlier than the current time return nothing.
    pub fn step_until(&mut self, time_us: u64) -> Step {
        while self.truth.state().time_us < time_us
            && !(self.truth.state().finished && self.truth.state().time_us >= time_us)
        {
            if self.truth.state().finished {
                break;
            }
            self.prev = *self.truth.state();
            self.truth.step();
            let cur = *self.truth.state();
            if let Some(h) = self.history.as_mut() {
                h.push(cur);
            }
            self.sample_sensors(&cur);
        }
        // After the mission has finished the sensors fall silent.
        let end = time_us.max(self.now_us);
        let cur = *self.truth.state();
        let truth = if end <= cur.time_us {
            interpolate(&self.prev, &cur, end)
        } else {
            TruthState {
                time_us: end,
                ..cur
            }
        };
        self.drain_step(end, truth)
    }

    /// Drive the sensor models from an external truth instead of the
    /// scenario's mission (an ArduPilot SITL's SIM_STATE in `reckon sim
    /// --live --truth-from`): the DVL, heading, GPS and depth models sample
    /// the straight line between the previous external state and `state`
    /// (time in simulated µs, increasing), with the same k, β, noise,
    /// dropouts, outliers, latency and heading class as in a scenario run.
    /// The DVL sees `state.velocity_ned_m_s` rotated into the body frame by
    /// the heading (a level vehicle: roll and pitch are not modelled);
    /// `speed_through_water_m_s` and the scenario's current are not used.
    /// A state not later than the previous one emits nothing.
    pub fn step_external(&mut self, state: TruthState) -> Step {
        let prev = self.external.unwrap_or(state);
        if self.external.is_some() && state.time_us <= prev.time_us {
            return self.drain_step(self.now_us, prev);
        }
        self.external = Some(state);
        self.prev = prev;
        if let Some(h) = self.history.as_mut() {
            h.push(state);
        }
        self.sample_sensors(&state);
        self.drain_step(state.time_us.max(self.now_us), state)
    }

    /// Return what is due up to `end` with the truth at `end`.
    fn drain_step(&mut self, end: u64, truth: TruthState) -> Step {
        self.now_us = end;
        let n = self.pending.partition_point(|(t, _, _)| *t <= end);
        let emissions = self
            .pending
            .drain(..n)
            .map(|(time_us, _, output)| Emission { time_us, output })
            .collect();
        let at_surface = truth.depth_m <= self.scenario.gps.antenna_depth_m;
        let gps_fix = self.gps.last_fix.filter(|f| {
            at_surface && f.time_us + 2 * self.gps.period_us >= end && f.time_us <= end
        });
        Step {
            emissions,
            truth,
            at_surface,
            gps_fix,
            unix_time_us: self.unix_time_us(end),
        }
    }

    /// Queue an emission, keeping `pending` sorted by (time, sequence):
    /// the sequence only grows, so it goes after everything due at or
    /// before `time_us` (nearly always the end: only the DVL's latency
    /// moves an emission behind later ones).
    fn push(&mut self, time_us: u64, output: Output) {
        let mut i = self.pending.len();
        while i > 0 && self.pending[i - 1].0 > time_us {
            i -= 1;
        }
        self.pending.insert(i, (time_us, self.seq, output));
        self.seq += 1;
    }
}

/// (year, month, day, hour, minute, second, hundredths) of a Unix time.
pub fn utc_fields(unix_s: f64) -> (u32, u32, u32, u32, u32, u32, u32) {
    let secs = unix_s.floor();
    let t = time::OffsetDateTime::from_unix_timestamp(secs as i64)
        .unwrap_or(time::OffsetDateTime::UNIX_EPOCH);
    let cs = ((unix_s - secs) * 100.0).floor();
    (
        t.year() as u32,
        u8::from(t.month()) as u32,
        t.day() as u32,
        t.hour() as u32,
        t.minute() as u32,
        t.second() as u32,
        cs as u32,
    )
}

/// The geodetic position of a truth state.
pub fn truth_point(t: &TruthState) -> GeoPoint {
    t.position()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn step_helpers_split_ports_and_autopilot_samples() {
        let s = Scenario::load("lake").unwrap();
        let mut sim = Simulator::new(&s, 1).unwrap();
        let step = sim.step_until(30_000_000);
        let dvl = step.bytes_for(Port::Dvl);
        let hdg = step.bytes_for(Port::Heading);
        assert!(dvl.starts_with(b"wrz,") && dvl.ends_with(b"\n"));
        assert!(hdg.starts_with(b"$HETHS,") && hdg.ends_with(b"\r\n"));
        assert!(step.bytes_for(Port::Gnss).is_empty());
        assert!(step.autopilot_samples().any(|i| matches!(i, Input::Gps(_))));
        assert!(step
            .autopilot_samples()
            .any(|i| matches!(i, Input::Depth(_))));
        // At the start the vehicle is at the surface with a fix (after the time to fix).
        assert!(step.at_surface);
        let fix = step.gps_fix.expect("a current fix");
        assert!((fix.lat_deg - step.truth.lat_deg).abs() < 1e-3);
        let ap = step.autopilot_truth(true);
        assert_eq!((ap.lat_deg, ap.lon_deg), (fix.lat_deg, fix.lon_deg));
        assert_eq!(ap.unix_time_us, 1_767_225_630_000_000);
        let ap = step.autopilot_truth(false);
        assert_eq!(
            (ap.lat_deg, ap.depth_m),
            (step.truth.lat_deg, step.truth.depth_m)
        );
    }

    /// An external truth (SITL's SIM_STATE) drives the same sensor models:
    /// the DVL measures R(−β)·(v_body / k) + noise, the heading carries the
    /// heading class's errors, and the mission is not flown.
    #[test]
    fn external_truth_drives_the_sensor_models() {
        let mut s = Scenario::load("lake").unwrap();
        s.dvl.k = 1.04;
        s.dvl.beta_deg = 3.0;
        s.dvl.ping_dropout_probability = 0.0;
        s.dvl.outlier_probability = 0.0;
        s.dvl.burst_rate_per_hour = 0.0;
        let mut sim = Simulator::new(&s, 5).unwrap();
        sim.record_sensor_truth();
        let v_ned = [0.6, 1.2, 0.1];
        let mut emitted = Vec::new();
        for i in 0..=200u64 {
            let st = TruthState {
                time_us: i * 50_000,
                lat_deg: 47.6 + i as f64 * 1e-6,
                lon_deg: -122.3,
                depth_m: 5.0,
                heading_deg: 60.0,
                speed_through_water_m_s: 0.0,
                velocity_ned_m_s: v_ned,
                distance_m: 0.0,
                roll_deg: 0.0,
                pitch_deg: 0.0,
                leg: 0,
                finished: false,
            };
            emitted.extend(sim.step_external(st).emissions);
        }
        // The mission did not move: the scenario's truth is still at its start.
        assert_eq!(sim.truth().time_us, 0);
        assert!(emitted.iter().any(|e| matches!(
            &e.output,
            Output::Serial {
                port: Port::Dvl,
                ..
            }
        )));
        let body = frd_from_ned_level(60.0, v_ned);
        assert!((body[0] - (0.6 * 0.5 + 1.2 * 0.75f64.sqrt())).abs() < 1e-12);
        let recs = sim.dvl_records();
        assert!(recs.len() >= 40, "{} DVL pings in 10 s", recs.len());
        let (sb, cb) = 3.0f64.to_radians().sin_cos();
        let want = [
            (body[0] * cb + body[1] * sb) / 1.04,
            (-body[0] * sb + body[1] * cb) / 1.04,
            body[2] / 1.04,
        ];
        let sigma = s.dvl.noise_sigma_m_s;
        for r in recs {
            assert!(r.valid);
            assert_eq!(r.true_velocity_frd_m_s, body);
            for (j, (m, w)) in r.measured_velocity_frd_m_s.iter().zip(want).enumerate() {
                let d = m - w;
                assert!(d.abs() < 5.0 * sigma + 1e-9, "axis {j}: {d} vs σ {sigma}");
            }
        }
        // Time going backwards emits nothing.
        let n = sim.dvl_records().len();
        let st = TruthState {
            time_us: 1_000,
            ..sim.external.unwrap()
        };
        assert!(sim.step_external(st).emissions.is_empty());
        assert_eq!(sim.dvl_records().len(), n);
    }

    /// A loopback driver steps in small wall-clock ticks, the fast run in
    /// big ones: the world must not depend on the step size.
    #[test]
    fn emissions_do_not_depend_on_the_stepping() {
        let s = Scenario::load("lake-5km").unwrap();
        let mut fine = Simulator::new(&s, 9).unwrap();
        let mut coarse = Simulator::new(&s, 9).unwrap();
        let mut a = Vec::new();
        let mut t = 0;
        while t < 400_000_000 {
            t = (t + 7_321).min(400_000_000);
            let st = fine.step_until(t);
            assert!(st.emissions.iter().all(|e| e.time_us <= t));
            a.extend(st.emissions);
        }
        let b = coarse.step_until(400_000_000).emissions;
        assert_eq!(a.len(), b.len());
        assert!(a == b);
        assert_eq!(fine.truth(), coarse.truth());
    }

    #[test]
    fn a_scenario_built_in_code_is_validated_too() {
        let mut s = Scenario::load("lake").unwrap();
        s.dvl.rate_hz = 0.0;
        let e = Simulator::new(&s, 1).err().expect("refused").to_string();
        assert!(e.contains("dvl.rate_hz"), "{e}");
    }

    #[test]
    fn utc_fields_known_date() {
        // 2026-01-01T00:00:00Z
        assert_eq!(utc_fields(1_767_225_600.0), (2026, 1, 1, 0, 0, 0, 0));
        // 2017-01-10T00:10:43.50Z
        assert_eq!(utc_fields(1_484_007_043.5), (2017, 1, 10, 0, 10, 43, 50));
    }

    #[test]
    fn same_seed_same_bytes_other_seed_other_bytes() {
        let s = Scenario::load("lake").unwrap();
        let run = |seed| {
            let mut sim = Simulator::new(&s, seed).unwrap();
            sim.step_until(120_000_000).emissions
        };
        let a = run(7);
        assert_eq!(a, run(7));
        assert_ne!(a, run(8));
        assert!(a.windows(2).all(|w| w[0].time_us <= w[1].time_us));
    }

    #[test]
    fn step_until_returns_emissions_up_to_the_time_only() {
        let s = Scenario::load("lake").unwrap();
        let mut sim = Simulator::new(&s, 1).unwrap();
        let a = sim.step_until(5_000_000);
        assert!(a.emissions.iter().all(|e| e.time_us <= 5_000_000));
        assert_eq!(a.truth.time_us, 5_000_000);
        let b = sim.step_until(6_000_000);
        assert!(b
            .emissions
            .iter()
            .all(|e| e.time_us > 5_000_000 && e.time_us <= 6_000_000));
        let dvl = b
            .emissions
            .iter()
            .filter(|e| {
                matches!(
                    e.output,
                    Output::Serial {
                        port: Port::Dvl,
                        ..
                    }
                )
            })
            .count() as f64;
        assert!((dvl - s.dvl.rate_hz).abs() <= 1.0, "{dvl}");
    }

    #[test]
    fn auv_pitches_to_dive_holds_trim_rolls_in_waves_and_the_dvl_sees_the_body_frame() {
        use crate::nav::level::{frd_to_ned, Attitude};
        let sc = Scenario::load("auv").unwrap();
        let mut sim = Simulator::new(&sc, 3).unwrap();
        sim.record_truth();
        sim.record_sensor_truth();
        let emissions = sim.run_to_end();
        let truth = sim.truth_history();
        let min_pitch = truth
            .iter()
            .map(|t| t.pitch_deg)
            .fold(f64::INFINITY, f64::min);
        let max_pitch = truth
            .iter()
            .map(|t| t.pitch_deg)
            .fold(f64::NEG_INFINITY, f64::max);
        assert!((min_pitch + 20.0).abs() < 0.5, "dives at −20°: {min_pitch}");
        assert!(max_pitch > 15.0 && max_pitch <= 22.5, "climbs: {max_pitch}");
        // Holding depth under water: the −4° trim.
        let at_depth: Vec<_> = truth
            .iter()
            .filter(|t| t.depth_m > 14.9 && t.velocity_ned_m_s[2].abs() < 1e-9)
            .collect();
        assert!(at_depth.len() > 1000);
        let settled = at_depth
            .iter()
            .filter(|t| (t.pitch_deg + 4.0).abs() < 0.05)
            .count();
        assert!(settled as f64 > 0.9 * at_depth.len() as f64, "{settled}");
        assert!(at_depth.iter().all(|t| t.roll_deg.abs() < 1e-9));
        // Waves at the surface: a few degrees of roll.
        let surf_roll = truth
            .iter()
            .filter(|t| t.depth_m == 0.0)
            .map(|t| t.roll_deg.abs())
            .fold(0.0, f64::max);
        assert!(surf_roll > 2.0 && surf_roll <= 4.0, "{surf_roll}");
        // The DVL's error-free body velocity, rotated back with the truth
        // attitude, is the truth's velocity over ground.
        let mut checked = 0;
        for r in sim.dvl_records().iter().step_by(50) {
            let t = super::super::run::truth_at(truth, r.time_us);
            let v = frd_to_ned(
                r.true_velocity_frd_m_s,
                Attitude::from_degrees(t.roll_deg, t.pitch_deg),
                t.heading_deg.to_radians(),
            );
            let want_h = (t.speed_through_water_m_s * t.heading_deg.to_radians().cos()
                + sc.environment.current_north_m_s)
                .hypot(
                    t.speed_through_water_m_s * t.heading_deg.to_radians().sin()
                        + sc.environment.current_east_m_s,
                );
            assert!((v[0].hypot(v[1]) - want_h).abs() < 1e-9);
            assert!((v[2] - t.velocity_ned_m_s[2]).abs() < 1e-9);
            checked += 1;
        }
        assert!(checked > 100);
        // The heading sensor's $PASHR carries the attitude.
        let pashr = emissions.iter().find_map(|e| match &e.output {
            Output::Serial {
                port: Port::Heading,
                bytes,
            } => Some(String::from_utf8_lossy(bytes).to_string()),
            _ => None,
        });
        assert!(pashr.unwrap().starts_with("$PASHR,"));
    }
}
