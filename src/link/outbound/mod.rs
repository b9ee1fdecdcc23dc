//! Outbound encoders: `NavSolution + config → MAVLink message` (pure):
//! `gps_input` (GPS_INPUT), `vision` (VISION_*, ODOMETRY,
//! SET_GPS_GLOBAL_ORIGIN), `announce` (STATUSTEXT, chunked and ASCII,
//! NAMED_VALUE_FLOAT, reckon's messages), `episodes` (a loss of an input as
//! one event, the one STATUSTEXT rate limit, their counts), and
//! [`Outputs`], which decides what is sent when.
//!
//! Facts from `docs/autopilots.md` that these rely on are pinned by the tests
//! below: GPS_INPUT ignore_flags bits and week/ms, degE7, yaw cdeg (36000 =
//! north, 0 = not given), VISION_POSITION_DELTA confidence through
//! VIS_VERR_MIN/MAX, covariance c0/c6/c11, ODOMETRY frames per flavour,
//! nothing velocity-like without bottom lock.

// SET_GPS_GLOBAL_ORIGIN is marked superseded (by MAV_CMD_DO_SET_GLOBAL_ORIGIN)
// in common.xml, but ArduSub and PX4 both still handle it (docs/autopilots.md).
#![allow(deprecated)]

mod announce;
pub mod episodes;
mod gps_input;
mod handover;
pub mod schedule;
mod vision;

pub use announce::*;
pub use episodes::{
    AnnounceCounts, Announcement, DvlGap, EpisodeCount, EpisodeCounts, EpisodeKind, RateLimit,
};
pub use gps_input::*;
pub use handover::*;
pub use schedule::{OutputKind, Schedule};
pub use vision::*;

use crate::geo::{wrap_360, wrap_pi};
use crate::link::config::{OutputsConfig, YawReference};
use crate::link::dialect::AnyMessage;
use crate::nav::NavSolution;

/// A geodetic origin (the autopilot's EKF origin).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Origin {
    pub lat_deg: f64,
    pub lon_deg: f64,
    pub alt_m: f64,
}

/// What the outputs need to know about the autopilot.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct AutopilotContext {
    pub vehicle_system_id: Option<u8>,
    /// UTC at the solution's time, if known.
    pub unix_time_us: Option<u64>,
}

/// The stateful part of the outputs: rate limits, the EKF origin, our own
/// reset_counter bumps and "origin only once per boot".
#[derive(Debug, Clone)]
pub struct Outputs {
    cfg: OutputsConfig,
    ekf_origin: Option<Origin>,
    /// Added to the navigator's reset_counter: bumped when the EKF origin changes.
    origin_resets: u8,
    origin_sent_this_boot: bool,
    vert_sigma_m: f64,
    /// The outputs' own clock.
    schedule: Schedule,
    /// The last VISION_POSITION_DELTA sent from a tick: (time, yaw (deg)).
    last_delta: Option<(u64, f64)>,
    /// σ_β of the calibration in use (deg), for the yaw σ with
    /// `yaw_reference = "dvl"`.
    beta_sigma_deg: f64,
    /// The vehicle's own GPS, for the surface handover.
    vehicle_gps: VehicleGps,
    /// Whether the last GPS_INPUT yielded to it.
    gps_yielding: bool,
    /// Whether a calibration has been identified (at least one baseline),
    /// for the PX4 ODOMETRY surface handover.
    calibration_identified: bool,
    /// Whether the last ODOMETRY stepped aside (velocity sent as unknown).
    odometry_yielding: bool,
    /// Time of validity of the first solution without a usable velocity
    /// since the last one with it (µs): while younger than
    /// `[outputs.announce] short_gap_s` GPS_INPUT keeps its fix type.
    velocity_lost_us: Option<u64>,
}

/// What a tick of the outputs' clock sends from.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct TickSolutions {
    /// The latest solution propagated to the tick's time, when it is fresh
    /// enough to be sent (`[outputs] propagate_max_ms`).
    pub fresh: Option<NavSolution>,
    /// With the DVL silent and `on_dvl_silent = "degrade"`: the held
    /// solution GPS_INPUT sends instead.
    pub held_gps: Option<NavSolution>,
}

