//! Ground truth: a vehicle on the ellipsoid following the scenario's mission.
//!
//! The integrator is independent of the dead-reckoning code path: each truth
//! step moves the vehicle along a geodesic (Karney's direct problem, via
//! geographiclib) by its over-ground velocity taken at the middle of the
//! step. The navigator's north/east increment code (`Ellipsoid::ne_to_dlatlon`)
//! is never used here.

use super::scenario::{AttitudeConfig, AttitudeModel, Scenario, Segment, TurnDirection};
use crate::geo::{wrap_180, wrap_360, GeoPoint};
use geographiclib_rs::{DirectGeodesic, Geodesic};
use serde::{Deserialize, Serialize};

/// The true state of the vehicle at one instant.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct TruthState {
    pub time_us: u64,
    pub lat_deg: f64,
    pub lon_deg: f64,
    /// Depth below the surface (m, positive down).
    pub depth_m: f64,
    /// Heading of the vehicle's (and the DVL's nominal) forward axis, deg from true north.
    pub heading_deg: f64,
    /// Speed through the water along the forward axis (m/s).
    pub speed_through_water_m_s: f64,
    /// Velocity over ground, NED (m/s), valid over the step that ended here.
    pub velocity_ned_m_s: [f64; 3],
    /// Horizontal distance travelled over ground since the start (m).
    pub distance_m: f64,
    /// Roll (deg, starboard down) and pitch (deg, nose up) of the vehicle,
    /// conventions of `src/nav/level.rs`; 0 for a level vehicle (the
    /// default `[attitude] model = "level"`).
    #[serde(default)]
    pub roll_deg: f64,
    #[serde(default)]
    pub pitch_deg: f64,
    /// Index of the mission leg being flown (after lawnmower expansion).
    pub leg: usize,
    /// True once every leg is done.
    pub finished: bool,
}

impl TruthState {
    pub fn position(&self) -> GeoPoint {
        GeoPoint::from_degrees(self.lat_deg, self.lon_deg)
    }
}

/// A primitive leg (lawnmowers are expanded into straights).
#[derive(Debug, Clone, Copy, PartialEq)]
enum Leg {
    Surface {
        duration_s: f64,
        speed_m_s: f64,
        heading_deg: Option<f64>,
    },
    Dive {
        depth_m: f64,
        speed_m_s: Option<f64>,
    },
    Straight {
        heading_deg: f64,
        distance_m: f64,
        speed_m_s: Option<f64>,
        turn: TurnDirection,
    },
    Turn {
        heading_deg: f64,
        direction: TurnDirection,
    },
}

fn expand(mission: &[Segment]) -> Vec<Leg> {
    let mut legs = Vec::new();
    for seg in mission {
        match *seg {
            Segment::Surface {
                duration_s,
                speed_m_s,
                heading_deg,
            } => legs.push(Leg::Surface {
                duration_s,
                speed_m_s,
                heading_deg,
            }),
            Segment::Dive { depth_m, speed_m_s } => legs.push(Leg::Dive { depth_m, speed_m_s }),
            Segment::Straight {
                heading_deg,
                distance_m,
                speed_m_s,
                turn,
            } => legs.push(Leg::Straight {
                heading_deg,
                distance_m,
                speed_m_s,
                turn,
            }),
            Segment::Turn {
                heading_deg,
                direction,
            } => legs.push(Leg::Turn {
                heading_deg,
                direction,
            }),
            Segment::Lawnmower {
                heading_deg,
                lines,
                line_length_m,
                spacing_m,
                first_turn,
                speed_m_s,
            } => {
                let sign = if first_turn == TurnDirection::Left {
                    -1.0
                } else {
                    1.0
                };
                let cross = wrap_360(heading_deg + sign * 90.0);
                for i in 0..lines {
                    let line_heading = wrap_360(heading_deg + if i % 2 == 0 { 0.0 } else { 180.0 });
                    let turn = if i == 0 {
                        TurnDirection::Shortest
                    } else if (i - 1) % 2 == 0 {
                        first_turn
                    } else {
                        opposite(first_turn)
                    };
                    if i > 0 {
                        legs.push(Leg::Straight {
                            heading_deg: cross,
                            distance_m: spacing_m,
                            speed_m_s,
                            turn,
                        });
                    }
                    legs.push(Leg::Straight {
                        heading_deg: line_heading,
                        distance_m: line_length_m,
                        speed_m_s,
                        turn,
                    });
                }
            }
        }
    }
    legs
}

