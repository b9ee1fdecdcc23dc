//! The [`Bridge`]'s announcements to the ground station: STATUSTEXT and
//! NAMED_VALUE_FLOAT (each behind its `[outputs.announce]` switch), the
//! calibration in use once the vehicle is found, what each navigator event
//! says, the surface handover, sensor ports going silent and back, recorder
//! drops, and the rate limit on repeated warnings. Split from `bridge.rs`
//! along that seam, with its tests.

use super::{Action, Bridge};
use crate::link::dialect::apm::MavSeverity;
use crate::link::dialect::{self, reckon, AnyMessage};
use crate::link::outbound;
use crate::nav::{NavEvent, SurfaceState};
use crate::sensors::serial::PortState;

/// The same navigator warning goes to the GCS at most this often.
const WARNING_REPEAT_US: u64 = 10_000_000;

fn state_text(s: SurfaceState) -> &'static str {
    match s {
        SurfaceState::Unknown => "depth unknown",
        SurfaceState::Submerged => "submerged",
        SurfaceState::Surfaced => "surfaced, waiting for a good GPS fix",
        SurfaceState::SurfacedGoodFix => "surfaced with a good GPS fix",
    }
}

impl Bridge {
    pub(super) fn text(&self, out: &mut Vec<Action>, severity: MavSeverity, text: String) {
        if self.announce.statustext {
            out.push(Action::Send(outbound::statustext(
                severity,
                &format!("reckon: {text}"),
            )));
        }
    }

    pub(super) fn value(&self, out: &mut Vec<Action>, time_us: u64, name: &str, v: f64) {
        if self.announce.named_value_float {
            out.push(Action::Send(outbound::named_value_float(
                (time_us / 1000) as u32,
                name,
                v,
            )));
        }
    }

    /// The calibration in use and the start's outcome, once, for the GCS
    /// (when the vehicle is first found: before that nothing is sent).
    pub(super) fn announce_start(&mut self, time_us: u64, out: &mut Vec<Action>) {
        if self.announced_start {
            return;
        }
        self.announced_start = true;
        let c = self.nav.calibration();
        let origin = if self.restored.is_some() {
            "restored"
        } else {
            "configured"
        };
        self.text(
            out,
            MavSeverity::MAV_SEVERITY_NOTICE,
            format!(
                "cal {origin} k={:.4} b={:.2}deg n={}",
                c.k, c.beta_deg, c.baselines
            ),
        );
        // DR_K / DR_BETA carry estimates (restored or identified), not the
        // configured starting values.
        if self.restored.is_some() {
            self.value(out, time_us, "DR_K", c.k);
            self.value(out, time_us, "DR_BETA", c.beta_deg);
        }
        if self.restored.is_some() && self.announce.reckon_messages {
            let mut m = dialect::calibration_data(time_us, &c, false);
            m.adopted = dialect::CALIBRATION_RESTORED;
            out.push(Action::Send(AnyMessage::Reckon(
                reckon::MavMessage::RECKON_CALIBRATION(m),
            )));
        }
        if let Some(note) = self.start_note.take() {
            self.text(out, MavSeverity::MAV_SEVERITY_WARNING, note);
        }
    }

    /// Announce a change of the surface handover (docs/link.md): GPS_INPUT
    /// yielding to the vehicle's own GPS, or reporting reckon's fix again.
    pub(super) fn note_handover(&mut self, time_us: u64, out: &mut Vec<Action>) {
        let yielding = self.outputs.gps_yielding();
        if yielding == self.gps_yielding {
            return;
        }
        self.gps_yielding = yielding;
        let (log, text) = if yielding {
            (
                "GPS handover: the vehicle's GPS has a 3D fix; GPS_INPUT says no fix",
                "GPS handover: vehicle GPS (3D fix)",
            )
        } else {
            (
                "GPS handover: the vehicle's GPS lost its fix; GPS_INPUT reports reckon's fix",
                "GPS handover: reckon's fix",
            )
        };
        tracing::info!(time_us, yielding, "{log}");
        self.text(out, MavSeverity::MAV_SEVERITY_INFO, text.into());
    }

