//! Replay throughput (records/s): reading a tlog with reckon's reader, and a
//! full replay (reader + autopilot decoding + navigator).
//!
//! `cargo bench --bench replay` runs criterion; `cargo bench --bench replay
//! -- --simple [TLOG]` writes the synthetic tlog (default
//! `target/bench-replay.tlog`), times both best-of-5 and prints one JSON
//! line — `scripts/bench-replay.sh` compares it with pymavlink on the same file.
//! `-- --simple TLOG --keep` times an existing TLOG instead of writing one
//! (two trees compared on the same input).

use criterion::{Criterion, Throughput};
use reckon::link::config::MavlinkConfig;
use reckon::nav::NavConfig;
#[path = "../tests/support/synth.rs"]
mod synth;
use reckon::record::TlogReader;
use reckon::replay::{replay_file, ReplayOptions};
use std::path::{Path, PathBuf};
use std::time::Instant;
use synth::{live_run, Mission};

fn write_tlog(path: &Path) -> u64 {
    // ~1 h of mission: 9 dives.
    let mission = Mission {
        dives: 9,
        ..Default::default()
    };
    let (_ev, records) = live_run(
        &mission,
        NavConfig::default(),
        MavlinkConfig::default(),
        Vec::new(),
    );
    let mut bytes = Vec::with_capacity(records.len() * 48);
    for (t, f) in &records {
        bytes.extend_from_slice(&t.to_be_bytes());
        bytes.extend_from_slice(f);
    }
    std::fs::write(path, bytes).expect("write bench tlog");
    records.len() as u64
}

fn read_all(path: &Path) -> u64 {
    let mut r = TlogReader::open(path).expect("open");
    let mut n = 0;
    while let Some(rec) = r.next_record().expect("read") {
        n += rec.frame.len() as u64 & 1; // touch the frame
        n += 1;
    }
    n
}

fn count_records(path: &Path) -> u64 {
    let mut r = TlogReader::open(path).expect("open");
    let mut n = 0;
    while r.next_record().expect("read").is_some() {
        n += 1;
    }
    n
}

fn replay_all(path: &Path) -> u64 {
    replay_file(path, &ReplayOptions::default(), None, |_, _| {})
        .expect("replay")
        .records
}

fn best_of<F: FnMut() -> u64>(n: usize, mut f: F) -> f64 {
    (0..n)
        .map(|_| {
            let t = Instant::now();
            std::hint::black_box(f());
            t.elapsed().as_secs_f64()
        })
        .fold(f64::INFINITY, f64::min)
}

fn default_path() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("target/bench-replay.tlog")
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    if let Some(i) = args.iter().position(|a| a == "--simple") {
        let path = args
            .get(i + 1)
            .filter(|a| !a.starts_with('-'))
            .map(PathBuf::from)
            .unwrap_or_else(default_path);
        // `--keep`: time an existing TLOG as it is (e.g. one file for two
        // trees compared in the same session) instead of writing it.
        let records = if args.iter().any(|a| a == "--keep") {
            count_records(&path)
        } else {
            write_tlog(&path)
        };
        let read_s = best_of(5, || read_all(&path));
        let replay_s = best_of(5, || replay_all(&path));
        println!(
            "{{\"tlog\":{:?},\"records\":{records},\"bytes\":{},\"read_s\":{read_s:.6},\"read_records_per_s\":{:.0},\"replay_s\":{replay_s:.6},\"replay_records_per_s\":{:.0}}}",
            path.display().to_string(),
            std::fs::metadata(&path).map(|m| m.len()).unwrap_or(0),
            records as f64 / read_s,
            records as f64 / replay_s
        );
        return;
    }
    let path = default_path();
    // nextest lists the benchmarks first (`--list`), then runs each: the
    // log is written only for a run.
    let listing = args.iter().any(|a| a == "--list");
    let records = if listing { 0 } else { write_tlog(&path) };
    let mut c = Criterion::default().configure_from_args().sample_size(10);
    let mut g = c.benchmark_group("tlog");
    g.throughput(Throughput::Elements(records));
    g.bench_function("read", |b| b.iter(|| read_all(&path)));
    g.bench_function("replay", |b| b.iter(|| replay_all(&path)));
    g.finish();
    c.final_summary();
}
