//! What PX4 does with reckon's ODOMETRY: the rules of PX4's
//! `src/modules/mavlink/mavlink_receiver.cpp` (`handle_message_odometry`)
//! and EKF2's `aid_sources/external_vision/ev_control.cpp`,
//! `ev_vel_control.cpp`, `ev_pos_control.cpp`, reduced to what reckon can
//! get wrong (facts and file names in docs/link.md):
//!
//! * the velocity frame is set only when `vx, vy, vz` are all finite and
//!   `child_frame_id` is a supported frame; `ev_control.cpp` returns
//!   *before* EV position fusion when the velocity frame is unset — a NaN
//!   velocity means no position fusion at all;
//! * the pose is used for `frame_id` LOCAL_NED / LOCAL_FRD with a finite
//!   position and variance, estimator type VISION / VIO / UNKNOWN / NAIVE;
//! * velocity is fused when finite with a finite variance; a NaN variance
//!   is replaced by EKF2's minimum (an overconfident velocity);
//! * a changed `reset_counter` makes EKF2 reset to the new position; an
//!   unannounced move larger than the innovation gate (EKF2_EV_GATE = 5σ,
//!   EKF2's own position variance small beside reckon's) is rejected for up
//!   to a second — an **unannounced jump**;
//! * a velocity with `child_frame_id` BODY_FRD is a *body-frame* velocity:
//!   EKF2 (`ev_vel.h` `EvVelBodyFrameFrd`, `fuseBodyFrameVelocity`) compares
//!   it with `R_to_earthᵀ · v_state`, its own full attitude, so the NED
//!   velocity it learns is `C_nb(own roll, pitch, yaw) · v`
//!   ([`Px4Ev::velocity_ned_m_s`], with the attitude given by
//!   [`Px4Ev::set_attitude_deg`]); LOCAL_NED is taken as it is.
//!
//! [`PosVelFilter`] is the part of EKF2 that turns a *biased* EV velocity
//! into a position error while GNSS is fused (docs/link.md "Body-frame
//! outputs"): a per-axis position/velocity Kalman filter with EKF2's
//! default noises, driven by a perfect IMU (the error state only).

use crate::link::dialect::apm::{self, MavFrame};
use crate::nav::level::{frd_to_ned, Attitude};

/// EKF2_ACC_NOISE default (m/s²): the process noise of the velocity.
pub const ACC_NOISE_M_S2: f64 = 0.35;
/// EKF2_GPS_P_NOISE default (m): the floor of the GNSS position σ.
pub const GPS_P_NOISE_M: f64 = 0.5;
/// EKF2_EVV_NOISE default (m/s): the floor of the EV velocity σ.
pub const EVV_NOISE_M_S: f64 = 0.1;

/// EKF2_EV_GATE default (σ).
pub const EV_GATE_SIGMA: f64 = 5.0;
/// The fastest a vehicle is assumed to move between two messages (m/s).
pub const MAX_SPEED_M_S: f64 = 3.0;

/// What PX4 made of one ODOMETRY.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct EvVerdict {
    /// The EV position reached the position fusion.
    pub position_fused: bool,
    /// The EV velocity reached the velocity fusion (finite, frame set).
    pub velocity_fused: bool,
    /// A velocity with a NaN variance: EKF2 would take its minimum variance.
    pub velocity_overconfident: bool,
    /// `reset_counter` changed since the previous message.
    pub reset: bool,
    /// The position moved beyond the innovation gate with the same counter.
    pub unannounced_jump: bool,
}

/// Counts over a run.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct EvCounts {
    pub odometry: u64,
    pub position_fused: u64,
    pub velocity_fused: u64,
    pub velocity_overconfident: u64,
    pub resets: u64,
    pub unannounced_jumps: u64,
}

/// The PX4 external-vision rules, fed every ODOMETRY in order.
#[derive(Debug, Clone, Default)]
pub struct Px4Ev {
    prev: Option<(u64, [f64; 2], u8)>,
    pub counts: EvCounts,
    /// The vehicle's attitude as EKF2 holds it: roll, pitch, yaw (deg).
    attitude_deg: Option<[f64; 3]>,
}

#[allow(deprecated)]
fn supported_child(f: MavFrame) -> bool {
    matches!(
        f,
        MavFrame::MAV_FRAME_LOCAL_NED
            | MavFrame::MAV_FRAME_LOCAL_ENU
            | MavFrame::MAV_FRAME_LOCAL_FRD
            | MavFrame::MAV_FRAME_LOCAL_FLU
            | MavFrame::MAV_FRAME_BODY_NED
            | MavFrame::MAV_FRAME_BODY_OFFSET_NED
            | MavFrame::MAV_FRAME_BODY_FRD
    )
}

impl Px4Ev {
    pub fn new() -> Self {
        Self::default()
    }

