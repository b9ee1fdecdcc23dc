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

/// How a text passes the one rate limit.
#[derive(Debug, Clone, Copy)]
enum Gate {
    /// Through it; `Some(kind)`: also at most once per [`outbound::episodes::REPEAT_US`]
    /// for that kind (a navigator warning).
    Limited(Option<&'static str>),
    /// Past it: an episode's end whose start was sent.
    Always,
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
        self.announce_text(out, severity, text, Gate::Limited(None));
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
        gate: Gate,
    ) {
        let sent = self.announce.statustext
            && match gate {
                Gate::Always => true,
                Gate::Limited(kind) => self.rate_limit.admit_kind(self.now_us, kind),
            };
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
            Gate::Always,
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
        // The first handover (at start: the vehicle's GPS simply in use)
        // is logged only.
        let announce = std::mem::replace(&mut self.handover_seen, true);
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
                if let NavWarning::AttitudeSource { source } = warning {
                    // The first real source is part of a normal start:
                    // logged only. So is "level" before any attitude came
                    // (the DVL can talk before the autopilot is bound).
                    let real = *source != crate::nav::level::AttitudeUsed::Level;
                    let first = !self.attitude_source_seen;
                    self.attitude_source_seen |= real;
                    tracing::info!(time_us, %text, "attitude source");
                    if !first {
                        self.text(out, MavSeverity::MAV_SEVERITY_INFO, text);
                    }
                    return;
                }
                tracing::warn!(time_us, kind = warning.kind(), %text, "navigator warning");
                // Every one in the log; to the GCS through the one rate
                // limit, the same kind at most every 10 s.
                let kind = Gate::Limited(Some(warning.kind()));
                self.announce_text(out, MavSeverity::MAV_SEVERITY_WARNING, text, kind);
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
                        Gate::Always,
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
mod tests;
