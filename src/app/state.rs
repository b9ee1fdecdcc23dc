//! Persisted state: the calibration (k, β and their σ) and the latest
//! navigation state (position, σ, UTC, surface state, reset counter)
//! survive restarts. JSON, written atomically (temporary file in the same
//! directory, fsync, rename), so a crash mid-write never leaves a torn file.
//!
//! Version 1 files (calibration only) still load; version 2 adds `nav` and
//! makes `calibration` optional (absent until one is adopted or restored).

use crate::nav::{CalibrationState, SurfaceState};
use serde::{Deserialize, Serialize};
use std::io::Write;
use std::path::Path;

const VERSION: u32 = 2;
/// Versions this build reads.
const READS: [u32; 2] = [1, 2];

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PersistedState {
    pub version: u32,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub calibration: Option<CalibrationState>,
    /// The navigation state at the latest solution (version 2).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub nav: Option<PersistedNav>,
    /// UTC of the save (s since the Unix epoch), for humans.
    pub saved_unix_s: u64,
}

/// The navigation state a restart may resume from.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PersistedNav {
    /// The host's wall clock at the solution (µs since the Unix epoch; read
    /// at the run's start and carried on by the monotonic clock).
    pub unix_time_us: u64,
    pub lat_deg: f64,
    pub lon_deg: f64,
    /// 1σ per-axis horizontal uncertainty of the solution (m).
    pub horizontal_sigma_m: f64,
    pub surface_state: SurfaceState,
    pub reset_counter: u8,
}

impl PersistedNav {
    fn plausible(&self) -> bool {
        self.lat_deg.is_finite()
            && self.lat_deg.abs() <= 90.0
            && self.lon_deg.is_finite()
            && self.lon_deg.abs() <= 360.0
            && self.horizontal_sigma_m.is_finite()
            && self.horizontal_sigma_m >= 0.0
    }
}

/// What a state file holds.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Loaded {
    pub calibration: Option<CalibrationState>,
    pub nav: Option<PersistedNav>,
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

/// Load the persisted state; `Ok(None)` when the file does not exist yet.
pub fn load(path: &Path) -> Result<Option<Loaded>, StateError> {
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
    let format = |reason: String| StateError::Format {
        path: path.display().to_string(),
        reason,
    };
    if !READS.contains(&s.version) {
        return Err(format(format!(
            "version {} (this build reads {READS:?})",
            s.version
        )));
    }
    if s.version == 1 && (s.calibration.is_none() || s.nav.is_some()) {
        return Err(format(
            "a version 1 file holds exactly a calibration".into(),
        ));
    }
    if let Some(c) = s.calibration {
        let ok = c.k.is_finite()
            && (0.5..=1.5).contains(&c.k)
            && c.beta_deg.is_finite()
            && c.k_sigma.is_finite()
            && c.beta_sigma_deg.is_finite();
        if !ok {
            return Err(format(format!("implausible calibration {c:?}")));
        }
    }
    if let Some(n) = s.nav {
        if !n.plausible() {
            return Err(format(format!("implausible navigation state {n:?}")));
        }
    }
    Ok(Some(Loaded {
        calibration: s.calibration,
        nav: s.nav,
    }))
}

/// Save the state atomically (write a temporary file, fsync, rename).
pub fn save(path: &Path, state: &Loaded) -> Result<(), StateError> {
    let io = |source| StateError::Io {
        path: path.display().to_string(),
        source,
    };
    let s = PersistedState {
        version: VERSION,
        calibration: state.calibration,
        nav: state.nav,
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

    fn only_cal(c: CalibrationState) -> Loaded {
        Loaded {
            calibration: Some(c),
            nav: None,
        }
    }

    fn nav() -> PersistedNav {
        PersistedNav {
            unix_time_us: 1_765_000_000_123_456,
            lat_deg: -36.812345678,
            lon_deg: 174.712345678,
            horizontal_sigma_m: 3.25,
            surface_state: SurfaceState::Submerged,
            reset_counter: 7,
        }
    }

    #[test]
    fn round_trip_and_missing_file() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("state.json");
        assert_eq!(load(&p).unwrap(), None);
        save(&p, &only_cal(cal())).unwrap();
        assert_eq!(load(&p).unwrap(), Some(only_cal(cal())));
        // Overwrite leaves no temporary file behind.
        save(&p, &only_cal(CalibrationState { k: 0.99, ..cal() })).unwrap();
        assert_eq!(load(&p).unwrap().unwrap().calibration.unwrap().k, 0.99);
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 1);
        // The navigation state, with and without a calibration, bit for bit.
        for c in [Some(cal()), None] {
            let s = Loaded {
                calibration: c,
                nav: Some(nav()),
            };
            save(&p, &s).unwrap();
            assert_eq!(load(&p).unwrap(), Some(s));
        }
    }

    #[test]
    fn a_version_1_file_still_loads() {
        // Exactly what the previous release wrote.
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("state.json");
        std::fs::write(
            &p,
            r#"{
  "version": 1,
  "calibration": {
    "k": 1.013,
    "beta_deg": -1.25,
    "k_sigma": 0.002,
    "beta_sigma_deg": 0.1,
    "baselines": 7
  },
  "saved_unix_s": 1765000000
}
"#,
        )
        .unwrap();
        assert_eq!(load(&p).unwrap(), Some(only_cal(cal())));
        // A version 1 file without its calibration is not one.
        std::fs::write(&p, r#"{"version": 1, "saved_unix_s": 1}"#).unwrap();
        assert!(matches!(load(&p), Err(StateError::Format { .. })));
    }

    #[test]
    fn refuses_garbage_and_implausible_values() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("state.json");
        std::fs::write(&p, "{not json").unwrap();
        assert!(matches!(load(&p), Err(StateError::Format { .. })));
        save(&p, &only_cal(CalibrationState { k: 3.0, ..cal() })).unwrap();
        assert!(matches!(load(&p), Err(StateError::Format { .. })));
        let bad = Loaded {
            calibration: None,
            nav: Some(PersistedNav {
                horizontal_sigma_m: -1.0,
                ..nav()
            }),
        };
        save(&p, &bad).unwrap();
        let e = load(&p).unwrap_err().to_string();
        assert!(e.contains("implausible navigation state"), "{e}");
        std::fs::write(&p, r#"{"version": 3, "saved_unix_s": 1}"#).unwrap();
        let e = load(&p).unwrap_err().to_string();
        assert!(e.contains("version 3"), "{e}");
    }
}
