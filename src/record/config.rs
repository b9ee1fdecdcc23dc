//! `[recorder]` configuration table.

use serde::{Deserialize, Serialize};
use std::path::PathBuf;

/// The `[recorder]` table.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RecorderConfig {
    /// Record a tlog (default true).
    pub enabled: bool,
    /// Directory of the logs (created if missing).
    pub dir: PathBuf,
    /// Start a new file beyond this size (bytes).
    pub max_file_bytes: u64,
    /// Start a new file when the current one is older than this (s); 0: never.
    pub max_file_age_s: u64,
    /// Remove the oldest logs when all of them together exceed this (bytes).
    pub max_total_bytes: u64,
    /// Also capture the raw bytes of every serial port (for bug reports).
    pub raw_capture: bool,
}

impl Default for RecorderConfig {
    fn default() -> Self {
        RecorderConfig {
            enabled: true,
            dir: PathBuf::from("logs"),
            max_file_bytes: 64 * 1024 * 1024,
            max_file_age_s: 3600,
            max_total_bytes: 2 * 1024 * 1024 * 1024,
            raw_capture: false,
        }
    }
}

impl RecorderConfig {
    /// Check values that cannot work: `Err((dotted key, reason))`.
    pub fn validate(&self) -> Result<(), (String, String)> {
        if self.dir.as_os_str().is_empty() {
            return Err(("recorder.dir".into(), "empty path".into()));
        }
        if self.max_file_bytes < 1024 {
            return Err((
                "recorder.max_file_bytes".into(),
                format!("{} is below the minimum of 1024", self.max_file_bytes),
            ));
        }
        if self.max_total_bytes < self.max_file_bytes {
            return Err((
                "recorder.max_total_bytes".into(),
                format!(
                    "{} is smaller than recorder.max_file_bytes ({})",
                    self.max_total_bytes, self.max_file_bytes
                ),
            ));
        }
        Ok(())
    }
}
