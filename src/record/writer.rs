//! The synchronous tlog writer: append-only files, flushed at least once a
//! second, `sync_data` at rotation and close, rotation by size or age, a
//! bounded disk budget (oldest logs removed first, with a warning).

use super::config::RecorderConfig;
use super::time::format_utc_compact;
use std::fs::{File, OpenOptions};
use std::io::{self, BufWriter, Write};
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

/// Data written to the OS at least this often.
pub const FLUSH_INTERVAL: Duration = Duration::from_secs(1);

/// Counters of a writer.
#[derive(Debug, Clone, Default, PartialEq, Eq, serde::Serialize)]
pub struct WriterStats {
    pub records: u64,
    pub bytes: u64,
    pub files_opened: u64,
    pub files_removed: u64,
    pub write_errors: u64,
}

/// File extension of tlogs and of raw serial captures.
pub const TLOG_EXT: &str = "tlog";
pub const RAW_EXT: &str = "raw";

/// One open output file with its size and the time of its first record.
struct Current {
    path: PathBuf,
    out: BufWriter<File>,
    bytes: u64,
    first_record_unix_us: Option<u64>,
    opened_at: Instant,
}

/// Writes `(time_unix_us, frame)` records to rotating tlog files in `cfg.dir`.
pub struct TlogWriter {
    cfg: RecorderConfig,
    current: Option<Current>,
    last_flush: Instant,
    seq: u32,
    stats: WriterStats,
    /// Files created by this writer, oldest first (for the raw captures' names).
    stamp: String,
}

fn io_ctx(e: io::Error, what: &str, p: &Path) -> io::Error {
    io::Error::new(e.kind(), format!("{what} {}: {e}", p.display()))
}

impl TlogWriter {
    /// Create the directory if needed; the first file is opened on the first record.
    pub fn new(cfg: RecorderConfig) -> io::Result<Self> {
        std::fs::create_dir_all(&cfg.dir)
            .map_err(|e| io_ctx(e, "cannot create log directory", &cfg.dir))?;
        Ok(TlogWriter {
            cfg,
            current: None,
            last_flush: Instant::now(),
            seq: 0,
            stats: WriterStats::default(),
            stamp: String::new(),
        })
    }

    pub fn config(&self) -> &RecorderConfig {
        &self.cfg
    }
    pub fn stats(&self) -> &WriterStats {
        &self.stats
    }
    /// Path of the file being written, if one is open.
    pub fn current_path(&self) -> Option<&Path> {
        self.current.as_ref().map(|c| c.path.as_path())
    }
    /// `<UTC stamp>-<seq>` of the current file: raw captures share it.
    pub fn current_stem(&self) -> &str {
        &self.stamp
    }

    /// Append one record. A frame larger than a MAVLink frame is refused.
    pub fn write_record(&mut self, time_unix_us: u64, frame: &[u8]) -> io::Result<()> {
        if frame.is_empty() || frame.len() > crate::link::framing::MAX_FRAME_LEN {
            return Err(io::Error::new(
                io::ErrorKind::InvalidInput,
                format!("not a MAVLink frame ({} bytes)", frame.len()),
            ));
        }
        let len = 8 + frame.len() as u64;
        if self.rotation_due(time_unix_us, len) {
            self.rotate(time_unix_us)?;
        }
        if self.current.is_none() {
            self.open_new(time_unix_us)?;
        }
        let cur = self.current.as_mut().expect("file open");
        // One write_all per record into the buffer: a crash can only cut the
        // last record, which the reader detects and skips.
        let mut rec = [0u8; 8 + crate::link::framing::MAX_FRAME_LEN];
        rec[..8].copy_from_slice(&time_unix_us.to_be_bytes());
        rec[8..8 + frame.len()].copy_from_slice(frame);
        if let Err(e) = cur.out.write_all(&rec[..len as usize]) {
            self.stats.write_errors += 1;
            return Err(e);
        }
        cur.bytes += len;
        cur.first_record_unix_us.get_or_insert(time_unix_us);
        self.stats.records += 1;
        self.stats.bytes += len;
        self.maybe_flush()
    }

