//! What the simulated autopilot (`reckon::sim::autopilot`) received.

use super::process::Reckon;
use reckon::link::dialect::apm::MavMessage;
use reckon::link::dialect::AnyMessage;
use reckon::sim::autopilot::{Received, SimAutopilot};
use std::time::Duration;

/// The text of a STATUSTEXT frame.
pub fn statustext(r: &Received) -> Option<String> {
    match &r.msg {
        AnyMessage::Apm(MavMessage::STATUSTEXT(s)) => {
            Some(s.text.to_str().unwrap_or("").to_string())
        }
        _ => None,
    }
}

/// The frames `f` picks out (ardupilotmega dialect), with their receive times.
pub fn typed<T>(rx: &[Received], f: impl Fn(&MavMessage) -> Option<T>) -> Vec<(f64, T)> {
    rx.iter()
        .filter_map(|r| match &r.msg {
            AnyMessage::Apm(m) => f(m).map(|d| (r.time_s, d)),
            _ => None,
        })
        .collect()
}

/// Wait (bounded by `timeout`, woken by each frame) until `pred` holds over
/// everything `sim` received; on a timeout panic naming `what`, with the
/// STATUSTEXTs received and, when given, reckon's log.
pub async fn wait_frames(
    sim: &SimAutopilot,
    what: &str,
    timeout: Duration,
    reckon: Option<&Reckon>,
    pred: impl FnMut(&[Received]) -> bool,
) -> Vec<Received> {
    match sim.wait_for(timeout, pred).await {
        Ok(rx) => rx,
        Err(rx) => {
            let texts: Vec<String> = rx.iter().filter_map(statustext).collect();
            panic!(
                "timed out after {timeout:?} waiting for {what} ({} frames; texts {texts:?}):\n{}",
                rx.len(),
                reckon.map(Reckon::log_text).unwrap_or_default()
            )
        }
    }
}
