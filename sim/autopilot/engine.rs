//! The simulated autopilot's behaviour, independent of the socket: which
//! streams are due and their MAVLink messages from the truth (with the
//! injected GPS faults and the frame storm), SET_MESSAGE_INTERVAL,
//! SET_GPS_GLOBAL_ORIGIN, PARAM_REQUEST_READ, GPS_INPUT (echoed as
//! GPS2_RAW, and ArduPilot's primary-GPS selection) and PX4's ODOMETRY.

use super::sub_model::{self, SubModel};
use super::{
    lock, lock_gps, Flavour, GpsSelection, Received, Shared, SimAutopilotConfig, Truth, TruthState,
};
use crate::link::dialect::apm::{self, MavMessage};
use crate::link::dialect::{encode_v2, AnyMessage};
use crate::sim::gps_primary::{GpsInstance, GpsSelector};
use mavlink::MavHeader;
use std::collections::HashMap;
use std::sync::{Arc, Mutex};
use std::time::Instant;

const MSG_HEARTBEAT: u32 = 0;
const MSG_SYSTEM_TIME: u32 = 2;
const MSG_GPS_RAW_INT: u32 = 24;
const MSG_ATTITUDE: u32 = 30;
const MSG_GLOBAL_POSITION_INT: u32 = 33;
const MSG_GPS_GLOBAL_ORIGIN: u32 = 49;
const MSG_SCALED_PRESSURE2: u32 = 137;
const MSG_TIMESYNC: u32 = 111;
const MSG_SIM_STATE: u32 = 108;
/// ArduPilot's `MAV_GCS_SYSID` default: MANUAL_CONTROL only from it.
const GCS_SYSID: u32 = 255;

/// The autopilot's behaviour, independent of the socket.
pub(super) struct Engine {
    cfg: SimAutopilotConfig,
    truth: Box<dyn Truth>,
    start: Instant,
    boot_start: Instant,
    seq: u8,
    interval_s: HashMap<u32, f64>,
    next_due_s: HashMap<u32, f64>,
    storm_since_s: Option<f64>,
    storm_done: u64,
    gps: Arc<Mutex<GpsSelection>>,
    /// HEARTBEAT custom mode (ArduSub's numbers) and armed flag, as
    /// DO_SET_MODE and COMPONENT_ARM_DISARM leave them.
    mode: u32,
    armed: bool,
    /// SITL mode: the vehicle, and GPS1's state from `SIM_GPS1_ENABLE` /
    /// `SIM_GPS1_TYPE` (fix, fix type).
    model: Option<SubModel>,
    sitl_gps1: (bool, u8),
}

impl Engine {
    pub(super) fn new(
        cfg: SimAutopilotConfig,
        truth: Box<dyn Truth>,
        start: Instant,
        gps: Arc<Mutex<GpsSelection>>,
    ) -> Self {
        let mut interval_s = HashMap::new();
        interval_s.insert(MSG_HEARTBEAT, 1.0);
        for id in [
            MSG_SYSTEM_TIME,
            MSG_GPS_RAW_INT,
            MSG_ATTITUDE,
            MSG_GLOBAL_POSITION_INT,
            MSG_SCALED_PRESSURE2,
        ] {
            interval_s.insert(id, cfg.default_interval_s);
        }
        interval_s.insert(MSG_GPS_GLOBAL_ORIGIN, 1.0);
        if cfg.flavour == Flavour::Px4 {
            // PX4 asks companions for TIMESYNC (tc1 = 0) about once a second.
            interval_s.insert(MSG_TIMESYNC, 1.0);
        }
        Engine {
            cfg,
            truth,
            start,
            boot_start: start,
            seq: 0,
            interval_s,
            next_due_s: HashMap::new(),
            storm_since_s: None,
            storm_done: 0,
            gps,
            mode: sub_model::MODE_MANUAL,
            armed: false,
            model: None,
            sitl_gps1: (true, 6),
        }
    }

