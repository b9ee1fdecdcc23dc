//! A synthetic mission recorded the way the live loop records, for tests,
//! benchmarks and demonstrations: an ArduSub-like autopilot (HEARTBEAT,
//! GPS_RAW_INT, SCALED_PRESSURE2, SYSTEM_TIME) and a DVL and heading sensor
//! on a vehicle that runs a straight leg at the surface, dives, and surfaces
//! again, repeatedly. The DVL has a scale error and a misalignment so that
//! calibration has something to find.
//!
//! [`live_run`] plays the role of `reckon run`: it drives the live run's
//! `app::bridge::Bridge`, records through the recorder's `Tap` as the run
//! loop does, and turns autopilot frames into link events by the link
//! task's own rule. Test support (included with `#[path]` by the tests,
//! benchmarks and examples that use it), not part of the library.

#![allow(dead_code)]

use reckon::app::bridge::{Action, Bridge, BridgeConfig};
use reckon::link::dialect::{apm, encode_v2, AnyMessage};
use reckon::link::framing::frames_in;
use reckon::link::protocol::{LinkProtocol, ProtocolConfig};
use reckon::link::task::{link_events_for, LinkEvent};
use reckon::nav::{NavConfig, NavEvent};
use reckon::record::{RecordSink, Tap, TimeBase};
use reckon::sample::{DvlSample, HeadingSample};
use reckon::sensors::Decoded;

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
    /// The vehicle pitches and rolls ([`Mission::attitude_deg`]): the
    /// autopilot sends ATTITUDE with it, the heading sensor reports no
    /// roll/pitch, and the DVL measures in the tilted body frame.
    pub attitude_frames: bool,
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
            attitude_frames: false,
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

    /// Roll and pitch (deg) at mission time `t_s` with `attitude_frames`:
    /// −15° nose down while descending, +15° climbing, a −4° trim at depth,
    /// a wave roll of ±3° at the surface.
    pub fn attitude_deg(&self, t_s: f64) -> (f64, f64) {
        let d0 = self.depth_at(t_s - 0.5);
        let d1 = self.depth_at(t_s + 0.5);
        let w = d1 - d0;
        let depth = self.depth_at(t_s);
        let pitch = if w > 0.01 {
            -15.0
        } else if w < -0.01 {
            15.0
        } else if depth > 1.0 {
            -4.0
        } else {
            0.0
        };
        let roll = if depth < 0.05 {
            3.0 * (t_s / 7.0 * std::f64::consts::TAU).sin()
        } else {
            0.0
        };
        (roll, pitch)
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
            let header = mavlink::MavHeader {
                system_id: sys as u32,
                component_id: comp,
                sequence: seq_ap,
            };
            encode_v2(header, &AnyMessage::Apm(m.clone()))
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
            if self.attitude_frames {
                let (roll, pitch) = self.attitude_deg(t);
                let att = apm::MavMessage::ATTITUDE(apm::ATTITUDE_DATA {
                    time_boot_ms: boot_ms,
                    roll: roll.to_radians() as f32,
                    pitch: pitch.to_radians() as f32,
                    yaw: self.course_deg.to_radians() as f32,
                    ..apm::ATTITUDE_DATA::DEFAULT
                });
                out.push((tu, 5, Happening::Frame(ap(&att, 1, 1))));
            }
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
                    roll_deg: (!self.attitude_frames).then_some(0.5),
                    pitch_deg: (!self.attitude_frames).then_some(-1.0),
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
            let mut v_frd = [v * b.cos(), -v * b.sin(), 0.0];
            if self.attitude_frames {
                let (roll, pitch) = self.attitude_deg(t);
                v_frd = reckon::nav::level::unlevel_to_frd(
                    v_frd,
                    reckon::nav::level::Attitude::from_degrees(roll, pitch),
                );
            }
            out.push((
                us(t),
                7,
                Happening::Dvl(DvlSample {
                    time_us: us(t),
                    velocity_frd_m_s: v_frd,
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

/// Run the mission "live" as `reckon run` would: record into `sink`
/// through a [`Tap`], drive a [`Bridge`] (status tick once a second of
/// mission time), return every navigator event.
pub fn live_run<S: RecordSink>(
    mission: &Mission,
    nav: NavConfig,
    mavlink: reckon::link::config::MavlinkConfig,
    sink: S,
) -> (Vec<NavEvent>, S) {
    live_run_with(mission, nav, mavlink, sink, |_, _| {}, |_, _| {})
}

/// [`live_run`], with each DVL / heading sample changed by `dvl` / `heading`
/// (given the happening's index) before it is recorded and used.
pub fn live_run_with<S: RecordSink>(
    mission: &Mission,
    nav: NavConfig,
    mavlink: reckon::link::config::MavlinkConfig,
    sink: S,
    mut dvl: impl FnMut(u64, &mut DvlSample),
    mut heading: impl FnMut(u64, &mut HeadingSample),
) -> (Vec<NavEvent>, S) {
    let cfg = BridgeConfig {
        nav,
        mavlink: mavlink.clone(),
        outputs: Default::default(),
    };
    let mut bridge = Bridge::new(&cfg, None).expect("valid nav config");
    bridge.keep_events(true);
    let mut tap = Tap::new(sink, mission.time_base, Some(1), 1, 191);
    let mut protocol = LinkProtocol::new(ProtocolConfig {
        system_id: mavlink.system_id,
        component_id: 191,
        heartbeat_period_us: 1_000_000,
        stream_interval_us: 200_000,
        bind_window_us: reckon::link::protocol::BIND_WINDOW_US,
    });
    let mut actions = Vec::new();
    let mut all = Vec::new();
    let mut next_tick_us = mission.t0_us + 1_000_000;
    for (k, (t, h)) in mission.happenings().into_iter().enumerate() {
        if t >= next_tick_us {
            bridge.on_status_tick(&mut actions);
            next_tick_us += 1_000_000;
        }
        // The outputs' own clock, as the live run loop ticks it.
        while let Some(due) = bridge.next_output_due_us() {
            if due > t {
                break;
            }
            let at = due.max(mission.t0_us);
            bridge.on_output_tick(at, &mut actions);
            for a in actions.drain(..) {
                if let Action::Send(m) = a {
                    tap.log(at, &m);
                }
            }
        }
        match &h {
            Happening::Frame(f) => {
                for rf in frames_in(f, None) {
                    for ev in link_events_for(&mut protocol, t, rf) {
                        // Recorded as the live run loop records: the frames
                        // the link took, as they arrived (not the other
                        // systems', nor the vehicle's before it was bound).
                        if let LinkEvent::Frame { time_us, raw, .. } = &ev {
                            tap.frame(*time_us, raw);
                        }
                        bridge.on_link(ev, &mut actions);
                    }
                }
            }
            Happening::Dvl(s) => {
                let mut s = *s;
                dvl(k as u64, &mut s);
                tap.dvl(&s);
                bridge.on_sensor(Decoded::Dvl(s), &mut actions);
            }
            Happening::Heading(s) => {
                let mut s = *s;
                heading(k as u64, &mut s);
                tap.heading(&s);
                bridge.on_sensor(Decoded::Heading(s), &mut actions);
            }
        }
        for a in actions.drain(..) {
            match a {
                // Sent at once: recorded as on the wire.
                Action::Send(m) => tap.log(t, &m),
                Action::Log { time_us, msg } => tap.log(time_us, &msg),
                Action::PersistCalibration(_) => {}
            }
        }
        all.extend(bridge.drain_events());
    }
    (all, tap.into_sink())
}