fn opposite(t: TurnDirection) -> TurnDirection {
    match t {
        TurnDirection::Left => TurnDirection::Right,
        TurnDirection::Right => TurnDirection::Left,
        TurnDirection::Shortest => TurnDirection::Shortest,
    }
}

/// The truth propagator.
pub struct Truth {
    geod: Geodesic,
    legs: Vec<Leg>,
    step_us: u64,
    cruise_m_s: f64,
    turn_rate_deg_s: f64,
    vertical_rate_m_s: f64,
    accel_m_s2: f64,
    current_ne_m_s: [f64; 2],
    // guidance
    target_heading_deg: f64,
    turn: TurnDirection,
    turning: bool,
    target_speed_m_s: f64,
    target_depth_m: f64,
    leg_started: bool,
    leg_distance_m: f64,
    surface_time_s: f64,
    attitude: AttitudeConfig,
    /// Smoothed pitch without the waves (deg).
    pitch_smooth_deg: f64,
    state: TruthState,
}

impl Truth {
    pub fn new(s: &Scenario) -> Truth {
        let legs = expand(&s.mission);
        let state = TruthState {
            time_us: 0,
            lat_deg: s.start.lat_deg,
            lon_deg: s.start.lon_deg,
            depth_m: 0.0,
            heading_deg: wrap_360(s.start.heading_deg),
            speed_through_water_m_s: 0.0,
            velocity_ned_m_s: [
                s.environment.current_north_m_s,
                s.environment.current_east_m_s,
                0.0,
            ],
            distance_m: 0.0,
            roll_deg: 0.0,
            pitch_deg: 0.0,
            leg: 0,
            finished: legs.is_empty(),
        };
        Truth {
            geod: Geodesic::wgs84(),
            legs,
            step_us: (s.vehicle.truth_step_ms * 1000.0).round().max(1.0) as u64,
            cruise_m_s: s.vehicle.cruise_speed_m_s,
            turn_rate_deg_s: s.vehicle.turn_rate_deg_s,
            vertical_rate_m_s: s.vehicle.vertical_rate_m_s,
            accel_m_s2: s.vehicle.acceleration_m_s2,
            current_ne_m_s: [
                s.environment.current_north_m_s,
                s.environment.current_east_m_s,
            ],
            target_heading_deg: wrap_360(s.start.heading_deg),
            turn: TurnDirection::Shortest,
            turning: false,
            target_speed_m_s: 0.0,
            target_depth_m: 0.0,
            leg_started: false,
            leg_distance_m: 0.0,
            surface_time_s: 0.0,
            attitude: s.attitude.clone(),
            pitch_smooth_deg: 0.0,
            state,
        }
    }

    pub fn state(&self) -> &TruthState {
        &self.state
    }

    pub fn step_us(&self) -> u64 {
        self.step_us
    }

    /// Water current over ground (north, east), m/s.
    pub fn current_ne_m_s(&self) -> [f64; 2] {
        self.current_ne_m_s
    }

    fn set_heading_target(&mut self, h: f64, dir: TurnDirection) {
        self.target_heading_deg = wrap_360(h);
        self.turn = dir;
        self.turning = wrap_180(self.target_heading_deg - self.state.heading_deg).abs() > 1e-9;
    }

