//! The navigator's warnings as a typed enum: one variant per situation,
//! carrying its numbers. `Display` gives the one-line text that goes to the
//! log and, prefixed with `reckon: `, to the GCS as STATUSTEXT.

use crate::nav::calib::{BaselineKind, CalibError};
use crate::nav::deviation::DeviationRefusal;
use crate::nav::level::AttitudeUsed;
use serde::{Deserialize, Serialize};
use std::fmt;

/// Something the navigator wants a human to know (carried by
/// [`NavEvent::Warning`](crate::nav::NavEvent::Warning)).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum NavWarning {
    /// No heading (fresh enough) at a DVL sample's time of validity.
    NoHeadingAtDvlTime,
    /// The DVL velocity became usable again.
    DvlVelocityValidAgain,
    /// The DVL reported no bottom lock (invalid velocity).
    BottomLockLost,
    /// The DVL velocity was not finite or faster than `max_speed_m_s`.
    DvlVelocityAbsurd,
    /// A valid DVL velocity that cannot be used for want of heading.
    DvlVelocityWithoutHeading,
    /// The dead reckoner refused a step (non-finite value, near a pole):
    /// the text of its [`GeoError`](crate::geo::GeoError).
    DeadReckoningStepRefused { reason: String },
    /// A gap in valid DVL velocity longer than `bridge_max_s`.
    DvlGapNotBridged { gap_s: f64 },
    /// A surface fix too far from the dead-reckoned position, refused.
    GpsFixFarFromDeadReckoning { distance_m: f64, limit_m: f64 },
    /// `fixes` consistent fixes far from the dead reckoning: GPS accepted.
    DeadReckoningDrifted { fixes: usize, distance_m: f64 },
    /// The GPS smoothing filter refused a fix as a glitch.
    GpsFixGlitch { lat_deg: f64, lon_deg: f64 },
    /// A dive baseline spanned a DVL gap longer than `bridge_max_s`.
    DiveBaselineDiscarded { bridge_max_s: f64 },
    /// A baseline's net displacement is below `calibration.min_baseline_m`.
    BaselineTooShort {
        kind: BaselineKind,
        net_m: f64,
        min_m: f64,
    },
    /// Identification of k and β failed on this baseline set.
    NotReidentified {
        kind: BaselineKind,
        error: CalibError,
    },
    /// `heading_model = "deviation"`: a heading-deviation model was
    /// identified and is now applied per sample.
    DeviationAdopted {
        harmonics: u8,
        baselines: u32,
        /// Largest departure of β(H) from a constant correction (deg).
        max_departure_deg: f64,
    },
    /// `heading_model = "deviation"`: no deviation model could be
    /// identified (heading coverage, too few baselines); the model in use
    /// (`kept_model`) or the constant k, β stays.
    DeviationRefused {
        error: DeviationRefusal,
        kept_model: bool,
    },
    /// The published position moved by more than its σ between two
    /// consecutive solutions without a dead-reckoning step explaining it
    /// (a bridged gap, a GPS filter restart, …): `reset_counter` was bumped.
    PositionJump {
        distance_m: f64,
        sigma_m: f64,
        reset_counter: u8,
    },
    /// The roll/pitch used to level the DVL velocity now comes from
    /// `source` (`attitude_source = "auto"`: announced on every change;
    /// `Level` means no fresh attitude: the vehicle is taken as level).
    AttitudeSource { source: AttitudeUsed },
    /// A valid DVL velocity that cannot be used for want of a fresh
    /// attitude from the configured `attitude_source`.
    DvlVelocityWithoutAttitude,
    /// The attitude at a DVL sample's time of validity is beyond
    /// ±`MAX_PITCH_DEG` (or not finite): the sample is refused and counted.
    AttitudeOutOfRange { pitch_deg: f64 },
}

