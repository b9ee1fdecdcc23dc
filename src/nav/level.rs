//! Attitude levelling of the DVL velocity: the conventions, written once.
//!
//! Frames: body FRD (x forward, y starboard, z down), navigation NED.
//! Angles (right-handed about the body axes, the aerospace ZYX sequence):
//! * roll φ about x, positive starboard side down;
//! * pitch θ about y, positive nose up;
//! * heading ψ about z, clockwise from true north seen from above.
//!
//! The body-to-NED rotation is
//!
//! ```text
//! C_nb(φ, θ, ψ) = R_z(ψ) · R_y(θ) · R_x(φ),   v_ned = C_nb · v_frd
//!
//!          | 1   0    0  |          |  cθ  0  sθ |          | cψ −sψ  0 |
//! R_x(φ) = | 0  cφ  −sφ  |  R_y(θ) = |  0   1  0  |  R_z(ψ) = | sψ  cψ  0 |
//!          | 0  sφ   cφ  |          | −sθ  0  cθ |          |  0   0  1 |
//! ```
//!
//! which is nalgebra's `Rotation3::from_euler_angles(roll, pitch, yaw)`
//! (roll applied first, then pitch, then yaw; checked by a test).
//!
//! **Levelling.** The navigator first levels the measured velocity,
//! `v_lev = R_y(θ) · R_x(φ) · v_frd` — the velocity in the *heading frame*
//! (x forward and y starboard, both horizontal; z down) — and then applies
//! the paper's eq. 5 to its horizontal part with ψ = H + β:
//!
//! ```text
//! v_ned = k · R_z(H + β) · R_y(θ) · R_x(φ) · v_frd
//! (V_N + i V_E) = k e^{iβ} · e^{iH} · (v_lev,x + i v_lev,y),   V_D = k · v_lev,z
//! ```
//!
//! **Why k/β identification stays exact.** A baseline's displacement is
//! D = ∫ k e^{iβ} e^{iH} v_lev,h dt = (a1 + i a2) · ∫ e^{iH} v_lev,h dt, with
//! a1 = k cos β, a2 = k sin β: still exactly linear in (a1, a2), with the
//! paper's regressors computed from the *levelled horizontal* velocity. So
//! `calib` and `baselines` are unchanged: they receive levelled integrals.
//! Levelling must come first: k·e^{iβ} is a complex gain on the horizontal
//! plane only, and the vertical component of the body velocity reaches the
//! horizontal through pitch (sin θ · v_z) before the gain applies. The model
//! treats β as a heading offset applied after levelling; a DVL physically
//! yawed by β on the hull (R_y R_x R_z(β) instead of R_z(β) R_y R_x) differs
//! by a horizontal term of order β·(1 − cos θ)·|v| (0.2 % of the speed at
//! θ = 20°, β = 2°; 4·10⁻⁵ at a −4° trim), which the simulator's DVL model
//! contains and the `auv` Monte Carlo measures.
//!
//! **Singular attitudes.** The rotation itself is never singular, but near
//! θ = ±90° heading and roll lose their meaning (gimbal lock) and a heading
//! sensor's ψ is no longer the azimuth of the forward axis. Samples with
//! |θ| > [`MAX_PITCH_DEG`] (or a non-finite angle) are refused and counted.

use crate::nav::config::AttitudeSource;
use crate::nav::dr::HeadingBuffer;
use serde::{Deserialize, Serialize};

/// Pitch beyond which a sample is refused (deg): heading and roll are
/// ill-defined near ±90°.
pub const MAX_PITCH_DEG: f64 = 80.0;

/// Which roll/pitch levelled a DVL sample.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum AttitudeUsed {
    HeadingSensor,
    Autopilot,
    /// None: the velocity was taken as level.
    Level,
}

/// Roll and pitch (rad) at one instant.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Attitude {
    pub roll_rad: f64,
    pub pitch_rad: f64,
}

impl Attitude {
    /// A level vehicle.
    pub const LEVEL: Attitude = Attitude {
        roll_rad: 0.0,
        pitch_rad: 0.0,
    };

