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
//!   to a second — an **unannounced jump**.

use crate::link::dialect::apm::{self, MavFrame};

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
