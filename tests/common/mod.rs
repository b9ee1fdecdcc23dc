//! Helpers shared by reckon's end-to-end tests: pseudo-terminal sensors
//! writing real wire formats, the Python interpreter with pymavlink, and
//! decoding what the simulated autopilot received with pymavlink.

#![allow(dead_code)]

use std::fs::File;
use std::io::Write;
use std::os::fd::OwnedFd;
use std::path::{Path, PathBuf};
use std::process::Command;

/// A fake serial device: the master side of a pty; reckon opens the slave.
pub struct PtyDevice {
    pub master: File,
    _slave: OwnedFd,
    pub slave_path: PathBuf,
}

impl PtyDevice {
    pub fn new() -> PtyDevice {
        let pty = nix::pty::openpty(None, None).expect("openpty");
        let mut t = nix::sys::termios::tcgetattr(&pty.slave).expect("tcgetattr");
        nix::sys::termios::cfmakeraw(&mut t);
        nix::sys::termios::tcsetattr(&pty.slave, nix::sys::termios::SetArg::TCSANOW, &t)
            .expect("tcsetattr");
        let slave_path = nix::unistd::ttyname(&pty.slave).expect("ttyname");
        PtyDevice {
            master: File::from(pty.master),
            _slave: pty.slave,
            slave_path,
        }
    }

    pub fn send(&mut self, bytes: &[u8]) {
        // A full pty buffer (reckon not reading yet) must not stall the test.
        let _ = self.master.write_all(bytes);
    }
}

/// CRC-8, polynomial 0x07, init 0, no reflection (Water Linked), computed
/// independently of reckon's decoder.
pub fn crc8_07(bytes: &[u8]) -> u8 {
    let mut crc = 0u8;
    for &b in bytes {
        crc ^= b;
        for _ in 0..8 {
            crc = if crc & 0x80 != 0 {
                (crc << 1) ^ 0x07
            } else {
                crc << 1
            };
        }
    }
    crc
}

/// A Water Linked `wrz` velocity report (protocol 3).
pub fn wrz(v_frd_m_s: [f64; 3], valid: bool, altitude_m: f64, unix_us: u64) -> String {
    let body = format!(
        "wrz,{:.4},{:.4},{:.4},{},{:.2},{:.4},1e-05;0;0;0;1e-05;0;0;0;1e-05,{},{},200.00,0",
        v_frd_m_s[0],
        v_frd_m_s[1],
        v_frd_m_s[2],
        if valid { "y" } else { "n" },
        altitude_m,
        if valid { 0.005 } else { 10.0 },
        unix_us,
        unix_us + 2000,
    );
    format!("{body}*{:02x}\n", crc8_07(body.as_bytes()))
}

/// NMEA `$HEHDT` true heading.
pub fn hehdt(heading_deg: f64) -> String {
    let body = format!("HEHDT,{heading_deg:.2},T");
    let cs = body.bytes().fold(0u8, |a, b| a ^ b);
    format!("${body}*{cs:02X}\r\n")
}

/// The Python interpreter for the tests: `$RECKON_PYTHON`, else `.venv/bin/python`.
pub fn python() -> PathBuf {
    std::env::var_os("RECKON_PYTHON")
        .map(PathBuf::from)
        .unwrap_or_else(|| Path::new(env!("CARGO_MANIFEST_DIR")).join(".venv/bin/python"))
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
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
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
