//! `reckon sim --live --truth-from tcpout:HOST:PORT`: an ArduPilot SITL's
//! SIM_STATE as the truth of the simulated sensors — our side of the MAVLink
//! connection (connecting with back-off, heartbeat, the stream requests, the
//! experiment's parameters, the flight of `--fly`, the SITL's GPS switched by
//! depth, the report at the end) and SIM_STATE → [`TruthState`].

use super::fly::{self, Action, Flight, Observed, Phase, Pilot};
use super::params::{experiment_params, ParamLoader, ParamOutcome, ParamRequest};
use super::report::Report;
use super::{truth_row, unix_now_us, LiveOptions, Outputs};
use crate::link::dialect::apm::{self, MavMessage};
use crate::link::dialect::{encode_v2, AnyMessage};
use crate::link::framing::FrameBuffer;
use crate::sim::scenario::Scenario;
use crate::sim::{Simulator, TruthState};
use anyhow::{bail, Context};
use std::io::Write;
use std::time::{Duration, Instant};
use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio::sync::watch;

/// Our MAVLink identity towards the SITL (a GCS-like component).
const OUR_SYSTEM: u8 = 255;
const OUR_COMPONENT: u8 = 192;
const MSG_SIM_STATE: u32 = 108;
/// Streams asked for besides SIM_STATE (5 Hz), for the report.
const MSG_GPS_RAW_INT: u32 = 24;
const MSG_GLOBAL_POSITION_INT: u32 = 33;
const MSG_GPS2_RAW: u32 = 124;
/// `MAV_MODE_FLAG_SAFETY_ARMED` in HEARTBEAT `base_mode`.
const ARMED_FLAG: u8 = 128;
/// The back-off of the connection: first wait, and the longest.
pub(super) const CONNECT_FIRST_WAIT_S: f64 = 0.5;
pub(super) const CONNECT_MAX_WAIT_S: f64 = 8.0;

struct Mav {
    seq: u8,
}

impl Mav {
    fn frame(&mut self, msg: MavMessage) -> Vec<u8> {
        let h = mavlink::MavHeader {
            system_id: OUR_SYSTEM as u32,
            component_id: OUR_COMPONENT,
            sequence: self.seq,
        };
        self.seq = self.seq.wrapping_add(1);
        encode_v2(h, &AnyMessage::Apm(msg))
    }
    fn heartbeat(&mut self) -> Vec<u8> {
        self.frame(MavMessage::HEARTBEAT(apm::HEARTBEAT_DATA {
            custom_mode: 0,
            mavtype: apm::MavType::MAV_TYPE_GCS,
            autopilot: apm::MavAutopilot::MAV_AUTOPILOT_INVALID,
            base_mode: apm::MavModeFlag::empty(),
            system_status: apm::MavState::MAV_STATE_ACTIVE,
            mavlink_version: 3,
        }))
    }
    fn command(&mut self, target: (u8, u8), command: apm::MavCmd, p1: f32, p2: f32) -> Vec<u8> {
        self.frame(MavMessage::COMMAND_LONG(apm::COMMAND_LONG_DATA {
            param1: p1,
            param2: p2,
            param3: 0.0,
            param4: 0.0,
            param5: 0.0,
            param6: 0.0,
            param7: 0.0,
            command,
            target_system: target.0,
            target_component: target.1,
            confirmation: 0,
        }))
    }
    /// SIM_STATE at 20 Hz, and the report's streams at 5 Hz.
    fn request_streams(&mut self, target: (u8, u8)) -> Vec<u8> {
        let iv = apm::MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL;
        let mut out = self.command(target, iv, MSG_SIM_STATE as f32, 50_000.0);
        for id in [MSG_GPS_RAW_INT, MSG_GLOBAL_POSITION_INT, MSG_GPS2_RAW] {
            out.extend(self.command(target, iv, id as f32, 200_000.0));
        }
        out
    }
    /// PARAM_SET (ArduPilot answers with PARAM_VALUE), then PARAM_REQUEST_READ
    /// of the same name (answered even when the set was refused).
    fn param_set(&mut self, target: (u8, u8), name: &str, value: f32) -> Vec<u8> {
        let mut out = self.frame(MavMessage::PARAM_SET(apm::PARAM_SET_DATA {
            param_value: value,
            target_system: target.0,
            target_component: target.1,
            param_id: name.into(),
            param_type: apm::MavParamType::MAV_PARAM_TYPE_REAL32,
        }));
        out.extend(self.frame(MavMessage::PARAM_REQUEST_READ(
            apm::PARAM_REQUEST_READ_DATA {
                param_index: -1,
                target_system: target.0,
                target_component: target.1,
                param_id: name.into(),
            },
        )));
        out
    }
    fn action(&mut self, target: (u8, u8), a: &Action) -> Vec<u8> {
        match *a {
            // param1 MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, param2 the custom mode.
            Action::SetMode(m) => {
                self.command(target, apm::MavCmd::MAV_CMD_DO_SET_MODE, 1.0, m as f32)
            }
            Action::Arm(on) => self.command(
                target,
                apm::MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
                if on { 1.0 } else { 0.0 },
                0.0,
            ),
            Action::Manual(s) => self.frame(MavMessage::MANUAL_CONTROL(apm::MANUAL_CONTROL_DATA {
                target: target.0,
                x: s.x,
                y: 0,
                z: s.z,
                r: s.r,
                ..Default::default()
            })),
        }
    }
}