    /// GPS1's fix and its type at this state: the SITL's receiver has one
    /// whenever enabled; the simulated vehicle's only at the surface.
    fn gps1_fix(&self, s: &TruthState, no_fix: bool) -> (bool, u8) {
        if self.cfg.sitl {
            (self.sitl_gps1.0 && !no_fix, self.sitl_gps1.1)
        } else {
            (s.depth_m <= self.cfg.surface_depth_m && !no_fix, 3)
        }
    }

    /// The truth now: the truth source's, or in SITL mode the flown vehicle
    /// (started where the truth is at 0).
    fn state(&mut self, now_s: f64) -> TruthState {
        let s = self.truth.state(now_s);
        if !self.cfg.sitl {
            return s;
        }
        let m = self
            .model
            .get_or_insert_with(|| SubModel::new(s.lat_deg, s.lon_deg, s.heading_deg));
        m.armed = self.armed;
        m.mode = self.mode;
        m.step_to(now_s);
        TruthState {
            lat_deg: m.lat_deg,
            lon_deg: m.lon_deg,
            depth_m: m.depth_m,
            heading_deg: m.heading_deg,
            roll_deg: 0.0,
            pitch_deg: 0.0,
            unix_time_us: s.unix_time_us,
        }
    }

    fn frame(&mut self, msg: MavMessage) -> Vec<u8> {
        let h = MavHeader {
            system_id: self.cfg.system_id as u32,
            component_id: 1,
            sequence: self.seq,
        };
        self.seq = self.seq.wrapping_add(1);
        encode_v2(h, &AnyMessage::Apm(msg))
    }

    fn boot_ms(&self) -> u32 {
        self.boot_start.elapsed().as_millis() as u32
    }

