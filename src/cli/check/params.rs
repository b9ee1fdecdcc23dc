//! The autopilot parameters the configured outputs need ([`wanted_params`]),
//! and how a value read back is judged and printed.

use crate::link::config::{OdometryFlavour, OutputsConfig};

/// What a parameter must be for the configured outputs.
#[derive(Debug, Clone, PartialEq)]
pub enum Want {
    /// One of these values.
    OneOf(Vec<i64>),
    /// These bits set.
    Bits(u32),
}

/// One parameter to read, what it must be and for which output.
#[derive(Debug, Clone, PartialEq)]
pub struct ParamWant {
    /// Names to try in order (renamed parameters: the current name first).
    pub names: Vec<String>,
    pub want: Want,
    pub why: String,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Verdict {
    Ok,
    Wrong,
    /// No PARAM_VALUE: unknown on this firmware (or the link lost it).
    NoAnswer,
}

impl ParamWant {
    fn new(names: &[&str], want: Want, why: &str) -> ParamWant {
        ParamWant {
            names: names.iter().map(|s| s.to_string()).collect(),
            want,
            why: why.to_string(),
        }
    }

    pub fn judge(&self, value: Option<(String, f32)>) -> Verdict {
        let Some((_, v)) = value else {
            return Verdict::NoAnswer;
        };
        let good = match &self.want {
            Want::OneOf(vals) => vals.iter().any(|w| (*w as f32 - v).abs() < 0.5),
            Want::Bits(mask) => v >= 0.0 && (v.round() as u32) & mask == *mask,
        };
        if good {
            Verdict::Ok
        } else {
            Verdict::Wrong
        }
    }

    fn wanted(&self) -> String {
        match &self.want {
            Want::OneOf(v) => v
                .iter()
                .map(|x| x.to_string())
                .collect::<Vec<_>>()
                .join(" or "),
            Want::Bits(m) => format!("bits {m:#b} set"),
        }
    }

    pub fn line(&self, value: Option<(String, f32)>, verdict: Verdict) -> String {
        match (value, verdict) {
            (Some((name, v)), Verdict::Ok) => format!("{name} = {v}: ok ({})", self.why),
            (Some((name, v)), _) => {
                format!("{name} = {v}: WRONG, {} needs {}", self.why, self.wanted())
            }
            (None, _) => format!(
                "{}: no answer (not on this firmware?), {} needs {}",
                self.names.join(" / "),
                self.why,
                self.wanted()
            ),
        }
    }
}

/// Merge the wants of several outputs on one parameter: any of their values.
fn add(v: &mut Vec<ParamWant>, w: ParamWant) {
    if let Some(e) = v.iter_mut().find(|e| e.names == w.names) {
        if let (Want::OneOf(a), Want::OneOf(b)) = (&mut e.want, &w.want) {
            for x in b {
                if !a.contains(x) {
                    a.push(*x);
                }
            }
        } else if let (Want::Bits(a), Want::Bits(b)) = (&mut e.want, &w.want) {
            *a |= b;
        }
        if !e.why.contains(&w.why) {
            e.why = format!("{}, {}", e.why, w.why);
        }
    } else {
        v.push(w);
    }
}

/// The parameters to read for these outputs on this kind of autopilot.
/// Long by design: one entry per parameter, each with its reason, read as
/// the table the user's `reckon check` prints.
pub fn wanted_params(o: &OutputsConfig, px4: bool) -> Vec<ParamWant> {
    let mut v = Vec::new();
    if px4 {
        let mut bits = 0u32;
        if o.odometry.enabled && o.odometry.flavour == OdometryFlavour::Px4 {
            bits |= 0b101; // horizontal position + velocity
        }
        if o.vision_position_estimate.enabled {
            bits |= 0b1;
        }
        if bits != 0 {
            add(
                &mut v,
                ParamWant::new(&["EKF2_EV_CTRL"], Want::Bits(bits), "external vision"),
            );
        }
        return v;
    }
    if o.gps_input.enabled {
        let (new, old) = if o.gps_input.gps_id == 0 {
            ("GPS1_TYPE", "GPS_TYPE")
        } else {
            ("GPS2_TYPE", "GPS_TYPE2")
        };
        add(
            &mut v,
            ParamWant::new(&[new, old], Want::OneOf(vec![14]), "gps_input"),
        );
        add(
            &mut v,
            ParamWant::new(&["EK3_SRC1_POSXY"], Want::OneOf(vec![3]), "gps_input"),
        );
        add(
            &mut v,
            ParamWant::new(&["EK3_SRC1_VELXY"], Want::OneOf(vec![3]), "gps_input"),
        );
        // Read for the handover line (what the vehicle will do): any valid value.
        add(
            &mut v,
            ParamWant::new(
                &["GPS_AUTO_SWITCH"],
                Want::OneOf(vec![0, 1, 2, 4]),
                "the surface handover",
            ),
        );
        add(
            &mut v,
            ParamWant::new(
                &["GPS_PRIMARY"],
                Want::OneOf(vec![0, 1]),
                "the surface handover",
            ),
        );
    }
    let vel = o.vision_position_delta.enabled || o.vision_speed_estimate.enabled;
    let pos = o.vision_position_estimate.enabled || o.global_vision_position_estimate.enabled;
    let odo = o.odometry.enabled && o.odometry.flavour == OdometryFlavour::Ardupilot;
    if vel || pos || odo {
        let why = if odo {
            "odometry"
        } else if pos {
            "vision_position_estimate"
        } else {
            "vision velocity"
        };
        add(
            &mut v,
            ParamWant::new(&["VISO_TYPE"], Want::OneOf(vec![1]), why),
        );
    }
    if vel {
        add(
            &mut v,
            ParamWant::new(&["EK3_SRC1_VELXY"], Want::OneOf(vec![6]), "vision velocity"),
        );
    }
    if pos || odo {
        let why = if odo {
            "odometry"
        } else {
            "vision_position_estimate"
        };
        add(
            &mut v,
            ParamWant::new(&["EK3_SRC1_POSXY"], Want::OneOf(vec![6]), why),
        );
    }
    if odo {
        add(
            &mut v,
            ParamWant::new(&["EK3_SRC1_VELXY"], Want::OneOf(vec![6]), "odometry"),
        );
    }
    v
}
