//! `reckon sim --live --truth-from URL --fly`: the scenario's mission flown
//! on an ArduSub SITL by MAVLink, as a pilot with a joystick would: the
//! vehicle put in ALT_HOLD (depth hold) and armed (COMMAND_LONG
//! DO_SET_MODE / COMPONENT_ARM_DISARM, repeated until the HEARTBEAT shows
//! them), then MANUAL_CONTROL at 10 Hz — ArduSub's joystick message
//! (`GCS_MAVLINK_Sub::handle_message` → `transform_manual_control_to_rc_override`;
//! accepted only from `MAV_GCS_SYSID`, 255 by default): `x` forward thrust,
//! `r` yaw rate (ALT_HOLD holds the heading while it is centred), `z` the
//! climb rate (500 holds the depth). Closed on SIM_STATE: speed, heading and
//! depth each by a small controller. Pure: [`Flight::tick`] says what to send.

use crate::sim::scenario::{Scenario, Segment};

/// ArduSub's ALT_HOLD (`Mode::Number::ALT_HOLD`).
pub const ALT_HOLD: u32 = 2;

/// One leg of the flight.
#[derive(Debug, Clone, PartialEq)]
pub enum Leg {
    /// Up to the surface, then `duration_s` there at `speed_m_s`.
    Surface {
        duration_s: f64,
        speed_m_s: f64,
        heading_deg: Option<f64>,
    },
    /// Down to `depth_m`, holding the heading, at `speed_m_s` (None: as before).
    Dive {
        depth_m: f64,
        speed_m_s: Option<f64>,
    },
    /// Turn to `heading_deg` (the shorter way), then `distance_m` over ground.
    Straight {
        heading_deg: f64,
        distance_m: f64,
        speed_m_s: f64,
    },
}

/// The scenario's mission as legs (a turn is a straight of 0 m; a
/// lawnmower its lines and the steps between them).
pub fn legs(scenario: &Scenario) -> Vec<Leg> {
    let cruise = scenario.vehicle.cruise_speed_m_s;
    let mut out = Vec::new();
    for s in &scenario.mission {
        match s {
            Segment::Surface {
                duration_s,
                speed_m_s,
                heading_deg,
            } => out.push(Leg::Surface {
                duration_s: *duration_s,
                speed_m_s: *speed_m_s,
                heading_deg: *heading_deg,
            }),
            Segment::Dive { depth_m, speed_m_s } => out.push(Leg::Dive {
                depth_m: *depth_m,
                speed_m_s: *speed_m_s,
            }),
            Segment::Straight {
                heading_deg,
                distance_m,
                speed_m_s,
                ..
            } => out.push(Leg::Straight {
                heading_deg: *heading_deg,
                distance_m: *distance_m,
                speed_m_s: speed_m_s.unwrap_or(cruise),
            }),
            Segment::Turn { heading_deg, .. } => out.push(Leg::Straight {
                heading_deg: *heading_deg,
                distance_m: 0.0,
                speed_m_s: cruise,
            }),
            Segment::Lawnmower {
                heading_deg,
                lines,
                line_length_m,
                spacing_m,
                first_turn,
                speed_m_s,
            } => {
                let v = speed_m_s.unwrap_or(cruise);
                let side = match first_turn {
                    crate::sim::scenario::TurnDirection::Left => -90.0,
                    _ => 90.0,
                };
                for i in 0..*lines {
                    let back = if i % 2 == 0 { 0.0 } else { 180.0 };
                    out.push(Leg::Straight {
                        heading_deg: crate::geo::wrap_360(heading_deg + back),
                        distance_m: *line_length_m,
                        speed_m_s: v,
                    });
                    if i + 1 < *lines {
                        out.push(Leg::Straight {
                            heading_deg: crate::geo::wrap_360(heading_deg + side),
                            distance_m: *spacing_m,
                            speed_m_s: v,
                        });
                    }
                }
            }
        }
    }
    out
}

/// What the pilot sees (from SIM_STATE).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Observed {
    pub t_s: f64,
    pub lat_deg: f64,
    pub lon_deg: f64,
    /// m, positive down.
    pub depth_m: f64,
    pub heading_deg: f64,
    /// Velocity along the heading (m/s).
    pub forward_speed_m_s: f64,
}

/// MANUAL_CONTROL axes as ArduSub reads them: `x`, `r` in −1000..1000,
/// `z` in 0..1000 with 500 neutral (ArduSub's convention).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Sticks {
    pub x: i16,
    pub r: i16,
    pub z: i16,
}

