//! How the DVL sits on the vehicle: per-axis signs, then a yaw offset and
//! an optional fixed tilt (roll/pitch of the DVL relative to the vehicle).
//!
//! Applied after parsing, to DVL and water-track samples:
//! 1. `axis_signs` map the device's axes to the DVL's own FRD axes (for
//!    vendors whose axes are unconfirmed: Nortek, Cerulean). `[1, -1, -1]`
//!    turns a forward-port-up device frame into FRD.
//! 2. `yaw_deg` (degrees clockwise, seen from above, from vehicle forward to
//!    DVL forward) rotates DVL-frame vectors into the vehicle frame:
//!    `v_vehicle = Rz(yaw) · v_dvl`. A DVL whose forward points to starboard
//!    (yaw 90°) reporting (1, 0, 0) means the vehicle moves to starboard.
//! 3. `roll_deg`, `pitch_deg` (default 0): a DVL mounted tilted on the hull,
//!    with the conventions of the vehicle attitude (`src/nav/level.rs`:
//!    roll about x starboard down, pitch about y nose up, ZYX):
//!    `v_vehicle = Rz(yaw) · Ry(pitch) · Rx(roll) · S · v_device`. All three
//!    axes are rotated; the navigator then levels the vehicle-frame vector
//!    with the vehicle's own roll and pitch.
//!
//! In TOML:
//! ```toml
//! [dvl.mounting]
//! yaw_deg = 45.0
//! axis_signs = [1, -1, -1]
//! pitch_deg = 0.0   # DVL tilted nose-up relative to the vehicle (deg)
//! roll_deg = 0.0
//! ```

use crate::sample::DvlSample;
use serde::{Deserialize, Serialize};

/// DVL mounting: per-axis signs then yaw offset. Deserialises with unknown
/// fields denied and signs checked to be ±1.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "MountingFields")]
pub struct Mounting {
    /// Degrees clockwise from vehicle forward to DVL forward.
    pub yaw_deg: f64,
    /// Sign applied to the device's x, y, z before the rotation (each ±1).
    pub axis_signs: [i8; 3],
    /// Fixed tilt of the DVL relative to the vehicle (deg): roll about x
    /// (starboard down), pitch about y (nose up); applied before the yaw.
    #[serde(default)]
    pub roll_deg: f64,
    #[serde(default)]
    pub pitch_deg: f64,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields, default)]
struct MountingFields {
    yaw_deg: f64,
    axis_signs: [i8; 3],
    roll_deg: f64,
    pitch_deg: f64,
}

impl Default for MountingFields {
    fn default() -> Self {
        Self {
            yaw_deg: 0.0,
            axis_signs: [1, 1, 1],
            roll_deg: 0.0,
            pitch_deg: 0.0,
        }
    }
}

impl TryFrom<MountingFields> for Mounting {
    type Error = String;
    fn try_from(f: MountingFields) -> Result<Self, String> {
        Mounting::new(f.yaw_deg, f.axis_signs)?.with_tilt_deg(f.roll_deg, f.pitch_deg)
    }
}

impl Default for Mounting {
    fn default() -> Self {
        Self {
            yaw_deg: 0.0,
            axis_signs: [1, 1, 1],
            roll_deg: 0.0,
            pitch_deg: 0.0,
        }
    }
}

impl Mounting {
    /// Checked constructor: finite yaw, signs ±1.
    pub fn new(yaw_deg: f64, axis_signs: [i8; 3]) -> Result<Self, String> {
        if !yaw_deg.is_finite() {
            return Err(format!("mounting yaw_deg must be finite, got {yaw_deg}"));
        }
        if axis_signs.iter().any(|s| *s != 1 && *s != -1) {
            return Err(format!(
                "mounting axis_signs must each be 1 or -1, got {axis_signs:?}"
            ));
        }
        Ok(Self {
            yaw_deg,
            axis_signs,
            roll_deg: 0.0,
            pitch_deg: 0.0,
        })
    }

    /// The same mounting with a fixed tilt (deg, each finite and within ±90°).
    pub fn with_tilt_deg(self, roll_deg: f64, pitch_deg: f64) -> Result<Self, String> {
        for (name, v) in [("roll_deg", roll_deg), ("pitch_deg", pitch_deg)] {
            if !(v.is_finite() && v.abs() <= 90.0) {
                return Err(format!("mounting {name} must be within ±90°, got {v}"));
            }
        }
        Ok(Self {
            roll_deg,
            pitch_deg,
            ..self
        })
    }

    /// A yaw offset only.
    pub fn from_yaw_deg(yaw_deg: f64) -> Self {
        Self {
            yaw_deg,
            ..Self::default()
        }
    }

    pub fn is_identity(&self) -> bool {
        self.yaw_deg == 0.0
            && self.axis_signs == [1, 1, 1]
            && self.roll_deg == 0.0
            && self.pitch_deg == 0.0
    }

    /// `r_vehicle_from_device` = Rz(yaw)·Ry(pitch)·Rx(roll)·diag(signs), row-major 3×3.
    pub fn matrix(&self) -> [[f64; 3]; 3] {
        let (s, c) = self.yaw_deg.to_radians().sin_cos();
        let (sp, cp) = self.pitch_deg.to_radians().sin_cos();
        let (sr, cr) = self.roll_deg.to_radians().sin_cos();
        // Rz(yaw)·Ry(pitch)·Rx(roll), written out (ZYX).
        let rz = [
            [c * cp, c * sp * sr - s * cr, c * sp * cr + s * sr],
            [s * cp, s * sp * sr + c * cr, s * sp * cr - c * sr],
            [-sp, cp * sr, cp * cr],
        ];
        let mut m = [[0.0; 3]; 3];
        for (i, row) in m.iter_mut().enumerate() {
            for (j, v) in row.iter_mut().enumerate() {
                *v = rz[i][j] * f64::from(self.axis_signs[j]);
            }
        }
        m
    }

