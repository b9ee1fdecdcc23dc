//! A synthetic mission recorded the way the live loop records, for tests,
//! benchmarks and demonstrations: an ArduSub-like autopilot (HEARTBEAT,
//! GPS_RAW_INT, SCALED_PRESSURE2, SYSTEM_TIME) and a DVL and heading sensor
//! on a vehicle that runs a straight leg at the surface, dives, and surfaces
//! again, repeatedly. The DVL has a scale error and a misalignment so that
//! calibration has something to find.
//!
//! [`live_run`] plays the role of `reckon run`: every sample passes through
//! [`NavLog`] and the navigator is fed exactly what is recorded.

use super::frame::build_v2_message;
use super::navlog::{NavLog, RecordSink};
use super::time::TimeBase;
use crate::link::dialect::apm;
use crate::nav::{NavConfig, NavEvent, Navigator};
use crate::replay::autopilot::AutopilotDecoder;
use crate::sample::{DvlSample, HeadingSample};

/// Parameters of the synthetic mission.
#[derive(Debug, Clone)]
pub struct Mission {
    pub start_lat_deg: f64,
    pub start_lon_deg: f64,
    /// Speed over ground (m/s) and true course (deg).
    pub speed_m_s: f64,
    pub course_deg: f64,
    /// DVL scale: measured = true / k_true; misalignment β (deg).
    pub k_true: f64,
    pub beta_true_deg: f64,
    /// Durations (s) of each surface leg and each dive.
    pub surface_s: f64,
    pub dive_s: f64,
    pub dives: u32,
    pub dvl_hz: f64,
    pub heading_hz: f64,
    pub autopilot_hz: f64,
    /// Host time of the first sample (µs) and the run's Unix offset.
    pub t0_us: u64,
    pub time_base: TimeBase,
    /// Unrelated traffic from other systems (GCS heartbeat, another vehicle).
    pub foreign_traffic: bool,
}

impl Default for Mission {
    fn default() -> Self {
        Mission {
            start_lat_deg: 43.0,
            start_lon_deg: 5.0,
            speed_m_s: 1.5,
            course_deg: 30.0,
            k_true: 1.03,
            beta_true_deg: 2.0,
            surface_s: 60.0,
            dive_s: 300.0,
            dives: 2,
            dvl_hz: 5.0,
            heading_hz: 10.0,
            autopilot_hz: 5.0,
            t0_us: 10_000_000,
            time_base: TimeBase {
                unix_offset_us: 1_797_113_734_000_000,
            },
            foreign_traffic: true,
        }
    }
}

/// One thing happening in the mission.
#[derive(Debug, Clone)]
pub enum Happening {
    /// A frame from the autopilot (or another system) as on the wire.
    Frame(Vec<u8>),
    Dvl(DvlSample),
    Heading(HeadingSample),
}

impl Mission {
    pub fn duration_s(&self) -> f64 {
        self.surface_s * (self.dives as f64 + 1.0) + self.dive_s * self.dives as f64
    }

    fn depth_at(&self, t_s: f64) -> f64 {
        let cycle = self.surface_s + self.dive_s;
        let c = t_s.rem_euclid(cycle);
        if t_s >= cycle * self.dives as f64 || c < self.surface_s {
            0.0
        } else {
            let d = c - self.surface_s;
            // 20 s down to 10 m, 20 s up.
            (d / 2.0).min(10.0).min((self.dive_s - d) / 2.0).max(0.0)
        }
    }