    /// Begin the current leg (set targets) if not yet begun; returns false when finished.
    fn begin_leg(&mut self) -> bool {
        if self.state.leg >= self.legs.len() {
            self.state.finished = true;
            return false;
        }
        if self.leg_started {
            return true;
        }
        self.leg_started = true;
        self.leg_distance_m = 0.0;
        self.surface_time_s = 0.0;
        match self.legs[self.state.leg] {
            Leg::Surface {
                speed_m_s,
                heading_deg,
                ..
            } => {
                self.target_depth_m = 0.0;
                self.target_speed_m_s = speed_m_s;
                if let Some(h) = heading_deg {
                    self.set_heading_target(h, TurnDirection::Shortest);
                }
            }
            Leg::Dive { depth_m, speed_m_s } => {
                self.target_depth_m = depth_m;
                if let Some(s) = speed_m_s {
                    self.target_speed_m_s = s;
                }
            }
            Leg::Straight {
                heading_deg,
                speed_m_s,
                turn,
                ..
            } => {
                self.target_speed_m_s = speed_m_s.unwrap_or(self.cruise_m_s);
                self.set_heading_target(heading_deg, turn);
            }
            Leg::Turn {
                heading_deg,
                direction,
            } => self.set_heading_target(heading_deg, direction),
        }
        true
    }

    fn leg_done(&self) -> bool {
        match self.legs[self.state.leg] {
            Leg::Surface { duration_s, .. } => self.surface_time_s >= duration_s,
            Leg::Dive { depth_m, .. } => (self.state.depth_m - depth_m).abs() < 1e-6,
            Leg::Straight { distance_m, .. } => self.leg_distance_m >= distance_m,
            Leg::Turn { .. } => !self.turning,
        }
    }

    /// The attitude model (`[attitude]`), after the step's kinematics:
    /// `pitch-to-dive` pitches to the vertical rate, θ* = atan(−w/u) while
    /// diving or climbing, the trim while holding depth under water (0 at
    /// the surface), within ±`max_pitch_deg`, smoothed
    /// by a first-order lag `pitch_time_constant_s`; waves add roll and pitch
    /// near the surface (two sinusoids each, fading out over
    /// `wave_depth_m`). Truth velocity is over ground and unchanged: the
    /// DVL sees it in the tilted body frame.
    fn attitude_step(&mut self, dt_s: f64, speed_m_s: f64, w_down_m_s: f64) {
        let a = &self.attitude;
        if a.model == AttitudeModel::Level {
            return;
        }
        let depth = self.state.depth_m;
        let under = depth > a.trim_below_m;
        let target = if speed_m_s > 0.1 && w_down_m_s.abs() > 1e-3 {
            (-w_down_m_s).atan2(speed_m_s).to_degrees()
        } else if under {
            a.trim_deg
        } else {
            0.0
        };
        let target = target.clamp(-a.max_pitch_deg, a.max_pitch_deg);
        let f = (dt_s / a.pitch_time_constant_s).min(1.0);
        self.pitch_smooth_deg += f * (target - self.pitch_smooth_deg);
        let t = self.state.time_us as f64 * 1e-6;
        let tau = std::f64::consts::TAU;
        let sea = (1.0 - depth / a.wave_depth_m).clamp(0.0, 1.0);
        let p = a.wave_period_s;
        let roll = a.wave_roll_deg
            * sea
            * (0.8 * (tau * t / p).sin() + 0.2 * (tau * t / (0.61 * p) + 1.0).sin());
        let pitch = a.wave_pitch_deg
            * sea
            * (0.8 * (tau * t / (0.83 * p) + 0.5).sin() + 0.2 * (tau * t / (0.47 * p)).sin());
        self.state.roll_deg = roll;
        self.state.pitch_deg = (self.pitch_smooth_deg + pitch).clamp(-89.0, 89.0);
    }

