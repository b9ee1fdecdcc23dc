//! Serial sensor input: one tokio task per port (edge code).
//!
//! The task opens the port, writes the configured start-up commands, feeds
//! what it reads to the port's sans-IO [`Decoder`] stamped with the injected
//! clock, and delivers decoded items on a bounded `mpsc` channel (raw bytes
//! optionally on a second one, for capture). When the port fails (a USB
//! adapter unplugged and re-enumerated) it is reopened with capped
//! exponential back-off. Health is published on a `watch` channel: a port
//! is `Silent` after `silent_after_s` without a valid sample.
//!
//! The task ends when the decoded-item receiver is dropped.

use super::mounting::Mounting;
use super::nmea::{nmea_sentence, NmeaConfig};
use super::rdi::Pd0Config;
use super::wl::wl_command;
use super::{build_decoder, Decoded, Decoder, DecoderOptions, Format, Rejects};
use serde::{Deserialize, Serialize};
use std::future::Future;
use std::sync::Arc;
use std::time::Duration;
use tokio::io::{AsyncRead, AsyncReadExt, AsyncWrite, AsyncWriteExt};
use tokio::sync::{mpsc, watch};
use tokio::task::JoinHandle;
use tokio::time::Instant;

/// An injected clock: host time in µs (monotonic in a live run).
pub type Clock = Arc<dyn Fn() -> u64 + Send + Sync>;

fn default_baud() -> u32 {
    115_200
}
fn default_silent_after_s() -> f64 {
    2.0
}
fn default_reopen_min_s() -> f64 {
    0.1
}
fn default_reopen_max_s() -> f64 {
    5.0
}

/// One serial sensor port (a TOML table in the configuration).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SerialConfig {
    /// Device path; prefer a stable `/dev/serial/by-id/...` link.
    pub path: String,
    #[serde(default = "default_baud")]
    pub baud: u32,
    /// Wire format (`wl-serial`, `pd6`, `pd0`, `pnorbt`, `cerulean`, `nmea`, `auto`).
    pub protocol: Format,
    /// Written to the device after each open, only when configured. For
    /// `wl-serial` the CRC is appended (`wcp,3` → `wcp,3*74\n`); `$`
    /// sentences get an NMEA checksum; others are sent with `\r\n`.
    #[serde(default)]
    pub startup_commands: Vec<String>,
    /// Health turns `Silent` after this long without a valid sample (s).
    #[serde(default = "default_silent_after_s")]
    pub silent_after_s: f64,
    /// Reopen back-off: first delay, doubling up to the maximum (s).
    #[serde(default = "default_reopen_min_s")]
    pub reopen_min_s: f64,
    #[serde(default = "default_reopen_max_s")]
    pub reopen_max_s: f64,
    /// DVL mounting applied to this port's DVL samples.
    #[serde(default)]
    pub mounting: Mounting,
    #[serde(default)]
    pub nmea: NmeaConfig,
    #[serde(default)]
    pub pd0: Pd0Config,
}

impl SerialConfig {
    /// A config with defaults for everything but path and protocol.
    pub fn new(path: impl Into<String>, protocol: Format) -> Self {
        Self {
            path: path.into(),
            baud: default_baud(),
            protocol,
            startup_commands: Vec::new(),
            silent_after_s: default_silent_after_s(),
            reopen_min_s: default_reopen_min_s(),
            reopen_max_s: default_reopen_max_s(),
            mounting: Mounting::default(),
            nmea: NmeaConfig::default(),
            pd0: Pd0Config::default(),
        }
    }

    pub(crate) fn source(&self) -> SourceSettings {
        SourceSettings {
            name: self.path.clone(),
            protocol: self.protocol,
            startup_commands: self.startup_commands.clone(),
            silent_after: secs(self.silent_after_s, 2.0),
            reopen_min: secs(self.reopen_min_s, 0.1),
            reopen_max: secs(self.reopen_max_s, 5.0),
            options: DecoderOptions {
                mounting: self.mounting.clone(),
                nmea: self.nmea.clone(),
                pd0: self.pd0.clone(),
            },
        }
    }
}

