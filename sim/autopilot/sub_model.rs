//! The simulated autopilot's SITL mode ([`super::SimAutopilotConfig::sitl`]):
//! a vehicle flown by MANUAL_CONTROL as ArduSub's ALT_HOLD flies it, so
//! `reckon sim --live --truth-from … --fly` can be tested without an
//! ArduSub SITL. What is ArduSub's (ArduSub/joystick.cpp, Attitude.cpp,
//! mode_althold.cpp, with the default parameters): the stick to PWM mapping
//! at `JS_GAIN_DEFAULT` 0.5 (`x`, `r` scaled by 0.4·gain around 1500;
//! `z` 0..1000 with 500 neutral, scaled by 0.8·gain), the climb rate from
//! the throttle with its dead band (`THR_DZ` 100 × gain) and
//! `PILOT_SPEED_UP` 50 cm/s (`PILOT_SPEED_DN` 0: the same; SITL's sub.parm
//! sets 200), the yaw rate `ACRO_YAW_P` 4.5 × the stick angle past the
//! `RC4_DZ` dead zone (40 µs × gain), the heading and depth held while the
//! sticks are centred, nothing moving while disarmed, and the pilot-input
//! failsafe (`FS_PILOT_TIMEOUT` 3 s: neutral sticks). What is not (the
//! vectored frame's physics): forward speed = thrust fraction × 3 m/s
//! reached with a 1.5 s time constant, a level vehicle, and positive
//! buoyancy of 0.1 m/s up to a resting depth of 0.2 m.

/// ArduSub's mode numbers (`Mode::Number`).
pub const MODE_ALT_HOLD: u32 = 2;
pub const MODE_MANUAL: u32 = 19;
/// Modes DO_SET_MODE accepts (STABILIZE, ACRO, ALT_HOLD, AUTO, GUIDED,
/// CIRCLE, SURFACE, POSHOLD, MANUAL, MOTOR_DETECT, SURFTRAK).
pub const MODES: &[u32] = &[0, 1, 2, 3, 4, 7, 9, 16, 19, 20, 21];

/// Parameters of a freshly wiped ArduSub SITL that `reckon sim --set-params`
/// touches (answered to PARAM_REQUEST_READ and PARAM_SET).
pub const SITL_DEFAULT_PARAMS: &[(&str, f32)] = &[
    ("GPS1_TYPE", 1.0),
    ("GPS2_TYPE", 0.0),
    ("GPS_AUTO_SWITCH", 1.0),
    ("GPS_PRIMARY", 0.0),
    ("EK3_SRC1_POSXY", 3.0),
    ("EK3_SRC1_VELXY", 3.0),
    ("EK3_SRC1_POSZ", 1.0),
    ("SIM_GPS1_TYPE", 1.0),
    ("SIM_GPS1_ENABLE", 1.0),
];

const GAIN: f64 = 0.5;
const PILOT_SPEED_M_S: f64 = 0.5;
const THROTTLE_DEADZONE: f64 = 100.0;
const ACRO_YAW_P: f64 = 4.5;
/// `RC4_DZ` (ArduSub's default 40 µs, radio.cpp) × gain.
const YAW_DEADZONE_US: f64 = 40.0 * GAIN;
const FS_PILOT_TIMEOUT_S: f64 = 3.0;
const FULL_THRUST_SPEED_M_S: f64 = 3.0;
const SPEED_TAU_S: f64 = 1.5;
const REST_DEPTH_M: f64 = 0.2;
const BUOYANCY_RISE_M_S: f64 = 0.1;

/// The vehicle's state.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SubModel {
    pub lat_deg: f64,
    pub lon_deg: f64,
    /// m, positive down.
    pub depth_m: f64,
    pub heading_deg: f64,
    /// Along the heading (m/s).
    pub speed_m_s: f64,
    /// Up (m/s), the last step's.
    pub climb_m_s: f64,
    pub armed: bool,
    pub mode: u32,
    /// The last MANUAL_CONTROL (x, r, z) and when (s).
    sticks: (i16, i16, i16),
    sticks_at_s: Option<f64>,
    t_s: f64,
}

/// Climb rate (m/s, up) from the `z` stick in ALT_HOLD
/// (`Sub::get_pilot_desired_climb_rate` after the joystick mapping).
pub fn climb_rate_m_s(z: i16) -> f64 {
    let pwm = 1500.0 - 500.0 * 0.8 * GAIN + z.clamp(0, 1000) as f64 * 0.8 * GAIN;
    let control_in = ((pwm - 1100.0) / 800.0 * 1000.0).clamp(0.0, 1000.0);
    let (bottom, top) = (
        500.0 - THROTTLE_DEADZONE * GAIN,
        500.0 + THROTTLE_DEADZONE * GAIN,
    );
    if control_in < bottom {
        PILOT_SPEED_M_S * (control_in - bottom) / bottom
    } else if control_in > top {
        PILOT_SPEED_M_S * (control_in - top) / (1000.0 - top)
    } else {
        0.0
    }
}

/// Yaw rate (°/s, clockwise) from the `r` stick.
pub fn yaw_rate_deg_s(r: i16) -> f64 {
    let dpwm = r.clamp(-1000, 1000) as f64 * 0.4 * GAIN;
    if dpwm.abs() <= YAW_DEADZONE_US {
        return 0.0;
    }
    // ±400 µs is ±45°, times ACRO_YAW_P per second.
    dpwm / 400.0 * 45.0 * ACRO_YAW_P
}

