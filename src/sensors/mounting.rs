//! How the DVL sits on the vehicle: per-axis signs, then a yaw offset.
//!
//! Applied after parsing, to DVL and water-track samples:
//! 1. `axis_signs` map the device's axes to the DVL's own FRD axes (for
//!    vendors whose axes are unconfirmed: Nortek, Cerulean). `[1, -1, -1]`
//!    turns a forward-port-up device frame into FRD.
//! 2. `yaw_deg` (degrees clockwise, seen from above, from vehicle forward to
//!    DVL forward) rotates DVL-frame vectors into the vehicle frame:
//!    `v_vehicle = Rz(yaw) · v_dvl`. A DVL whose forward points to starboard
//!    (yaw 90°) reporting (1, 0, 0) means the vehicle moves to starboard.
//!
//! In TOML:
//! ```toml
//! [dvl.mounting]
//! yaw_deg = 45.0
//! axis_signs = [1, -1, -1]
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
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields, default)]
struct MountingFields {
    yaw_deg: f64,
    axis_signs: [i8; 3],
}

impl Default for MountingFields {
    fn default() -> Self {
        Self {
            yaw_deg: 0.0,
            axis_signs: [1, 1, 1],
        }
    }
}

impl TryFrom<MountingFields> for Mounting {
    type Error = String;
    fn try_from(f: MountingFields) -> Result<Self, String> {
        Mounting::new(f.yaw_deg, f.axis_signs)
    }
}

impl Default for Mounting {
    fn default() -> Self {
        Self {
            yaw_deg: 0.0,
            axis_signs: [1, 1, 1],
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
        self.yaw_deg == 0.0 && self.axis_signs == [1, 1, 1]
    }

    /// `r_vehicle_from_device`, row-major 3×3.
    pub fn matrix(&self) -> [[f64; 3]; 3] {
        let (s, c) = self.yaw_deg.to_radians().sin_cos();
        let rz = [[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]];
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
    }
}
