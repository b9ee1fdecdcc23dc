//! `reckon check --devices-s N`: open every configured sensor port with
//! the task `reckon run` uses, listen, and say what each port sent (samples,
//! rejects, the detected format, magnetic heading sentences).

use crate::app::config::Config;
use crate::link::task::Clock;
use crate::sensors::serial::{SensorHandle, SerialConfig};
use crate::sensors::{Decoded, Format};
use std::time::Duration;

/// What one sensor port said during the probe.
#[derive(Debug, Clone, PartialEq)]
pub struct DeviceReport {
    pub name: &'static str,
    pub address: String,
    pub configured: Format,
    pub samples: u64,
    pub other_items: u64,
    pub rejects: crate::sensors::Rejects,
    pub bytes: u64,
    pub detected: Option<Format>,
    pub state: String,
    pub last_error: Option<String>,
    /// NMEA magnetic-heading sentences (`HDG`, `HDM`) seen in the first bytes.
    pub magnetic_sentences: Vec<&'static str>,
}

impl DeviceReport {
    pub fn line(&self) -> String {
        let rejects: Vec<String> = self
            .rejects
            .by_reason()
            .iter()
            .filter(|(_, n)| *n > 0)
            .map(|(r, n)| format!("{r} {n}"))
            .collect();
        let fmt = |f: Option<Format>| {
            f.map_or("none".to_string(), |f| {
                serde_json::to_value(f)
                    .ok()
                    .and_then(|v| v.as_str().map(str::to_string))
                    .unwrap_or_else(|| format!("{f:?}"))
            })
        };
        let mut s = format!(
            "device {} {}: {} samples, {} other items, {} bytes, rejects: {}, detected format {} (configured {}), {}",
            self.name,
            self.address,
            self.samples,
            self.other_items,
            self.bytes,
            if rejects.is_empty() { "none".into() } else { rejects.join(", ") },
            fmt(self.detected),
            fmt(Some(self.configured)),
            self.state
        );
        if let Some(e) = &self.last_error {
            s.push_str(&format!(", last error: {e}"));
        }
        if self.samples == 0 {
            s.push_str(" — NO SAMPLE");
        }
        s
    }
}

/// The NMEA magnetic-heading sentence types (`HDG`, `HDM`, any talker) in
/// `bytes`, in that order, each once.
pub fn magnetic_sentences(bytes: &[u8]) -> Vec<&'static str> {
    ["HDG", "HDM"]
        .into_iter()
        .filter(|kind| {
            bytes.windows(7).any(|w| {
                w[0] == b'$'
                    && w[1..3].iter().all(u8::is_ascii_alphabetic)
                    && &w[3..6] == kind.as_bytes()
                    && w[6] == b','
            })
        })
        .collect()
}

/// A magnetic heading sensor under the constant heading model: say what to
/// set (a compass's deviation depends on heading; one β cannot absorb it).
pub fn magnetic_heading_advice(
    d: &DeviceReport,
    model: crate::nav::HeadingModel,
) -> Option<String> {
    (d.name == "heading"
        && !d.magnetic_sentences.is_empty()
        && model == crate::nav::HeadingModel::Constant)
        .then(|| {
            format!(
                "WARNING: the heading sensor sends magnetic headings ({}) but the heading model is constant: set [nav.calibration] heading_model = \"deviation\" (and do a compass swing), or a deviation of a few degrees stays in the dead reckoning",
                d.magnetic_sentences.join(", ")
            )
        })
}

/// A sensor port being probed: name, address, configured format, its task,
/// decoded items and raw bytes.
type Probe = (
    &'static str,
    String,
    Format,
    SensorHandle,
    tokio::sync::mpsc::Receiver<Decoded>,
    tokio::sync::mpsc::Receiver<crate::sensors::serial::RawChunk>,
);

