//! The [`Bridge`]'s announcements to the ground station: STATUSTEXT and
//! NAMED_VALUE_FLOAT (each behind its `[outputs.announce]` switch), the
//! version, configuration and calibration in use once the vehicle is found,
//! what each navigator event says, the episodes (a DVL gap, a sensor port
//! without valid samples: one text at the start, one at the end, nothing
//! for a short gap), the surface handover, recorder drops, and the one rate
//! limit every STATUSTEXT passes. Split from `bridge.rs` along that seam,
//! with its tests.

use super::{Action, Announcement, Bridge};
use crate::link::dialect::apm::MavSeverity;
use crate::link::dialect::{self, reckon, AnyMessage};
use crate::link::outbound::{self, DvlGap, EpisodeKind};
use crate::nav::{LostLockPolicy, NavEvent, NavWarning, SurfaceState};
use crate::sensors::serial::PortState;

/// Announcements kept for the status page between two drains (the oldest
/// go first when nobody drains them).
const ANNOUNCEMENTS_KEPT: usize = 256;

fn state_text(s: SurfaceState) -> &'static str {
    match s {
        SurfaceState::Unknown => "depth unknown",
        SurfaceState::Submerged => "submerged",
        SurfaceState::Surfaced => "surfaced, waiting for a good GPS fix",
        SurfaceState::SurfacedGoodFix => "surfaced with a good GPS fix",
    }
}

/// The surface handover's (log line, STATUSTEXT) when GPS_INPUT starts
/// (`yielding`) or stops yielding to the vehicle's GPS.
fn handover_texts(yielding: bool) -> (&'static str, &'static str) {
    if yielding {
        (
            "GPS handover: the vehicle's GPS has a 3D fix; GPS_INPUT says no fix",
            "GPS handover: vehicle GPS (3D fix)",
        )
    } else {
        (
            "GPS handover: the vehicle's GPS lost its fix; GPS_INPUT reports reckon's fix",
            "GPS handover: reckon's fix",
        )
    }
}

impl Bridge {
    /// A text for the ground station, through the one rate limit.
    pub(super) fn text(&mut self, out: &mut Vec<Action>, severity: MavSeverity, text: String) {
        self.announce_text(out, severity, text, false);
    }

    /// `text`, or with `always` past the rate limit: an episode's end
    /// whose start was sent (at most one per start, so the limit still
    /// bounds the rate), lest the ground station be left showing a loss.
    /// Sent whole: ASCII, chunked past 50 bytes
    /// ([`outbound::statustext_chunks`]).
    fn announce_text(
        &mut self,
        out: &mut Vec<Action>,
        severity: MavSeverity,
        text: String,
        always: bool,
    ) {
        let sent = self.announce.statustext && (always || self.rate_limit.admit(self.now_us));
        if sent {
            let id = self.next_text_id;
            self.next_text_id = self.next_text_id.checked_add(1).unwrap_or(1);
            let msgs = outbound::statustext_chunks(severity, &format!("reckon: {text}"), id);
            out.extend(msgs.into_iter().map(Action::Send));
            self.stats.announce.statustext_sent += 1;
        } else if self.announce.statustext {
            self.stats.announce.statustext_held_back += 1;
            tracing::debug!(%text, held_back = self.stats.announce.statustext_held_back, "STATUSTEXT held back by the rate limit");
        }
        if self.keep_events {
            if self.announcements.len() >= ANNOUNCEMENTS_KEPT {
                self.announcements.remove(0);
            }
            self.announcements.push(Announcement {
                time_us: self.now_us,
                severity,
                text,
                sent,
            });
        }
    }