    fn message(
        &mut self,
        id: u32,
        s: &TruthState,
        origin: Option<apm::GPS_GLOBAL_ORIGIN_DATA>,
        gps_fault: ((f64, f64), bool),
    ) -> Option<MavMessage> {
        let boot_ms = self.boot_ms();
        let ((off_n, off_e), no_fix) = gps_fault;
        let (gps_fix, gps1_fix_type) = self.gps1_fix(s, no_fix);
        let (gps_lat, gps_lon) = if off_n != 0.0 || off_e != 0.0 {
            let e = crate::geo::EllipsoidName::Wgs84.ellipsoid();
            let p = crate::geo::GeoPoint::from_degrees(s.lat_deg, s.lon_deg);
            let q = e.direct(p, off_e.atan2(off_n).to_degrees(), off_n.hypot(off_e));
            (q.lat_deg(), q.lon_deg())
        } else {
            (s.lat_deg, s.lon_deg)
        };
        let e7 = |d: f64| (d * 1e7).round() as i32;
        Some(match id {
            MSG_HEARTBEAT => MavMessage::HEARTBEAT(apm::HEARTBEAT_DATA {
                custom_mode: self.mode,
                mavtype: apm::MavType::MAV_TYPE_SUBMARINE,
                autopilot: match self.cfg.flavour {
                    Flavour::ArduSub => apm::MavAutopilot::MAV_AUTOPILOT_ARDUPILOTMEGA,
                    Flavour::Px4 => apm::MavAutopilot::MAV_AUTOPILOT_PX4,
                },
                base_mode: if self.armed {
                    apm::MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
                        | apm::MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED
                } else {
                    apm::MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
                },
                system_status: apm::MavState::MAV_STATE_ACTIVE,
                mavlink_version: 3,
            }),
            MSG_SYSTEM_TIME => MavMessage::SYSTEM_TIME(apm::SYSTEM_TIME_DATA {
                time_unix_usec: s.unix_time_us,
                time_boot_ms: boot_ms,
            }),
            MSG_GPS_RAW_INT => MavMessage::GPS_RAW_INT(apm::GPS_RAW_INT_DATA {
                time_usec: s.unix_time_us,
                lat: if gps_fix { e7(gps_lat) } else { 0 },
                lon: if gps_fix { e7(gps_lon) } else { 0 },
                alt: if gps_fix {
                    (self.cfg.site_alt_msl_m * 1000.0).round() as i32
                } else {
                    0
                },
                eph: if gps_fix { 80 } else { u16::MAX },
                epv: u16::MAX,
                vel: 0,
                cog: 0,
                fix_type: if gps_fix && gps1_fix_type == 6 {
                    apm::GpsFixType::GPS_FIX_TYPE_RTK_FIXED
                } else if gps_fix {
                    apm::GpsFixType::GPS_FIX_TYPE_3D_FIX
                } else {
                    apm::GpsFixType::GPS_FIX_TYPE_NO_FIX
                },
                satellites_visible: if gps_fix { self.cfg.gps_satellites } else { 0 },
                h_acc: if gps_fix { 800 } else { 0 },
                ..Default::default()
            }),
            MSG_ATTITUDE => MavMessage::ATTITUDE(apm::ATTITUDE_DATA {
                time_boot_ms: boot_ms,
                roll: s.roll_deg.to_radians() as f32,
                pitch: s.pitch_deg.to_radians() as f32,
                yaw: crate::geo::wrap_pi(s.heading_deg.to_radians()) as f32,
                ..Default::default()
            }),
            MSG_GLOBAL_POSITION_INT => {
                MavMessage::GLOBAL_POSITION_INT(apm::GLOBAL_POSITION_INT_DATA {
                    time_boot_ms: boot_ms,
                    lat: e7(s.lat_deg),
                    lon: e7(s.lon_deg),
                    alt: ((self.cfg.site_alt_msl_m - s.depth_m) * 1000.0) as i32,
                    relative_alt: (-s.depth_m * 1000.0) as i32,
                    hdg: (crate::geo::wrap_360(s.heading_deg) * 100.0) as u16,
                    ..Default::default()
                })
            }
            MSG_SCALED_PRESSURE2 => MavMessage::SCALED_PRESSURE2(apm::SCALED_PRESSURE2_DATA {
                time_boot_ms: boot_ms,
                press_abs: (self.cfg.surface_pressure_hpa
                    + self.cfg.water_density_kg_m3
                        * crate::link::inbound::G0_M_S2
                        * s.depth_m.max(0.0)
                        / 100.0) as f32,
                press_diff: 0.0,
                temperature: 1500,
                temperature_press_diff: 0,
            }),
            MSG_GPS_GLOBAL_ORIGIN => MavMessage::GPS_GLOBAL_ORIGIN(origin?),
            MSG_SIM_STATE => {
                let m = self.model.as_ref()?;
                let v = m.velocity_ned_m_s();
                MavMessage::SIM_STATE(apm::SIM_STATE_DATA {
                    lat: s.lat_deg as f32,
                    lon: s.lon_deg as f32,
                    lat_int: e7(s.lat_deg),
                    lon_int: e7(s.lon_deg),
                    alt: (self.cfg.site_alt_msl_m - s.depth_m) as f32,
                    vn: v[0] as f32,
                    ve: v[1] as f32,
                    vd: v[2] as f32,
                    yaw: crate::geo::wrap_pi(s.heading_deg.to_radians()) as f32,
                    ..Default::default()
                })
            }
            MSG_TIMESYNC => MavMessage::TIMESYNC(apm::TIMESYNC_DATA {
                tc1: 0,
                ts1: self.boot_start.elapsed().as_nanos() as i64,
                target_system: 0,
                target_component: 0,
            }),
            _ => return None,
        })
    }