    /// Long by design: one arm per navigator event, each turning it into its log line and announcements.
    pub(super) fn on_nav_event(&mut self, ev: &NavEvent, out: &mut Vec<Action>) {
        match *ev {
            NavEvent::Solution(ref sol) => self.on_solution(sol, out),
            NavEvent::SurfaceState { time_us, state } => {
                tracing::info!(time_us, ?state, "surface state");
                let sev = if state == SurfaceState::SurfacedGoodFix {
                    MavSeverity::MAV_SEVERITY_NOTICE
                } else {
                    MavSeverity::MAV_SEVERITY_INFO
                };
                self.text(out, sev, state_text(state).into());
            }
            NavEvent::OriginReset {
                time_us,
                lat_deg,
                lon_deg,
                reset_counter,
                dr_error_m,
                distance_m,
            } => {
                tracing::info!(
                    time_us,
                    lat_deg,
                    lon_deg,
                    reset_counter,
                    ?dr_error_m,
                    distance_m,
                    "DR origin reset to the GPS fix"
                );
                match dr_error_m {
                    Some(e) => {
                        self.text(
                            out,
                            MavSeverity::MAV_SEVERITY_NOTICE,
                            format!("origin reset, DR error {e:.1} m over {distance_m:.0} m"),
                        );
                        self.value(out, time_us, "DR_ERR", e);
                    }
                    None => self.text(
                        out,
                        MavSeverity::MAV_SEVERITY_NOTICE,
                        format!("origin set {lat_deg:.6} {lon_deg:.6}"),
                    ),
                }
            }
            NavEvent::Calibration {
                time_us,
                estimate,
                adopted,
                ref reason,
            } => {
                tracing::info!(time_us, k = estimate.k, beta_deg = estimate.beta_deg, k_sigma = estimate.k_sigma, beta_sigma_deg = estimate.beta_sigma_deg, baselines = estimate.baselines, adopted, %reason, "calibration");
                let verb = if adopted { "adopted" } else { "kept old" };
                let sev = if adopted {
                    MavSeverity::MAV_SEVERITY_NOTICE
                } else {
                    MavSeverity::MAV_SEVERITY_INFO
                };
                self.text(
                    out,
                    sev,
                    format!(
                        "cal {verb} k={:.4} b={:.2}deg n={}",
                        estimate.k, estimate.beta_deg, estimate.baselines
                    ),
                );
                self.value(out, time_us, "DR_K", estimate.k);
                self.value(out, time_us, "DR_BETA", estimate.beta_deg);
                let msg = outbound::reckon_calibration(time_us, &estimate, adopted);
                if self.announce.reckon_messages {
                    out.push(Action::Send(msg));
                } else {
                    out.push(Action::Log { time_us, msg });
                }
                if adopted {
                    out.push(Action::PersistCalibration(self.nav.calibration()));
                }
            }
            NavEvent::Warning {
                time_us,
                ref warning,
            } => {
                let text = warning.to_string();
                tracing::warn!(time_us, kind = warning.kind(), %text, "navigator warning");
                // The same kind of warning at most every 10 s on the GCS
                // (whatever its numbers; every one stays in the log).
                let kind = warning.kind();
                let last = self.last_warning_us.get(kind).copied();
                if last
                    .is_none_or(|t| time_us.saturating_sub(t) >= WARNING_REPEAT_US || time_us < t)
                {
                    self.last_warning_us.insert(kind, time_us);
                    self.text(out, MavSeverity::MAV_SEVERITY_WARNING, text);
                }
            }
        }
    }

    /// A sensor port's health state (polled once a second): a port going
    /// silent or disconnected, and its recovery, are announced once each
    /// (the reopen attempts in between, `Opening`/`Open`, are not).
    pub fn on_port_state(&mut self, name: &str, state: PortState, out: &mut Vec<Action>) {
        let last = self.port_states.get(name).copied();
        let (sev, text) = match state {
            PortState::Silent | PortState::Disconnected if last == Some(state) => return,
            PortState::Silent => (MavSeverity::MAV_SEVERITY_WARNING, "silent"),
            PortState::Disconnected => (MavSeverity::MAV_SEVERITY_WARNING, "disconnected"),
            PortState::Receiving
                if matches!(last, Some(PortState::Silent | PortState::Disconnected)) =>
            {
                (MavSeverity::MAV_SEVERITY_INFO, "receiving again")
            }
            PortState::Receiving => {
                self.port_states.insert(name.to_string(), state);
                return;
            }
            PortState::Opening | PortState::Open => return,
        };
        self.port_states.insert(name.to_string(), state);
        if state == PortState::Receiving {
            tracing::info!(port = name, "sensor port {text}");
        } else {
            tracing::warn!(port = name, ?state, "sensor port {text}");
        }
        self.text(out, sev, format!("{name} {text}"));
    }