pub(crate) fn secs(s: f64, fallback: f64) -> Duration {
    Duration::try_from_secs_f64(s)
        .or_else(|_| Duration::try_from_secs_f64(fallback))
        .unwrap_or(Duration::from_secs(1))
}

/// The port's connection state.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum PortState {
    /// Trying to open.
    Opening,
    /// Open, but no valid sample yet since opening.
    Open,
    /// Valid samples arriving.
    Receiving,
    /// Open, no valid sample for `silent_after_s`.
    Silent,
    /// Failed; waiting to reopen.
    Disconnected,
}

/// A health snapshot (published on the `watch` channel).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SensorHealth {
    pub state: PortState,
    pub last_error: Option<String>,
    /// Navigation samples (DVL, heading, GPS) delivered.
    pub samples: u64,
    /// Other decoded items delivered (replies, reports).
    pub other_items: u64,
    /// Reject counters of the current decoder plus earlier connections.
    pub rejects: Rejects,
    pub bytes: u64,
    /// Times the port was (re)opened successfully.
    pub opens: u64,
    /// Raw chunks dropped because the raw channel was full.
    pub raw_dropped: u64,
    /// Injected-clock time of the last valid sample (µs).
    pub last_sample_time_us: Option<u64>,
    /// The format the decoder is reading: what `auto` detection locked onto,
    /// or the configured format once a sample decoded; `None` before.
    pub detected: Option<Format>,
}

impl Default for SensorHealth {
    fn default() -> Self {
        Self {
            state: PortState::Opening,
            last_error: None,
            samples: 0,
            other_items: 0,
            rejects: Rejects::default(),
            bytes: 0,
            opens: 0,
            raw_dropped: 0,
            last_sample_time_us: None,
            detected: None,
        }
    }
}

/// Raw bytes as read, for capture.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RawChunk {
    pub time_us: u64,
    pub bytes: Vec<u8>,
}

/// A running sensor task.
pub struct SensorHandle {
    pub task: JoinHandle<()>,
    pub health: watch::Receiver<SensorHealth>,
}

/// A sensor port's task before it runs: its health channel and the future
/// that runs the port. The application spawns it (sensors never spawn).
pub struct SensorTask {
    pub health: watch::Receiver<SensorHealth>,
    pub run: std::pin::Pin<Box<dyn Future<Output = ()> + Send + 'static>>,
}

/// Settings shared by serial and TCP sources.
#[derive(Debug, Clone)]
pub(crate) struct SourceSettings {
    pub name: String,
    pub protocol: Format,
    pub startup_commands: Vec<String>,
    pub silent_after: Duration,
    pub reopen_min: Duration,
    pub reopen_max: Duration,
    pub options: DecoderOptions,
}

/// The bytes written for a start-up command in `protocol`.
pub fn startup_bytes(protocol: Format, command: &str) -> Vec<u8> {
    let c = command.trim_end_matches(['\r', '\n']);
    let s = match protocol {
        Format::WlSerial => wl_command(c),
        Format::WlJson => format!("{c}\n"),
        _ if c.starts_with('$') && !c.contains('*') => nmea_sentence(c),
        _ => format!("{c}\r\n"),
    };
    s.into_bytes()
}

/// Open `config.path` and run the port until `decoded`'s receiver is dropped.
pub fn serial_task(
    config: SerialConfig,
    clock: impl Fn() -> u64 + Send + Sync + 'static,
    decoded: mpsc::Sender<Decoded>,
    raw: Option<mpsc::Sender<RawChunk>>,
) -> SensorTask {
    let settings = config.source();
    let path = config.path.clone();
    let baud = config.baud;
    let opener = move || {
        let path = path.clone();
        async move {
            let builder = tokio_serial::new(path, baud);
            tokio_serial::SerialStream::open(&builder).map_err(std::io::Error::from)
        }
    };
    source_task(settings, opener, Arc::new(clock), decoded, raw)
}