    fn rotation_due(&self, time_unix_us: u64, len: u64) -> bool {
        let Some(cur) = &self.current else {
            return false;
        };
        if cur.bytes > 0 && cur.bytes + len > self.cfg.max_file_bytes {
            return true;
        }
        if self.cfg.max_file_age_s > 0 {
            let age_limit_us = self.cfg.max_file_age_s.saturating_mul(1_000_000);
            if let Some(first) = cur.first_record_unix_us {
                if time_unix_us.saturating_sub(first) >= age_limit_us {
                    return true;
                }
            }
            if cur.opened_at.elapsed() >= Duration::from_secs(self.cfg.max_file_age_s)
                && cur.bytes > 0
            {
                return true;
            }
        }
        false
    }

    /// Flush if a second has passed since the last flush (call it from a timer too).
    pub fn maybe_flush(&mut self) -> io::Result<()> {
        if self.last_flush.elapsed() >= FLUSH_INTERVAL {
            self.flush()?;
        }
        Ok(())
    }

    /// Hand everything buffered to the OS.
    pub fn flush(&mut self) -> io::Result<()> {
        self.last_flush = Instant::now();
        if let Some(cur) = self.current.as_mut() {
            cur.out.flush()?;
        }
        Ok(())
    }

    /// Flush and `sync_data` the current file, then start a new one with the next record.
    pub fn rotate(&mut self, _time_unix_us: u64) -> io::Result<()> {
        self.close_current()?;
        self.enforce_budget()?;
        Ok(())
    }

    fn close_current(&mut self) -> io::Result<()> {
        if let Some(mut cur) = self.current.take() {
            cur.out.flush()?;
            cur.out.get_ref().sync_data()?;
            tracing::debug!(file = %cur.path.display(), bytes = cur.bytes, "tlog closed");
        }
        Ok(())
    }

    fn open_new(&mut self, time_unix_us: u64) -> io::Result<()> {
        self.seq += 1;
        let stamp = format!("{}-{:04}", format_utc_compact(time_unix_us), self.seq);
        let mut path = self.cfg.dir.join(format!("reckon-{stamp}.{TLOG_EXT}"));
        let mut n = 0;
        while path.exists() {
            n += 1;
            path = self.cfg.dir.join(format!("reckon-{stamp}-{n}.{TLOG_EXT}"));
        }
        let f = OpenOptions::new()
            .append(true)
            .create_new(true)
            .open(&path)
            .map_err(|e| io_ctx(e, "cannot create tlog", &path))?;
        tracing::info!(file = %path.display(), "recording to tlog");
        self.stamp = stamp;
        self.stats.files_opened += 1;
        self.current = Some(Current {
            path,
            out: BufWriter::with_capacity(64 * 1024, f),
            bytes: 0,
            first_record_unix_us: None,
            opened_at: Instant::now(),
        });
        self.enforce_budget()
    }

    /// Remove the oldest logs (tlogs and raw captures) of `dir` until the
    /// total is within `max_total_bytes`; the file being written is kept.
    pub fn enforce_budget(&mut self) -> io::Result<()> {
        let keep = self.current.as_ref().map(|c| c.path.clone());
        let removed = enforce_budget(&self.cfg.dir, self.cfg.max_total_bytes, keep.as_deref())?;
        self.stats.files_removed += removed;
        Ok(())
    }

    /// Flush, `sync_data` and close.
    pub fn close(mut self) -> io::Result<WriterStats> {
        self.close_current()?;
        Ok(self.stats.clone())
    }
}

impl Drop for TlogWriter {
    fn drop(&mut self) {
        let _ = self.close_current();
    }
}

/// reckon's log files in `dir` (tlogs and raw captures), oldest first by name
/// (names start with the UTC time of their first record).
pub fn list_logs(dir: &Path) -> io::Result<Vec<(PathBuf, u64)>> {
    let mut out = Vec::new();
    for e in std::fs::read_dir(dir)? {
        let e = e?;
        let p = e.path();
        let name = e.file_name().to_string_lossy().into_owned();
        let ext_ok = p.extension().is_some_and(|x| x == TLOG_EXT || x == RAW_EXT);
        if name.starts_with("reckon-") && ext_ok && e.file_type()?.is_file() {
            out.push((p, e.metadata()?.len()));
        }
    }
    out.sort();
    Ok(out)
}