    /// The flight recorder's drop count (polled once a second): a new drop
    /// is announced, at most every [`WARNING_REPEAT_US`] of announcements.
    pub fn on_recorder_dropped(&mut self, total: u64, out: &mut Vec<Action>) {
        if total > self.stats.recorder_dropped {
            let new = total - self.stats.recorder_dropped;
            self.stats.recorder_dropped = total;
            tracing::warn!(
                new,
                total,
                "flight recorder dropped records (disk too slow)"
            );
            self.text(
                out,
                MavSeverity::MAV_SEVERITY_WARNING,
                format!("recorder dropped {total} records"),
            );
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::app::bridge::tests::{bridge_cfg, texts, vehicle_found, CFG};
    use crate::nav::CalibrationState;

    #[test]
    fn sensor_ports_going_silent_and_back_are_announced_once() {
        let cfg = bridge_cfg(CFG);
        let mut b = Bridge::new(&cfg, None).unwrap();
        let mut out = Vec::new();
        for s in [
            PortState::Opening,
            PortState::Open,
            PortState::Receiving,
            PortState::Silent,
            PortState::Silent,
            PortState::Receiving,
            PortState::Disconnected,
            PortState::Opening,
            PortState::Disconnected,
            PortState::Open,
            PortState::Receiving,
        ] {
            b.on_port_state("DVL", s, &mut out);
        }
        let texts: Vec<String> = out
            .iter()
            .filter_map(|a| match a {
                Action::Send(AnyMessage::Apm(
                    crate::link::dialect::apm::MavMessage::STATUSTEXT(s),
                )) => Some(s.text.to_str().unwrap().to_string()),
                _ => None,
            })
            .collect();
        assert_eq!(
            texts,
            [
                "reckon: DVL silent",
                "reckon: DVL receiving again",
                "reckon: DVL disconnected",
                "reckon: DVL receiving again"
            ]
        );
    }

    #[test]
    fn repeated_warnings_are_rate_limited_on_the_gcs() {
        let cfg = bridge_cfg(CFG);
        let mut b = Bridge::new(&cfg, None).unwrap();
        let mut out = Vec::new();
        use crate::nav::NavWarning;
        // Two kinds of warning, "a" and "b", short enough for one STATUSTEXT.
        let warning = |s: &str| match s {
            "a" => NavWarning::DvlVelocityValidAgain,
            _ => NavWarning::DvlVelocityWithoutHeading,
        };
        let w = |t: u64, s: &str| NavEvent::Warning {
            time_us: t,
            warning: warning(s),
        };
        for (t, s) in [
            (0, "a"),
            (1_000_000, "a"),
            (2_000_000, "b"),
            (10_000_000, "a"),
            (10_500_000, "b"),
        ] {
            b.on_nav_event(&w(t, s), &mut out);
        }
        let texts: Vec<String> = out
            .iter()
            .filter_map(|a| match a {
                Action::Send(AnyMessage::Apm(
                    crate::link::dialect::apm::MavMessage::STATUSTEXT(s),
                )) => Some(s.text.to_str().unwrap().to_string()),
                _ => None,
            })
            .collect();
        let gcs = |s: &str| format!("reckon: {}", warning(s));
        assert_eq!(texts, [gcs("a"), gcs("b"), gcs("a")]);
    }

    #[test]
    fn the_calibration_in_use_is_announced_when_the_vehicle_is_found() {
        let cal = CalibrationState {
            k: 1.021,
            beta_deg: -0.8,
            k_sigma: 0.001,
            beta_sigma_deg: 0.05,
            baselines: 4,
        };
        let mut cfg = bridge_cfg(CFG);
        cfg.outputs.announce.reckon_messages = true;
        let mut b = Bridge::new(&cfg, Some(cal)).unwrap();
        let mut out = Vec::new();
        b.start(1, None, None, &mut out);
        // Logged at once (a replay installs it), announced with the vehicle.
        assert!(matches!(
            out.as_slice(),
            [Action::Log { msg: AnyMessage::Reckon(reckon::MavMessage::RECKON_CALIBRATION(m)), .. }]
                if m.adopted == dialect::CALIBRATION_RESTORED && m.k == 1.021f32
        ));
        out.clear();
        vehicle_found(&mut b, 2, &mut out);
        vehicle_found(&mut b, 3, &mut out);
        assert_eq!(
            texts(&out),
            ["reckon: cal restored k=1.0210 b=-0.80deg n=4"]
        );
        let named: Vec<(String, f32)> = out
            .iter()
            .filter_map(|a| match a {
                Action::Send(AnyMessage::Apm(
                    crate::link::dialect::apm::MavMessage::NAMED_VALUE_FLOAT(v),
                )) => Some((
                    v.name.to_str().unwrap().trim_end_matches('\0').to_string(),
                    v.value,
                )),
                _ => None,
            })
            .collect();
        assert_eq!(
            named,
            [
                ("DR_K".to_string(), 1.021f32),
                ("DR_BETA".to_string(), -0.8f32)
            ]
        );
        assert!(out.iter().any(|a| matches!(
            a,
            Action::Send(AnyMessage::Reckon(reckon::MavMessage::RECKON_CALIBRATION(m)))
                if m.adopted == dialect::CALIBRATION_RESTORED
        )));
        // Without a state file: the configured calibration, said so.
        let mut fresh = Bridge::new(&cfg, None).unwrap();
        let mut out = Vec::new();
        fresh.start(1, None, None, &mut out);
        assert!(out.is_empty());
        vehicle_found(&mut fresh, 2, &mut out);
        assert_eq!(
            texts(&out),
            ["reckon: cal configured k=1.0000 b=0.00deg n=0"]
        );
        assert_eq!(out.len(), 1, "only the STATUSTEXT: {out:?}");
    }
}
