//! `reckon replay` end to end against pymavlink, on a log pymavlink wrote
//! (issue 21 item 6; docs/recorder.md, "Benchmark").
//!
//! ```text
//! cargo bench --bench replay_pymavlink [-- [--seconds S] [--runs N] [--baseline OLD_RECKON] [--keep]]
//! ```
//!
//! 1. Writes `target/bench-survey-pymavlink.tlog` with pymavlink
//!    (`tests/python/rec_tlog.py write … SECONDS`: reckon's sample messages
//!    through pymavlink's mavgen bindings of `dialects/reckon.xml`, the
//!    autopilot's GPS, depth, heartbeat and time, and other systems'
//!    traffic; 6125 s by default, 196 000 records); `--keep` reuses it.
//! 2. Times pymavlink reading it with `recv_match()` to the end
//!    (`tests/python/rec_bench_pymavlink.py`, best of 3, the interpreter's
//!    start and mavgen not counted).
//! 3. Times `reckon replay LOG --json OUT` from process start to exit, N
//!    runs (default 7), and, with `--baseline`, another reckon binary (e.g.
//!    an older commit's) on the same log, the two alternating.
//! 4. Times the library's `replay_file` in-process (best of 5) for the
//!    share of the end-to-end time that is not the replay itself.
//!
//! Prints one line per figure and one JSON line. Python is found as the
//! tests find it: `$RECKON_PYTHON`, else `.venv/bin/python`; without
//! pymavlink the bench stops with a message saying how to install it.
//! Run by `cargo test --all-targets` (no `--bench` argument) it does nothing.

use reckon::replay::{replay_file, ReplayOptions};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::Instant;

const ROOT: &str = env!("CARGO_MANIFEST_DIR");

fn python() -> PathBuf {
    std::env::var_os("RECKON_PYTHON")
        .map(PathBuf::from)
        .unwrap_or_else(|| Path::new(ROOT).join(".venv/bin/python"))
}

fn require_pymavlink() -> PathBuf {
    let py = python();
    let ok = Command::new(&py)
        .args(["-c", "import pymavlink, lxml"])
        .stderr(Stdio::null())
        .status()
        .map(|s| s.success())
        .unwrap_or(false);
    if !ok {
        eprintln!(
            "replay_pymavlink: this bench writes its log with pymavlink, but `{} -c 'import pymavlink'` failed.\n\
             Create the venv: python3 -m venv .venv && .venv/bin/pip install -r tests/python/requirements.txt\n\
             or point RECKON_PYTHON at an interpreter that has it.",
            py.display()
        );
        std::process::exit(2);
    }
    py
}

fn run_python(py: &Path, args: &[&str]) -> serde_json::Value {
    let out = Command::new(py)
        .args(args)
        .current_dir(ROOT)
        .output()
        .expect("run python");
    assert!(
        out.status.success(),
        "{} {args:?} failed ({}):\n{}",
        py.display(),
        out.status,
        String::from_utf8_lossy(&out.stderr)
    );
    let text = String::from_utf8_lossy(&out.stdout);
    let last = text.lines().last().unwrap_or_default();
    serde_json::from_str(last).unwrap_or_else(|e| panic!("{e}: {text}"))
}