impl Sticks {
    pub const NEUTRAL: Sticks = Sticks { x: 0, r: 0, z: 500 };
}

/// Depth error within which a dive counts as done (m).
const DEPTH_REACHED_M: f64 = 0.3;
/// Heading error within which a turn counts as done (°).
const HEADING_REACHED_DEG: f64 = 3.0;
/// ArduSub's yaw dead zone as an `r` stick: `RC4_DZ` 40 µs (radio.cpp) ×
/// `JS_GAIN_DEFAULT` 0.5 = 20 µs, and `r` moves the PWM by 0.4 × gain = 0.2
/// µs per unit.
const YAW_DEAD_ZONE_STICK: f64 = 100.0;

#[derive(Debug, Clone, Copy)]
struct LegState {
    lat_deg: f64,
    lon_deg: f64,
    heading_deg: f64,
    /// When the surface was reached (Surface) or the turn done (Straight).
    reached_s: Option<f64>,
}

/// The legs, flown one after the other by stick controllers.
#[derive(Debug)]
pub struct Pilot {
    legs: Vec<Leg>,
    leg: usize,
    state: Option<LegState>,
    /// The speed held by a dive without its own (m/s).
    speed_m_s: f64,
    /// Integral of the speed controller (x stick units).
    x_integral: f64,
    /// Depth at which the surface counts as reached (m).
    surface_depth_m: f64,
    last_t_s: Option<f64>,
}

fn angle_diff_deg(to: f64, from: f64) -> f64 {
    (to - from + 540.0).rem_euclid(360.0) - 180.0
}

fn clamp_stick(v: f64, lo: f64, hi: f64) -> i16 {
    v.clamp(lo, hi).round() as i16
}

impl Pilot {
    pub fn new(legs: Vec<Leg>, surface_depth_m: f64) -> Pilot {
        Pilot {
            legs,
            leg: 0,
            state: None,
            speed_m_s: 0.0,
            x_integral: 0.0,
            surface_depth_m,
            last_t_s: None,
        }
    }

    #[cfg(test)]
    pub fn finished(&self) -> bool {
        self.leg >= self.legs.len()
    }

    /// The leg being flown (index, leg).
    pub fn current(&self) -> Option<(usize, &Leg)> {
        self.legs.get(self.leg).map(|l| (self.leg, l))
    }

    /// Speed (x) by PI on the forward speed.
    fn speed_stick(&mut self, target_m_s: f64, o: &Observed, dt_s: f64) -> i16 {
        let err = target_m_s - o.forward_speed_m_s;
        self.x_integral = (self.x_integral + 150.0 * err * dt_s).clamp(-1000.0, 1000.0);
        if target_m_s == 0.0 {
            self.x_integral = 0.0;
            return 0;
        }
        clamp_stick(400.0 * err + self.x_integral, -1000.0, 1000.0)
    }

    /// Yaw rate (r) by P on the heading error (15 per degree, ±500: about
    /// 50 °/s), starting at [`YAW_DEAD_ZONE_STICK`] + 10 so that a small
    /// error still turns; centred within 1° (ALT_HOLD then holds it).
    fn heading_stick(target_deg: f64, o: &Observed) -> i16 {
        let e = angle_diff_deg(target_deg, o.heading_deg);
        if e.abs() <= 1.0 {
            return 0;
        }
        let r = e.signum() * (YAW_DEAD_ZONE_STICK + 10.0 + 15.0 * e.abs());
        clamp_stick(r, -500.0, 500.0)
    }

    /// Climb rate (z) by P on the depth error (500 per metre).
    fn depth_stick(target_m: f64, o: &Observed) -> i16 {
        clamp_stick(500.0 - 500.0 * (target_m - o.depth_m), 0.0, 1000.0)
    }

    /// The sticks at this observation; `None` once every leg is flown.
    pub fn step(&mut self, o: &Observed) -> Option<Sticks> {
        let dt_s = self.last_t_s.map_or(0.0, |t| (o.t_s - t).clamp(0.0, 1.0));
        self.last_t_s = Some(o.t_s);
        loop {
            let leg = self.legs.get(self.leg)?.clone();
            let st = *self.state.get_or_insert(LegState {
                lat_deg: o.lat_deg,
                lon_deg: o.lon_deg,
                heading_deg: o.heading_deg,
                reached_s: None,
            });
            match self.leg_sticks(&leg, st, o, dt_s) {
                Some(s) => return Some(s),
                None => {
                    self.leg += 1;
                    self.state = None;
                }
            }
        }
    }