    /// The announcements since the last call (kept with
    /// [`Bridge::keep_events`]), oldest first.
    pub fn drain_announcements(&mut self) -> std::vec::Drain<'_, Announcement> {
        self.announcements.drain(..)
    }

    /// The DVL gap in progress reached `short_gap_s` at the bridge's
    /// clock: announce its start, once.
    pub(super) fn check_dvl_gap(&mut self, out: &mut Vec<Action>) {
        let threshold_s = self.announce.short_gap_s;
        let now = self.now_us;
        let Some(g) = self.dvl_gap.as_mut().filter(|g| !g.announced) else {
            return;
        };
        if g.duration_s(now) < threshold_s {
            return;
        }
        g.announced = true;
        let kind = g.kind;
        let d_s = g.duration_s(now);
        let cfg = self.nav.config();
        let coast_s = cfg.lost_lock_policy.coast_limit_s(cfg);
        let speed = cfg.lost_lock_speed_m_s;
        let doing = if d_s < coast_s {
            "coasting"
        } else {
            "holding position"
        };
        let policy = match cfg.lost_lock_policy {
            LostLockPolicy::Coast => "coast",
            LostLockPolicy::Hold => "hold",
        };
        tracing::warn!(
            lost_for_s = d_s,
            policy,
            coast_limit_s = coast_s,
            "DVL {} for {d_s:.1} s: {doing} (on the last velocity for up to {coast_s:.0} s, then holding position; σ growing at {speed} m/s)",
            kind.lost()
        );
        self.text(
            out,
            MavSeverity::MAV_SEVERITY_WARNING,
            format!("DVL {} for {d_s:.0} s: {doing}", kind.lost()),
        );
    }

    /// A navigator warning that opens or closes the DVL velocity's gap (or
    /// is part of one): handled here, true; any other, false.
    fn on_dvl_edge(&mut self, time_us: u64, w: &NavWarning, out: &mut Vec<Action>) -> bool {
        if let Some(kind) = EpisodeKind::opened_by(w) {
            tracing::debug!(time_us, kind = w.kind(), "DVL velocity unusable: {w}");
            if self.dvl_gap.is_none() {
                self.dvl_gap = Some(DvlGap::open(kind, time_us, self.last_valid.as_ref()));
            }
            return true;
        }
        match w {
            NavWarning::NoHeadingAtDvlTime => {
                tracing::debug!(time_us, "{w}");
                true
            }
            NavWarning::DvlVelocityValidAgain => {
                self.close_dvl_gap(time_us, out);
                true
            }
            _ => false,
        }
    }

    /// The DVL velocity is usable again at `time_us`: a short gap is
    /// counted, an announced one ends with what happened.
    fn close_dvl_gap(&mut self, time_us: u64, out: &mut Vec<Action>) {
        let Some(g) = self.dvl_gap.take() else {
            return;
        };
        let d_s = g.duration_s(time_us);
        let count = self.stats.announce.episodes.of(g.kind);
        if !g.announced {
            count.not_announced += 1;
            tracing::debug!(
                time_us,
                gap_s = d_s,
                coasted_m = g.coasted_m,
                "short DVL gap ({}): not announced",
                g.kind.lost()
            );
            return;
        }
        count.announced += 1;
        let sigma = g
            .sigma_added_m()
            .map(|s| format!(", σ +{s:.1} m"))
            .unwrap_or_default();
        tracing::info!(
            time_us,
            gap_s = d_s,
            coasted_m = g.coasted_m,
            sigma_added_m = g.sigma_added_m(),
            "DVL {} after {d_s:.1} s: coasted {:.0} m{sigma}",
            g.kind.back(),
            g.coasted_m
        );
        self.announce_text(
            out,
            MavSeverity::MAV_SEVERITY_INFO,
            format!(
                "DVL {} after {d_s:.1} s: coasted {:.0} m{sigma}",
                g.kind.back(),
                g.coasted_m
            ),
            true,
        );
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
        let oc = self.outputs.config();
        let outputs: Vec<&str> = [
            (oc.gps_input.enabled, "gps_input"),
            (oc.vision_position_delta.enabled, "vision_position_delta"),
            (oc.vision_speed_estimate.enabled, "vision_speed_estimate"),
            (
                oc.vision_position_estimate.enabled,
                "vision_position_estimate",
            ),
            (
                oc.global_vision_position_estimate.enabled,
                "global_vision_position_estimate",
            ),
            (oc.odometry.enabled, "odometry"),
        ]
        .into_iter()
        .filter_map(|(on, name)| on.then_some(name))
        .collect();
        let outputs = if outputs.is_empty() {
            "none".to_string()
        } else {
            outputs.join(", ")
        };
        self.text(
            out,
            MavSeverity::MAV_SEVERITY_NOTICE,
            format!(
                "v{} running, configuration loaded; outputs: {outputs}",
                env!("CARGO_PKG_VERSION")
            ),
        );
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
        // Before the first dive the vehicle's GPS is simply in use: the
        // start says nothing of it (logged only).
        let announce = self.dived;
        let (log, text) = handover_texts(yielding);
        tracing::info!(time_us, yielding, "{log}");
        if announce {
            self.text(out, MavSeverity::MAV_SEVERITY_INFO, text.into());
        }
    }

    /// Long by design: one arm per navigator event, each turning it into its log line and announcements.
    pub(super) fn on_nav_event(&mut self, ev: &NavEvent, out: &mut Vec<Action>) {
        match *ev {
            NavEvent::Solution(ref sol) => self.on_solution(sol, out),
            NavEvent::SurfaceState { time_us, state } => {
                tracing::info!(time_us, ?state, "surface state");
                self.dived |= state == SurfaceState::Submerged;
                let sev = if state == SurfaceState::SurfacedGoodFix {
                    MavSeverity::MAV_SEVERITY_NOTICE
                } else {
                    MavSeverity::MAV_SEVERITY_INFO
                };
                // Until an origin exists, "origin set" says it all.
                if self.origin_known {
                    self.text(out, sev, state_text(state).into());
                }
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
                self.origin_known = true;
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
                if self.on_dvl_edge(time_us, warning, out) {
                    return;
                }
                let text = warning.to_string();
                if let NavWarning::AttitudeSource { .. } = warning {
                    // The first source is part of a normal start: logged only.
                    let first = !std::mem::replace(&mut self.attitude_source_seen, true);
                    tracing::info!(time_us, %text, "attitude source");
                    if !first {
                        self.text(out, MavSeverity::MAV_SEVERITY_INFO, text);
                    }
                    return;
                }
                tracing::warn!(time_us, kind = warning.kind(), %text, "navigator warning");
                // Every one in the log; to the GCS through the one rate limit.
                self.text(out, MavSeverity::MAV_SEVERITY_WARNING, text);
            }
        }
    }

    /// A sensor port's health state (polled once a second): a port
    /// without a valid sample for its `silent_after_s` ("no valid DVL
    /// sample": frames may well arrive) or disconnected, and its recovery,
    /// are one episode, announced at its start and end — unless a DVL gap
    /// is in progress, which already says what is missing (the DVL sending
    /// frames without bottom lock, the heading the DVL velocity needs):
    /// then it is logged only. The reopen attempts in between
    /// (`Opening`/`Open`) are not announced.
    pub fn on_port_state(&mut self, name: &str, state: PortState, out: &mut Vec<Action>) {
        let last = self.port_states.get(name).copied();
        match state {
            PortState::Silent | PortState::Disconnected if last == Some(state) => {}
            PortState::Silent | PortState::Disconnected => {
                self.port_states.insert(name.to_string(), state);
                let text = if state == PortState::Silent {
                    format!("no valid {name} sample")
                } else {
                    format!("{name} disconnected")
                };
                let covered = self.dvl_gap.is_some();
                let since = self.port_gaps.get(name).map_or(self.now_us, |g| g.0);
                let announced = self.port_gaps.get(name).is_some_and(|g| g.1) || !covered;
                self.port_gaps.insert(name.to_string(), (since, announced));
                if covered {
                    tracing::info!(
                        port = name,
                        ?state,
                        "sensor port: {text} (within the DVL gap in progress)"
                    );
                } else {
                    tracing::warn!(port = name, ?state, "sensor port: {text}");
                    self.text(out, MavSeverity::MAV_SEVERITY_WARNING, text);
                }
            }
            PortState::Receiving => {
                self.port_states.insert(name.to_string(), state);
                let Some((since, announced)) = self.port_gaps.remove(name) else {
                    return;
                };
                let alerted_s = self.now_us.saturating_sub(since) as f64 * 1e-6;
                tracing::info!(port = name, alerted_s, "sensor port receiving again");
                let count = &mut self.stats.announce.episodes.sensor_port;
                if announced {
                    count.announced += 1;
                    self.announce_text(
                        out,
                        MavSeverity::MAV_SEVERITY_INFO,
                        format!("{name} receiving again"),
                        true,
                    );
                } else {
                    count.not_announced += 1;
                }
            }
            PortState::Opening | PortState::Open => {}
        }
    }

    /// The flight recorder's drop count (polled once a second): a new drop
    /// is announced (through the one rate limit).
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
                "reckon: no valid DVL sample",
                "reckon: DVL receiving again",
                "reckon: DVL disconnected",
                "reckon: DVL receiving again"
            ]
        );
        assert_eq!(b.stats.announce.episodes.sensor_port.announced, 2);
    }

    #[test]
    fn a_port_without_valid_samples_inside_a_dvl_gap_is_not_announced_again() {
        // The DVL sends frames without bottom lock: the gap says it; the
        // port's "no valid sample" (and its recovery) would say it twice.
        let cfg = bridge_cfg(CFG);
        let mut b = Bridge::new(&cfg, None).unwrap();
        let mut out = Vec::new();
        let lost = NavEvent::Warning {
            time_us: 1_000_000,
            warning: crate::nav::NavWarning::BottomLockLost,
        };
        b.on_nav_event(&lost, &mut out);
        b.on_port_state("DVL", PortState::Receiving, &mut out);
        b.on_port_state("DVL", PortState::Silent, &mut out);
        b.on_port_state("DVL", PortState::Receiving, &mut out);
        assert!(texts(&out).is_empty(), "{:?}", texts(&out));
        assert_eq!(b.stats.announce.episodes.sensor_port.not_announced, 1);
    }

    #[test]
    fn every_text_passes_one_rate_limit_and_what_it_holds_back_is_counted() {
        let mut cfg = bridge_cfg(CFG);
        cfg.outputs.announce.statustext_per_minute = 6.0;
        cfg.outputs.announce.statustext_burst = 3;
        let mut b = Bridge::new(&cfg, None).unwrap();
        b.keep_events(true);
        let mut out = Vec::new();
        use crate::nav::NavWarning;
        // Navigator warnings of two kinds and a bridge text share the bucket.
        let w = |t: u64, warning: NavWarning| NavEvent::Warning {
            time_us: t,
            warning,
        };
        let glitch = || NavWarning::GpsFixGlitch {
            lat_deg: 1.0,
            lon_deg: 2.0,
        };
        b.on_nav_event(&w(0, glitch()), &mut out);
        b.on_nav_event(&w(0, NavWarning::DvlVelocityAbsurd), &mut out);
        b.on_nav_event(&w(0, glitch()), &mut out);
        b.on_recorder_dropped(5, &mut out);
        b.on_nav_event(&w(0, glitch()), &mut out);
        // A DVL edge is an episode, not a text: neither sent nor held.
        assert_eq!(texts(&out).len(), 3, "{:?}", texts(&out));
        assert_eq!(b.stats.announce.statustext_sent, 3);
        assert_eq!(b.stats.announce.statustext_held_back, 1);
        // 6 a minute: 10 s later one more goes.
        b.see_time(10_500_000);
        b.on_nav_event(&w(10_500_000, glitch()), &mut out);
        assert_eq!(texts(&out).len(), 4);
        // The page sees every one, held back or not.
        let kept: Vec<bool> = b.drain_announcements().map(|a| a.sent).collect();
        assert_eq!(kept, [true, true, true, false, true]);
    }

    /// Every navigator warning, with worst-case numbers. The `match` has
    /// no wildcard: a new warning does not compile until it is listed.
    fn every_warning() -> Vec<crate::nav::NavWarning> {
        use crate::nav::calib::{BaselineKind, CalibError};
        use crate::nav::deviation::DeviationRefusal;
        use crate::nav::level::AttitudeUsed;
        use crate::nav::NavWarning as W;
        let big = 99_999.9;
        let all = vec![
            W::NoHeadingAtDvlTime,
            W::DvlVelocityValidAgain,
            W::BottomLockLost,
            W::DvlVelocityAbsurd,
            W::DvlVelocityWithoutHeading,
            W::DeadReckoningStepRefused {
                reason: crate::geo::GeoError::NearPole {
                    lat_deg: -89.999999,
                }
                .to_string(),
            },
            W::DvlGapNotBridged { gap_s: 86_400.0 },
            W::GpsFixFarFromDeadReckoning {
                distance_m: big,
                limit_m: big,
            },
            W::DeadReckoningDrifted {
                fixes: usize::MAX,
                distance_m: big,
            },
            W::GpsFixGlitch {
                lat_deg: -89.123456789,
                lon_deg: -179.123456789,
            },
            W::DiveBaselineDiscarded {
                bridge_max_s: 3600.0,
            },
            W::BaselineTooShort {
                kind: BaselineKind::SurfaceLeg,
                net_m: big,
                min_m: big,
            },
            W::NotReidentified {
                kind: BaselineKind::SurfaceLeg,
                error: CalibError::TooShort {
                    net_m: big,
                    min_m: big,
                },
            },
            W::DeviationAdopted {
                harmonics: u8::MAX,
                baselines: u32::MAX,
                max_departure_deg: -179.99,
            },
            W::DeviationRefused {
                error: DeviationRefusal::Degenerate { term: "c2".into() },
                kept_model: true,
            },
            W::DeviationRefused {
                error: DeviationRefusal::Coverage {
                    term: "s2".into(),
                    worst_sigma_deg: big,
                    max_sigma_deg: big,
                },
                kept_model: false,
            },
            W::PositionJump {
                distance_m: big,
                sigma_m: big,
                reset_counter: u8::MAX,
            },
            W::AttitudeSource {
                source: AttitudeUsed::HeadingSensor,
            },
            W::AttitudeSource {
                source: AttitudeUsed::Level,
            },
            W::DvlVelocityWithoutAttitude,
            W::AttitudeOutOfRange { pitch_deg: -179.99 },
        ];
        for w in &all {
            match w {
                W::NoHeadingAtDvlTime
                | W::DvlVelocityValidAgain
                | W::BottomLockLost
                | W::DvlVelocityAbsurd
                | W::DvlVelocityWithoutHeading
                | W::DeadReckoningStepRefused { .. }
                | W::DvlGapNotBridged { .. }
                | W::GpsFixFarFromDeadReckoning { .. }
                | W::DeadReckoningDrifted { .. }
                | W::GpsFixGlitch { .. }
                | W::DiveBaselineDiscarded { .. }
                | W::BaselineTooShort { .. }
                | W::NotReidentified { .. }
                | W::DeviationAdopted { .. }
                | W::DeviationRefused { .. }
                | W::PositionJump { .. }
                | W::AttitudeSource { .. }
                | W::DvlVelocityWithoutAttitude
                | W::AttitudeOutOfRange { .. } => {}
            }
        }
        all
    }

    #[test]
    fn every_statustext_reckon_can_send_is_ascii_and_whole() {
        use crate::link::dialect::apm::{MavMessage, STATUSTEXT_DATA};
        use crate::link::outbound::{STATUSTEXT_CHUNK_BYTES, STATUSTEXT_MAX_CHUNKS};
        use crate::nav::{NavWarning, SurfaceState};
        // Given: a bridge with a limit that holds nothing back, made to say
        // everything it can say, with worst-case numbers.
        let mut cfg = bridge_cfg(CFG);
        cfg.outputs.announce.statustext_burst = 100;
        cfg.outputs.vision_position_delta.enabled = true;
        cfg.outputs.vision_speed_estimate.enabled = true;
        cfg.outputs.vision_position_estimate.enabled = true;
        cfg.outputs.global_vision_position_estimate.enabled = true;
        cfg.outputs.odometry.enabled = true;
        let mut b = Bridge::new(&cfg, None).unwrap();
        b.start_note = Some("no resume: state 31536000 s old, max 31536000 s".into());
        let mut out = Vec::new();
        vehicle_found(&mut b, 1, &mut out);
        let t = u64::MAX / 4;
        b.see_time(t);
        let origin = |dr_error_m| NavEvent::OriginReset {
            time_us: t,
            lat_deg: -89.123456,
            lon_deg: -179.123456,
            reset_counter: u8::MAX,
            dr_error_m,
            distance_m: 9_999_999.0,
        };
        b.on_nav_event(&origin(None), &mut out);
        b.on_nav_event(&origin(Some(9_999_999.9)), &mut out);
        for state in [
            SurfaceState::Unknown,
            SurfaceState::Submerged,
            SurfaceState::Surfaced,
            SurfaceState::SurfacedGoodFix,
        ] {
            b.on_nav_event(&NavEvent::SurfaceState { time_us: t, state }, &mut out);
        }
        for adopted in [true, false] {
            b.on_nav_event(
                &NavEvent::Calibration {
                    time_us: t,
                    estimate: CalibrationState {
                        k: -1.23456789,
                        beta_deg: -179.999,
                        k_sigma: 1.0,
                        beta_sigma_deg: 1.0,
                        baselines: u32::MAX,
                    },
                    adopted,
                    reason: "why".into(),
                },
                &mut out,
            );
        }
        for w in every_warning() {
            b.on_nav_event(
                &NavEvent::Warning {
                    time_us: t,
                    warning: w,
                },
                &mut out,
            );
        }
        // Every episode kind, a day long: start and end.
        for w in [
            NavWarning::BottomLockLost,
            NavWarning::DvlVelocityAbsurd,
            NavWarning::DvlVelocityWithoutHeading,
            NavWarning::DvlVelocityWithoutAttitude,
        ] {
            let t0 = b.now_us;
            b.on_nav_event(
                &NavEvent::Warning {
                    time_us: t0,
                    warning: w,
                },
                &mut out,
            );
            if let Some(g) = b.dvl_gap.as_mut() {
                g.coasted_m = 9_999_999.9;
                g.sigma_before_m = Some(0.0);
                g.sigma_max_m = Some(9_999_999.9);
            }
            b.see_time(t0 + 86_400_000_000);
            b.check_dvl_gap(&mut out);
            let back = NavEvent::Warning {
                time_us: b.now_us,
                warning: NavWarning::DvlVelocityValidAgain,
            };
            b.on_nav_event(&back, &mut out);
        }
        for s in [
            PortState::Receiving,
            PortState::Silent,
            PortState::Receiving,
            PortState::Disconnected,
            PortState::Receiving,
        ] {
            b.on_port_state("heading", s, &mut out);
        }
        b.on_recorder_dropped(u64::MAX, &mut out);
        for yielding in [true, false] {
            let (_, text) = handover_texts(yielding);
            b.text(&mut out, MavSeverity::MAV_SEVERITY_INFO, text.into());
        }
        // Then: every frame ASCII within 50 bytes; a longer text in chunks
        // as the MAVLink spec reassembles them, none cut.
        let frames: Vec<STATUSTEXT_DATA> = out
            .iter()
            .filter_map(|a| match a {
                Action::Send(AnyMessage::Apm(MavMessage::STATUSTEXT(s))) => Some(s.clone()),
                _ => None,
            })
            .collect();
        let mut whole = Vec::new();
        let mut i = 0;
        while i < frames.len() {
            let f = &frames[i];
            let len = |s: &STATUSTEXT_DATA| {
                let raw = s.text.as_slice();
                raw.iter().position(|c| *c == 0).unwrap_or(raw.len())
            };
            let mut text = String::new();
            if f.id == 0 {
                text.push_str(std::str::from_utf8(&f.text.as_slice()[..len(f)]).unwrap());
                i += 1;
            } else {
                let mut seq = 0u8;
                loop {
                    let c = &frames[i];
                    assert_eq!((c.id, c.chunk_seq), (f.id, seq), "chunk order: {c:?}");
                    text.push_str(std::str::from_utf8(&c.text.as_slice()[..len(c)]).unwrap());
                    i += 1;
                    if len(c) < STATUSTEXT_CHUNK_BYTES {
                        break;
                    }
                    seq += 1;
                }
                assert!(
                    text.len() > STATUSTEXT_CHUNK_BYTES,
                    "chunked yet short: {text}"
                );
            }
            assert!(text.is_ascii(), "{text}");
            assert!(
                text.len() < STATUSTEXT_CHUNK_BYTES * STATUSTEXT_MAX_CHUNKS - 3,
                "cut: {text}"
            );
            whole.push(text);
        }
        // Everything was said (nothing held back) and said once.
        assert_eq!(b.stats.announce.statustext_held_back, 0);
        assert_eq!(whole.len() as u64, b.stats.announce.statustext_sent);
        let ids: Vec<u16> = frames.iter().filter(|f| f.id != 0).map(|f| f.id).collect();
        assert!(ids.windows(2).all(|w| w[0] <= w[1]), "ids reused: {ids:?}");
        for want in [
            "reckon: v",
            "no resume",
            "origin set",
            "origin reset",
            "surfaced with a good GPS fix",
            "cal adopted",
            "cal kept old",
            "GPS fix rejected as a glitch",
            "deviation refused",
            "DVL bottom lock lost",
            "DVL bottom lock back after 86400.0 s: coasted 10000000 m, sigma +9999999.9 m",
            "DVL velocity unusable: no heading",
            "DVL velocity unusable: no roll/pitch",
            "DVL velocity absurd",
            "no valid heading sample",
            "heading disconnected",
            "heading receiving again",
            "recorder dropped",
            "position jumped",
            "GPS handover: vehicle GPS",
        ] {
            assert!(
                whole.iter().any(|t| t.contains(want)),
                "no {want:?} in {whole:#?}"
            );
        }
        println!(
            "{} texts, longest {} bytes",
            whole.len(),
            whole.iter().map(String::len).max().unwrap_or(0)
        );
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
        let version = format!(
            "reckon: v{} running, configuration loaded; outputs: gps_input",
            env!("CARGO_PKG_VERSION")
        );
        assert_eq!(
            texts(&out),
            [
                version.as_str(),
                "reckon: cal restored k=1.0210 b=-0.80deg n=4"
            ]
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
            [
                version.as_str(),
                "reckon: cal configured k=1.0000 b=0.00deg n=0"
            ]
        );
        // The version text is chunked (64 bytes): two frames, then the calibration.
        assert_eq!(out.len(), 3, "only the STATUSTEXT: {out:?}");
    }
}