impl NavWarning {
    /// A stable name for the situation, without its numbers.
    pub fn kind(&self) -> &'static str {
        match self {
            NavWarning::NoHeadingAtDvlTime => "no_heading_at_dvl_time",
            NavWarning::DvlVelocityValidAgain => "dvl_velocity_valid_again",
            NavWarning::BottomLockLost => "bottom_lock_lost",
            NavWarning::DvlVelocityAbsurd => "dvl_velocity_absurd",
            NavWarning::DvlVelocityWithoutHeading => "dvl_velocity_without_heading",
            NavWarning::DeadReckoningStepRefused { .. } => "dead_reckoning_step_refused",
            NavWarning::DvlGapNotBridged { .. } => "dvl_gap_not_bridged",
            NavWarning::GpsFixFarFromDeadReckoning { .. } => "gps_fix_far_from_dead_reckoning",
            NavWarning::DeadReckoningDrifted { .. } => "dead_reckoning_drifted",
            NavWarning::GpsFixGlitch { .. } => "gps_fix_glitch",
            NavWarning::DiveBaselineDiscarded { .. } => "dive_baseline_discarded",
            NavWarning::BaselineTooShort { .. } => "baseline_too_short",
            NavWarning::NotReidentified { .. } => "not_reidentified",
            NavWarning::PositionJump { .. } => "position_jump",
            NavWarning::DeviationAdopted { .. } => "deviation_adopted",
            NavWarning::DeviationRefused { .. } => "deviation_refused",
            NavWarning::AttitudeSource { .. } => "attitude_source",
            NavWarning::DvlVelocityWithoutAttitude => "dvl_velocity_without_attitude",
            NavWarning::AttitudeOutOfRange { .. } => "attitude_out_of_range",
        }
    }
}

/// How a baseline kind is named in warnings and calibration reasons.
pub(crate) fn baseline_kind_text(kind: BaselineKind) -> &'static str {
    match kind {
        BaselineKind::SurfaceLeg => "surface leg",
        BaselineKind::Dive => "dive",
    }
}