/// Delete the oldest reckon logs in `dir` until their total is ≤ `max_total_bytes`.
/// Returns how many files were removed.
pub fn enforce_budget(dir: &Path, max_total_bytes: u64, keep: Option<&Path>) -> io::Result<u64> {
    let files = list_logs(dir)?;
    let mut total: u64 = files.iter().map(|(_, n)| n).sum();
    let mut removed = 0;
    for (p, n) in &files {
        if total <= max_total_bytes {
            break;
        }
        if Some(p.as_path()) == keep {
            continue;
        }
        match std::fs::remove_file(p) {
            Ok(()) => {
                total -= n;
                removed += 1;
                tracing::warn!(file = %p.display(), bytes = n, max_total_bytes, "log disk budget exceeded: removed oldest log");
            }
            Err(e) => tracing::warn!(file = %p.display(), error = %e, "cannot remove old log"),
        }
    }
    Ok(removed)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::link::framing::test_support::heartbeat;
    use crate::record::TlogReader;

    fn hb(seq: u8) -> Vec<u8> {
        heartbeat(seq)
    }
    fn cfg(dir: &Path) -> RecorderConfig {
        RecorderConfig {
            dir: dir.to_path_buf(),
            max_file_bytes: 1024,
            max_file_age_s: 10,
            max_total_bytes: 1 << 30,
            ..Default::default()
        }
    }
    fn read_dir_records(dir: &Path) -> Vec<u64> {
        let mut t = Vec::new();
        for (p, _) in list_logs(dir).unwrap() {
            for r in TlogReader::open(&p).unwrap() {
                t.push(r.unwrap().time_unix_us);
            }
        }
        t
    }

    #[test]
    fn rotates_by_size_and_keeps_every_record_in_order() {
        let d = tempfile::tempdir().unwrap();
        let mut w = TlogWriter::new(cfg(d.path())).unwrap();
        let t0 = 1_797_113_734_000_000;
        for i in 0..200u64 {
            w.write_record(t0 + i * 1000, &hb(i as u8)).unwrap();
        }
        let st = w.close().unwrap();
        let files = list_logs(d.path()).unwrap();
        assert!(files.len() >= 6, "{files:?}");
        assert!(files.iter().all(|(_, n)| *n <= 1024));
        assert_eq!(st.records, 200);
        let times = read_dir_records(d.path());
        assert_eq!(times, (0..200).map(|i| t0 + i * 1000).collect::<Vec<_>>());
    }

    #[test]
    fn rotates_by_record_age() {
        let d = tempfile::tempdir().unwrap();
        let mut c = cfg(d.path());
        c.max_file_bytes = 1 << 20;
        let mut w = TlogWriter::new(c).unwrap();
        let t0 = 1_797_113_734_000_000;
        for i in 0..30u64 {
            w.write_record(t0 + i * 1_000_000, &hb(i as u8)).unwrap();
        }
        w.close().unwrap();
        assert_eq!(list_logs(d.path()).unwrap().len(), 3);
        assert_eq!(read_dir_records(d.path()).len(), 30);
    }

    #[test]
    fn disk_budget_removes_oldest_first() {
        let d = tempfile::tempdir().unwrap();
        let mut c = cfg(d.path());
        c.max_total_bytes = 3000;
        let mut w = TlogWriter::new(c).unwrap();
        let t0 = 1_797_113_734_000_000;
        for i in 0..300u64 {
            w.write_record(t0 + i * 1000, &hb(i as u8)).unwrap();
        }
        let st = w.close().unwrap();
        let files = list_logs(d.path()).unwrap();
        let total: u64 = files.iter().map(|(_, n)| n).sum();
        assert!(total <= 3000 + 1024, "{total}");
        assert!(st.files_removed > 0);
        // What is left is the newest data, contiguous up to the last record.
        let times = read_dir_records(d.path());
        assert_eq!(*times.last().unwrap(), t0 + 299 * 1000);
        assert!(times.windows(2).all(|w| w[1] == w[0] + 1000));
    }

    #[test]
    fn missing_dir_is_created_and_bad_frames_refused() {
        let d = tempfile::tempdir().unwrap();
        let sub = d.path().join("a/b");
        let mut w = TlogWriter::new(cfg(&sub)).unwrap();
        assert!(w.write_record(1, &[]).is_err());
        assert!(w.write_record(1, &[0u8; 400]).is_err());
        w.write_record(1, &hb(0)).unwrap();
        assert!(w.current_path().unwrap().starts_with(&sub));
    }
}