/// A SIM_STATE as the simulator's truth at `time_us` (simulated µs).
/// Depth = `surface_alt_m` − altitude. Returns the truth and (roll, pitch) in degrees.
pub fn truth_from_sim_state(
    s: &apm::SIM_STATE_DATA,
    time_us: u64,
    surface_alt_m: f64,
) -> Option<(TruthState, f64, f64)> {
    let (lat_deg, lon_deg) = if s.lat_int != 0 || s.lon_int != 0 {
        (s.lat_int as f64 * 1e-7, s.lon_int as f64 * 1e-7)
    } else {
        (s.lat as f64, s.lon as f64)
    };
    let vals = [
        lat_deg,
        lon_deg,
        s.alt as f64,
        s.vn as f64,
        s.ve as f64,
        s.vd as f64,
        s.yaw as f64,
    ];
    if vals.iter().any(|v| !v.is_finite()) || lat_deg.abs() > 90.0 || lon_deg.abs() > 180.0 {
        return None;
    }
    let v = [s.vn as f64, s.ve as f64, s.vd as f64];
    Some((
        TruthState {
            time_us,
            lat_deg,
            lon_deg,
            depth_m: surface_alt_m - s.alt as f64,
            heading_deg: crate::geo::wrap_360((s.yaw as f64).to_degrees()),
            speed_through_water_m_s: v[0].hypot(v[1]),
            velocity_ned_m_s: v,
            distance_m: 0.0,
            // The DVL model of an external truth is level (step_external);
            // roll/pitch go to the autopilot stand-in separately.
            roll_deg: 0.0,
            pitch_deg: 0.0,
            leg: 0,
            finished: false,
        },
        (s.roll as f64).to_degrees(),
        (s.pitch as f64).to_degrees(),
    ))
}