    /// Advance one truth step.
    pub fn step(&mut self) -> &TruthState {
        if !self.begin_leg() {
            self.state.time_us += self.step_us;
            return &self.state;
        }
        let dt = self.step_us as f64 * 1e-6;
        let s0 = self.state;
        // Heading: finite turn rate.
        let max_turn = self.turn_rate_deg_s * dt;
        let mut h1 = s0.heading_deg;
        if self.turning {
            let remaining = match self.turn {
                TurnDirection::Shortest => wrap_180(self.target_heading_deg - h1),
                TurnDirection::Right => (self.target_heading_deg - h1).rem_euclid(360.0),
                TurnDirection::Left => -(h1 - self.target_heading_deg).rem_euclid(360.0),
            };
            if remaining.abs() <= max_turn {
                h1 = self.target_heading_deg;
                self.turning = false;
            } else {
                h1 = wrap_360(h1 + max_turn * remaining.signum());
            }
        } else {
            h1 = self.target_heading_deg;
        }
        // Speed and depth: rate-limited.
        let ds = (self.target_speed_m_s - s0.speed_through_water_m_s)
            .clamp(-self.accel_m_s2 * dt, self.accel_m_s2 * dt);
        let v1 = s0.speed_through_water_m_s + ds;
        let dz = (self.target_depth_m - s0.depth_m)
            .clamp(-self.vertical_rate_m_s * dt, self.vertical_rate_m_s * dt);
        let z1 = s0.depth_m + dz;
        // Over-ground velocity at the middle of the step.
        let h_mid = (s0.heading_deg + 0.5 * wrap_180(h1 - s0.heading_deg)).to_radians();
        let v_mid = 0.5 * (s0.speed_through_water_m_s + v1);
        let vn = v_mid * h_mid.cos() + self.current_ne_m_s[0];
        let ve = v_mid * h_mid.sin() + self.current_ne_m_s[1];
        let step_m = (vn * vn + ve * ve).sqrt() * dt;
        let (lat, lon) = if step_m > 0.0 {
            let az = ve.atan2(vn).to_degrees();
            self.geod.direct(s0.lat_deg, s0.lon_deg, az, step_m)
        } else {
            (s0.lat_deg, s0.lon_deg)
        };
        self.state = TruthState {
            time_us: s0.time_us + self.step_us,
            lat_deg: lat,
            lon_deg: lon,
            depth_m: z1,
            heading_deg: h1,
            speed_through_water_m_s: v1,
            velocity_ned_m_s: [vn, ve, dz / dt],
            distance_m: s0.distance_m + step_m,
            roll_deg: 0.0,
            pitch_deg: 0.0,
            leg: s0.leg,
            finished: false,
        };
        self.attitude_step(dt, v1, dz / dt);
        self.leg_distance_m += step_m;
        if matches!(self.legs[self.state.leg], Leg::Surface { .. }) && z1 <= 1e-9 {
            self.surface_time_s += dt;
        }
        if self.leg_done() {
            self.state.leg += 1;
            self.leg_started = false;
            if self.state.leg >= self.legs.len() {
                self.state.finished = true;
            }
        }
        &self.state
    }
}

