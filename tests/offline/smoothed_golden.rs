//! The smoothed tracks of `lake` (and of `lake-bursts`, whose DVL drop-outs
//! exercise the heading bridge) are those of the dive collector before it
//! bounded its memory (issue 25): every smoothed dive, serialised to JSON
//! (shortest round-trip floats, so bit for bit), is digested and compared
//! with the digest kept in `tests/fixtures/smoothed-golden.txt`. It was
//! regenerated once since, when the RTS pass became the structured O(N)
//! one (`nav::smoother::rts`, checked there against the textbook
//! recursion to 1e-9): every closure, k and max correction printed here
//! stayed the same to its last digit, β moved by ≤ 4e-12°. Regenerate (only on purpose, for a
//! change that is meant to alter the smoothed track) with
//! `RECKON_WRITE_GOLDEN=1 cargo test --test offline smoothed_golden`.

use std::fmt::Write as _;

/// FNV-1a, 64 bit: a stable digest without a dependency.
fn fnv1a(bytes: &[u8]) -> u64 {
    bytes.iter().fold(0xcbf2_9ce4_8422_2325, |h, b| {
        (h ^ u64::from(*b)).wrapping_mul(0x0000_0100_0000_01b3)
    })
}

/// One line per dive: its point count, closure, smoothed k and the digest
/// of its whole JSON; a refused dive gives its reason.
fn digest(name: &str, seed_offset: u64) -> String {
    let s = reckon::sim::Scenario::load(name).unwrap();
    let r = reckon::sim::run(&s, s.seed + seed_offset).unwrap();
    let mut out = String::new();
    for d in &r.smoothed_dives {
        match d {
            Ok(d) => {
                let json = serde_json::to_string(d).unwrap();
                writeln!(
                    out,
                    "{name} seed+{seed_offset}: points={} closure_m={:.9} k={:.12} beta_deg={:.12} max_correction_m={:.9} json_fnv={:016x} json_len={}",
                    d.points.len(),
                    d.closure_m,
                    d.k,
                    d.beta_deg,
                    d.max_correction_m,
                    fnv1a(json.as_bytes()),
                    json.len()
                )
                .unwrap();
            }
            Err(e) => writeln!(out, "{name} seed+{seed_offset}: refused: {e}").unwrap(),
        }
    }
    out
}

#[test]
fn smoothed_golden_lake_tracks_are_unchanged_bit_for_bit() {
    // Given: the scenarios and seeds of the golden file.
    let mut now = String::new();
    for (name, off) in [("lake", 0), ("lake", 1), ("lake-bursts", 0)] {
        now.push_str(&digest(name, off));
    }
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/tests/fixtures/smoothed-golden.txt"
    );
    if std::env::var_os("RECKON_WRITE_GOLDEN").is_some() {
        std::fs::write(path, &now).unwrap();
    }
    // Then: every dive smooths to the same points, bit for bit.
    let golden = std::fs::read_to_string(path).unwrap();
    assert!(golden.lines().count() >= 3, "{golden}");
    assert_eq!(now, golden);
}