/// Connect to the SITL, retrying a refused (or otherwise failed)
/// connection with back-off ([`CONNECT_FIRST_WAIT_S`] doubling to
/// [`CONNECT_MAX_WAIT_S`]): ArduPilot SITL opens its TCP ports only once it
/// has started (and 5762/5763 only after a client is on 5760). `None`:
/// stopped (signal or `--duration-s`) before it answered.
async fn connect_with_retry(
    addr: &str,
    stop: &mut watch::Receiver<bool>,
    deadline: Option<Instant>,
) -> anyhow::Result<Option<tokio::net::TcpStream>> {
    let mut wait_s = CONNECT_FIRST_WAIT_S;
    let mut attempts = 0u32;
    loop {
        attempts += 1;
        match tokio::net::TcpStream::connect(addr).await {
            Ok(s) => {
                tracing::info!(sitl = %addr, attempts, "connected to the SITL");
                return Ok(Some(s));
            }
            Err(e) if e.kind() == std::io::ErrorKind::InvalidInput => {
                return Err(e).with_context(|| format!("--truth-from: {addr} is not HOST:PORT"));
            }
            Err(e) => tracing::warn!(
                sitl = %addr, error = %e,
                "the SITL is not answering yet: retrying in {wait_s:.1} s"
            ),
        }
        let sleep = tokio::time::sleep(Duration::from_secs_f64(wait_s));
        let until_deadline = async {
            match deadline {
                Some(d) => tokio::time::sleep_until(d.into()).await,
                None => std::future::pending().await,
            }
        };
        tokio::select! {
            _ = stop.changed() => return Ok(None),
            _ = until_deadline => {
                tracing::info!("--duration-s reached before the SITL answered");
                return Ok(None);
            }
            _ = sleep => {}
        }
        wait_s = (wait_s * 2.0).min(CONNECT_MAX_WAIT_S);
    }
}

/// Our side of one SITL connection: what each arriving frame and each
/// tick make us send.
struct Session {
    opts: LiveOptions,
    scenario: Scenario,
    seed: u64,
    out: Outputs,
    mav: Mav,
    target: Option<(u8, u8)>,
    sim: Option<Simulator>,
    /// Simulated time 0: the first SIM_STATE's arrival.
    t0: Option<Instant>,
    /// The session's clock (parameters, flight, report).
    start: Instant,
    last_request: Option<Instant>,
    gps_enabled: bool,
    gps_switched: bool,
    sim_states: u64,
    rejected: u64,
    next_status_s: f64,
    params: Option<ParamLoader>,
    flight: Option<Flight>,
    last_obs: Option<Observed>,
    report: Report,
    /// `--fly`: the mission is flown.
    done: bool,
}

/// The longest `--fly` waits for ALT_HOLD and arming (s).
const ARM_TIMEOUT_S: f64 = 90.0;

impl Session {
    fn new(
        scenario: Scenario,
        seed: u64,
        opts: LiveOptions,
        out: Outputs,
        start: Instant,
    ) -> Session {
        let flight = opts
            .fly
            .then(|| Flight::new(Pilot::new(fly::legs(&scenario), opts.gps_on_depth_m)));
        Session {
            params: opts
                .set_params
                .then(|| ParamLoader::new(experiment_params(opts.gps1))),
            flight,
            opts,
            scenario,
            seed,
            out,
            mav: Mav { seq: 0 },
            target: None,
            sim: None,
            t0: None,
            start,
            last_request: None,
            gps_enabled: true,
            gps_switched: false,
            sim_states: 0,
            rejected: 0,
            next_status_s: 0.0,
            last_obs: None,
            report: Report::new(),
            done: false,
        }
    }

    fn now_s(&self) -> f64 {
        self.start.elapsed().as_secs_f64()
    }

    /// Once a second: our HEARTBEAT, and the stream requests again while no
    /// SIM_STATE arrives.
    fn housekeeping(&mut self) -> Vec<u8> {
        let mut out = self.mav.heartbeat();
        if let Some(tg) = self.target {
            let stale = self.t0.is_none() || self.sim_states == 0;
            if stale
                && self
                    .last_request
                    .is_none_or(|t| t.elapsed() >= Duration::from_secs(3))
            {
                out.extend(self.mav.request_streams(tg));
                self.last_request = Some(Instant::now());
                tracing::info!(system = tg.0, "SIM_STATE requested at 20 Hz");
            }
        }
        out
    }