    /// Streams due now.
    pub(super) fn due(&mut self, shared: &Mutex<Shared>) -> Vec<Vec<u8>> {
        let now_s = self.start.elapsed().as_secs_f64();
        let (origin, gps_fault) = {
            let mut g = lock(shared);
            if g.reboot_requested {
                g.reboot_requested = false;
                g.origin = None;
                let mut sel = lock_gps(&self.gps);
                sel.select = GpsSelector::default();
                sel.gps2 = GpsInstance::default();
                self.boot_start = Instant::now();
            }
            if self.cfg.sitl {
                let p = |name: &str| g.params.iter().find(|(n, _)| n == name).map(|(_, v)| *v);
                self.sitl_gps1 = (
                    p("SIM_GPS1_ENABLE").is_none_or(|v| v != 0.0),
                    if p("SIM_GPS1_TYPE") == Some(5.0) {
                        3
                    } else {
                        6
                    },
                );
            }
            let f = &g.faults;
            let offset = if f.glitch_fixes_left > 0 {
                f.glitch_ne_m
            } else {
                f.gps_offset_ne_m
            };
            (g.origin.clone(), (offset, f.gps_no_fix))
        };
        let s = self.state(now_s);
        if self.cfg.sitl {
            lock(shared).sitl_vehicle = self.model;
        }
        if self.cfg.flavour == Flavour::ArduSub {
            self.select_gps(shared, now_s, &s, gps_fault.1);
        }
        let mut ids: Vec<u32> = self.interval_s.keys().copied().collect();
        ids.sort_unstable();
        let mut out = Vec::new();
        for id in ids {
            let iv = self.interval_s[&id];
            if iv <= 0.0 {
                continue;
            }
            let due = self.next_due_s.get(&id).copied().unwrap_or(0.0);
            if now_s >= due {
                self.next_due_s.insert(id, now_s + iv);
                if let Some(m) = self.message(id, &s, origin.clone(), gps_fault) {
                    out.push(self.frame(m));
                    if id == MSG_GPS_RAW_INT {
                        let mut g = lock(shared);
                        g.faults.glitch_fixes_left = g.faults.glitch_fixes_left.saturating_sub(1);
                    }
                }
            }
        }
        out.extend(self.storm(shared, now_s));
        out
    }

    /// ArduPilot's `update_primary` at this tick: GPS1 is the simulated
    /// receiver (3D fix with `gps_satellites` at the surface, else no fix),
    /// GPS2 reckon's last GPS_INPUT.
    fn select_gps(&mut self, shared: &Mutex<Shared>, now_s: f64, s: &TruthState, no_fix: bool) {
        let boot_ms = self.boot_ms() as u64;
        let (fix, fix_type) = self.gps1_fix(s, no_fix);
        let gps1 = GpsInstance {
            fix_type: if fix { fix_type } else { 1 },
            satellites: if fix { self.cfg.gps_satellites } else { 0 },
            h_acc_m: fix.then_some(0.8),
            last_ms: Some(boot_ms),
        };
        let (auto_switch, primary) = {
            let g = lock(shared);
            let param = |name: &str, default: i32| {
                g.params
                    .iter()
                    .find(|(n, _)| n == name)
                    .map_or(default, |(_, v)| v.round() as i32)
            };
            (param("GPS_AUTO_SWITCH", 1), param("GPS_PRIMARY", 0))
        };
        let mut sel = lock_gps(&self.gps);
        let gps2 = sel.gps2;
        let before = sel.select.primary();
        let after = sel
            .select
            .update(boot_ms, auto_switch, primary, [gps1, gps2]);
        if after != before {
            sel.switches.push((now_s, after));
        }
    }

    /// Storm frames due now (fault hook).
    fn storm(&mut self, shared: &Mutex<Shared>, now_s: f64) -> Vec<Vec<u8>> {
        let mut g = lock(shared);
        let f = &mut g.faults;
        if f.storm_per_s <= 0.0 || f.storm.is_empty() {
            self.storm_since_s = None;
            self.storm_done = 0;
            return Vec::new();
        }
        let since = *self.storm_since_s.get_or_insert(now_s);
        let due = ((now_s - since) * f.storm_per_s) as u64;
        let n = due.saturating_sub(self.storm_done).min(10_000);
        let out: Vec<Vec<u8>> = (0..n)
            .map(|i| f.storm[((self.storm_done + i) % f.storm.len() as u64) as usize].clone())
            .collect();
        self.storm_done += n;
        f.storm_sent += n;
        out
    }