impl fmt::Display for NavWarning {
    /// Long by design: one arm per warning, each its log and STATUSTEXT wording.
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            NavWarning::PositionJump {
                distance_m,
                sigma_m,
                reset_counter,
            } => write!(
                f,
                "position jumped {distance_m:.1} m (σ {sigma_m:.1} m): reset_counter {reset_counter}"
            ),
            NavWarning::DeviationAdopted {
                harmonics,
                baselines,
                max_departure_deg,
            } => write!(
                f,
                "deviation model on: {harmonics} harmonic(s), ±{max_departure_deg:.1}° ({baselines} baselines; β(H) departs from a constant β by up to that)"
            ),
            // Long: the GCS gets it whole, in STATUSTEXT chunks.
            NavWarning::DeviationRefused { error, kept_model } => write!(
                f,
                "deviation refused: do a compass swing: {error}; {}; {}",
                if *kept_model {
                    "keeping the deviation model in use"
                } else {
                    "keeping the constant k, β"
                },
                error.advice()
            ),
            NavWarning::AttitudeSource { source } => match source {
                AttitudeUsed::HeadingSensor => f.write_str("attitude: heading sensor roll/pitch"),
                AttitudeUsed::Autopilot => f.write_str("attitude: autopilot roll/pitch"),
                AttitudeUsed::Level => f.write_str("no roll/pitch: DVL taken as level"),
            },
            NavWarning::DvlVelocityWithoutAttitude => {
                f.write_str("no fresh roll/pitch at the DVL time: not integrating")
            }
            NavWarning::AttitudeOutOfRange { pitch_deg } => {
                write!(f, "pitch {pitch_deg:.1} deg beyond ±80: DVL sample refused")
            }
            NavWarning::NoHeadingAtDvlTime => {
                f.write_str("no heading at the DVL time of validity: not integrating")
            }
            NavWarning::DvlVelocityValidAgain => f.write_str("DVL velocity valid again"),
            NavWarning::BottomLockLost => f.write_str(
                "DVL bottom lock lost: coasting, then holding position; uncertainty growing",
            ),
            NavWarning::DvlVelocityAbsurd => {
                f.write_str("DVL velocity absurd or not finite: rejected")
            }
            NavWarning::DvlVelocityWithoutHeading => {
                f.write_str("DVL velocity unusable without heading")
            }
            NavWarning::DeadReckoningStepRefused { reason } => {
                write!(f, "dead-reckoning step refused: {reason}")
            }
            NavWarning::DvlGapNotBridged { gap_s } => write!(
                f,
                "DVL gap of {gap_s:.0} s not bridged: baselines across it discarded"
            ),
            NavWarning::GpsFixFarFromDeadReckoning {
                distance_m,
                limit_m,
            } => write!(
                f,
                "GPS fix {distance_m:.0} m from the dead-reckoned position (limit {limit_m:.0} m): rejected as a glitch"
            ),
            NavWarning::DeadReckoningDrifted { fixes, distance_m } => write!(
                f,
                "{fixes} consistent GPS fixes {distance_m:.0} m from the dead-reckoned position: the dead reckoning drifted, accepting GPS"
            ),
            NavWarning::GpsFixGlitch { lat_deg, lon_deg } => write!(
                f,
                "GPS fix rejected as a glitch ({lat_deg:.5}, {lon_deg:.5})"
            ),
            NavWarning::DiveBaselineDiscarded { bridge_max_s } => write!(
                f,
                "dive baseline discarded: DVL gap longer than {bridge_max_s:.0} s during the dive"
            ),
            NavWarning::BaselineTooShort { kind, net_m, min_m } => write!(
                f,
                "{} baseline too short ({net_m:.0} m net, need {min_m:.0} m): k, β not re-identified",
                baseline_kind_text(*kind)
            ),
            NavWarning::NotReidentified { kind, error } => write!(
                f,
                "{}: k, β not re-identified: {error}",
                baseline_kind_text(*kind)
            ),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn display_keeps_the_wording_the_gcs_sees() {
        let cases = [
            (
                NavWarning::GpsFixFarFromDeadReckoning {
                    distance_m: 61.4,
                    limit_m: 25.0,
                },
                "GPS fix 61 m from the dead-reckoned position (limit 25 m): rejected as a glitch",
            ),
            (
                NavWarning::DeadReckoningDrifted {
                    fixes: 5,
                    distance_m: 120.0,
                },
                "5 consistent GPS fixes 120 m from the dead-reckoned position: the dead reckoning drifted, accepting GPS",
            ),
            (
                NavWarning::GpsFixGlitch {
                    lat_deg: -36.8,
                    lon_deg: 174.7,
                },
                "GPS fix rejected as a glitch (-36.80000, 174.70000)",
            ),
            (
                NavWarning::BaselineTooShort {
                    kind: BaselineKind::SurfaceLeg,
                    net_m: 12.3,
                    min_m: 50.0,
                },
                "surface leg baseline too short (12 m net, need 50 m): k, β not re-identified",
            ),
            (
                NavWarning::NotReidentified {
                    kind: BaselineKind::Dive,
                    error: CalibError::Singular,
                },
                "dive: k, β not re-identified: identification is ill-conditioned or not finite",
            ),
            (
                NavWarning::DvlGapNotBridged { gap_s: 75.2 },
                "DVL gap of 75 s not bridged: baselines across it discarded",
            ),
            (
                NavWarning::DiveBaselineDiscarded { bridge_max_s: 60.0 },
                "dive baseline discarded: DVL gap longer than 60 s during the dive",
            ),
            (
                NavWarning::DeviationRefused {
                    error: DeviationRefusal::Coverage {
                        term: "s1".into(),
                        worst_sigma_deg: 4.26,
                        max_sigma_deg: 1.0,
                    },
                    kept_model: false,
                },
                "deviation refused: do a compass swing: the baselines' heading coverage cannot separate the deviation terms (1σ 4.26° > 1.00° on s1); keeping the constant k, β; do a compass swing at the surface with GPS (a slow circle, or a box of 100–150 m sides) and survey at several headings",
            ),
            (
                NavWarning::DeviationAdopted {
                    harmonics: 2,
                    baselines: 14,
                    max_departure_deg: 3.42,
                },
                "deviation model on: 2 harmonic(s), ±3.4° (14 baselines; β(H) departs from a constant β by up to that)",
            ),
            (
                NavWarning::BottomLockLost,
                "DVL bottom lock lost: coasting, then holding position; uncertainty growing",
            ),
        ];
        for (w, text) in cases {
            assert_eq!(w.to_string(), text);
        }
    }

    #[test]
    fn kind_ignores_the_numbers() {
        let a = NavWarning::DvlGapNotBridged { gap_s: 70.0 };
        let b = NavWarning::DvlGapNotBridged { gap_s: 90.0 };
        assert_eq!(a.kind(), b.kind());
        assert_ne!(a.to_string(), b.to_string());
        assert_ne!(a.kind(), NavWarning::BottomLockLost.kind());
    }
}