    /// 20 Hz: the parameters, then the flight.
    fn control(&mut self) -> anyhow::Result<Vec<u8>> {
        let mut out = Vec::new();
        let Some(tg) = self.target else {
            return Ok(out);
        };
        let now_s = self.now_s();
        if let Some(l) = self.params.as_mut() {
            if let Some(ParamRequest::Set { name, value }) = l.due(now_s) {
                out.extend(self.mav.param_set(tg, name, value));
            }
            if !l.finished() {
                return Ok(out);
            }
            let outcomes = l.outcomes().to_vec();
            self.params = None;
            let mut bad = Vec::new();
            for (name, value, o) in outcomes {
                match o {
                    ParamOutcome::Confirmed => {
                        tracing::info!("parameter {name} = {value}: read back")
                    }
                    ParamOutcome::Differs { read_back } => {
                        bad.push(format!("{name} set to {value}, reads {read_back}"))
                    }
                    ParamOutcome::NoAnswer => bad.push(format!(
                        "{name}: no PARAM_VALUE (unknown to this autopilot?)"
                    )),
                }
            }
            if !bad.is_empty() {
                bail!(
                    "the SITL did not take the experiment's parameters: {}",
                    bad.join("; ")
                );
            }
            tracing::info!("the experiment's parameters are set");
        }
        let Some(f) = self.flight.as_mut() else {
            return Ok(out);
        };
        if self.sim_states > 0 {
            f.start(now_s);
        }
        if matches!(f.phase(), Phase::Mode | Phase::Arm) && f.arming_for_s(now_s) > ARM_TIMEOUT_S {
            bail!("--fly: the SITL did not take ALT_HOLD and arm in {ARM_TIMEOUT_S} s (its STATUSTEXT above says why)");
        }
        let before = (f.phase(), f.pilot().current().map(|(i, _)| i));
        let actions = f.tick(now_s, self.last_obs.as_ref());
        let after = (f.phase(), f.pilot().current().map(|(i, l)| (i, l.clone())));
        if before.0 != after.0 || before.1 != after.1.as_ref().map(|(i, _)| *i) {
            tracing::info!(phase = ?after.0, leg = ?after.1, "--fly");
        }
        for a in &actions {
            if !matches!(a, Action::Manual(_)) {
                tracing::info!(?a, "--fly: command sent");
            }
            out.extend(self.mav.action(tg, a));
        }
        self.done = f.phase() == Phase::Done;
        Ok(out)
    }

    /// One frame from the SITL.
    fn on_frame(&mut self, header: mavlink::MavHeader, m: MavMessage) -> anyhow::Result<Vec<u8>> {
        let from_target = self.target == Some((header.system_id as u8, header.component_id));
        let now_s = self.now_s();
        match m {
            MavMessage::HEARTBEAT(h)
                if self.target.is_none()
                    && h.mavtype != apm::MavType::MAV_TYPE_GCS
                    && h.autopilot != apm::MavAutopilot::MAV_AUTOPILOT_INVALID =>
            {
                let tg = (header.system_id as u8, header.component_id);
                self.target = Some(tg);
                tracing::info!(
                    system = tg.0,
                    "autopilot found; SIM_STATE requested at 20 Hz"
                );
                self.last_request = Some(Instant::now());
                return Ok(self.mav.request_streams(tg));
            }
            MavMessage::HEARTBEAT(h) if from_target => {
                if let Some(f) = self.flight.as_mut() {
                    f.on_heartbeat(h.custom_mode, h.base_mode.bits() & ARMED_FLAG != 0);
                }
            }
            MavMessage::PARAM_VALUE(p) => {
                let name = p
                    .param_id
                    .to_str()
                    .unwrap_or("")
                    .trim_end_matches('\0')
                    .to_string();
                if let Some(l) = self.params.as_mut() {
                    l.on_param_value(&name, p.param_value);
                }
            }
            MavMessage::COMMAND_ACK(a) if a.result != apm::MavResult::MAV_RESULT_ACCEPTED => {
                tracing::warn!(command = ?a.command, result = ?a.result, "the SITL refused a command");
            }
            MavMessage::STATUSTEXT(t) => {
                let text = t
                    .text
                    .to_str()
                    .unwrap_or("")
                    .trim_end_matches('\0')
                    .to_string();
                tracing::info!(severity = ?t.severity, "SITL: {text}");
            }
            MavMessage::GPS_RAW_INT(g) if from_target => {
                self.report.on_gps_raw(now_s, g.fix_type as u8)
            }
            MavMessage::GPS2_RAW(g) if from_target => {
                self.report
                    .on_gps2_raw(now_s, g.fix_type as u8, g.lat, g.lon)
            }
            MavMessage::GLOBAL_POSITION_INT(g) if from_target => {
                self.report.on_global_position(g.lat, g.lon)
            }
            MavMessage::SIM_STATE(s) => return self.on_sim_state(&s),
            _ => {}
        }
        Ok(Vec::new())
    }

