//! The recorder task: a dedicated thread owning a [`TlogWriter`], fed by a
//! bounded channel. [`RecorderHandle::record`] never blocks: when the queue
//! is full the record is dropped and counted.

use super::config::RecorderConfig;
use super::raw_capture::RawCaptureWriter;
use super::writer::{TlogWriter, WriterStats, FLUSH_INTERVAL};
use std::collections::HashMap;
use std::io;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::mpsc::{self, RecvTimeoutError, SyncSender, TrySendError};
use std::sync::Arc;

/// Records queued before [`RecorderHandle::record`] starts dropping.
pub const QUEUE_LEN: usize = 8192;

enum Cmd {
    Record {
        time_unix_us: u64,
        frame: Vec<u8>,
    },
    Raw {
        port: String,
        time_unix_us: u64,
        data: Vec<u8>,
    },
    Flush(tokio::sync::oneshot::Sender<()>),
    Close(tokio::sync::oneshot::Sender<io::Result<RecorderSummary>>),
}

/// What a recorder did, returned by [`RecorderHandle::flush_and_close`].
#[derive(Debug, Clone, Default, PartialEq, Eq, serde::Serialize)]
pub struct RecorderSummary {
    pub writer: WriterStats,
    /// Records dropped because the queue was full or the recorder had stopped.
    pub dropped: u64,
    /// Records the writer failed to write (I/O errors).
    pub failed: u64,
    pub raw_bytes: u64,
}

/// Starts recorders.
pub struct Recorder;

impl Recorder {
    /// Start the recorder thread (nothing is started when `cfg.enabled` is false).
    pub fn spawn(cfg: RecorderConfig) -> io::Result<RecorderHandle> {
        let dropped = Arc::new(AtomicU64::new(0));
        if !cfg.enabled {
            return Ok(RecorderHandle {
                tx: None,
                dropped,
                raw_capture: false,
            });
        }
        cfg.validate()
            .map_err(|(k, r)| io::Error::new(io::ErrorKind::InvalidInput, format!("{k}: {r}")))?;
        let raw_capture = cfg.raw_capture;
        let writer = TlogWriter::new(cfg)?;
        let (tx, rx) = mpsc::sync_channel(QUEUE_LEN);
        let d = dropped.clone();
        std::thread::Builder::new()
            .name("reckon-recorder".into())
            .spawn(move || run(writer, rx, d))?;
        Ok(RecorderHandle {
            tx: Some(tx),
            dropped,
            raw_capture,
        })
    }
}

fn run(mut writer: TlogWriter, rx: mpsc::Receiver<Cmd>, dropped: Arc<AtomicU64>) {
    let mut raws: HashMap<String, RawCaptureWriter> = HashMap::new();
    let mut raw_stem = String::new();
    let mut failed = 0u64;
    let mut raw_bytes = 0u64;
    let warn = |what: &str, e: &io::Error, n: u64| {
        if n == 1 || n % 1000 == 0 {
            tracing::warn!(error = %e, count = n, "recorder: {what}");
        }
    };
    let finish =
        |writer: TlogWriter, raws: &mut HashMap<String, RawCaptureWriter>, failed, raw_bytes| {
            for w in raws.values_mut() {
                let _ = w.sync();
            }
            writer.close().map(|stats| RecorderSummary {
                writer: stats,
                dropped: dropped.load(Ordering::Relaxed),
                failed,
                raw_bytes,
            })
        };
    loop {
        match rx.recv_timeout(FLUSH_INTERVAL) {
            Ok(Cmd::Record {
                time_unix_us,
                frame,
            }) => {
                if let Err(e) = writer.write_record(time_unix_us, &frame) {
                    failed += 1;
                    warn("cannot write tlog record", &e, failed);
                }
            }
            Ok(Cmd::Raw {
                port,
                time_unix_us,
                data,
            }) => {
                let stem = if writer.current_stem().is_empty() {
                    super::time::format_utc_compact(time_unix_us)
                } else {
                    writer.current_stem().to_string()
                };
                if stem != raw_stem {
                    for w in raws.values_mut() {
                        let _ = w.sync();
                    }
                    raws.clear();
                    raw_stem = stem;
                }
                let w = match raws.entry(port.clone()) {
                    std::collections::hash_map::Entry::Occupied(o) => o.into_mut(),
                    std::collections::hash_map::Entry::Vacant(v) => {
                        match RawCaptureWriter::create(&writer.config().dir, &raw_stem, &port) {
                            Ok(w) => v.insert(w),
                            Err(e) => {
                                failed += 1;
                                warn("cannot create raw capture", &e, failed);
                                continue;
                            }
                        }
                    }
                };
                match w.write_chunk(time_unix_us, &data) {
                    Ok(()) => raw_bytes += data.len() as u64,
                    Err(e) => {
                        failed += 1;
                        warn("cannot write raw capture", &e, failed);
                    }
                }
            }
            Ok(Cmd::Flush(done)) => {
                let _ = writer.flush();
                for w in raws.values_mut() {
                    let _ = w.flush();
                }
                let _ = done.send(());
            }
            Ok(Cmd::Close(done)) => {
                let _ = done.send(finish(writer, &mut raws, failed, raw_bytes));
                return;
            }
            Err(RecvTimeoutError::Timeout) => {}
            Err(RecvTimeoutError::Disconnected) => {
                let _ = finish(writer, &mut raws, failed, raw_bytes);
                return;
            }
        }
        if let Err(e) = writer.maybe_flush() {
            failed += 1;
            warn("cannot flush tlog", &e, failed);
        }
        for w in raws.values_mut() {
            let _ = w.flush();
        }
    }
}

