//! `reckon sim --live --truth-from tcpout:HOST:PORT`: an ArduPilot SITL's
//! SIM_STATE as the truth of the simulated sensors — our side of the MAVLink
//! connection (heartbeat, the SIM_STATE request, the SITL's GPS switched by
//! depth) and SIM_STATE → [`TruthState`].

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

/// Our MAVLink identity towards the SITL (a GCS-like component).
const OUR_SYSTEM: u8 = 255;
const OUR_COMPONENT: u8 = 192;
const MSG_SIM_STATE: u32 = 108;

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
    fn request_sim_state(&mut self, target: (u8, u8)) -> Vec<u8> {
        self.frame(MavMessage::COMMAND_LONG(apm::COMMAND_LONG_DATA {
            param1: MSG_SIM_STATE as f32,
            param2: 50_000.0, // µs: 20 Hz
            param3: 0.0,
            param4: 0.0,
            param5: 0.0,
            param6: 0.0,
            param7: 0.0,
            command: apm::MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL,
            target_system: target.0,
            target_component: target.1,
            confirmation: 0,
        }))
    }
    fn param_set(&mut self, target: (u8, u8), name: &str, value: f32) -> Vec<u8> {
        self.frame(MavMessage::PARAM_SET(apm::PARAM_SET_DATA {
            param_value: value,
            target_system: target.0,
            target_component: target.1,
            param_id: name.into(),
            param_type: apm::MavParamType::MAV_PARAM_TYPE_INT8,
        }))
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

/// `reckon sim --live --truth-from`: the simulated sensors driven by an
/// ArduPilot SITL's SIM_STATE.
///
/// Long by design: the one select loop of the SITL connection (heartbeat,
/// SIM_STATE requests, the GPS switch by depth, status lines), whose state
/// the arms share, then the GPS restored at exit.
pub(super) async fn truth_from(
    scenario: Scenario,
    seed: u64,
    opts: LiveOptions,
    url: &str,
    mut stop: tokio::sync::watch::Receiver<bool>,
) -> anyhow::Result<()> {
    let Some(addr) = url.strip_prefix("tcpout:") else {
        bail!("--truth-from {url}: expected tcpout:HOST:PORT (an ArduPilot SITL's TCP port, e.g. tcpout:127.0.0.1:5763)");
    };
    let stream = tokio::net::TcpStream::connect(addr)
        .await
        .with_context(|| format!("connecting to the SITL at {addr}"))?;
    let _ = stream.set_nodelay(true);
    let (mut rd, mut wr) = stream.into_split();
    // Made at the first SIM_STATE, so that the sensors' UTC (simulated time
    // 0 = that SIM_STATE's arrival) is the host's clock.
    let mut sim: Option<Simulator> = None;
    let mut out = Outputs::open(&scenario, &opts, &opts.reckon_mavlink)?;
    tracing::info!(
        sitl = %addr,
        dvl = %out.dvl.slave_path.display(), heading = %out.heading.slave_path.display(),
        "live simulation from the SITL's SIM_STATE"
    );
    let mut mav = Mav { seq: 0 };
    let mut frames = FrameBuffer::new();
    let mut buf = vec![0u8; 65536];
    let mut target: Option<(u8, u8)> = None;
    let mut t0: Option<Instant> = None;
    let start = Instant::now();
    let mut housekeeping = tokio::time::interval(Duration::from_secs(1));
    let mut last_request: Option<Instant> = None;
    let mut gps_enabled = true;
    let mut gps_switched = false;
    let mut sim_states = 0u64;
    let mut rejected = 0u64;
    let mut next_status_s = 0.0;
    loop {
        tokio::select! {
            _ = stop.changed() => break,
            _ = housekeeping.tick() => {
                if opts.duration_s.is_some_and(|d| start.elapsed().as_secs_f64() >= d) {
                    tracing::info!("--duration-s reached");
                    break;
                }
                wr.write_all(&mav.heartbeat()).await.context("writing to the SITL")?;
                if let Some(tg) = target {
                    let stale = t0.is_none() || sim_states == 0;
                    if stale && last_request.is_none_or(|t| t.elapsed() >= Duration::from_secs(3)) {
                        wr.write_all(&mav.request_sim_state(tg)).await?;
                        last_request = Some(Instant::now());
                        tracing::info!(system = tg.0, "SIM_STATE requested at 20 Hz");
                    }
                }
            }
            r = rd.read(&mut buf) => {
                let n = match r {
                    Ok(0) => { tracing::warn!("the SITL closed the connection"); break }
                    Ok(n) => n,
                    Err(e) => { tracing::warn!(error = %e, "reading from the SITL"); break }
                };
                for f in frames.push(&buf[..n]) {
                    let AnyMessage::Apm(m) = f.msg else { continue };
                    match m {
                        MavMessage::HEARTBEAT(h) if target.is_none()
                            && h.mavtype != apm::MavType::MAV_TYPE_GCS
                            && h.autopilot != apm::MavAutopilot::MAV_AUTOPILOT_INVALID => {
                            let tg = (f.header.system_id as u8, f.header.component_id);
                            target = Some(tg);
                            tracing::info!(system = tg.0, "autopilot found; SIM_STATE requested at 20 Hz");
                            wr.write_all(&mav.request_sim_state(tg)).await?;
                            last_request = Some(Instant::now());
                        }
                        MavMessage::SIM_STATE(s) => {
                            if sim.is_none() {
                                let mut sc = scenario.clone();
                                sc.start.unix_time_s = unix_now_us() as f64 * 1e-6;
                                sim = Some(Simulator::new(&sc, seed)?);
                            }
                            let Some(sim) = sim.as_mut() else { continue };
                            let t0 = *t0.get_or_insert_with(Instant::now);
                            let time_us = t0.elapsed().as_micros() as u64;
                            let Some((truth, roll, pitch)) = truth_from_sim_state(&s, time_us, opts.surface_alt_m) else {
                                rejected += 1;
                                continue;
                            };
                            sim_states += 1;
                            let step = sim.step_external(truth);
                            out.write_step(&step);
                            if let Some(w) = out.csv.as_mut() {
                                let _ = w.write_all(truth_row(sim.unix_time_us(truth.time_us), &truth, roll, pitch).as_bytes());
                            }
                            if let Some(tg) = target {
                                let want = if gps_enabled && truth.depth_m > opts.gps_off_depth_m {
                                    Some(false)
                                } else if !gps_enabled && truth.depth_m < opts.gps_on_depth_m {
                                    Some(true)
                                } else { None };
                                if let Some(on) = want {
                                    wr.write_all(&mav.param_set(tg, "SIM_GPS1_ENABLE", if on { 1.0 } else { 0.0 })).await?;
                                    gps_enabled = on;
                                    gps_switched = true;
                                    tracing::info!(depth_m = format!("{:.2}", truth.depth_m), "SIM_GPS1_ENABLE = {}", on as u8);
                                }
                            }
                            let t_s = time_us as f64 * 1e-6;
                            if t_s >= next_status_s {
                                next_status_s += opts.status_every_s;
                                tracing::info!(t_s = format!("{t_s:.1}"), sim_states, rejected,
                                    lat_deg = truth.lat_deg, lon_deg = truth.lon_deg,
                                    depth_m = format!("{:.2}", truth.depth_m),
                                    heading_deg = format!("{:.1}", truth.heading_deg), gps1 = gps_enabled, "live");
                            }
                        }
                        _ => {}
                    }
                }
            }
        }
    }
    if gps_switched && !gps_enabled {
        if let Some(tg) = target {
            let _ = wr
                .write_all(&mav.param_set(tg, "SIM_GPS1_ENABLE", 1.0))
                .await;
            let _ = wr.flush().await;
            tracing::info!("SIM_GPS1_ENABLE = 1 (restored at exit)");
        }
    }
    if let Some(mut w) = out.csv.take() {
        w.flush()?;
    }
    tracing::info!(
        sim_states,
        rejected,
        dvl_dropped_bytes = out.dvl.dropped_bytes,
        "live simulation stopped"
    );
    Ok(())
}