    pub fn from_degrees(roll_deg: f64, pitch_deg: f64) -> Attitude {
        Attitude {
            roll_rad: roll_deg.to_radians(),
            pitch_rad: pitch_deg.to_radians(),
        }
    }

    /// Finite, and |pitch| ≤ [`MAX_PITCH_DEG`].
    pub fn is_usable(&self) -> bool {
        self.roll_rad.is_finite()
            && self.pitch_rad.is_finite()
            && self.pitch_rad.abs() <= MAX_PITCH_DEG.to_radians()
    }
}

/// `R_y(θ) · R_x(φ) · v`: a body-FRD vector in the heading frame
/// (horizontal forward, horizontal starboard, down).
pub fn level_frd(v_frd: [f64; 3], att: Attitude) -> [f64; 3] {
    let (sr, cr) = att.roll_rad.sin_cos();
    let (sp, cp) = att.pitch_rad.sin_cos();
    let [x, y, z] = v_frd;
    // R_x(φ)
    let (y1, z1) = (cr * y - sr * z, sr * y + cr * z);
    // R_y(θ)
    [cp * x + sp * z1, y1, -sp * x + cp * z1]
}

/// The inverse of [`level_frd`]: a heading-frame vector in body FRD,
/// `R_x(φ)ᵀ · R_y(θ)ᵀ · v`.
pub fn unlevel_to_frd(v_lev: [f64; 3], att: Attitude) -> [f64; 3] {
    let (sr, cr) = att.roll_rad.sin_cos();
    let (sp, cp) = att.pitch_rad.sin_cos();
    let [x, y, z] = v_lev;
    let (x1, z1) = (cp * x - sp * z, sp * x + cp * z);
    [x1, cr * y + sr * z1, -sr * y + cr * z1]
}

/// `C_nb · v_frd = R_z(ψ) · R_y(θ) · R_x(φ) · v_frd`: a body vector in NED.
pub fn frd_to_ned(v_frd: [f64; 3], att: Attitude, heading_rad: f64) -> [f64; 3] {
    let l = level_frd(v_frd, att);
    let (s, c) = heading_rad.sin_cos();
    [c * l[0] - s * l[1], s * l[0] + c * l[1], l[2]]
}

/// `C_nbᵀ · v_ned`: a NED vector in the body frame.
pub fn ned_to_frd(v_ned: [f64; 3], att: Attitude, heading_rad: f64) -> [f64; 3] {
    let (s, c) = heading_rad.sin_cos();
    let [n, e, d] = v_ned;
    unlevel_to_frd([c * n + s * e, -s * n + c * e, d], att)
}

/// A short history of roll/pitch samples, interpolated to a DVL sample's
/// time of validity with exactly the heading's rules ([`HeadingBuffer`]):
/// interpolated between the bracketing samples, the nearest one within
/// `max_age` outside the history, and a hole wider than `2 × max_age`
/// never bridged (`None`). Roll is interpolated the short way round ±180°.
#[derive(Debug, Clone)]
pub struct AttitudeBuffer {
    roll: HeadingBuffer,
    pitch: HeadingBuffer,
    seen: bool,
}

impl AttitudeBuffer {
    pub fn new(capacity: usize, max_age_us: u64) -> Self {
        AttitudeBuffer {
            roll: HeadingBuffer::new(capacity, max_age_us),
            pitch: HeadingBuffer::new(capacity, max_age_us),
            seen: false,
        }
    }

    /// Add roll and pitch (deg). Non-finite values and out-of-order samples
    /// are dropped (false). A pitch beyond ±90° is not an attitude: dropped.
    pub fn push(&mut self, time_us: u64, roll_deg: f64, pitch_deg: f64) -> bool {
        if !(roll_deg.is_finite() && pitch_deg.is_finite() && pitch_deg.abs() <= 90.0) {
            return false;
        }
        if self.roll.latest().is_some_and(|(t, _)| time_us < t) {
            return false;
        }
        let ok = self.roll.push(time_us, roll_deg.to_radians())
            && self.pitch.push(time_us, pitch_deg.to_radians());
        self.seen |= ok;
        ok
    }

    /// Whether this source ever gave an attitude.
    pub fn seen(&self) -> bool {
        self.seen
    }

