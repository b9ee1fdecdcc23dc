//! Reading what reckon's flight recorder wrote.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// The first `*.tlog` in `dir`, if any.
pub fn find_tlog(dir: &Path) -> Option<PathBuf> {
    std::fs::read_dir(dir)
        .ok()?
        .flatten()
        .map(|e| e.path())
        .find(|p| p.extension().is_some_and(|x| x == "tlog"))
}

/// Records in all tlogs of `dir` (0 when there is no such directory); every
/// file must read to its end (a cut final record only in the file being
/// written).
pub fn tlog_records(dir: &Path) -> u64 {
    let mut total = 0;
    let Ok(entries) = std::fs::read_dir(dir) else {
        return 0;
    };
    for e in entries {
        let p = e.expect("read_dir entry").path();
        if p.extension().is_some_and(|x| x == "tlog") {
            let mut r = reckon::record::TlogReader::open(&p).expect("open tlog");
            while r.next_record().expect("read tlog").is_some() {}
            total += r.stats().records;
        }
    }
    total
}

/// Message counts by name, as reckon's reader sees a tlog.
pub fn tlog_counts(tlog: &Path) -> BTreeMap<String, u64> {
    use mavlink::Message;
    let mut counts = BTreeMap::new();
    let mut r = reckon::record::TlogReader::open(tlog).expect("open tlog");
    while let Some(rec) = r.next_record().expect("read tlog") {
        let name = reckon::link::dialect::AnyMessage::default_message_from_id(rec.header.msg_id)
            .map(|m| m.message_name().to_string())
            .unwrap_or_else(|| format!("UNKNOWN_{}", rec.header.msg_id));
        *counts.entry(name).or_insert(0) += 1;
    }
    counts
}

/// The bytes of every raw serial capture (`*.raw`) in `dir`, as text.
pub fn raw_capture_text(dir: &Path) -> String {
    let mut text = String::new();
    let Ok(entries) = std::fs::read_dir(dir) else {
        return text;
    };
    for e in entries.flatten() {
        if e.path().extension().is_some_and(|x| x == "raw") {
            let (chunks, _cut) =
                reckon::record::raw_capture::read_capture(&e.path()).expect("read raw capture");
            for (_, b) in chunks {
                text.push_str(&String::from_utf8_lossy(&b));
            }
        }
    }
    text
}