    /// The drop-connection fault, taken once.
    pub(super) fn take_drop(&self, shared: &Mutex<Shared>) -> bool {
        std::mem::take(&mut lock(shared).faults.drop_connection)
    }

    /// Handle one frame from reckon; returns replies.
    fn handle(&mut self, header: MavHeader, msg: AnyMessage, g: &mut Shared) -> Vec<MavMessage> {
        let time_s = self.start.elapsed().as_secs_f64();
        let mut replies = Vec::new();
        if let AnyMessage::Apm(m) = &msg {
            match m {
                MavMessage::COMMAND_LONG(c) if c.target_system == self.cfg.system_id => {
                    let result = self.command(c);
                    replies.push(MavMessage::COMMAND_ACK(apm::COMMAND_ACK_DATA {
                        command: c.command,
                        result,
                        target_system: header.system_id as u8,
                        target_component: header.component_id,
                        ..Default::default()
                    }));
                }
                #[allow(deprecated)]
                MavMessage::SET_GPS_GLOBAL_ORIGIN(o) if o.target_system == self.cfg.system_id => {
                    if g.origin.is_some() {
                        g.origin_attempts_refused += 1;
                    } else {
                        g.origin = Some(apm::GPS_GLOBAL_ORIGIN_DATA {
                            latitude: o.latitude,
                            longitude: o.longitude,
                            altitude: o.altitude,
                            time_usec: o.time_usec,
                        });
                        self.next_due_s.remove(&MSG_GPS_GLOBAL_ORIGIN);
                    }
                }
                MavMessage::ODOMETRY(o) if self.cfg.flavour == Flavour::Px4 => {
                    g.px4_ev.on_odometry(o);
                }
                MavMessage::PARAM_REQUEST_READ(r) if r.target_system == self.cfg.system_id => {
                    replies.extend(param_value(&g.params, r));
                }
                MavMessage::PARAM_SET(p) if p.target_system == self.cfg.system_id => {
                    replies.extend(param_set(&mut g.params, p));
                }
                MavMessage::MANUAL_CONTROL(mc)
                    if header.system_id == GCS_SYSID && mc.target == self.cfg.system_id =>
                {
                    if let Some(m) = self.model.as_mut() {
                        m.manual_control(time_s, mc.x, mc.r, mc.z);
                    }
                }
                // AP_GPS hands GPS_INPUT with gps_id 1 to GPS2 when its type is
                // MAV (14); a parameter table without GPS2_TYPE takes it.
                MavMessage::GPS_INPUT(gi)
                    if self.cfg.flavour == Flavour::ArduSub
                        && gi.gps_id == 1
                        && g.params
                            .iter()
                            .find(|(n, _)| n == "GPS2_TYPE")
                            .is_none_or(|(_, v)| *v == 14.0) =>
                {
                    let no_h_acc = gi.ignore_flags.contains(
                        apm::GpsInputIgnoreFlags::GPS_INPUT_IGNORE_FLAG_HORIZONTAL_ACCURACY,
                    );
                    lock_gps(&self.gps).gps2 = GpsInstance {
                        fix_type: gi.fix_type as u8,
                        satellites: gi.satellites_visible,
                        h_acc_m: (!no_h_acc).then_some(gi.horiz_accuracy),
                        last_ms: Some(self.boot_ms() as u64),
                    };
                    replies.push(MavMessage::GPS2_RAW(apm::GPS2_RAW_DATA {
                        time_usec: gi.time_usec,
                        lat: gi.lat,
                        lon: gi.lon,
                        alt: (gi.alt * 1000.0) as i32,
                        eph: (gi.hdop * 100.0) as u16,
                        epv: u16::MAX,
                        fix_type: gi.fix_type,
                        satellites_visible: gi.satellites_visible,
                        h_acc: (gi.horiz_accuracy * 1000.0) as u32,
                        ..Default::default()
                    }));
                }
                _ => {}
            }
        }
        g.received.push(Received {
            time_s,
            header,
            msg,
        });
        replies
    }

