//! Raw serial capture for bug reports: one file per port,
//! `reckon-<stamp>-<port>.raw`, made of chunks
//! `u64 BE µs since the Unix epoch | u32 BE length | length bytes as read`.

use std::fs::{File, OpenOptions};
use std::io::{self, BufWriter, Read, Write};
use std::path::{Path, PathBuf};

/// Largest chunk accepted by the reader (a read from a serial port is far smaller).
pub const MAX_CHUNK: usize = 1 << 20;

/// A port name usable in a file name (`/dev/ttyUSB0` → `dev_ttyUSB0`).
pub fn sanitize_port(port: &str) -> String {
    let s: String = port
        .trim_start_matches('/')
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || c == '-' || c == '.' {
                c
            } else {
                '_'
            }
        })
        .collect();
    if s.is_empty() {
        "port".into()
    } else {
        s
    }
}

/// Writer of one port's capture.
pub struct RawCaptureWriter {
    path: PathBuf,
    out: BufWriter<File>,
    pub bytes: u64,
}

impl RawCaptureWriter {
    pub fn create(dir: &Path, stem: &str, port: &str) -> io::Result<Self> {
        let path = dir.join(format!(
            "reckon-{stem}-{}.{}",
            sanitize_port(port),
            super::writer::RAW_EXT
        ));
        let f = OpenOptions::new().append(true).create(true).open(&path)?;
        Ok(RawCaptureWriter {
            path,
            out: BufWriter::new(f),
            bytes: 0,
        })
    }
    pub fn path(&self) -> &Path {
        &self.path
    }
    pub fn write_chunk(&mut self, time_unix_us: u64, data: &[u8]) -> io::Result<()> {
        let mut head = [0u8; 12];
        head[..8].copy_from_slice(&time_unix_us.to_be_bytes());
        head[8..].copy_from_slice(&(data.len() as u32).to_be_bytes());
        self.out.write_all(&head)?;
        self.out.write_all(data)?;
        self.bytes += 12 + data.len() as u64;
        Ok(())
    }
    pub fn flush(&mut self) -> io::Result<()> {
        self.out.flush()
    }
    pub fn sync(&mut self) -> io::Result<()> {
        self.out.flush()?;
        self.out.get_ref().sync_data()
    }
}

/// One chunk of a capture: (µs since the Unix epoch, bytes).
pub type Chunk = (u64, Vec<u8>);

/// Read a capture back: the chunks, and whether the file ended mid-chunk.
pub fn read_capture(path: &Path) -> io::Result<(Vec<Chunk>, bool)> {
    let mut bytes = Vec::new();
    File::open(path)?.read_to_end(&mut bytes)?;
    let mut out = Vec::new();
    let mut i = 0;
    while i < bytes.len() {
        if bytes.len() - i < 12 {
            return Ok((out, true));
        }
        let t = u64::from_be_bytes(bytes[i..i + 8].try_into().expect("8"));
        let n = u32::from_be_bytes(bytes[i + 8..i + 12].try_into().expect("4")) as usize;
        if n > MAX_CHUNK || bytes.len() - i - 12 < n {
            return Ok((out, true));
        }
        out.push((t, bytes[i + 12..i + 12 + n].to_vec()));
        i += 12 + n;
    }
    Ok((out, false))
}
