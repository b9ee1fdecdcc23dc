//! Python with pymavlink, for decoding with pymavlink's own generated
//! bindings of `dialects/reckon.xml`.

use std::path::{Path, PathBuf};
use std::process::Command;

fn root() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

/// The Python interpreter for the tests: `$RECKON_PYTHON`, else `.venv/bin/python`.
pub fn python() -> PathBuf {
    std::env::var_os("RECKON_PYTHON")
        .map(PathBuf::from)
        .unwrap_or_else(|| root().join(".venv/bin/python"))
}

/// Fail (not skip) with a clear message when pymavlink is not available.
pub fn require_pymavlink() -> PathBuf {
    let py = python();
    let ok = Command::new(&py)
        .args(["-c", "import pymavlink, lxml"])
        .status()
        .map(|s| s.success())
        .unwrap_or(false);
    assert!(
        ok,
        "pymavlink is required by this test but `{} -c 'import pymavlink'` failed.\n\
         Create the venv: python3 -m venv .venv && .venv/bin/pip install -r tests/python/requirements.txt\n\
         or point RECKON_PYTHON at an interpreter that has it.",
        py.display()
    );
    py
}

/// Decode MAVLink bytes with pymavlink, using bindings generated from
/// dialects/reckon.xml by pymavlink's own mavgen. One JSON object per message.
pub fn pymavlink_decode(bytes: &[u8]) -> Vec<serde_json::Value> {
    pymavlink_decode_signed(bytes, None)
}

/// [`pymavlink_decode`], verifying MAVLink 2 signatures with `key_hex`.
pub fn pymavlink_decode_signed(bytes: &[u8], key_hex: Option<&str>) -> Vec<serde_json::Value> {
    let py = require_pymavlink();
    let dir = tempfile::tempdir().expect("tempdir");
    let frames = dir.path().join("frames.bin");
    std::fs::write(&frames, bytes).expect("write frames");
    let root = root();
    let out = Command::new(&py)
        .arg(root.join("tests/python/mavgen_reckon.py"))
        .arg(root.join("dialects/reckon.xml"))
        .arg(&frames)
        .args(key_hex)
        .output()
        .expect("run python");
    assert!(
        out.status.success(),
        "mavgen_reckon.py failed ({}):\n{}",
        out.status,
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8_lossy(&out.stdout)
        .lines()
        .map(|l| serde_json::from_str(l).unwrap_or_else(|e| panic!("{e}: {l}")))
        .collect()
}

/// Messages of one type from a pymavlink decode.
pub fn of_type<'a>(msgs: &'a [serde_json::Value], t: &str) -> Vec<&'a serde_json::Value> {
    msgs.iter().filter(|m| m["mavpackettype"] == t).collect()
}

/// Run `tests/python/rec_tlog.py CMD dialects/reckon.xml TLOG` (read a tlog
/// with pymavlink, or write one as MAVProxy would) and parse its JSON.
pub fn rec_tlog(cmd: &str, tlog: &Path) -> serde_json::Value {
    let py = require_pymavlink();
    let out = Command::new(&py)
        .arg(root().join("tests/python/rec_tlog.py"))
        .arg(cmd)
        .arg(root().join("dialects/reckon.xml"))
        .arg(tlog)
        .output()
        .expect("run python");
    assert!(
        out.status.success(),
        "rec_tlog.py {cmd} failed ({}):\n{}",
        out.status,
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout)
        .unwrap_or_else(|e| panic!("{e}: {}", String::from_utf8_lossy(&out.stdout)))
}