pub(crate) fn source_task<O, F, S>(
    settings: SourceSettings,
    opener: O,
    clock: Clock,
    decoded: mpsc::Sender<Decoded>,
    raw: Option<mpsc::Sender<RawChunk>>,
) -> SensorTask
where
    O: FnMut() -> F + Send + 'static,
    F: Future<Output = std::io::Result<S>> + Send + 'static,
    S: AsyncRead + AsyncWrite + Unpin + Send + 'static,
{
    let (health_tx, health) = watch::channel(SensorHealth::default());
    SensorTask {
        health,
        run: Box::pin(run_source(settings, opener, clock, decoded, raw, health_tx)),
    }
}

enum End {
    /// The consumer is gone: stop.
    Stop,
    /// The connection failed: reopen.
    Failed(std::io::Error),
}

fn set_state(h: &watch::Sender<SensorHealth>, state: PortState, error: Option<String>) {
    h.send_modify(|s| {
        s.state = state;
        if error.is_some() {
            s.last_error = error;
        }
    });
}

async fn run_source<O, F, S>(
    settings: SourceSettings,
    mut opener: O,
    clock: Clock,
    decoded: mpsc::Sender<Decoded>,
    raw: Option<mpsc::Sender<RawChunk>>,
    health: watch::Sender<SensorHealth>,
) where
    O: FnMut() -> F + Send + 'static,
    F: Future<Output = std::io::Result<S>> + Send + 'static,
    S: AsyncRead + AsyncWrite + Unpin + Send + 'static,
{
    let mut backoff = settings.reopen_min;
    // Rejects of decoders from earlier connections.
    let mut past = Rejects::default();
    loop {
        if decoded.is_closed() {
            return;
        }
        set_state(&health, PortState::Opening, None);
        match opener().await {
            Err(e) => {
                tracing::debug!(port = %settings.name, error = %e, "open failed");
                set_state(&health, PortState::Disconnected, Some(e.to_string()));
            }
            Ok(port) => {
                tracing::info!(port = %settings.name, protocol = ?settings.protocol, "sensor port open");
                health.send_modify(|s| {
                    s.opens += 1;
                    s.state = PortState::Open;
                });
                let mut decoder = build_decoder(settings.protocol, &settings.options);
                let end = connection(
                    &settings,
                    port,
                    decoder.as_mut(),
                    &clock,
                    &decoded,
                    raw.as_ref(),
                    &health,
                    past,
                    &mut backoff,
                )
                .await;
                past = super::detect::add(past, decoder.rejects());
                match end {
                    End::Stop => return,
                    End::Failed(e) => {
                        tracing::warn!(port = %settings.name, error = %e, "sensor port failed; reopening");
                        set_state(&health, PortState::Disconnected, Some(e.to_string()));
                    }
                }
            }
        }
        // Wait, but stop promptly if the consumer goes away.
        tokio::select! {
            _ = tokio::time::sleep(backoff) => {}
            _ = decoded.closed() => return,
        }
        backoff = (backoff * 2).min(settings.reopen_max);
    }
}

