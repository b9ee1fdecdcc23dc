//! How a gap in valid DVL velocity is bridged when bottom lock returns
//! (`[nav] bridge_model`): the one rule the live navigator (`dvl_aid`) and
//! the dive smoother (`smoother`) both follow.
//!
//! The DVL is blind during the gap but the heading sensor is not. The
//! `trapezoid` bridge averages the two north–east velocities either side,
//! so a gap across a turn is bridged along the chord: a lawnmower U-turn
//! inside a 50 s gap comes out tens of metres short. The `heading` bridge
//! (the default) interpolates the *body-frame* (levelled FRD) velocity
//! linearly in time between the two valid samples and rotates it by the
//! heading measured at every heading sample inside the gap, so the bridged
//! path turns with the vehicle; only the speed is interpolated.
//!
//! [`bridge_nodes`] returns the interior nodes (one per heading sample
//! strictly inside the gap). Each caller turns a node into its own step
//! exactly as it turns a measured DVL sample into one (regressors, lever
//! arm from the heading's yaw rate, deviation basis) and integrates
//! node to node by the trapezoid, so the calibration integrals, the
//! deviation regressors and the position all see the same path. When the
//! heading does not cover the gap (a hole, stale samples) there are no
//! nodes and the bridge is the trapezoid.

use crate::nav::dr::{HeadingAt, HeadingBuffer};
use serde::{Deserialize, Serialize};

/// `[nav] bridge_model`: how a DVL gap up to `bridge_max_s` is bridged.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum BridgeModel {
    /// Body-frame velocity interpolated in time, rotated by the heading
    /// measured through the gap.
    #[default]
    Heading,
    /// The mean of the north–east velocities either side (the chord).
    Trapezoid,
}

/// One interior node of a heading-aided bridge.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BridgeNode {
    /// A heading sample's time inside the gap (µs).
    pub time_us: u64,
    /// The levelled FRD velocity interpolated to `time_us` (m/s).
    pub v_level_frd_m_s: [f64; 3],
    /// The heading (and yaw rate) at `time_us`.
    pub heading: HeadingAt,
}

/// Most nodes one bridge may have. A 60 s gap under a 200 Hz heading is
/// 12 000; past this the heading samples are thinned evenly.
pub const MAX_BRIDGE_NODES: usize = 16_384;