/// The solution in the frame `yaw` names the vehicle's: for
/// [`YawReference::Dvl`] the heading is heading + β (the DVL's forward
/// axis, the course frame the velocity was integrated in) and the body-FRD
/// velocity and step displacement are re-expressed in that frame; for
/// [`YawReference::HeadingSensor`] the solution as it is.
pub fn in_yaw_reference(sol: &NavSolution, yaw: YawReference) -> NavSolution {
    let mut s = *sol;
    if yaw == YawReference::Dvl {
        let h_rad = (sol.heading_deg + sol.beta_deg).to_radians();
        let beta_rad = sol.beta_deg.to_radians();
        s.heading_deg = wrap_360(sol.heading_deg + sol.beta_deg);
        let [vn, ve, vd] = sol.velocity_ned_m_s;
        let (vf, vs) = crate::nav::dr::ne_to_frd(vn, ve, h_rad);
        s.velocity_frd_m_s = [vf, vs, vd];
        // The step displacement rotated by −β (FRD of the heading sensor → FRD of the DVL).
        let [df, ds, dd] = sol.delta_position_frd_m;
        let (sb, cb) = beta_rad.sin_cos();
        s.delta_position_frd_m = [cb * df + sb * ds, -sb * df + cb * ds, dd];
    }
    s
}

/// 1σ of the yaw the outputs report (rad): the heading sensor's assumed
/// σ ([`ATTITUDE_SIGMA_RAD`]), and with `yaw_reference = "dvl"` also σ_β.
pub fn yaw_sigma_rad(yaw: YawReference, beta_sigma_deg: f64) -> f64 {
    match yaw {
        YawReference::HeadingSensor => ATTITUDE_SIGMA_RAD,
        YawReference::Dvl => {
            let b = beta_sigma_deg.to_radians();
            if b.is_finite() {
                ATTITUDE_SIGMA_RAD.hypot(b)
            } else {
                ATTITUDE_SIGMA_RAD
            }
        }
    }
}

impl Outputs {
    pub fn new(cfg: OutputsConfig) -> Self {
        let ekf_origin = cfg.ekf_origin.as_ref().map(|o| Origin {
            lat_deg: o.lat_deg,
            lon_deg: o.lon_deg,
            alt_m: o.alt_m,
        });
        let vert_sigma_m = cfg.gps_input.vertical_accuracy_m;
        let schedule = Schedule::new(&cfg);
        Outputs {
            cfg,
            ekf_origin,
            origin_resets: 0,
            origin_sent_this_boot: false,
            vert_sigma_m,
            schedule,
            last_delta: None,
            beta_sigma_deg: 0.0,
            vehicle_gps: VehicleGps::default(),
            gps_yielding: false,
            calibration_identified: false,
            odometry_yielding: false,
            velocity_lost_us: None,
        }
    }

    /// The calibration in use: σ_β for the yaw σ, and whether it was
    /// identified (at least one baseline) for the PX4 surface handover.
    pub fn set_calibration(&mut self, cal: &crate::nav::CalibrationState) {
        self.beta_sigma_deg = cal.beta_sigma_deg;
        self.calibration_identified = cal.baselines > 0;
    }

    /// Whether the last ODOMETRY stepped aside at the surface (PX4
    /// flavour, vehicle GPS good, no calibration identified: velocity sent
    /// as unknown).
    pub fn odometry_yielding(&self) -> bool {
        self.odometry_yielding
    }

    /// The PX4 ODOMETRY surface handover at host time `now_us`: a
    /// velocity biased by an unidentified k/β is not white noise, and
    /// EKF2 fuses it as if it were (docs/link.md "Body-frame outputs").
    fn odometry_steps_aside(&self, now_us: u64) -> bool {
        let o = &self.cfg.odometry;
        o.flavour == crate::link::config::OdometryFlavour::Px4
            && o.handover == crate::link::config::GpsHandover::Yield
            && !self.calibration_identified
            && gps_good(&self.cfg.gps_input, &self.vehicle_gps, now_us)
    }

    /// σ_β (deg) of the calibration in use (the yaw σ with `yaw_reference = "dvl"`).
    pub fn set_beta_sigma_deg(&mut self, beta_sigma_deg: f64) {
        self.beta_sigma_deg = beta_sigma_deg;
    }

    fn yaw_sigma_rad(&self) -> f64 {
        yaw_sigma_rad(self.cfg.yaw_reference, self.beta_sigma_deg)
    }

    /// The earliest deadline of the outputs' clock (µs): `None` with no
    /// output enabled, at or before now when a tick is due.
    pub fn next_due_us(&self) -> Option<u64> {
        self.schedule.next_due_us()
    }

    /// SET_GPS_GLOBAL_ORIGIN when configured and not yet sent this boot
    /// (at a new solution: it needs the DR origin).
    pub fn on_new_solution(&mut self, sol: &NavSolution, ap: &AutopilotContext) -> Vec<AnyMessage> {
        let mut out = Vec::new();
        self.velocity_lost_us = if sol.velocity_valid {
            None
        } else {
            self.velocity_lost_us.or(Some(sol.time_us))
        };
        self.origin(sol, ap, &mut out);
        out
    }