    /// EKF2's own attitude (roll, pitch, yaw in deg), by which it rotates a
    /// body-frame velocity.
    pub fn set_attitude_deg(&mut self, roll_deg: f64, pitch_deg: f64, yaw_deg: f64) {
        self.attitude_deg = Some([roll_deg, pitch_deg, yaw_deg]);
    }

    /// The NED velocity (m/s) and its largest variance EKF2 takes from an
    /// ODOMETRY: a BODY_FRD velocity rotated by EKF2's own attitude
    /// (`None` before [`Self::set_attitude_deg`]), a LOCAL_NED one as it
    /// is; `None` for a non-finite velocity or another frame.
    pub fn velocity_ned_m_s(&self, o: &apm::ODOMETRY_DATA) -> Option<([f64; 3], f64)> {
        let v = [o.vx as f64, o.vy as f64, o.vz as f64];
        if !v.iter().all(|x| x.is_finite()) {
            return None;
        }
        let var = [0, 6, 11]
            .map(|i| o.velocity_covariance[i] as f64)
            .into_iter()
            .fold(0.0, f64::max);
        let ned = match o.child_frame_id {
            MavFrame::MAV_FRAME_BODY_FRD => {
                let [r, p, y] = self.attitude_deg?;
                frd_to_ned(v, Attitude::from_degrees(r, p), y.to_radians())
            }
            MavFrame::MAV_FRAME_LOCAL_NED => v,
            _ => return None,
        };
        Some((ned, var))
    }

    pub fn on_odometry(&mut self, o: &apm::ODOMETRY_DATA) -> EvVerdict {
        let mut v = EvVerdict::default();
        self.counts.odometry += 1;
        let vel_finite = [o.vx, o.vy, o.vz].iter().all(|x| x.is_finite());
        let velocity_frame_set = vel_finite && supported_child(o.child_frame_id);
        let estimator_ok = matches!(
            o.estimator_type,
            apm::MavEstimatorType::MAV_ESTIMATOR_TYPE_VISION
                | apm::MavEstimatorType::MAV_ESTIMATOR_TYPE_VIO
                | apm::MavEstimatorType::MAV_ESTIMATOR_TYPE_UNKNOWN
                | apm::MavEstimatorType::MAV_ESTIMATOR_TYPE_NAIVE
        );
        let pose_frame_ok = matches!(
            o.frame_id,
            MavFrame::MAV_FRAME_LOCAL_NED | MavFrame::MAV_FRAME_LOCAL_FRD
        );
        let pos = [o.x as f64, o.y as f64];
        let var = o.pose_covariance[0].max(o.pose_covariance[6]) as f64;
        let pose_ok = pos.iter().all(|x| x.is_finite()) && var.is_finite() && var >= 0.0;
        if !(estimator_ok && velocity_frame_set) {
            // ev_control.cpp: `default: return;` before controlEvPosFusion.
            return v;
        }
        let vel_var = [0, 6, 11].map(|i| o.velocity_covariance[i]);
        // A finite velocity is fused; a NaN variance becomes EKF2's minimum.
        v.velocity_fused = true;
        v.velocity_overconfident = !vel_var.iter().all(|x| x.is_finite());
        if pose_frame_ok && pose_ok {
            v.position_fused = true;
            if let Some((t_prev, p_prev, rc_prev)) = self.prev {
                if rc_prev != o.reset_counter {
                    v.reset = true;
                } else {
                    let dt_s = o.time_usec.saturating_sub(t_prev) as f64 * 1e-6;
                    let moved = (pos[0] - p_prev[0]).hypot(pos[1] - p_prev[1]);
                    let gate = EV_GATE_SIGMA * var.sqrt() + MAX_SPEED_M_S * dt_s;
                    v.unannounced_jump = moved > gate;
                }
            }
            self.prev = Some((o.time_usec, pos, o.reset_counter));
        }
        let c = &mut self.counts;
        c.position_fused += v.position_fused as u64;
        c.velocity_fused += v.velocity_fused as u64;
        c.velocity_overconfident += v.velocity_overconfident as u64;
        c.resets += v.reset as u64;
        c.unannounced_jumps += v.unannounced_jump as u64;
        v
    }
}

/// One horizontal axis of EKF2's position and velocity, as errors from
/// the truth (m, m/s) with their covariance: the IMU is taken as perfect,
/// so the errors move only by the process noise and the measurements'
/// errors. A velocity measurement biased by b pulls the velocity error
/// towards b, which the position integrates until GNSS pulls it back.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PosVelFilter {
    /// Position and velocity error (m, m/s).
    pub error: [f64; 2],
    p: [[f64; 2]; 2],
}

impl Default for PosVelFilter {
    fn default() -> Self {
        PosVelFilter {
            error: [0.0; 2],
            p: [[1.0, 0.0], [0.0, 0.25]],
        }
    }
}