/// Seconds from spawning `bin replay tlog --json out` to its exit.
fn replay_process(bin: &Path, tlog: &Path, out: &Path) -> f64 {
    let t = Instant::now();
    let status = Command::new(bin)
        .arg("replay")
        .arg(tlog)
        .arg("--json")
        .arg(out)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .status()
        .expect("spawn reckon");
    let s = t.elapsed().as_secs_f64();
    assert!(
        status.success(),
        "{} replay failed: {status}",
        bin.display()
    );
    s
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn arg<T: std::str::FromStr>(args: &[String], name: &str) -> Option<T> {
    let i = args.iter().position(|a| a == name)?;
    args.get(i + 1)?.parse().ok()
}

/// Long by design: the bench's steps in order, as the opening comment lists them.
fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    if !args.iter().any(|a| a == "--bench") {
        return; // `cargo test --all-targets`: not a benchmark run
    }
    let seconds: u32 = arg(&args, "--seconds").unwrap_or(6125);
    let runs: usize = arg(&args, "--runs").unwrap_or(7).max(1);
    let baseline: Option<PathBuf> = arg(&args, "--baseline");
    let keep = args.iter().any(|a| a == "--keep");
    let py = require_pymavlink();
    let xml = format!("{ROOT}/dialects/reckon.xml");
    let tlog = Path::new(ROOT).join("target/bench-survey-pymavlink.tlog");
    std::fs::create_dir_all(tlog.parent().expect("target")).expect("target dir");
    if !(keep && tlog.exists()) {
        let w = run_python(
            &py,
            &[
                "tests/python/rec_tlog.py",
                "write",
                &xml,
                tlog.to_str().expect("utf-8 path"),
                &seconds.to_string(),
            ],
        );
        eprintln!("written by pymavlink: {w}");
    }
    let bytes = std::fs::metadata(&tlog).map(|m| m.len()).unwrap_or(0);
    let p = run_python(
        &py,
        &[
            "tests/python/rec_bench_pymavlink.py",
            &xml,
            tlog.to_str().expect("utf-8 path"),
            "3",
        ],
    );
    let py_records = p["records"].as_u64().unwrap_or(0);
    let py_s = p["seconds"].as_f64().unwrap_or(f64::NAN);
    let bin = PathBuf::from(env!("CARGO_BIN_EXE_reckon"));
    let out = tempfile::tempdir().expect("tempdir");
    let json = out.path().join("replay.json");
    let (mut new_s, mut old_s) = (Vec::new(), Vec::new());
    for _ in 0..runs {
        new_s.push(replay_process(&bin, &tlog, &json));
        if let Some(b) = &baseline {
            old_s.push(replay_process(b, &tlog, &out.path().join("old.json")));
        }
    }
    let report: serde_json::Value =
        serde_json::from_slice(&std::fs::read(&json).expect("replay json")).expect("json");
    let records = report["records"].as_u64().unwrap_or(0);
    // Timing a replay that read a different log would be meaningless.
    assert_eq!(
        records, py_records,
        "reckon replayed {records} records, pymavlink read {py_records}"
    );
    let lib_s = (0..5)
        .map(|_| {
            let t = Instant::now();
            let r = replay_file(&tlog, &ReplayOptions::default(), None, |_, _| {}).expect("replay");
            std::hint::black_box(r.records);
            t.elapsed().as_secs_f64()
        })
        .fold(f64::INFINITY, f64::min);
    let new_med = median(new_s.clone());
    let new_best = new_s.iter().copied().fold(f64::INFINITY, f64::min);
    println!(
        "log: {} records ({:.1} MB) written by pymavlink; pymavlink counted {py_records}",
        records,
        bytes as f64 / 1e6
    );
    println!(
        "pymavlink recv_match() to the end: {:.3} s, {:.0} records/s",
        py_s,
        py_records as f64 / py_s
    );
    println!(
        "reckon replay --json, process start to exit ({runs} runs): median {:.1} ms ({:.2} M records/s, {:.0}× pymavlink), best {:.1} ms ({:.2} M records/s, {:.0}×)",
        new_med * 1e3,
        records as f64 / new_med / 1e6,
        py_s / new_med,
        new_best * 1e3,
        records as f64 / new_best / 1e6,
        py_s / new_best
    );
    println!(
        "reckon replay_file in-process (best of 5, no smoothing): {:.1} ms ({:.2} M records/s)",
        lib_s * 1e3,
        records as f64 / lib_s / 1e6
    );
    let old_med = (!old_s.is_empty()).then(|| median(old_s.clone()));
    if let (Some(b), Some(m)) = (&baseline, old_med) {
        println!(
            "baseline {} (same log, alternating): median {:.1} ms ({:.2} M records/s, {:.0}× pymavlink); new/old speed {:.2}×",
            b.display(),
            m * 1e3,
            records as f64 / m / 1e6,
            py_s / m,
            m / new_med
        );
    }
    println!(
        "{{\"records\":{records},\"bytes\":{bytes},\"pymavlink_s\":{py_s:.6},\"replay_median_s\":{new_med:.6},\"replay_best_s\":{new_best:.6},\"replay_records_per_s\":{:.0},\"ratio_vs_pymavlink\":{:.1},\"in_process_s\":{lib_s:.6},\"baseline_median_s\":{}}}",
        records as f64 / new_med,
        py_s / new_med,
        old_med.map_or("null".to_string(), |m| format!("{m:.6}"))
    );
}