/// Linear interpolation of the truth between two consecutive states
/// (heading interpolated the short way round).
pub fn interpolate(a: &TruthState, b: &TruthState, time_us: u64) -> TruthState {
    if b.time_us <= a.time_us || time_us >= b.time_us {
        return TruthState { time_us, ..*b };
    }
    if time_us <= a.time_us {
        return TruthState { time_us, ..*a };
    }
    let f = (time_us - a.time_us) as f64 / (b.time_us - a.time_us) as f64;
    let l = |x: f64, y: f64| x + f * (y - x);
    TruthState {
        time_us,
        lat_deg: l(a.lat_deg, b.lat_deg),
        lon_deg: a.lon_deg + f * wrap_180(b.lon_deg - a.lon_deg),
        depth_m: l(a.depth_m, b.depth_m),
        heading_deg: wrap_360(a.heading_deg + f * wrap_180(b.heading_deg - a.heading_deg)),
        speed_through_water_m_s: l(a.speed_through_water_m_s, b.speed_through_water_m_s),
        roll_deg: l(a.roll_deg, b.roll_deg),
        pitch_deg: l(a.pitch_deg, b.pitch_deg),
        velocity_ned_m_s: b.velocity_ned_m_s,
        distance_m: l(a.distance_m, b.distance_m),
        leg: b.leg,
        finished: b.finished,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geo::Ellipsoid;

    fn scenario(mission: &str) -> Scenario {
        let text = format!(
            "name = \"t\"\n[start]\nlat_deg = 30.5\nlon_deg = 114.3\nheading_deg = 0\n{mission}"
        );
        Scenario::from_toml(&text, "t").unwrap()
    }

    #[test]
    fn straight_run_covers_the_distance_along_the_heading() {
        let s = scenario(
            "[[mission]]\ntype = \"straight\"\nheading_deg = 60\ndistance_m = 1000\nspeed_m_s = 2.0\n",
        );
        let mut t = Truth::new(&s);
        let start = t.state().position();
        while !t.state().finished {
            t.step();
        }
        let end = t.state().position();
        let d = Ellipsoid::WGS84.distance_m(start, end);
        // The turn from 0° to 60° happens while accelerating: the net
        // displacement is a little less than the path length.
        assert!(
            (t.state().distance_m - 1000.0).abs() < 2.1,
            "{}",
            t.state().distance_m
        );
        assert!(d > 990.0 && d <= 1000.5, "{d}");
    }

    #[test]
    fn a_meridian_run_matches_the_geodesic_direct_solution() {
        // Heading north from rest: the path is a meridian (a geodesic), so the
        // end point must match Karney's direct solution for the distance covered.
        let s = scenario(
            "[vehicle]\ntruth_step_ms = 200\n[[mission]]\ntype = \"straight\"\nheading_deg = 0\ndistance_m = 5000\n",
        );
        let mut t = Truth::new(&s);
        let start = t.state().position();
        while !t.state().finished {
            t.step();
        }
        let expect = Ellipsoid::WGS84.direct(start, 0.0, t.state().distance_m);
        let d = Ellipsoid::WGS84.distance_m(expect, t.state().position());
        assert!(d < 0.01, "{d} m");
        assert!((t.state().lon_deg - 114.3).abs() < 1e-12);
    }

    #[test]
    fn current_drifts_a_surfaced_vehicle() {
        let s = scenario(
            "[environment]\ncurrent_north_m_s = 0.1\ncurrent_east_m_s = 0.0\n[[mission]]\ntype = \"surface\"\nduration_s = 100\n",
        );
        let mut t = Truth::new(&s);
        let start = t.state().position();
        while !t.state().finished {
            t.step();
        }
        let d = Ellipsoid::WGS84.distance_m(start, t.state().position());
        assert!((d - 10.0).abs() < 0.05, "{d}");
        assert!(t.state().lat_deg > 30.5);
    }

    #[test]
    fn turns_at_the_configured_rate_and_dives_at_the_vertical_rate() {
        let s = scenario(
            "[vehicle]\nturn_rate_deg_s = 5\nvertical_rate_m_s = 0.25\ntruth_step_ms = 100\n[[mission]]\ntype = \"turn\"\nheading_deg = 90\ndirection = \"left\"\n[[mission]]\ntype = \"dive\"\ndepth_m = 5\n",
        );
        let mut t = Truth::new(&s);
        while t.state().leg == 0 {
            t.step();
        }
        // Left from 0° to 90° is 270° of turn: 54 s at 5°/s.
        assert!((t.state().time_us as f64 * 1e-6 - 54.0).abs() < 0.15);
        let t0 = t.state().time_us;
        while !t.state().finished {
            t.step();
        }
        assert!(((t.state().time_us - t0) as f64 * 1e-6 - 20.0).abs() < 0.15);
        assert!((t.state().depth_m - 5.0).abs() < 1e-9);
    }

    #[test]
    fn lawnmower_alternates_direction() {
        let s = scenario(
            "[[mission]]\ntype = \"lawnmower\"\nheading_deg = 0\nlines = 3\nline_length_m = 200\nspacing_m = 50\n",
        );
        let legs = expand(&s.mission);
        assert_eq!(legs.len(), 5);
        let hs: Vec<f64> = legs
            .iter()
            .map(|l| match l {
                Leg::Straight { heading_deg, .. } => *heading_deg,
                _ => f64::NAN,
            })
            .collect();
        assert_eq!(hs, vec![0.0, 90.0, 180.0, 90.0, 0.0]);
        let mut t = Truth::new(&s);
        let start = t.state().position();
        while !t.state().finished {
            t.step();
        }
        // Ends roughly 100 m east of the start, 200 m north.
        let (n, e) = Ellipsoid::WGS84
            .local_ne_m(start, t.state().position())
            .unwrap();
        assert!(
            (e - 100.0).abs() < 25.0 && (n - 200.0).abs() < 40.0,
            "{n} {e}"
        );
    }
}
