//! Outbound encoders: `NavSolution + config → MAVLink message` (pure):
//! `gps_input` (GPS_INPUT), `vision` (VISION_*, ODOMETRY,
//! SET_GPS_GLOBAL_ORIGIN), `announce` (STATUSTEXT, NAMED_VALUE_FLOAT, reckon's
//! messages), and [`Outputs`], which decides what is sent when.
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
mod gps_input;
mod handover;
mod vision;

pub use announce::*;
pub use gps_input::*;
pub use handover::*;
pub use vision::*;

use crate::link::config::OutputsConfig;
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
    last_gps_input_us: Option<u64>,
    vert_sigma_m: f64,
    /// The vehicle's own GPS, for the surface handover.
    vehicle_gps: VehicleGps,
    /// Whether the last GPS_INPUT yielded to it.
    gps_yielding: bool,
}

impl Outputs {
    pub fn new(cfg: OutputsConfig) -> Self {
        let ekf_origin = cfg.ekf_origin.as_ref().map(|o| Origin {
            lat_deg: o.lat_deg,
            lon_deg: o.lon_deg,
            alt_m: o.alt_m,
        });
        let vert_sigma_m = cfg.gps_input.vertical_accuracy_m;
        Outputs {
            cfg,
            ekf_origin,
            origin_resets: 0,
            origin_sent_this_boot: false,
            last_gps_input_us: None,
            vert_sigma_m,
            vehicle_gps: VehicleGps::default(),
            gps_yielding: false,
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

    /// GPS_INPUT for `sol` at host time `now_us`, the surface handover
    /// applied. Every GPS_INPUT reckon sends is built here.
    pub fn gps_input_message(
        &mut self,
        sol: &NavSolution,
        unix_time_us: Option<u64>,
        now_us: u64,
    ) -> AnyMessage {
        let g = &self.cfg.gps_input;
        let mut m = gps_input(sol, g, unix_time_us);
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

    /// Every enabled output for one solution.
    pub fn on_solution(&mut self, sol: &NavSolution, ap: &AutopilotContext) -> Vec<AnyMessage> {
        let mut out = Vec::new();
        let so = &self.cfg.set_gps_global_origin;
        if so.enabled && !self.origin_sent_this_boot {
            if let Some(sysid) = ap.vehicle_system_id {
                // The altitude: configured, else that of the fix the DR
                // origin was set from (GPS_RAW_INT `alt`, MSL). Without
                // either, nothing is sent: altitude 0 would put the
                // autopilot's local z at minus the site altitude.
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
        let g = &self.cfg.gps_input;
        if g.enabled {
            let period_us = (1e6 / g.rate_hz) as u64;
            // 10% slack so a 5 Hz DVL is not decimated to 2.5 Hz by jitter.
            let due = self
                .last_gps_input_us
                .is_none_or(|t| sol.time_us >= t + period_us * 9 / 10 || sol.time_us < t);
            if due {
                out.push(self.gps_input_message(sol, ap.unix_time_us, sol.time_us));
                self.last_gps_input_us = Some(sol.time_us);
            }
        }
        if self.cfg.vision_position_delta.enabled {
            out.extend(vision_position_delta(sol, &self.cfg.vision_position_delta));
        }
        if self.cfg.vision_speed_estimate.enabled {
            out.extend(vision_speed_estimate(sol));
        }
        let rc = self.reset_counter(sol);
        if let Some(o) = self.ekf_origin {
            if self.cfg.vision_position_estimate.enabled {
                out.extend(vision_position_estimate(sol, &o, rc, self.vert_sigma_m));
            }
            if self.cfg.global_vision_position_estimate.enabled {
                out.extend(global_vision_position_estimate(
                    sol,
                    &o,
                    rc,
                    self.vert_sigma_m,
                ));
            }
        }
        if self.cfg.odometry.enabled {
            out.extend(odometry(
                sol,
                self.cfg.odometry.flavour,
                self.ekf_origin.as_ref(),
                rc,
                self.vert_sigma_m,
            ));
        }
        out
    }
}

#[cfg(test)]
pub(crate) mod tests;