    /// A tick of the outputs' own clock at `time_us`: every output due
    /// (each at its `rate_hz`) is encoded from `sols.fresh`, the latest
    /// solution propagated to `time_us`, with `time_usec` = the send time;
    /// GPS_INPUT from `sols.held_gps` instead when the DVL is silent and
    /// `on_dvl_silent = "degrade"`. A due output with nothing to send from
    /// sends nothing (its deadline moves on all the same).
    pub fn on_tick(
        &mut self,
        time_us: u64,
        sols: &TickSolutions,
        ap: &AutopilotContext,
    ) -> Vec<AnyMessage> {
        let mut out = Vec::new();
        let due = self.schedule.due(time_us);
        if due.is_empty() {
            return out;
        }
        let yaw = self.cfg.yaw_reference;
        let fresh = sols.fresh.map(|s| in_yaw_reference(&s, yaw));
        let yaw_sigma = self.yaw_sigma_rad();
        let vert = self.vert_sigma_m;
        for kind in due {
            match kind {
                OutputKind::GpsInput => {
                    let held = sols.held_gps.map(|s| in_yaw_reference(&s, yaw));
                    if let Some(s) = fresh.or(held) {
                        out.push(self.gps_input_message(&s, ap.unix_time_us, time_us));
                    }
                }
                OutputKind::VisionPositionDelta => {
                    let m = fresh.and_then(|s| self.tick_delta(&s));
                    if m.is_none() {
                        self.last_delta = None;
                    }
                    out.extend(m);
                }
                OutputKind::VisionSpeedEstimate => {
                    out.extend(fresh.and_then(|s| vision_speed_estimate(&s)));
                }
                OutputKind::VisionPositionEstimate => {
                    if let (Some(s), Some(o)) = (fresh, self.ekf_origin) {
                        let rc = self.reset_counter(&s);
                        out.extend(vision_position_estimate_yaw(&s, &o, rc, vert, yaw_sigma));
                    }
                }
                OutputKind::GlobalVisionPositionEstimate => {
                    if let (Some(s), Some(o)) = (fresh, self.ekf_origin) {
                        let rc = self.reset_counter(&s);
                        out.extend(global_vision_position_estimate_yaw(
                            &s, &o, rc, vert, yaw_sigma,
                        ));
                    }
                }
                OutputKind::Odometry => {
                    if let Some(mut s) = fresh {
                        let rc = self.reset_counter(&s);
                        self.odometry_yielding = self.odometry_steps_aside(time_us);
                        // Stepping aside: the velocity as unknown, the
                        // position as always (EV position fusion stays on).
                        s.velocity_valid &= !self.odometry_yielding;
                        out.extend(odometry_yaw(
                            &s,
                            self.cfg.odometry.flavour,
                            self.ekf_origin.as_ref(),
                            rc,
                            vert,
                            yaw_sigma,
                        ));
                    }
                }
            }
        }
        out
    }

    /// VISION_POSITION_DELTA at a tick: the body-FRD velocity (the tilted
    /// body frame, [`body_frd_m_s`]: ArduPilot rotates it by its own
    /// attitude) over the time since the previous delta (one period for the
    /// first, or after more than two periods), the heading change over the
    /// same time as a body-frame angle. Nothing without bottom lock.
    fn tick_delta(&mut self, s: &NavSolution) -> Option<AnyMessage> {
        let period_us = self
            .schedule
            .period_us(OutputKind::VisionPositionDelta)
            .unwrap_or(200_000);
        let (dt_us, dyaw) = match self.last_delta {
            Some((t, yaw)) if s.time_us > t && s.time_us - t <= 2 * period_us => {
                (s.time_us - t, wrap_pi((s.heading_deg - yaw).to_radians()))
            }
            _ => (period_us, 0.0),
        };
        let dt_s = dt_us as f64 * 1e-6;
        let mut d = *s;
        d.delta_time_us = dt_us;
        d.delta_yaw_rad = dyaw;
        d.delta_position_frd_m = body_frd_m_s(s).map(|v| v * dt_s);
        let angle_delta_rad = body_angle_delta_rad(s, dyaw);
        let m = vision_position_delta_body(&d, angle_delta_rad, &self.cfg.vision_position_delta)?;
        self.last_delta = Some((s.time_us, s.heading_deg));
        Some(m)
    }