/// Long by design: the one select loop of an open port (read, start-up commands, silence timer, shutdown), whose state the arms share.
#[allow(clippy::too_many_arguments)]
async fn connection<S: AsyncRead + AsyncWrite + Unpin + Send>(
    settings: &SourceSettings,
    mut port: S,
    decoder: &mut dyn Decoder,
    clock: &Clock,
    decoded: &mpsc::Sender<Decoded>,
    raw: Option<&mpsc::Sender<RawChunk>>,
    health: &watch::Sender<SensorHealth>,
    past: Rejects,
    backoff: &mut Duration,
) -> End {
    for c in &settings.startup_commands {
        // One write per command: the WL DVL times out between characters.
        let bytes = startup_bytes(settings.protocol, c);
        if let Err(e) = port.write_all(&bytes).await {
            return End::Failed(e);
        }
        if let Err(e) = port.flush().await {
            return End::Failed(e);
        }
    }
    let mut buf = vec![0u8; 4096];
    let mut items = Vec::new();
    let mut silent_deadline = Some(Instant::now() + settings.silent_after);
    loop {
        let read = port.read(&mut buf);
        let n = match silent_deadline {
            Some(deadline) => tokio::select! {
                r = read => r,
                _ = tokio::time::sleep_until(deadline) => {
                    set_state(health, PortState::Silent, None);
                    silent_deadline = None;
                    continue;
                }
                _ = decoded.closed() => return End::Stop,
            },
            None => tokio::select! {
                r = read => r,
                _ = decoded.closed() => return End::Stop,
            },
        };
        let n = match n {
            Ok(0) => {
                return End::Failed(std::io::Error::new(
                    std::io::ErrorKind::UnexpectedEof,
                    "end of stream",
                ))
            }
            Ok(n) => n,
            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => continue,
            Err(e) => return End::Failed(e),
        };
        let t = clock();
        let bytes = buf.get(..n).unwrap_or(&[]);
        let mut raw_dropped = 0;
        if let Some(raw) = raw {
            if raw
                .try_send(RawChunk {
                    time_us: t,
                    bytes: bytes.to_vec(),
                })
                .is_err()
            {
                raw_dropped = 1;
            }
        }
        items.clear();
        decoder.push_into(bytes, t, &mut items);
        let mut samples = 0u64;
        let mut valid = false;
        for item in &items {
            if item.is_sample() {
                samples += 1;
                valid |= match item {
                    Decoded::Dvl(s) => s.valid,
                    Decoded::Heading(h) => h.valid,
                    Decoded::Gps(g) => g.fix_type >= 2,
                    Decoded::Other(_) => false,
                };
            }
        }
        let others = items.len() as u64 - samples;
        for item in items.drain(..) {
            if decoded.send(item).await.is_err() {
                return End::Stop;
            }
        }
        if valid {
            silent_deadline = Some(Instant::now() + settings.silent_after);
            *backoff = settings.reopen_min;
        }
        let rejects = super::detect::add(past, decoder.rejects());
        let detected = decoder.detected_format();
        health.send_modify(|s| {
            s.detected = detected.or(s.detected).or_else(|| {
                (samples > 0 && settings.protocol != Format::Auto).then_some(settings.protocol)
            });
            s.bytes += n as u64;
            s.samples += samples;
            s.other_items += others;
            s.raw_dropped += raw_dropped;
            s.rejects = rejects;
            if valid {
                s.state = PortState::Receiving;
                s.last_sample_time_us = Some(t);
            }
        });
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn spawn(t: SensorTask) -> SensorHandle {
        SensorHandle {
            task: tokio::spawn(t.run),
            health: t.health,
        }
    }

    #[test]
    fn config_from_toml() {
        let c: SerialConfig = toml::from_str(
            r#"
            path = "/dev/serial/by-id/usb-FTDI-if00"
            protocol = "wl-serial"
            startup_commands = ["wcp,3"]
            [mounting]
            yaw_deg = 45.0
            "#,
        )
        .unwrap();
        assert_eq!(c.baud, 115_200);
        assert_eq!(c.protocol, Format::WlSerial);
        assert_eq!(c.mounting.yaw_deg, 45.0);
        assert_eq!(c.silent_after_s, 2.0);
        assert!(toml::from_str::<SerialConfig>(
            "path = \"x\"\nprotocol = \"pd0\"\nbaudrate = 9600"
        )
        .is_err());
        assert!(toml::from_str::<SerialConfig>("path = \"x\"\nprotocol = \"nope\"").is_err());
    }

    #[test]
    fn startup_command_bytes() {
        assert_eq!(startup_bytes(Format::WlSerial, "wcp,3"), b"wcp,3*74\n");
        assert_eq!(
            startup_bytes(Format::Cerulean, "$SEND-DVPDL"),
            b"$SEND-DVPDL*7B\r\n"
        );
        assert_eq!(startup_bytes(Format::Pd6, "CS"), b"CS\r\n");
    }

    async fn within<T>(f: impl std::future::Future<Output = T>) -> T {
        tokio::time::timeout(Duration::from_secs(5), f)
            .await
            .expect("timed out")
    }

    /// A duplex in-memory port: the task reads what the test writes.
    #[tokio::test]
    async fn health_says_which_format_auto_detection_found() {
        let (tx, mut rx) = mpsc::channel(64);
        let (ends_tx, mut ends_rx) = mpsc::unbounded_channel();
        let opener = move || {
            let (task_side, test_side) = tokio::io::duplex(4096);
            let _ = ends_tx.send(test_side);
            async move { Ok::<_, std::io::Error>(task_side) }
        };
        let cfg = SerialConfig::new("mem", Format::Auto);
        let clock = Arc::new(|| 1_000_000u64);
        let h = spawn(source_task(cfg.source(), opener, clock, tx, None));
        let mut end = ends_rx.recv().await.unwrap();
        assert_eq!(h.health.borrow().detected, None, "nothing read yet");
        for _ in 0..3 {
            end.write_all(b"wrx,112.83,0.007,0.017,0.006,0.000,0.93,y,0*d2\n")
                .await
                .unwrap();
        }
        let _ = within(rx.recv()).await;
        let mut health = h.health.clone();
        within(health.wait_for(|s| s.detected == Some(Format::WlSerial)))
            .await
            .unwrap();
    }

    #[tokio::test]
    async fn silent_then_receiving_then_reopen_after_eof() {
        let (tx, mut rx) = mpsc::channel(64);
        let (ends_tx, mut ends_rx) = mpsc::unbounded_channel();
        let opener = move || {
            let (task_side, test_side) = tokio::io::duplex(4096);
            let _ = ends_tx.send(test_side);
            async move { Ok::<_, std::io::Error>(task_side) }
        };
        let mut cfg = SerialConfig::new("mem", Format::WlSerial);
        cfg.silent_after_s = 0.3;
        cfg.startup_commands = vec!["wcp,3".into()];
        let t0 = Instant::now();
        let clock = Arc::new(move || t0.elapsed().as_micros() as u64);
        let mut h = spawn(source_task(cfg.source(), opener, clock, tx, None));
        let mut end = ends_rx.recv().await.unwrap();
        let mut cmd = [0u8; 9];
        end.read_exact(&mut cmd).await.unwrap();
        assert_eq!(&cmd, b"wcp,3*74\n");
        // No data: silent after 0.3 s.
        within(h.health.wait_for(|s| s.state == PortState::Silent))
            .await
            .unwrap();
        end.write_all(b"wrx,112.83,0.007,0.017,0.006,0.000,0.93,y,0*d2\n")
            .await
            .unwrap();
        let Decoded::Dvl(s) = rx.recv().await.unwrap() else {
            panic!()
        };
        assert!(s.valid);
        assert!(s.time_us >= 300_000, "stamped by the injected clock");
        within(
            h.health
                .wait_for(|s| s.samples == 1 && s.last_sample_time_us.is_some()),
        )
        .await
        .unwrap();
        // Unplug: the other side closes; the task reopens.
        drop(end);
        let mut end = within(ends_rx.recv()).await.unwrap();
        within(end.read_exact(&mut cmd)).await.unwrap();
        within(h.health.wait_for(|s| s.opens == 2)).await.unwrap();
        end.write_all(b"wrx,112.83,0.007,0.017,0.006,0.000,0.93,y,0*d3\n")
            .await
            .unwrap();
        within(h.health.wait_for(|s| s.rejects.bad_checksum == 1))
            .await
            .unwrap();
        assert_eq!(h.health.borrow().samples, 1);
        drop(rx);
        tokio::time::timeout(Duration::from_secs(5), &mut h.task)
            .await
            .expect("task stops when the receiver is dropped")
            .unwrap();
    }
}