impl SubModel {
    pub fn new(lat_deg: f64, lon_deg: f64, heading_deg: f64) -> SubModel {
        SubModel {
            lat_deg,
            lon_deg,
            depth_m: REST_DEPTH_M,
            heading_deg,
            speed_m_s: 0.0,
            climb_m_s: 0.0,
            armed: false,
            mode: MODE_MANUAL,
            sticks: (0, 0, 500),
            sticks_at_s: None,
            t_s: 0.0,
        }
    }

    /// A MANUAL_CONTROL at `t_s`.
    pub fn manual_control(&mut self, t_s: f64, x: i16, r: i16, z: i16) {
        self.sticks = (x, r, z);
        self.sticks_at_s = Some(t_s);
    }

    /// Advance to `t_s`.
    pub fn step_to(&mut self, t_s: f64) {
        let dt = (t_s - self.t_s).clamp(0.0, 1.0);
        self.t_s = t_s;
        if dt == 0.0 {
            return;
        }
        let fresh = self
            .sticks_at_s
            .is_some_and(|at| t_s - at <= FS_PILOT_TIMEOUT_S);
        let (x, r, z) = if self.armed && fresh {
            self.sticks
        } else {
            (0, 0, 500)
        };
        let thrust = x.clamp(-1000, 1000) as f64 * 0.4 * GAIN / 400.0;
        let target = if self.armed {
            thrust * FULL_THRUST_SPEED_M_S
        } else {
            0.0
        };
        self.speed_m_s += (target - self.speed_m_s) * (dt / SPEED_TAU_S).min(1.0);
        if self.armed {
            self.heading_deg = crate::geo::wrap_360(self.heading_deg + yaw_rate_deg_s(r) * dt);
        }
        self.climb_m_s = if self.armed && self.mode == MODE_ALT_HOLD {
            climb_rate_m_s(z)
        } else if self.armed {
            // Other modes: the throttle as in ALT_HOLD, but no depth hold:
            // buoyancy wins at neutral.
            let c = climb_rate_m_s(z);
            if c == 0.0 {
                BUOYANCY_RISE_M_S
            } else {
                c
            }
        } else {
            BUOYANCY_RISE_M_S
        };
        self.depth_m = (self.depth_m - self.climb_m_s * dt).max(REST_DEPTH_M);
        if self.depth_m <= REST_DEPTH_M {
            self.climb_m_s = self.climb_m_s.min(0.0);
        }
        let e = crate::geo::EllipsoidName::Wgs84.ellipsoid();
        let q = e.direct(
            crate::geo::GeoPoint::from_degrees(self.lat_deg, self.lon_deg),
            self.heading_deg,
            self.speed_m_s * dt,
        );
        (self.lat_deg, self.lon_deg) = (q.lat_deg(), q.lon_deg());
    }

    /// NED velocity (m/s).
    pub fn velocity_ned_m_s(&self) -> [f64; 3] {
        let (s, c) = self.heading_deg.to_radians().sin_cos();
        [self.speed_m_s * c, self.speed_m_s * s, -self.climb_m_s]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_throttle_has_ardusubs_dead_band_and_pilot_speed() {
        assert_eq!(climb_rate_m_s(500), 0.0);
        // ±100 of z is ±40 µs, ±50 of control_in: the edge of the dead band.
        assert_eq!(climb_rate_m_s(600), 0.0);
        assert_eq!(climb_rate_m_s(400), 0.0);
        assert!(climb_rate_m_s(610) > 0.0);
        assert!(climb_rate_m_s(300) < 0.0);
        // Full stick: control_in 750 (gain 0.5), 200 past the band of 450.
        assert!((climb_rate_m_s(1000) - 0.5 * 200.0 / 450.0).abs() < 1e-9);
        assert!((climb_rate_m_s(0) + 0.5 * 200.0 / 450.0).abs() < 1e-9);
        assert_eq!(yaw_rate_deg_s(100), 0.0, "inside the RC4 dead zone");
        assert!(yaw_rate_deg_s(-110) < 0.0);
        assert!((yaw_rate_deg_s(1000) - 0.5 * 45.0 * 4.5).abs() < 1e-9);
    }

    #[test]
    fn it_moves_only_armed_holds_depth_in_alt_hold_and_neutralises_stale_sticks() {
        let mut m = SubModel::new(47.6, -122.3, 0.0);
        m.manual_control(0.0, 1000, 0, 0);
        m.step_to(2.0);
        assert_eq!(m.speed_m_s, 0.0, "disarmed");
        assert_eq!(m.depth_m, REST_DEPTH_M);
        m.armed = true;
        m.mode = MODE_ALT_HOLD;
        let mut t = 2.0;
        while t < 12.0 {
            t += 0.05;
            m.manual_control(t, 1000, 0, 0);
            m.step_to(t);
        }
        assert!(m.depth_m > 1.0, "dived to {}", m.depth_m);
        assert!((m.speed_m_s - 1.5).abs() < 0.1, "{}", m.speed_m_s);
        assert!(m.lat_deg > 47.6 + 1e-4, "moved north");
        // Centred: the depth holds.
        let d = m.depth_m;
        m.manual_control(t, 0, 0, 500);
        m.step_to(t + 1.0);
        assert_eq!(m.depth_m, d);
        // No input for over 3 s: neutral, so no dive although z says down.
        m.manual_control(t + 1.0, 0, 0, 0);
        m.step_to(t + 1.5);
        assert!(m.depth_m > d, "fresh sticks dive");
        m.step_to(t + 4.1);
        let d = m.depth_m;
        m.step_to(t + 5.0);
        assert_eq!(m.depth_m, d, "stale sticks are neutral");
        let v = m.velocity_ned_m_s();
        assert!(v[0] > 0.0 && v[1].abs() < 1e-6);
    }
}