    /// One SIM_STATE: a step of the sensors, the pilot's view, the GPS by depth.
    fn on_sim_state(&mut self, s: &apm::SIM_STATE_DATA) -> anyhow::Result<Vec<u8>> {
        if self.sim.is_none() {
            let mut sc = self.scenario.clone();
            sc.start.unix_time_s = unix_now_us() as f64 * 1e-6;
            self.sim = Some(Simulator::new(&sc, self.seed)?);
        }
        let t0 = *self.t0.get_or_insert_with(Instant::now);
        let time_us = t0.elapsed().as_micros() as u64;
        let Some((truth, roll, pitch)) = truth_from_sim_state(s, time_us, self.opts.surface_alt_m)
        else {
            self.rejected += 1;
            return Ok(Vec::new());
        };
        self.sim_states += 1;
        self.report.on_sim_state(truth.lat_deg, truth.lon_deg);
        let yaw = (s.yaw as f64).sin_cos();
        self.last_obs = Some(Observed {
            t_s: self.now_s(),
            lat_deg: truth.lat_deg,
            lon_deg: truth.lon_deg,
            depth_m: truth.depth_m,
            heading_deg: truth.heading_deg,
            forward_speed_m_s: s.vn as f64 * yaw.1 + s.ve as f64 * yaw.0,
        });
        let Some(sim) = self.sim.as_mut() else {
            return Ok(Vec::new());
        };
        let step = sim.step_external(truth);
        self.out.write_step(&step);
        if let Some(w) = self.out.csv.as_mut() {
            let _ = w.write_all(
                truth_row(sim.unix_time_us(truth.time_us), &truth, roll, pitch).as_bytes(),
            );
        }
        let mut out = Vec::new();
        if let Some(tg) = self.target {
            let want = if self.gps_enabled && truth.depth_m > self.opts.gps_off_depth_m {
                Some(false)
            } else if !self.gps_enabled && truth.depth_m < self.opts.gps_on_depth_m {
                Some(true)
            } else {
                None
            };
            if let Some(on) = want {
                out.extend(
                    self.mav
                        .param_set(tg, "SIM_GPS1_ENABLE", if on { 1.0 } else { 0.0 }),
                );
                self.gps_enabled = on;
                self.gps_switched = true;
                self.report.on_gps1_switch(self.now_s(), on);
                tracing::info!(
                    depth_m = format!("{:.2}", truth.depth_m),
                    "SIM_GPS1_ENABLE = {}",
                    on as u8
                );
            }
        }
        let t_s = time_us as f64 * 1e-6;
        if t_s >= self.next_status_s {
            self.next_status_s += self.opts.status_every_s;
            tracing::info!(
                t_s = format!("{t_s:.1}"),
                sim_states = self.sim_states,
                rejected = self.rejected,
                lat_deg = truth.lat_deg,
                lon_deg = truth.lon_deg,
                depth_m = format!("{:.2}", truth.depth_m),
                heading_deg = format!("{:.1}", truth.heading_deg),
                gps1 = self.gps_enabled,
                "live"
            );
        }
        Ok(out)
    }
}

