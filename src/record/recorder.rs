//! The recorder task: a dedicated thread owning a [`TlogWriter`], fed by a
//! bounded channel. [`RecorderHandle::record`] never blocks: when the queue
//! is full the record is dropped and counted.

use super::config::RecorderConfig;
use super::raw_capture::RawCaptureWriter;
use super::writer::{TlogWriter, WriterStats, FLUSH_INTERVAL};
use std::collections::HashMap;
use std::io;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::mpsc::{self, RecvTimeoutError, SyncSender, TryRecvError, TrySendError};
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
        Self::spawn_inner(cfg, QUEUE_LEN, None)
    }

    /// `gate`: the thread waits for it before consuming (tests).
    fn spawn_inner(
        cfg: RecorderConfig,
        queue_len: usize,
        gate: Option<mpsc::Receiver<()>>,
    ) -> io::Result<RecorderHandle> {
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
        let (tx, rx) = mpsc::sync_channel(queue_len);
        let d = dropped.clone();
        std::thread::Builder::new()
            .name("reckon-recorder".into())
            .spawn(move || {
                if let Some(g) = gate {
                    let _ = g.recv();
                }
                run(writer, rx, d)
            })?;
        Ok(RecorderHandle {
            tx: Some(tx),
            dropped,
            raw_capture,
        })
    }
}

/// How long the recorder thread pauses once its queue ran dry before it
/// waits on the queue again. Records queued in the meantime are taken
/// without a wake-up, so a busy link costs no thread wake-up per record
/// (a sender wakes the thread only when it is blocked waiting); the cost
/// is at most this much more delay before a record reaches the file.
const BATCH_PAUSE: std::time::Duration = std::time::Duration::from_millis(5);

/// The next command: taken at once while the queue has some (`busy`);
/// once it is empty, after [`BATCH_PAUSE`], waiting up to the flush interval.
fn next_cmd(rx: &mpsc::Receiver<Cmd>, busy: &mut bool) -> Result<Cmd, RecvTimeoutError> {
    if *busy {
        match rx.try_recv() {
            Ok(c) => return Ok(c),
            Err(TryRecvError::Disconnected) => return Err(RecvTimeoutError::Disconnected),
            Err(TryRecvError::Empty) => std::thread::sleep(BATCH_PAUSE),
        }
    }
    let c = rx.recv_timeout(FLUSH_INTERVAL);
    *busy = c.is_ok();
    c
}

/// Long by design: the recorder thread's one command loop (record, raw capture, flush, rotate, close), whose state the arms share.
fn run(mut writer: TlogWriter, rx: mpsc::Receiver<Cmd>, dropped: Arc<AtomicU64>) {
    let mut raws: HashMap<String, RawCaptureWriter> = HashMap::new();
    let mut raw_stem = String::new();
    let mut failed = 0u64;
    let mut raw_bytes = 0u64;
    let warn = |what: &str, e: &io::Error, n: u64| {
        if n == 1 || n.is_multiple_of(1000) {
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
    let mut busy = false;
    loop {
        match next_cmd(&rx, &mut busy) {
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
                let summary = finish(writer, &mut raws, failed, raw_bytes);
                // Refuse (and count) every later record before answering, so
                // that once `flush_and_close` returns nothing is accepted.
                drop(rx);
                let _ = done.send(summary);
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
                if n == 1 || n.is_multiple_of(1000) {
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::link::framing::test_support::heartbeat;
    use crate::record::raw_capture::read_capture;
    use crate::record::writer::list_logs;
    use crate::record::TlogReader;

    fn hb(seq: u8) -> Vec<u8> {
        heartbeat(seq)
    }

    #[tokio::test]
    async fn records_in_order_captures_raw_bytes_and_closes() {
        let d = tempfile::tempdir().unwrap();
        let cfg = RecorderConfig {
            dir: d.path().to_path_buf(),
            raw_capture: true,
            ..Default::default()
        };
        let h = Recorder::spawn(cfg).unwrap();
        let t0 = 1_797_113_734_000_000;
        for i in 0..5000u64 {
            assert!(h.record(t0 + i, &hb(i as u8)));
            if i % 1000 == 0 {
                assert!(h.capture_raw("/dev/ttyUSB0", t0 + i, b"wrz,0.1,0.2\n"));
            }
        }
        h.flush().await;
        let summary = h.clone().flush_and_close().await.unwrap();
        assert_eq!(summary.writer.records, 5000);
        assert_eq!(summary.dropped, 0);
        // After close every record is refused and counted.
        assert!(!h.record(t0, &hb(0)));
        assert_eq!(h.dropped(), 1);
        let logs = list_logs(d.path()).unwrap();
        let tlog = logs
            .iter()
            .find(|(p, _)| p.extension().unwrap() == "tlog")
            .unwrap();
        let n = TlogReader::open(&tlog.0).unwrap().count();
        assert_eq!(n, 5000);
        let raw = logs
            .iter()
            .find(|(p, _)| p.to_string_lossy().ends_with("dev_ttyUSB0.raw"))
            .unwrap();
        let (chunks, truncated) = read_capture(&raw.0).unwrap();
        assert_eq!(chunks.len(), 5);
        assert_eq!(chunks[0], (t0, b"wrz,0.1,0.2\n".to_vec()));
        assert!(!truncated);
        // A capture cut mid-chunk keeps its whole chunks.
        let bytes = std::fs::read(&raw.0).unwrap();
        std::fs::write(&raw.0, &bytes[..bytes.len() - 3]).unwrap();
        let (chunks, truncated) = read_capture(&raw.0).unwrap();
        assert_eq!((chunks.len(), truncated), (4, true));
    }

    #[test]
    fn disabled_and_invalid_configurations() {
        let h = Recorder::spawn(RecorderConfig {
            enabled: false,
            ..Default::default()
        })
        .unwrap();
        assert!(!h.is_enabled());
        assert!(!h.record(1, &hb(0)));
        assert_eq!(h.close_blocking().unwrap().writer.records, 0);
        let d = tempfile::tempdir().unwrap();
        let bad = RecorderConfig {
            dir: d.path().to_path_buf(),
            max_file_bytes: 10,
            ..Default::default()
        };
        let e = Recorder::spawn(bad).err().unwrap();
        assert!(e.to_string().contains("recorder.max_file_bytes"), "{e}");
        let cfg: RecorderConfig = toml::from_str("dir = \"x\"\nmax_file_bytes = 4096").unwrap();
        assert!(cfg.enabled && cfg.max_file_bytes == 4096);
        assert!(toml::from_str::<RecorderConfig>("bogus = 1").is_err());
    }

    #[test]
    fn a_full_queue_drops_and_counts_without_blocking() {
        let d = tempfile::tempdir().unwrap();
        let cfg = RecorderConfig {
            dir: d.path().to_path_buf(),
            ..Default::default()
        };
        let (open, gate) = mpsc::channel();
        let h = Recorder::spawn_inner(cfg, 4, Some(gate)).unwrap();
        let t = std::time::Instant::now();
        let sent: Vec<bool> = (0..10u64)
            .map(|i| h.record(1_797_113_734_000_000 + i, &hb(i as u8)))
            .collect();
        assert!(
            t.elapsed() < std::time::Duration::from_secs(1),
            "record() must not block"
        );
        assert_eq!(sent.iter().filter(|s| **s).count(), 4);
        assert_eq!(h.dropped(), 6);
        open.send(()).unwrap();
        let s = h.close_blocking().unwrap();
        assert_eq!((s.writer.records, s.dropped), (4, 6));
    }
}