    /// The sticks of one leg, `None` when it is done.
    fn leg_sticks(&mut self, leg: &Leg, st: LegState, o: &Observed, dt_s: f64) -> Option<Sticks> {
        match *leg {
            Leg::Surface {
                duration_s,
                speed_m_s,
                heading_deg,
            } => {
                if st.reached_s.is_none() && o.depth_m <= self.surface_depth_m {
                    self.state.as_mut()?.reached_s = Some(o.t_s);
                }
                if self
                    .state?
                    .reached_s
                    .is_some_and(|t| o.t_s - t >= duration_s)
                {
                    return None;
                }
                self.speed_m_s = speed_m_s;
                Some(Sticks {
                    x: self.speed_stick(speed_m_s, o, dt_s),
                    r: Self::heading_stick(heading_deg.unwrap_or(st.heading_deg), o),
                    z: Self::depth_stick(0.0, o),
                })
            }
            Leg::Dive { depth_m, speed_m_s } => {
                if (o.depth_m - depth_m).abs() <= DEPTH_REACHED_M {
                    return None;
                }
                let v = speed_m_s.unwrap_or(self.speed_m_s);
                self.speed_m_s = v;
                Some(Sticks {
                    x: self.speed_stick(v, o, dt_s),
                    r: Self::heading_stick(st.heading_deg, o),
                    z: Self::depth_stick(depth_m, o),
                })
            }
            Leg::Straight {
                heading_deg,
                distance_m,
                speed_m_s,
            } => {
                let turned =
                    angle_diff_deg(heading_deg, o.heading_deg).abs() <= HEADING_REACHED_DEG;
                if st.reached_s.is_none() && turned {
                    // The distance counts from the end of the turn.
                    let s = self.state.as_mut()?;
                    s.reached_s = Some(o.t_s);
                    s.lat_deg = o.lat_deg;
                    s.lon_deg = o.lon_deg;
                }
                let from = self.state?;
                if from.reached_s.is_some() {
                    let d = crate::geo::EllipsoidName::Wgs84.ellipsoid().distance_m(
                        crate::geo::GeoPoint::from_degrees(from.lat_deg, from.lon_deg),
                        crate::geo::GeoPoint::from_degrees(o.lat_deg, o.lon_deg),
                    );
                    if d >= distance_m {
                        return None;
                    }
                }
                self.speed_m_s = speed_m_s;
                Some(Sticks {
                    x: self.speed_stick(speed_m_s, o, dt_s),
                    r: Self::heading_stick(heading_deg, o),
                    // Hold the depth reached by the dive (500: ALT_HOLD holds).
                    z: 500,
                })
            }
        }
    }
}

/// Where the flight is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Phase {
    /// Waiting for the autopilot (and the parameters).
    Waiting,
    /// DO_SET_MODE ALT_HOLD until the HEARTBEAT shows it.
    Mode,
    /// COMPONENT_ARM_DISARM until the HEARTBEAT shows armed.
    Arm,
    /// Flying the legs.
    Mission,
    /// Mission flown: disarmed.
    Done,
}

/// What to send.
#[derive(Debug, Clone, PartialEq)]
pub enum Action {
    SetMode(u32),
    Arm(bool),
    Manual(Sticks),
}

/// Seconds between repeated mode / arm commands.
pub const COMMAND_RETRY_S: f64 = 2.0;
/// Seconds between MANUAL_CONTROL (10 Hz; ArduSub's pilot-input failsafe
/// neutralises the sticks after `FS_PILOT_TIMEOUT`, 3 s).
pub const MANUAL_EVERY_S: f64 = 0.1;

/// The flight: mode, arming, the legs, disarming.
#[derive(Debug)]
pub struct Flight {
    phase: Phase,
    pilot: Pilot,
    last_command_s: Option<f64>,
    last_manual_s: Option<f64>,
    mode: Option<u32>,
    armed: bool,
    sticks: Sticks,
    /// When the Arm phase began (for the caller's time-out).
    arm_since_s: Option<f64>,
}

impl Flight {
    pub fn new(pilot: Pilot) -> Flight {
        Flight {
            phase: Phase::Waiting,
            pilot,
            last_command_s: None,
            last_manual_s: None,
            mode: None,
            armed: false,
            sticks: Sticks::NEUTRAL,
            arm_since_s: None,
        }
    }