    /// All happenings in time order, `(host time µs, happening)`.
    pub fn happenings(&self) -> Vec<(u64, Happening)> {
        let mut out: Vec<(u64, u8, Happening)> = Vec::new();
        let dur = self.duration_s();
        let (sc, cc) = self.course_deg.to_radians().sin_cos();
        let (vn, ve) = (self.speed_m_s * cc, self.speed_m_s * sc);
        let r_earth = 6_378_137.0;
        let pos = |t: f64| {
            let n = vn * t;
            let e = ve * t;
            (
                self.start_lat_deg + (n / r_earth).to_degrees(),
                self.start_lon_deg
                    + (e / (r_earth * self.start_lat_deg.to_radians().cos())).to_degrees(),
            )
        };
        let us = |t: f64| self.t0_us + (t * 1e6).round() as u64;
        let mut seq_ap = 0u8;
        let mut ap = |m: &apm::MavMessage, sys: u8, comp: u8| {
            seq_ap = seq_ap.wrapping_add(1);
            build_v2_message(seq_ap, sys, comp, m)
        };
        // Autopilot.
        let n_ap = (dur * self.autopilot_hz) as u64;
        for i in 0..n_ap {
            let t = i as f64 / self.autopilot_hz;
            let tu = us(t);
            let boot_ms = (t * 1000.0) as u32;
            if i % (self.autopilot_hz as u64).max(1) == 0 {
                let hb = apm::MavMessage::HEARTBEAT(apm::HEARTBEAT_DATA {
                    custom_mode: 19,
                    mavtype: apm::MavType::MAV_TYPE_SUBMARINE,
                    autopilot: apm::MavAutopilot::MAV_AUTOPILOT_ARDUPILOTMEGA,
                    base_mode: apm::MavModeFlag::empty(),
                    system_status: apm::MavState::MAV_STATE_ACTIVE,
                    mavlink_version: 3,
                });
                out.push((tu, 0, Happening::Frame(ap(&hb, 1, 1))));
                let st = apm::MavMessage::SYSTEM_TIME(apm::SYSTEM_TIME_DATA {
                    time_unix_usec: self.time_base.to_unix_us(tu),
                    time_boot_ms: boot_ms,
                });
                out.push((tu, 1, Happening::Frame(ap(&st, 1, 1))));
                if self.foreign_traffic {
                    let gcs = apm::MavMessage::HEARTBEAT(apm::HEARTBEAT_DATA {
                        custom_mode: 0,
                        mavtype: apm::MavType::MAV_TYPE_GCS,
                        autopilot: apm::MavAutopilot::MAV_AUTOPILOT_INVALID,
                        base_mode: apm::MavModeFlag::empty(),
                        system_status: apm::MavState::MAV_STATE_ACTIVE,
                        mavlink_version: 3,
                    });
                    out.push((tu, 2, Happening::Frame(ap(&gcs, 255, 190))));
                    // Another vehicle's GPS far away: must never be taken as ours.
                    let other = apm::MavMessage::GPS_RAW_INT(apm::GPS_RAW_INT_DATA {
                        lat: -330_000_000,
                        lon: 1_510_000_000,
                        fix_type: apm::GpsFixType::GPS_FIX_TYPE_3D_FIX,
                        satellites_visible: 12,
                        eph: 70,
                        ..apm::GPS_RAW_INT_DATA::DEFAULT
                    });
                    out.push((tu, 3, Happening::Frame(ap(&other, 2, 1))));
                }
            }
            let depth = self.depth_at(t);
            let press = 1013.25 + depth * 1025.0 * 9.80665 / 100.0;
            let sp = apm::MavMessage::SCALED_PRESSURE2(apm::SCALED_PRESSURE2_DATA {
                time_boot_ms: boot_ms,
                press_abs: press as f32,
                ..apm::SCALED_PRESSURE2_DATA::DEFAULT
            });
            out.push((tu, 4, Happening::Frame(ap(&sp, 1, 1))));
            let (lat, lon) = pos(t);
            let surfaced = depth < 0.05;
            // Deterministic "noise" of a few dm.
            let nz = |k: u64| ((k.wrapping_mul(2_654_435_761) % 1000) as f64 / 1000.0 - 0.5) * 4e-6;
            let gps = apm::MavMessage::GPS_RAW_INT(apm::GPS_RAW_INT_DATA {
                time_usec: tu,
                lat: ((lat + nz(i)) * 1e7).round() as i32,
                lon: ((lon + nz(i + 7)) * 1e7).round() as i32,
                alt: if surfaced {
                    0
                } else {
                    -(depth * 1000.0) as i32
                },
                eph: if surfaced { 80 } else { 9999 },
                epv: 120,
                vel: u16::MAX,
                cog: u16::MAX,
                fix_type: if surfaced {
                    apm::GpsFixType::GPS_FIX_TYPE_3D_FIX
                } else {
                    apm::GpsFixType::GPS_FIX_TYPE_NO_FIX
                },
                satellites_visible: if surfaced { 14 } else { 0 },
                h_acc: if surfaced { 800 } else { 0 },
                ..apm::GPS_RAW_INT_DATA::DEFAULT
            });
            out.push((tu, 5, Happening::Frame(ap(&gps, 1, 1))));
        }
        // Heading sensor.
        let n_h = (dur * self.heading_hz) as u64;
        for i in 0..n_h {
            let t = i as f64 / self.heading_hz + 0.013;
            out.push((
                us(t),
                6,
                Happening::Heading(HeadingSample {
                    time_us: us(t),
                    heading_deg: self.course_deg,
                    roll_deg: Some(0.5),
                    pitch_deg: Some(-1.0),
                    valid: true,
                }),
            ));
        }
        // DVL: measured in the DVL's (misaligned) frame, scaled by 1/k.
        let n_d = (dur * self.dvl_hz) as u64;
        let b = self.beta_true_deg.to_radians();
        for i in 0..n_d {
            let t = i as f64 / self.dvl_hz + 0.037;
            let v = self.speed_m_s / self.k_true;
            out.push((
                us(t),
                7,
                Happening::Dvl(DvlSample {
                    time_us: us(t),
                    velocity_frd_m_s: [v * b.cos(), -v * b.sin(), 0.0],
                    valid: true,
                    fom_m_s: Some(0.003),
                    covariance_frd: None,
                    altitude_m: Some(20.0 - self.depth_at(t)),
                    device_time_of_validity_us: None,
                }),
            ));
        }
        out.sort_by_key(|(t, k, _)| (*t, *k));
        out.into_iter().map(|(t, _, h)| (t, h)).collect()
    }
}

/// Run the mission "live": record through a [`NavLog`] into `sink`, feed
/// the navigator what is recorded, return every event it produced.
pub fn live_run<S: RecordSink>(
    mission: &Mission,
    nav: NavConfig,
    mavlink: crate::link::config::MavlinkConfig,
    sink: S,
) -> (Vec<NavEvent>, S) {
    let mut navigator = Navigator::new(nav).expect("valid nav config");
    let mut log = NavLog::new(sink, mission.time_base, 1, 191);
    let mut decoder = AutopilotDecoder::new(mavlink, (1, 191), None);
    let mut all = Vec::new();
    for (t, h) in mission.happenings() {
        let inputs = match &h {
            Happening::Frame(f) => {
                log.frame(t, f);
                match super::frame::parse_header(f) {
                    Ok(hd) => decoder.decode(t, &hd, hd.payload(f)),
                    Err(_) => Vec::new(),
                }
            }
            Happening::Dvl(s) => vec![log.dvl(s)],
            Happening::Heading(s) => vec![log.heading(s)],
        };
        for i in inputs {
            let ev = navigator.push(&i);
            log.events(&ev);
            all.extend(ev);
        }
    }
    (all, log.into_sink())
}
