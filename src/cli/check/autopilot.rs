//! `reckon check --probe-s N`: the MAVLink probe — wait for the vehicle's
//! heartbeat over the link task, then read the wanted parameters
//! (PARAM_REQUEST_READ → PARAM_VALUE) within the window.

use super::params::{wanted_params, ParamWant};
use crate::link::config::OutputsConfig;
use crate::link::dialect::apm::{self, MavMessage};
use crate::link::dialect::AnyMessage;
use crate::link::protocol::{ProtocolEvent, Vehicle};
use crate::link::task::LinkEvent;
use std::time::Duration;

fn param_id(name: &str) -> String {
    name.chars().take(16).collect()
}

/// What the autopilot probe found.
pub struct AutopilotReport {
    pub vehicle: Option<Vehicle>,
    /// Each wanted parameter with the (name, value) that answered.
    pub params: Vec<(ParamWant, Option<(String, f32)>)>,
    /// The link's counters at the end of the probe.
    pub link: crate::link::task::LinkStats,
    /// With `system_id` unset: the autopilots heard when reckon refused to
    /// bind to any (more than one in the start window).
    pub ambiguous: Vec<Vehicle>,
    /// Autopilots heard besides the vehicle (ignored).
    pub others: Vec<Vehicle>,
}

/// What the probe learns from the link's protocol events besides the vehicle.
fn note_event(ev: &ProtocolEvent, ambiguous: &mut Vec<Vehicle>, others: &mut Vec<Vehicle>) {
    match ev {
        ProtocolEvent::VehiclesAmbiguous(vs) => *ambiguous = vs.clone(),
        ProtocolEvent::OtherVehicle(v) => others.push(*v),
        _ => {}
    }
}

/// Long by design: one select loop over the probe window (heartbeat, parameter requests and replies, deadline).
pub(super) async fn probe_autopilot(
    mut link: crate::link::task::LinkHandle,
    outputs: &OutputsConfig,
    window: Duration,
) -> AutopilotReport {
    let deadline = tokio::time::Instant::now() + window;
    let (mut ambiguous, mut others) = (Vec::new(), Vec::new());
    let vehicle = loop {
        match tokio::time::timeout_at(deadline, link.events.recv()).await {
            Ok(Some(LinkEvent::Protocol {
                event: ProtocolEvent::VehicleFound(v),
                ..
            })) => break Some(v),
            Ok(Some(LinkEvent::Protocol { event, .. })) => {
                note_event(&event, &mut ambiguous, &mut others)
            }
            Ok(Some(_)) => {}
            Ok(None) | Err(_) => break None,
        }
    };
    let Some(v) = vehicle else {
        return AutopilotReport {
            vehicle: None,
            params: Vec::new(),
            link: link.counters.read(),
            ambiguous,
            others,
        };
    };
    let px4 = v.autopilot == apm::MavAutopilot::MAV_AUTOPILOT_PX4;
    let wants = wanted_params(outputs, px4);
    let mut values: std::collections::HashMap<String, f32> = std::collections::HashMap::new();
    let names: Vec<String> = wants.iter().flat_map(|w| w.names.clone()).collect();
    // Ask for each (again every second until answered, up to the window, at
    // least 3 s after the heartbeat).
    let param_deadline = deadline.max(tokio::time::Instant::now() + Duration::from_secs(3));
    let mut ask = tokio::time::interval(Duration::from_secs(1));
    'outer: loop {
        let done = |values: &std::collections::HashMap<String, f32>| {
            wants
                .iter()
                .all(|w| w.names.iter().any(|n| values.contains_key(n)))
        };
        if done(&values) {
            break;
        }
        tokio::select! {
            _ = tokio::time::sleep_until(param_deadline) => break 'outer,
            _ = ask.tick() => {
                for n in names.iter().filter(|n| !values.contains_key(*n)) {
                    let m = AnyMessage::Apm(MavMessage::PARAM_REQUEST_READ(apm::PARAM_REQUEST_READ_DATA {
                        param_index: -1,
                        target_system: v.system_id,
                        target_component: v.component_id,
                        param_id: param_id(n).as_str().into(),
                    }));
                    let _ = link.outgoing.try_send(m);
                }
            }
            ev = link.events.recv() => match ev {
                Some(LinkEvent::Frame { msg: AnyMessage::Apm(MavMessage::PARAM_VALUE(p)), .. }) => {
                    if let Ok(id) = p.param_id.to_str() {
                        let id = id.trim_end_matches('\0').to_string();
                        if names.contains(&id) {
                            values.insert(id, p.param_value);
                        }
                    }
                }
                Some(LinkEvent::Protocol { event, .. }) => note_event(&event, &mut ambiguous, &mut others),
                Some(_) => {}
                None => break 'outer,
            },
        }
    }
    let params = wants
        .into_iter()
        .map(|w| {
            let got = w
                .names
                .iter()
                .find_map(|n| values.get(n).map(|v| (n.clone(), *v)));
            (w, got)
        })
        .collect();
    AutopilotReport {
        vehicle: Some(v),
        params,
        link: link.counters.read(),
        ambiguous,
        others,
    }
}