    pub fn phase(&self) -> Phase {
        self.phase
    }

    pub fn pilot(&self) -> &Pilot {
        &self.pilot
    }

    /// Seconds spent trying to arm (or to set the mode) so far.
    pub fn arming_for_s(&self, now_s: f64) -> f64 {
        self.arm_since_s.map_or(0.0, |t| now_s - t)
    }

    /// The autopilot's HEARTBEAT: its custom mode and armed flag.
    pub fn on_heartbeat(&mut self, custom_mode: u32, armed: bool) {
        self.mode = Some(custom_mode);
        self.armed = armed;
    }

    /// The parameters are loaded: start.
    pub fn start(&mut self, now_s: f64) {
        if self.phase == Phase::Waiting {
            self.phase = Phase::Mode;
            self.arm_since_s = Some(now_s);
        }
    }

    fn command_due(&mut self, now_s: f64) -> bool {
        let due = self
            .last_command_s
            .is_none_or(|t| now_s - t >= COMMAND_RETRY_S || now_s < t);
        if due {
            self.last_command_s = Some(now_s);
        }
        due
    }

    /// What to send at `now_s`, with the latest observation.
    pub fn tick(&mut self, now_s: f64, o: Option<&Observed>) -> Vec<Action> {
        let mut out = Vec::new();
        match self.phase {
            Phase::Waiting | Phase::Done => {}
            Phase::Mode => {
                if self.mode == Some(ALT_HOLD) {
                    self.phase = Phase::Arm;
                    self.last_command_s = None;
                } else if self.command_due(now_s) {
                    out.push(Action::SetMode(ALT_HOLD));
                }
            }
            Phase::Arm => {
                if self.armed {
                    self.phase = Phase::Mission;
                } else if self.command_due(now_s) {
                    out.push(Action::Arm(true));
                }
            }
            Phase::Mission => {
                if let Some(o) = o {
                    match self.pilot.step(o) {
                        Some(s) => self.sticks = s,
                        None => {
                            self.sticks = Sticks::NEUTRAL;
                            self.phase = Phase::Done;
                            out.push(Action::Manual(Sticks::NEUTRAL));
                            out.push(Action::Arm(false));
                            return out;
                        }
                    }
                }
            }
        }
        // Sticks from the start (neutral until the mission): the pilot-input
        // failsafe never sees silence.
        if self.phase != Phase::Waiting
            && self.phase != Phase::Done
            && self
                .last_manual_s
                .is_none_or(|t| now_s - t >= MANUAL_EVERY_S || now_s < t)
        {
            self.last_manual_s = Some(now_s);
            out.push(Action::Manual(self.sticks));
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A crude vehicle answering the sticks (ArduSub-like gains), to close
    /// the loop in a test.
    fn fly(legs: Vec<Leg>, max_s: f64) -> (Vec<Observed>, Pilot) {
        let mut p = Pilot::new(legs, 1.0);
        let mut o = Observed {
            t_s: 0.0,
            lat_deg: 47.6,
            lon_deg: -122.3,
            depth_m: 0.5,
            heading_deg: 10.0,
            forward_speed_m_s: 0.0,
        };
        let mut seen = Vec::new();
        let e = crate::geo::EllipsoidName::Wgs84.ellipsoid();
        let dt = 0.05;
        while let Some(s) = p.step(&o) {
            seen.push(o);
            assert!((0..=1000).contains(&s.z), "{s:?}");
            assert!(s.x.abs() <= 1000 && s.r.abs() <= 500, "{s:?}");
            let v_ss = s.x as f64 / 1000.0 * 1.6;
            o.forward_speed_m_s += (v_ss - o.forward_speed_m_s) * dt / 1.5;
            o.heading_deg = crate::geo::wrap_360(o.heading_deg + s.r as f64 / 1000.0 * 100.0 * dt);
            let climb = if (s.z - 500).abs() <= 125 {
                0.0
            } else {
                (s.z - 500) as f64 / 500.0 * 0.5
            };
            o.depth_m = (o.depth_m - climb * dt).max(0.45);
            let q = e.direct(
                crate::geo::GeoPoint::from_degrees(o.lat_deg, o.lon_deg),
                o.heading_deg,
                o.forward_speed_m_s * dt,
            );
            (o.lat_deg, o.lon_deg) = (q.lat_deg(), q.lon_deg());
            o.t_s += dt;
            assert!(o.t_s < max_s, "not done in {max_s} s at {:?}", p.current());
        }
        (seen, p)
    }

    #[test]
    fn the_pilot_flies_surface_dive_straight_and_back_up() {
        let legs = vec![
            Leg::Surface {
                duration_s: 20.0,
                speed_m_s: 1.0,
                heading_deg: Some(45.0),
            },
            Leg::Dive {
                depth_m: 4.0,
                speed_m_s: None,
            },
            Leg::Straight {
                heading_deg: 135.0,
                distance_m: 30.0,
                speed_m_s: 1.0,
            },
            Leg::Surface {
                duration_s: 5.0,
                speed_m_s: 0.0,
                heading_deg: None,
            },
        ];
        let (seen, p) = fly(legs, 400.0);
        assert!(p.finished());
        // The surface leg held its heading and reached its speed.
        let late_surface: Vec<_> = seen
            .iter()
            .filter(|o| o.t_s > 12.0 && o.t_s < 20.0)
            .collect();
        assert!(late_surface
            .iter()
            .all(|o| (o.heading_deg - 45.0).abs() < 5.0));
        assert!(
            late_surface
                .iter()
                .all(|o| (o.forward_speed_m_s - 1.0).abs() < 0.2),
            "speed {:?}",
            late_surface.last()
        );
        let deepest = seen.iter().map(|o| o.depth_m).fold(0.0, f64::max);
        assert!((deepest - 4.0).abs() < 0.5, "deepest {deepest}");
        // Turned to 135° under water, and ended at the surface.
        assert!(seen
            .iter()
            .any(|o| o.depth_m > 3.5 && (o.heading_deg - 135.0).abs() < 3.0));
        let last = seen.last().unwrap();
        assert!(last.depth_m <= 1.0, "{last:?}");
    }

    #[test]
    fn the_flight_sets_the_mode_arms_flies_and_disarms() {
        let legs = vec![Leg::Surface {
            duration_s: 1.0,
            speed_m_s: 0.0,
            heading_deg: None,
        }];
        let mut f = Flight::new(Pilot::new(legs, 1.0));
        let o = Observed {
            t_s: 0.0,
            lat_deg: 47.6,
            lon_deg: -122.3,
            depth_m: 0.5,
            heading_deg: 0.0,
            forward_speed_m_s: 0.0,
        };
        assert!(f.tick(0.0, Some(&o)).is_empty(), "nothing before start");
        f.start(0.0);
        let a = f.tick(0.0, Some(&o));
        assert!(a.contains(&Action::SetMode(ALT_HOLD)), "{a:?}");
        assert!(a.contains(&Action::Manual(Sticks::NEUTRAL)), "{a:?}");
        // Repeated until the heartbeat says so, not faster.
        assert!(!f.tick(1.0, Some(&o)).contains(&Action::SetMode(ALT_HOLD)));
        assert!(f.tick(2.1, Some(&o)).contains(&Action::SetMode(ALT_HOLD)));
        f.on_heartbeat(ALT_HOLD, false);
        f.tick(2.2, Some(&o));
        assert_eq!(f.phase(), Phase::Arm);
        assert!(f.tick(2.3, Some(&o)).contains(&Action::Arm(true)));
        f.on_heartbeat(ALT_HOLD, true);
        f.tick(2.4, Some(&o));
        assert_eq!(f.phase(), Phase::Mission);
        let mut t = 2.5;
        let mut disarmed = false;
        while t < 10.0 && !disarmed {
            let o = Observed { t_s: t, ..o };
            disarmed = f.tick(t, Some(&o)).contains(&Action::Arm(false));
            t += 0.05;
        }
        assert!(disarmed, "the 1 s surface leg never ended");
        assert!(t > 3.4, "ended at {t}");
        assert_eq!(f.phase(), Phase::Done);
        assert!(f.tick(t + 1.0, Some(&o)).is_empty());
    }

    #[test]
    fn a_lawnmower_becomes_lines_and_steps() {
        let mut s = Scenario::load("lawnmower").unwrap();
        s.mission.retain(|m| matches!(m, Segment::Lawnmower { .. }));
        let Some(Segment::Lawnmower { lines, .. }) = s.mission.first().cloned() else {
            panic!("no lawnmower in the lawnmower scenario");
        };
        let l = legs(&s);
        assert_eq!(l.len() as u32, 2 * lines - 1);
    }
}