/// `reckon sim --live --truth-from`: the simulated sensors driven by an
/// ArduPilot SITL's SIM_STATE (and, with `--fly`, the SITL flown).
pub(super) async fn truth_from(
    scenario: Scenario,
    seed: u64,
    opts: LiveOptions,
    url: &str,
    mut stop: watch::Receiver<bool>,
) -> anyhow::Result<()> {
    let Some(addr) = url.strip_prefix("tcpout:") else {
        bail!("--truth-from {url}: expected tcpout:HOST:PORT (an ArduPilot SITL's TCP port, e.g. tcpout:127.0.0.1:5760)");
    };
    let start = Instant::now();
    let deadline = opts.duration_s.map(|d| start + Duration::from_secs_f64(d));
    let out = Outputs::open(&scenario, &opts, &opts.reckon_mavlink)?;
    let Some(stream) = connect_with_retry(addr, &mut stop, deadline).await? else {
        return Ok(());
    };
    let _ = stream.set_nodelay(true);
    let (mut rd, mut wr) = stream.into_split();
    tracing::info!(
        sitl = %addr,
        dvl = %out.dvl.slave_path.display(), heading = %out.heading.slave_path.display(),
        "live simulation from the SITL's SIM_STATE"
    );
    let mut s = Session::new(scenario, seed, opts, out, start);
    let mut frames = FrameBuffer::new();
    let mut buf = vec![0u8; 65536];
    let mut housekeeping = tokio::time::interval(Duration::from_secs(1));
    let mut control = tokio::time::interval(Duration::from_millis(50));
    control.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Skip);
    loop {
        let send = tokio::select! {
            _ = stop.changed() => break,
            _ = housekeeping.tick() => {
                if deadline.is_some_and(|d| Instant::now() >= d) {
                    tracing::info!("--duration-s reached");
                    break;
                }
                s.housekeeping()
            }
            _ = control.tick() => s.control()?,
            r = rd.read(&mut buf) => {
                let n = match r {
                    Ok(0) => { tracing::warn!("the SITL closed the connection"); break }
                    Ok(n) => n,
                    Err(e) => { tracing::warn!(error = %e, "reading from the SITL"); break }
                };
                let mut send = Vec::new();
                for f in frames.push(&buf[..n]) {
                    if let AnyMessage::Apm(m) = f.msg {
                        send.extend(s.on_frame(f.header, m)?);
                    }
                }
                send
            }
        };
        if !send.is_empty() {
            wr.write_all(&send).await.context("writing to the SITL")?;
        }
        if s.done {
            tracing::info!("--fly: mission flown, disarmed");
            break;
        }
    }
    finish(s, rd, wr).await
}

/// The GPS restored, the connection closed gracefully (FIN, then what the
/// SITL still sends read until it closes or 1 s: closing with unread data
/// would reset the connection and could lose the last commands, the disarm
/// among them), the truth CSV flushed, the report printed.
async fn finish(
    mut s: Session,
    mut rd: tokio::net::tcp::OwnedReadHalf,
    mut wr: tokio::net::tcp::OwnedWriteHalf,
) -> anyhow::Result<()> {
    if s.gps_switched && !s.gps_enabled {
        if let Some(tg) = s.target {
            let _ = wr
                .write_all(&s.mav.param_set(tg, "SIM_GPS1_ENABLE", 1.0))
                .await;
            tracing::info!("SIM_GPS1_ENABLE = 1 (restored at exit)");
        }
    }
    let _ = wr.flush().await;
    let _ = wr.shutdown().await;
    let mut buf = vec![0u8; 65536];
    let _ = tokio::time::timeout(Duration::from_secs(1), async {
        while matches!(rd.read(&mut buf).await, Ok(n) if n > 0) {}
    })
    .await;
    if let Some(mut w) = s.out.csv.take() {
        w.flush()?;
    }
    print!("{}", s.report.table());
    let _ = std::io::stdout().flush();
    let (gps2_m, ekf_m) = s.report.gps1_off_medians_m();
    tracing::info!(
        gps2_raw_median_m = gps2_m.map(|m| format!("{m:.2}")),
        global_position_median_m = ekf_m.map(|m| format!("{m:.2}")),
        sim_states = s.sim_states,
        rejected = s.rejected,
        dvl_dropped_bytes = s.out.dvl.dropped_bytes,
        "live simulation stopped"
    );
    Ok(())
}