    fn origin(&mut self, sol: &NavSolution, ap: &AutopilotContext, out: &mut Vec<AnyMessage>) {
        let so = &self.cfg.set_gps_global_origin;
        if so.enabled && !self.origin_sent_this_boot {
            if let Some(sysid) = ap.vehicle_system_id {
                let alt_m = so.alt_m.or(sol.origin_alt_m);
                let o = alt_m.map(|alt_m| Origin {
                    lat_deg: so.lat_deg.unwrap_or(sol.origin_lat_deg),
                    lon_deg: so.lon_deg.unwrap_or(sol.origin_lon_deg),
                    alt_m,
                });
                if let Some((o, m)) =
                    o.and_then(|o| Some((o, set_gps_global_origin(sysid, &o, ap.unix_time_us)?)))
                {
                    out.push(m);
                    self.origin_sent_this_boot = true;
                    self.on_ekf_origin(o);
                }
            }
        }
    }

    pub fn config(&self) -> &OutputsConfig {
        &self.cfg
    }

    pub fn ekf_origin(&self) -> Option<Origin> {
        self.ekf_origin
    }

    pub fn origin_sent_this_boot(&self) -> bool {
        self.origin_sent_this_boot
    }

    /// The autopilot reported its EKF origin (GPS_GLOBAL_ORIGIN).
    pub fn on_ekf_origin(&mut self, o: Origin) {
        let moved = self.ekf_origin.is_some_and(|old| {
            (old.lat_deg - o.lat_deg).abs() > 1e-7 || (old.lon_deg - o.lon_deg).abs() > 1e-7
        });
        if moved {
            self.origin_resets = self.origin_resets.wrapping_add(1);
        }
        self.ekf_origin = Some(o);
    }

    /// A report of the vehicle's own GPS receiver (GPS_RAW_INT / GPS2_RAW of
    /// `mavlink.gps_instance`, from the autopilot: not a serial GNSS the
    /// autopilot never sees), for the surface handover.
    pub fn on_vehicle_gps(&mut self, s: &crate::sample::GpsSample) {
        self.vehicle_gps.on_report(s, &self.cfg.gps_input);
    }

    /// What the handover knows of the vehicle's GPS.
    pub fn vehicle_gps(&self) -> &VehicleGps {
        &self.vehicle_gps
    }

    /// Whether the last GPS_INPUT yielded to the vehicle's GPS (fix_type 1).
    pub fn gps_yielding(&self) -> bool {
        self.gps_yielding
    }

    /// Whether the velocity has been unusable, at `now_us`, for less than
    /// `[outputs.announce] short_gap_s` (a short gap, e.g. a dropped ping).
    pub fn in_short_gap(&self, now_us: u64) -> bool {
        let short_us = (self.cfg.announce.short_gap_s * 1e6) as u64;
        self.velocity_lost_us
            .is_some_and(|t| now_us.saturating_sub(t) < short_us)
    }

    /// GPS_INPUT for `sol` at host time `now_us`, the surface handover
    /// applied. Every GPS_INPUT reckon sends is built here. In a short gap
    /// ([`Outputs::in_short_gap`]) the fix type is σ's alone
    /// (`degrade_without_bottom_lock` waits for the gap to last): a single
    /// dropped ping does not change it; σ grows as the gap implies.
    pub fn gps_input_message(
        &mut self,
        sol: &NavSolution,
        unix_time_us: Option<u64>,
        now_us: u64,
    ) -> AnyMessage {
        let g = &self.cfg.gps_input;
        let mut m = gps_input_in_gap(sol, g, unix_time_us, self.in_short_gap(now_us));
        if let AnyMessage::Apm(crate::link::dialect::apm::MavMessage::GPS_INPUT(d)) = &mut m {
            self.gps_yielding = apply_handover(d, g, &self.vehicle_gps, now_us);
        }
        m
    }

    /// The autopilot rebooted: its EKF origin is gone and may be set again.
    pub fn on_reboot(&mut self) {
        self.origin_sent_this_boot = false;
        if self.cfg.ekf_origin.is_none() {
            self.ekf_origin = None;
        }
        self.origin_resets = self.origin_resets.wrapping_add(1);
    }

    fn reset_counter(&self, sol: &NavSolution) -> u8 {
        sol.reset_counter.wrapping_add(self.origin_resets)
    }

    /// The outputs for one solution at the solution's time: the origin
    /// (when due) and a tick at `sol.time_us` — the same rules as `reckon
    /// run`'s clock, for tests and tools that feed the encoders solution by
    /// solution. Outputs not due at that time send nothing.
    pub fn on_solution(&mut self, sol: &NavSolution, ap: &AutopilotContext) -> Vec<AnyMessage> {
        let mut out = self.on_new_solution(sol, ap);
        let sols = TickSolutions {
            fresh: Some(*sol),
            held_gps: None,
        };
        out.extend(self.on_tick(sol.time_us, &sols, ap));
        out
    }
}

#[cfg(test)]
mod body_tests;
#[cfg(test)]
pub(crate) mod tests;