    /// Roll and pitch at `time_us`, or `None` when stale (see the type).
    pub fn at(&self, time_us: u64) -> Option<Attitude> {
        Some(Attitude {
            roll_rad: self.roll.at(time_us)?.heading_rad,
            pitch_rad: self.pitch.at(time_us)?.heading_rad,
        })
    }
}

/// Roll and pitch at time of validity `t` by `[nav] attitude_source`, from
/// the heading sensor's and the autopilot's buffers, and which source gave
/// them; `None` when the configured source has no fresh attitude (never
/// bridged). `auto` takes the heading sensor's, else the autopilot's, else
/// level. One rule for the navigator and the smoother.
pub fn select(
    source: AttitudeSource,
    sensor: &AttitudeBuffer,
    autopilot: &AttitudeBuffer,
    t: u64,
) -> Option<(Attitude, AttitudeUsed)> {
    let from_sensor = || sensor.at(t).map(|a| (a, AttitudeUsed::HeadingSensor));
    let from_autopilot = || autopilot.at(t).map(|a| (a, AttitudeUsed::Autopilot));
    match source {
        AttitudeSource::Level => Some((Attitude::LEVEL, AttitudeUsed::Level)),
        AttitudeSource::HeadingSensor => from_sensor(),
        AttitudeSource::Autopilot => from_autopilot(),
        AttitudeSource::Auto => from_sensor()
            .or_else(from_autopilot)
            .or(Some((Attitude::LEVEL, AttitudeUsed::Level))),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Matrix3, Rotation3, Vector3};
    use proptest::prelude::*;

    fn rx(a: f64) -> Matrix3<f64> {
        let (s, c) = a.sin_cos();
        Matrix3::new(1.0, 0.0, 0.0, 0.0, c, -s, 0.0, s, c)
    }
    fn ry(a: f64) -> Matrix3<f64> {
        let (s, c) = a.sin_cos();
        Matrix3::new(c, 0.0, s, 0.0, 1.0, 0.0, -s, 0.0, c)
    }
    fn rz(a: f64) -> Matrix3<f64> {
        let (s, c) = a.sin_cos();
        Matrix3::new(c, -s, 0.0, s, c, 0.0, 0.0, 0.0, 1.0)
    }

    fn close(a: [f64; 3], b: [f64; 3], tol: f64) -> bool {
        a.iter().zip(b.iter()).all(|(x, y)| (x - y).abs() <= tol)
    }

    #[test]
    fn known_values() {
        // Nose up 30°, moving along the body x axis at 2 m/s: 1.732 m/s
        // forward over ground and climbing 1 m/s (down = −1).
        let v = level_frd([2.0, 0.0, 0.0], Attitude::from_degrees(0.0, 30.0));
        assert!(close(v, [3f64.sqrt(), 0.0, -1.0], 1e-12), "{v:?}");
        // Rolled 90° starboard down: body y points down.
        let v = level_frd([0.0, 1.0, 0.0], Attitude::from_degrees(90.0, 0.0));
        assert!(close(v, [0.0, 0.0, 1.0], 1e-12), "{v:?}");
        // Heading east, nose down 10°: body x is east and down.
        let v = frd_to_ned(
            [1.0, 0.0, 0.0],
            Attitude::from_degrees(0.0, -10.0),
            90f64.to_radians(),
        );
        let (s, c) = 10f64.to_radians().sin_cos();
        assert!(close(v, [0.0, c, s], 1e-12), "{v:?}");
        // The issue's 10° pitch: a level reading under-reads the speed by 1.5 %.
        let v = level_frd([1.0, 0.0, 0.0], Attitude::from_degrees(0.0, 10.0));
        assert!((1.0 - v[0] - 0.0152).abs() < 1e-4, "{v:?}");
    }

    #[test]
    fn nalgebra_from_euler_angles_is_zyx_like_ours() {
        for &(r, p, y) in &[(0.1, -0.3, 2.0), (-1.2, 0.7, -2.9), (0.0, 1.3, 0.4)] {
            let ours = rz(y) * ry(p) * rx(r);
            let na = Rotation3::from_euler_angles(r, p, y);
            assert!((ours - na.matrix()).abs().max() < 1e-12);
            let v = Vector3::new(0.3, -1.1, 0.25);
            let want = ours * v;
            let got = frd_to_ned(
                [v.x, v.y, v.z],
                Attitude {
                    roll_rad: r,
                    pitch_rad: p,
                },
                y,
            );
            assert!(close(got, [want.x, want.y, want.z], 1e-12));
        }
    }

    proptest! {
        #[test]
        fn levelling_matches_independent_rotations(
            r in -3.1f64..3.1, p in -1.5f64..1.5, h in -10.0f64..10.0,
            x in -5.0f64..5.0, y in -5.0f64..5.0, z in -5.0f64..5.0,
        ) {
            let att = Attitude { roll_rad: r, pitch_rad: p };
            let v = Vector3::new(x, y, z);
            let lev = ry(p) * rx(r) * v;
            prop_assert!(close(level_frd([x, y, z], att), [lev.x, lev.y, lev.z], 1e-9));
            let ned = Rotation3::from_euler_angles(r, p, h) * v;
            let got = frd_to_ned([x, y, z], att, h);
            prop_assert!(close(got, [ned.x, ned.y, ned.z], 1e-9));
            // Heading wraps: h and h ± 2π give the same vector.
            let wrapped = frd_to_ned([x, y, z], att, h + std::f64::consts::TAU);
            prop_assert!(close(got, wrapped, 1e-9));
            // Round trips.
            prop_assert!(close(ned_to_frd(got, att, h), [x, y, z], 1e-9));
            prop_assert!(close(unlevel_to_frd(level_frd([x, y, z], att), att), [x, y, z], 1e-9));
            // A rotation keeps the length.
            let n = (got[0].powi(2) + got[1].powi(2) + got[2].powi(2)).sqrt();
            prop_assert!((n - v.norm()).abs() < 1e-9);
        }
    }

    #[test]
    fn sweep_toward_90_deg_pitch_refuses_the_singular_cases() {
        let mut refused = 0;
        let mut used = 0;
        for i in -900..=900 {
            let pitch_deg = i as f64 * 0.1;
            let a = Attitude::from_degrees(5.0, pitch_deg);
            if a.is_usable() {
                used += 1;
                assert!(pitch_deg.abs() <= MAX_PITCH_DEG + 1e-9);
                // Still an exact rotation where it is used.
                let v = level_frd([1.0, 0.0, 0.0], a);
                assert!((v[0] - a.pitch_rad.cos()).abs() < 1e-12);
            } else {
                refused += 1;
                assert!(pitch_deg.abs() > MAX_PITCH_DEG);
            }
        }
        assert_eq!(refused, 2 * 100); // (80°, 90°] on both sides
        assert_eq!(used, 1601);
        assert!(!Attitude::from_degrees(f64::NAN, 0.0).is_usable());
        assert!(!Attitude::from_degrees(0.0, f64::INFINITY).is_usable());
    }

    #[test]
    fn buffer_interpolates_and_never_bridges_a_stale_hole() {
        let mut b = AttitudeBuffer::new(16, 500_000);
        assert!(!b.seen() && b.at(0).is_none());
        assert!(b.push(1_000_000, 179.0, 10.0));
        assert!(b.push(1_100_000, -179.0, 12.0));
        assert!(b.seen());
        let a = b.at(1_050_000).unwrap();
        // Roll the short way round ±180°, pitch linearly.
        assert!(
            (a.roll_rad.to_degrees().abs() - 180.0).abs() < 1e-9,
            "{a:?}"
        );
        assert!((a.pitch_rad.to_degrees() - 11.0).abs() < 1e-9);
        // Nearest within max age, nothing beyond.
        assert!(b.at(1_500_000).is_some());
        assert!(b.at(1_700_000).is_none());
        // A hole wider than 2 × max age is not bridged.
        assert!(b.push(3_000_000, 0.0, 0.0));
        assert!(b.at(2_000_000).is_none());
        // Bad samples are dropped.
        assert!(!b.push(3_100_000, f64::NAN, 0.0));
        assert!(!b.push(3_100_000, 0.0, 95.0));
        assert!(!b.push(2_900_000, 0.0, 0.0), "out of order");
    }
}