/// Open every configured sensor port with the same task `reckon run` uses
/// (start-up commands included) and listen for `window`.
pub(super) async fn probe_devices(
    cfg: &Config,
    window: Duration,
    clock: Clock,
) -> Vec<DeviceReport> {
    use tokio::sync::mpsc;
    let mut ports: Vec<Probe> = Vec::new();
    let open_serial = |name: &'static str, c: &SerialConfig| {
        let (tx, rx) = mpsc::channel(256);
        let (raw_tx, raw_rx) = mpsc::channel(64);
        let k = clock.clone();
        let t = crate::sensors::serial::serial_task(c.clone(), move || k(), tx, Some(raw_tx));
        let h = SensorHandle {
            task: tokio::spawn(t.run),
            health: t.health,
        };
        (name, c.path.clone(), c.protocol, h, rx, raw_rx)
    };
    if let Some(d) = &cfg.dvl {
        ports.push(open_serial("dvl", d));
    }
    if let Some(h) = &cfg.heading {
        ports.push(open_serial("heading", h));
    }
    if let Some(t) = &cfg.dvl_tcp {
        let (tx, rx) = mpsc::channel(256);
        let (raw_tx, raw_rx) = mpsc::channel(64);
        let k = clock.clone();
        let task = crate::sensors::tcp::tcp_task(t.clone(), move || k(), tx, Some(raw_tx));
        let h = SensorHandle {
            task: tokio::spawn(task.run),
            health: task.health,
        };
        ports.push(("dvl_tcp", t.socket_address(), t.protocol, h, rx, raw_rx));
    }
    let listen = ports.into_iter().map(
        |(name, address, configured, h, mut rx, mut raw_rx)| async move {
            let deadline = tokio::time::Instant::now() + window;
            // The first bytes, for format detection (bounded).
            let mut head: Vec<u8> = Vec::new();
            loop {
                tokio::select! {
                    _ = tokio::time::sleep_until(deadline) => break,
                    d = rx.recv() => if d.is_none() { break },
                    r = raw_rx.recv() => match r {
                        Some(c) if head.len() < 64 * 1024 => head.extend_from_slice(&c.bytes),
                        Some(_) => {}
                        None => break,
                    },
                }
            }
            let health = h.health.borrow().clone();
            h.task.abort();
            DeviceReport {
                name,
                address,
                configured,
                samples: health.samples,
                other_items: health.other_items,
                rejects: health.rejects,
                bytes: health.bytes,
                detected: crate::sensors::detect::detect_format(&head),
                state: format!("{:?}", health.state).to_lowercase(),
                last_error: health.last_error,
                magnetic_sentences: magnetic_sentences(&head),
            }
        },
    );
    // All ports listen over the same window.
    let tasks: Vec<_> = listen.map(tokio::spawn).collect();
    let mut out = Vec::new();
    for t in tasks {
        if let Ok(r) = t.await {
            out.push(r);
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn magnetic_sentences_under_the_constant_model_get_advice() {
        // Given: a compass sending HDG and HDM among a FOG's HDT.
        let bytes = b"$HEHDT,12.0,T*2A\r\n$HCHDG,98.3,0.0,E,12.6,W*57\r\n$IIHDM,100.0,M*3A\r\n";
        assert_eq!(magnetic_sentences(bytes), vec!["HDG", "HDM"]);
        assert!(magnetic_sentences(b"$HEHDT,12.0,T*2A\r\n$GPGGA,1,2\r\n").is_empty());
        assert!(magnetic_sentences(b"HDG,HDM,").is_empty(), "not a sentence");
        let report = |name, magnetic_sentences| DeviceReport {
            name,
            address: "/dev/ttyUSB1".into(),
            configured: Format::Nmea,
            samples: 10,
            other_items: 0,
            rejects: Default::default(),
            bytes: 100,
            detected: None,
            state: "running".into(),
            last_error: None,
            magnetic_sentences,
        };
        // When / then: advice on the heading port under the constant model
        // only.
        use crate::nav::HeadingModel::{Constant, Deviation};
        let advice = magnetic_heading_advice(&report("heading", vec!["HDG"]), Constant).unwrap();
        assert!(advice.contains("heading_model = \"deviation\"") && advice.contains("HDG"));
        assert!(magnetic_heading_advice(&report("heading", vec!["HDG"]), Deviation).is_none());
        assert!(magnetic_heading_advice(&report("heading", vec![]), Constant).is_none());
        assert!(magnetic_heading_advice(&report("dvl", vec!["HDM"]), Constant).is_none());
    }
}