/// Cheap to clone; every clone feeds the same recorder.
#[derive(Clone)]
pub struct RecorderHandle {
    tx: Option<SyncSender<Cmd>>,
    dropped: Arc<AtomicU64>,
    raw_capture: bool,
}

impl RecorderHandle {
    /// A handle that records nothing.
    pub fn disabled() -> Self {
        RecorderHandle {
            tx: None,
            dropped: Arc::new(AtomicU64::new(0)),
            raw_capture: false,
        }
    }

    pub fn is_enabled(&self) -> bool {
        self.tx.is_some()
    }

    /// Queue one record; never blocks. Returns false (and counts a drop) if
    /// the queue is full or the recorder has stopped.
    pub fn record(&self, time_unix_us: u64, frame: &[u8]) -> bool {
        let Some(tx) = &self.tx else { return false };
        self.send(
            tx,
            Cmd::Record {
                time_unix_us,
                frame: frame.to_vec(),
            },
        )
    }

    /// Queue raw bytes read from a serial port (no-op unless `raw_capture`).
    pub fn capture_raw(&self, port: &str, time_unix_us: u64, data: &[u8]) -> bool {
        let Some(tx) = &self.tx else { return false };
        if !self.raw_capture {
            return false;
        }
        self.send(
            tx,
            Cmd::Raw {
                port: port.to_string(),
                time_unix_us,
                data: data.to_vec(),
            },
        )
    }

    fn send(&self, tx: &SyncSender<Cmd>, cmd: Cmd) -> bool {
        match tx.try_send(cmd) {
            Ok(()) => true,
            Err(TrySendError::Full(_)) | Err(TrySendError::Disconnected(_)) => {
                let n = self.dropped.fetch_add(1, Ordering::Relaxed) + 1;
                if n == 1 || n % 1000 == 0 {
                    tracing::warn!(dropped = n, "recorder queue full: record dropped");
                }
                false
            }
        }
    }

    /// Records dropped so far.
    pub fn dropped(&self) -> u64 {
        self.dropped.load(Ordering::Relaxed)
    }

    async fn send_waiting(tx: &SyncSender<Cmd>, mut cmd: Cmd) -> bool {
        loop {
            match tx.try_send(cmd) {
                Ok(()) => return true,
                Err(TrySendError::Full(c)) => {
                    cmd = c;
                    tokio::task::yield_now().await;
                    std::thread::yield_now();
                }
                Err(TrySendError::Disconnected(_)) => return false,
            }
        }
    }

    /// Wait until everything queued so far is handed to the OS.
    pub async fn flush(&self) {
        let Some(tx) = &self.tx else { return };
        let (done, wait) = tokio::sync::oneshot::channel();
        if Self::send_waiting(tx, Cmd::Flush(done)).await {
            let _ = wait.await;
        }
    }

    /// Write everything queued, `sync_data` and close the file.
    pub async fn flush_and_close(self) -> io::Result<RecorderSummary> {
        let dropped = self.dropped();
        let Some(tx) = &self.tx else {
            return Ok(RecorderSummary {
                dropped,
                ..Default::default()
            });
        };
        let (done, wait) = tokio::sync::oneshot::channel();
        if !Self::send_waiting(tx, Cmd::Close(done)).await {
            return Err(io::Error::new(
                io::ErrorKind::BrokenPipe,
                "recorder already stopped",
            ));
        }
        wait.await
            .map_err(|_| io::Error::new(io::ErrorKind::BrokenPipe, "recorder stopped"))?
    }

    /// [`Self::flush_and_close`] for code without an async runtime.
    pub fn close_blocking(self) -> io::Result<RecorderSummary> {
        let Some(tx) = self.tx.clone() else {
            return Ok(RecorderSummary {
                dropped: self.dropped(),
                ..Default::default()
            });
        };
        let (done, wait) = tokio::sync::oneshot::channel();
        tx.send(Cmd::Close(done))
            .map_err(|_| io::Error::new(io::ErrorKind::BrokenPipe, "recorder already stopped"))?;
        wait.blocking_recv()
            .map_err(|_| io::Error::new(io::ErrorKind::BrokenPipe, "recorder stopped"))?
    }
}