impl PosVelFilter {
    /// Predict over `dt_s` with EKF2_ACC_NOISE as the process noise.
    pub fn predict(&mut self, dt_s: f64) {
        if !(dt_s > 0.0) {
            return;
        }
        let [[a, b], [_, d]] = self.p;
        self.error[0] += self.error[1] * dt_s;
        let q = ACC_NOISE_M_S2 * ACC_NOISE_M_S2;
        let (dt2, dt3, dt4) = (dt_s * dt_s, dt_s.powi(3), dt_s.powi(4));
        let b1 = b + d * dt_s + q * dt3 / 2.0;
        self.p = [
            [a + 2.0 * b * dt_s + d * dt2 + q * dt4 / 4.0, b1],
            [b1, d + q * dt2],
        ];
    }

    /// Fuse a measurement of state `i` (0 position, 1 velocity) whose
    /// error from the truth is `measured_error` with variance `var`.
    pub fn fuse(&mut self, i: usize, measured_error: f64, var: f64) {
        if !(measured_error.is_finite() && var.is_finite() && var > 0.0) {
            return;
        }
        let s = self.p[i][i] + var;
        let k = [self.p[0][i] / s, self.p[1][i] / s];
        let y = measured_error - self.error[i];
        self.error[0] += k[0] * y;
        self.error[1] += k[1] * y;
        let row = self.p[i];
        for (r, kr) in k.iter().enumerate() {
            for (c, pc) in row.iter().enumerate() {
                self.p[r][c] -= kr * pc;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Rotation3, Vector3};

    fn odometry(v: [f32; 3], child: MavFrame) -> apm::ODOMETRY_DATA {
        let mut c = [0.0f32; 21];
        c[0] = 0.01;
        c[6] = 0.01;
        c[11] = 0.04;
        apm::ODOMETRY_DATA {
            vx: v[0],
            vy: v[1],
            vz: v[2],
            velocity_covariance: c,
            child_frame_id: child,
            ..Default::default()
        }
    }

    #[test]
    fn a_body_frame_velocity_is_rotated_by_ekf2s_own_attitude() {
        let (roll, pitch, yaw) = (2.0f64, -9.0f64, 120.0f64);
        let v = [1.5f32, 0.1, 0.05];
        let mut ev = Px4Ev::new();
        let o = odometry(v, MavFrame::MAV_FRAME_BODY_FRD);
        assert_eq!(ev.velocity_ned_m_s(&o), None, "no attitude yet");
        ev.set_attitude_deg(roll, pitch, yaw);
        let (ned, var) = ev.velocity_ned_m_s(&o).unwrap();
        // Independently: the ZYX rotation PX4's quaternion stands for.
        let c =
            Rotation3::from_euler_angles(roll.to_radians(), pitch.to_radians(), yaw.to_radians());
        let want = c * Vector3::new(v[0] as f64, v[1] as f64, v[2] as f64);
        for i in 0..3 {
            assert!((ned[i] - want[i]).abs() < 1e-6, "{ned:?} {want:?}");
        }
        assert!((var - 0.04).abs() < 1e-7);
        // Nose down at 1.5 m/s forward: the vehicle sinks.
        assert!(ned[2] > 0.2, "{ned:?}");
        // LOCAL_NED is taken as it is; NaN is no velocity.
        let o = odometry(v, MavFrame::MAV_FRAME_LOCAL_NED);
        assert_eq!(ev.velocity_ned_m_s(&o).unwrap().0, v.map(|x| x as f64));
        let o = odometry([f32::NAN; 3], MavFrame::MAV_FRAME_BODY_FRD);
        assert_eq!(ev.velocity_ned_m_s(&o), None);
    }

    /// 100 s of 10 Hz EV velocity biased by `bias_m_s` (σ 0.1) with a 1 Hz
    /// GNSS position of zero error: the position error at the end.
    fn biased(bias_m_s: f64, ev_var: f64) -> f64 {
        let mut f = PosVelFilter::default();
        for i in 1..=1000 {
            f.predict(0.1);
            f.fuse(1, bias_m_s, ev_var);
            if i % 10 == 0 {
                f.fuse(0, 0.0, GPS_P_NOISE_M * GPS_P_NOISE_M);
            }
        }
        f.error[0]
    }

    #[test]
    fn a_biased_velocity_fused_as_white_noise_drags_the_position() {
        let b = 0.06; // 4 % of 1.5 m/s
        let e = biased(b, 0.01);
        assert!(e > 0.1, "{e}");
        // Linear in the bias, zero without one.
        assert!((biased(2.0 * b, 0.01) - 2.0 * e).abs() < 1e-9);
        assert_eq!(biased(0.0, 0.01), 0.0);
        // The same velocity said unknown (σ 100 m/s) does nothing.
        assert!(biased(b, 1e4).abs() < 0.01 * e, "{}", biased(b, 1e4));
    }
}