/// The interior nodes of the bridge from the valid sample at `t_p_us`
/// (levelled FRD velocity `v_p`) to the one at `t_c_us` (`v_c`): one per
/// heading sample in `headings` strictly between the two. Empty for the
/// trapezoid model, for a gap with no heading sample inside, or when the
/// heading does not cover every node (then the trapezoid applies).
pub fn bridge_nodes(
    model: BridgeModel,
    headings: &HeadingBuffer,
    t_p_us: u64,
    v_p: [f64; 3],
    t_c_us: u64,
    v_c: [f64; 3],
) -> Vec<BridgeNode> {
    if model == BridgeModel::Trapezoid || t_c_us <= t_p_us.saturating_add(1) {
        return Vec::new();
    }
    let times: Vec<u64> = headings.times_between(t_p_us, t_c_us).collect();
    let stride = times.len().div_ceil(MAX_BRIDGE_NODES).max(1);
    let span = (t_c_us - t_p_us) as f64;
    let mut nodes = Vec::with_capacity(times.len() / stride + 1);
    for &t in times.iter().step_by(stride) {
        let Some(heading) = headings.at(t) else {
            return Vec::new();
        };
        let f = (t - t_p_us) as f64 / span;
        let v_level_frd_m_s = [0, 1, 2].map(|i| v_p[i] + f * (v_c[i] - v_p[i]));
        nodes.push(BridgeNode {
            time_us: t,
            v_level_frd_m_s,
            heading,
        });
    }
    nodes
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::nav::dr::regressors_u;
    use std::f64::consts::PI;

    /// Integrate the bridge (trapezoid node to node) as the callers do:
    /// north, east displacement (m).
    fn path_ne(model: BridgeModel, b: &HeadingBuffer, t_p: u64, t_c: u64, v: [f64; 3]) -> [f64; 2] {
        let mut pts: Vec<(u64, [f64; 3], f64)> = vec![(t_p, v, b.at(t_p).unwrap().heading_rad)];
        pts.extend(
            bridge_nodes(model, b, t_p, v, t_c, v)
                .iter()
                .map(|n| (n.time_us, n.v_level_frd_m_s, n.heading.heading_rad)),
        );
        pts.push((t_c, v, b.at(t_c).unwrap().heading_rad));
        let mut d = [0.0; 2];
        for w in pts.windows(2) {
            let dt = (w[1].0 - w[0].0) as f64 * 1e-6;
            let (e0, n0) = regressors_u(w[0].1, w[0].2);
            let (e1, n1) = regressors_u(w[1].1, w[1].2);
            d[0] += 0.5 * (n0 + n1) * dt;
            d[1] += 0.5 * (e0 + e1) * dt;
        }
        d
    }

    #[test]
    fn a_u_turn_inside_the_gap_is_bridged_along_the_turn_not_the_chord() {
        // Given: 1 m/s forward, heading north, a 180° turn at a steady rate
        // over 40 s, headings at 10 Hz, no DVL in between.
        let mut b = HeadingBuffer::new(1024, 500_000);
        for i in 0..=400u64 {
            b.push(i * 100_000, PI * i as f64 / 400.0);
        }
        let v = [1.0, 0.0, 0.0];
        // When: bridged by each model.
        let heading = path_ne(BridgeModel::Heading, &b, 0, 40_000_000, v);
        let chord = path_ne(BridgeModel::Trapezoid, &b, 0, 40_000_000, v);
        // Then: the semicircle of length 40 m ends 2r = 80/π m east of the
        // start; the trapezoid (north + south) bridges to the start itself.
        let r = 40.0 / PI;
        assert!(heading[0].abs() < 0.01, "north {}", heading[0]);
        assert!((heading[1] - 2.0 * r).abs() < 0.01, "east {}", heading[1]);
        assert!(chord[0].abs() < 1e-9 && chord[1].abs() < 1e-9, "{chord:?}");
    }

    #[test]
    fn a_hole_in_the_heading_falls_back_to_the_trapezoid() {
        // Given: headings that stop for 10 s in the middle of the gap.
        let mut b = HeadingBuffer::new(1024, 200_000);
        for i in (0..=100u64).filter(|i| !(40..60).contains(i)) {
            b.push(i * 100_000, 0.01 * i as f64);
        }
        // When / then: no nodes, so the caller bridges by the trapezoid.
        let n = bridge_nodes(
            BridgeModel::Heading,
            &b,
            0,
            [1.0, 0.0, 0.0],
            10_000_000,
            [1.0, 0.0, 0.0],
        );
        assert!(n.is_empty());
    }

    #[test]
    fn the_speed_is_interpolated_in_time_and_the_trapezoid_model_has_no_nodes() {
        let mut b = HeadingBuffer::new(64, 500_000);
        for i in 0..=10u64 {
            b.push(i * 1_000_000, 0.0);
        }
        let n = bridge_nodes(
            BridgeModel::Heading,
            &b,
            0,
            [2.0, 0.0, 0.0],
            10_000_000,
            [1.0, 0.5, 0.0],
        );
        assert_eq!(n.len(), 9);
        assert!((n[4].v_level_frd_m_s[0] - 1.5).abs() < 1e-12);
        assert!((n[4].v_level_frd_m_s[1] - 0.25).abs() < 1e-12);
        let t = bridge_nodes(
            BridgeModel::Trapezoid,
            &b,
            0,
            [2.0, 0.0, 0.0],
            10_000_000,
            [1.0, 0.5, 0.0],
        );
        assert!(t.is_empty());
    }
}