    /// A vector in the device frame, in the vehicle FRD frame.
    pub fn apply_vector(&self, v: [f64; 3]) -> [f64; 3] {
        let m = self.matrix();
        let mut out = [0.0; 3];
        for (i, o) in out.iter_mut().enumerate() {
            *o = m[i][0] * v[0] + m[i][1] * v[1] + m[i][2] * v[2];
        }
        out
    }

    /// The sample with velocity (and covariance, `M C Mᵀ`) in the vehicle frame.
    pub fn apply(&self, s: &DvlSample) -> DvlSample {
        let mut out = *s;
        out.velocity_frd_m_s = self.apply_vector(s.velocity_frd_m_s);
        if let Some(c) = s.covariance_frd {
            let m = self.matrix();
            let mut r = [0.0; 9];
            for i in 0..3 {
                for j in 0..3 {
                    let mut acc = 0.0;
                    for k in 0..3 {
                        for l in 0..3 {
                            acc += m[i][k] * c[k * 3 + l] * m[j][l];
                        }
                    }
                    r[i * 3 + j] = acc;
                }
            }
            out.covariance_frd = Some(r);
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sensors::dvl;

    fn close(a: [f64; 3], b: [f64; 3]) -> bool {
        a.iter().zip(b).all(|(x, y)| (x - y).abs() < 1e-12)
    }

    #[test]
    fn yaw_90_maps_dvl_forward_to_vehicle_starboard() {
        let m = Mounting::from_yaw_deg(90.0);
        assert!(close(m.apply_vector([1.0, 0.0, 0.0]), [0.0, 1.0, 0.0]));
        assert!(close(m.apply_vector([0.0, 1.0, 0.0]), [-1.0, 0.0, 0.0]));
        assert!(close(m.apply_vector([0.0, 0.0, 0.3]), [0.0, 0.0, 0.3]));
        let m = Mounting::from_yaw_deg(-45.0);
        let h = 0.5f64.sqrt();
        assert!(close(m.apply_vector([1.0, 0.0, 0.0]), [h, -h, 0.0]));
    }

    #[test]
    fn signs_then_yaw_and_covariance_rotates() {
        let m = Mounting::new(180.0, [1, -1, -1]).unwrap();
        assert!(close(m.apply_vector([1.0, 2.0, 3.0]), [-1.0, 2.0, -3.0]));
        let mut s = dvl(5, [1.0, 0.0, 0.0], true);
        s.covariance_frd = Some([4.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 9.0]);
        let r = Mounting::from_yaw_deg(90.0).apply(&s);
        let c = r.covariance_frd.unwrap();
        assert!(
            (c[0] - 1.0).abs() < 1e-12 && (c[4] - 4.0).abs() < 1e-12 && (c[8] - 9.0).abs() < 1e-12
        );
        assert_eq!(r.time_us, 5);
    }

    #[test]
    fn deserialises_with_defaults_and_denies_unknown_fields() {
        let m: Mounting = toml::from_str("yaw_deg = 12.5").unwrap();
        assert_eq!(m, Mounting::from_yaw_deg(12.5));
        let m: Mounting = toml::from_str("axis_signs = [1, -1, -1]").unwrap();
        assert_eq!(m.axis_signs, [1, -1, -1]);
        assert!(toml::from_str::<Mounting>("yaw = 1.0").is_err());
        assert!(toml::from_str::<Mounting>("axis_signs = [1, 2, 1]").is_err());
        assert!(Mounting::default().is_identity());
        let m: Mounting = toml::from_str("pitch_deg = -5.0\nroll_deg = 1.5").unwrap();
        assert_eq!((m.roll_deg, m.pitch_deg), (1.5, -5.0));
        assert!(!m.is_identity());
        assert!(toml::from_str::<Mounting>("pitch_deg = 120.0").is_err());
    }

    #[test]
    fn tilt_is_the_zyx_rotation_of_the_attitude_convention() {
        let m = Mounting::new(30.0, [1, 1, 1])
            .unwrap()
            .with_tilt_deg(-7.0, 12.0)
            .unwrap();
        let na = nalgebra::Rotation3::from_euler_angles(
            (-7f64).to_radians(),
            12f64.to_radians(),
            30f64.to_radians(),
        );
        let v = nalgebra::Vector3::new(0.4, -1.2, 0.3);
        let want = na * v;
        assert!(close(
            m.apply_vector([v.x, v.y, v.z]),
            [want.x, want.y, want.z]
        ));
        // A DVL pitched 10° nose-down on a level vehicle moving forward
        // reads a forward and a down component.
        let m = Mounting::default().with_tilt_deg(0.0, -10.0).unwrap();
        let (s, c) = 10f64.to_radians().sin_cos();
        // device sees (c, 0, -s)·1 m/s; the vehicle frame gets (1, 0, 0).
        assert!(close(m.apply_vector([c, 0.0, -s]), [1.0, 0.0, 0.0]));
    }
}