    /// COMMAND_LONG: SET_MESSAGE_INTERVAL; DO_SET_MODE (param1 custom-mode
    /// flag, param2 an ArduSub mode) and COMPONENT_ARM_DISARM (param1 1 / 0),
    /// both shown in the HEARTBEAT.
    fn command(&mut self, c: &apm::COMMAND_LONG_DATA) -> apm::MavResult {
        match c.command {
            apm::MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL => {
                let id = c.param1 as u32;
                let iv = match c.param2 {
                    v if v < 0.0 => 0.0,
                    0.0 => self.cfg.default_interval_s,
                    v => v as f64 / 1e6,
                };
                self.interval_s.insert(id, iv);
                self.next_due_s.remove(&id);
                apm::MavResult::MAV_RESULT_ACCEPTED
            }
            apm::MavCmd::MAV_CMD_DO_SET_MODE => {
                let mode = c.param2 as u32;
                if c.param2 >= 0.0 && sub_model::MODES.contains(&mode) {
                    self.mode = mode;
                    apm::MavResult::MAV_RESULT_ACCEPTED
                } else {
                    apm::MavResult::MAV_RESULT_FAILED
                }
            }
            apm::MavCmd::MAV_CMD_COMPONENT_ARM_DISARM => {
                self.armed = c.param1 == 1.0;
                apm::MavResult::MAV_RESULT_ACCEPTED
            }
            _ => apm::MavResult::MAV_RESULT_UNSUPPORTED,
        }
    }

    /// Record one chunk of bytes and handle the frames it completed, under one
    /// lock (so a snapshot never sees bytes without their frames); returns
    /// the reply frames.
    pub(super) fn handle_chunk(
        &mut self,
        bytes: &[u8],
        frames: Vec<crate::link::framing::ReceivedFrame>,
        shared: &Mutex<Shared>,
    ) -> Vec<Vec<u8>> {
        let replies: Vec<MavMessage> = {
            let mut g = lock(shared);
            g.raw.extend_from_slice(bytes);
            frames
                .into_iter()
                .flat_map(|f| self.handle(f.header, f.msg, &mut g))
                .collect()
        };
        replies.into_iter().map(|m| self.frame(m)).collect()
    }
}

/// PARAM_VALUE for a PARAM_REQUEST_READ (by name, or by index when
/// `param_index` ≥ 0); `None` for an unknown parameter.
fn param_value(params: &[(String, f32)], r: &apm::PARAM_REQUEST_READ_DATA) -> Option<MavMessage> {
    let index = if r.param_index >= 0 {
        r.param_index as usize
    } else {
        let id = r.param_id.to_str().ok()?.trim_end_matches('\0');
        params.iter().position(|(n, _)| n == id)?
    };
    let (name, value) = params.get(index)?;
    Some(MavMessage::PARAM_VALUE(apm::PARAM_VALUE_DATA {
        param_value: *value,
        param_count: params.len() as u16,
        param_index: index as u16,
        param_id: name.as_str().into(),
        param_type: apm::MavParamType::MAV_PARAM_TYPE_REAL32,
    }))
}

/// PARAM_SET: a known parameter takes the value and is answered with
/// PARAM_VALUE (as ArduPilot does); an unknown one gets no answer.
fn param_set(params: &mut [(String, f32)], p: &apm::PARAM_SET_DATA) -> Option<MavMessage> {
    let id = p.param_id.to_str().ok()?.trim_end_matches('\0');
    let index = params.iter().position(|(n, _)| n == id)?;
    if !p.param_value.is_finite() {
        return None;
    }
    params[index].1 = p.param_value;
    Some(MavMessage::PARAM_VALUE(apm::PARAM_VALUE_DATA {
        param_value: p.param_value,
        param_count: params.len() as u16,
        param_index: index as u16,
        param_id: id.into(),
        param_type: apm::MavParamType::MAV_PARAM_TYPE_REAL32,
    }))
}
