//! Persisted state: the calibration (k, β and their σ) survives restarts.
//! JSON, written atomically (temporary file in the same directory, fsync,
//! rename), so a crash mid-write never leaves a torn file.

use crate::nav::CalibrationState;
use serde::{Deserialize, Serialize};
use std::io::Write;
use std::path::Path;

const VERSION: u32 = 1;

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PersistedState {
    pub version: u32,
    pub calibration: CalibrationState,
    /// UTC of the save (s since the Unix epoch), for humans.
    pub saved_unix_s: u64,
}

#[derive(Debug, thiserror::Error)]
pub enum StateError {
    #[error("{path}: {source}")]
    Io {
        path: String,
        #[source]
        source: std::io::Error,
    },
    #[error("{path}: not a reckon state file: {reason}")]
    Format { path: String, reason: String },
}

/// Load the persisted calibration; `Ok(None)` when the file does not exist yet.
pub fn load(path: &Path) -> Result<Option<CalibrationState>, StateError> {
    let text = match std::fs::read_to_string(path) {
        Ok(t) => t,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
        Err(source) => {
            return Err(StateError::Io {
                path: path.display().to_string(),
                source,
            })
        }
    };
    let s: PersistedState = serde_json::from_str(&text).map_err(|e| StateError::Format {
        path: path.display().to_string(),
        reason: e.to_string(),
    })?;
    if s.version != VERSION {
        return Err(StateError::Format {
            path: path.display().to_string(),
            reason: format!("version {} (expected {VERSION})", s.version),
        });
    }
    let c = s.calibration;
    let ok = c.k.is_finite()
        && (0.5..=1.5).contains(&c.k)
        && c.beta_deg.is_finite()
        && c.k_sigma.is_finite()
        && c.beta_sigma_deg.is_finite();
    if !ok {
        return Err(StateError::Format {
            path: path.display().to_string(),
            reason: format!("implausible calibration {c:?}"),
        });
    }
    Ok(Some(c))
}

/// Save the calibration atomically.
pub fn save(path: &Path, calibration: &CalibrationState) -> Result<(), StateError> {
    let io = |source| StateError::Io {
        path: path.display().to_string(),
        source,
    };
    let s = PersistedState {
        version: VERSION,
        calibration: *calibration,
        saved_unix_s: std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map_or(0, |d| d.as_secs()),
    };
    let text = serde_json::to_string_pretty(&s).map_err(|e| io(std::io::Error::other(e)))?;
    let file_name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_else(|| "state".into());
    // Unique per save, so two overlapping saves never share a temporary file.
    let nanos = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_nanos());
    let tmp = path.with_file_name(format!(".{file_name}.tmp.{}.{nanos}", std::process::id()));
    let mut f = std::fs::File::create(&tmp).map_err(io)?;
    f.write_all(text.as_bytes()).map_err(io)?;
    f.write_all(b"\n").map_err(io)?;
    f.sync_all().map_err(io)?;
    drop(f);
    std::fs::rename(&tmp, path).map_err(io)?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cal() -> CalibrationState {
        CalibrationState {
            k: 1.013,
            beta_deg: -1.25,
            k_sigma: 0.002,
            beta_sigma_deg: 0.1,
            baselines: 7,
        }
    }

    #[test]
    fn round_trip_and_missing_file() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("state.json");
        assert_eq!(load(&p).unwrap(), None);
        save(&p, &cal()).unwrap();
        assert_eq!(load(&p).unwrap(), Some(cal()));
        // Overwrite leaves no temporary file behind.
        save(&p, &CalibrationState { k: 0.99, ..cal() }).unwrap();
        assert_eq!(load(&p).unwrap().unwrap().k, 0.99);
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 1);
    }

    #[test]
    fn refuses_garbage_and_implausible_values() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("state.json");
        std::fs::write(&p, "{not json").unwrap();
        assert!(matches!(load(&p), Err(StateError::Format { .. })));
        save(&p, &CalibrationState { k: 3.0, ..cal() }).unwrap();
        assert!(matches!(load(&p), Err(StateError::Format { .. })));
    }
}
