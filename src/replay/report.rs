//! What `reckon replay --json` reports: the surfacings, calibration events,
//! dives, determinism check and track that make up a [`ReplayReport`].

use super::{InputCounts, TimeMap};
use crate::nav::smoother::SmoothedDive;
use crate::nav::{CalibrationState, NavSolution};
use crate::record::ReadStats;
use serde::{Deserialize, Serialize};
use std::path::PathBuf;

/// One surfacing: the DR origin reset to the GPS fix.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Surfacing {
    pub time_us: u64,
    pub time_unix_us: u64,
    pub lat_deg: f64,
    pub lon_deg: f64,
    pub reset_counter: u8,
    /// Dead-reckoning error against the fix (m); `None` for the first origin.
    pub dr_error_m: Option<f64>,
    /// Distance travelled since the previous surfacing (m).
    pub distance_m: f64,
    /// DR error as a percentage of the distance travelled.
    pub dr_error_pct: Option<f64>,
}

/// One calibration event.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CalibrationPoint {
    pub time_us: u64,
    pub k: f64,
    pub beta_deg: f64,
    pub k_sigma: f64,
    pub beta_sigma_deg: f64,
    pub baselines: u32,
    pub adopted: bool,
    pub reason: String,
}

/// One dive of the log (from the last good fix before it to the first good
/// fix after it) and what the smoother made of it (`dives` in `--json`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DiveSummary {
    /// Host time of the start fix (µs).
    pub start_time_us: u64,
    /// Host time of the end fix; `null` for a dive the log ends in.
    pub end_time_us: Option<u64>,
    pub smoothed: bool,
    /// Why the dive was not smoothed (absent when it was).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub reason: Option<String>,
    /// Real-time dead reckoning's end against the end fix (m); `null` when not smoothed.
    pub closure_m: Option<f64>,
    /// Largest distance of the smoothed track from the real-time one (m).
    pub max_correction_m: Option<f64>,
    /// The smoothed calibration.
    pub k: Option<f64>,
    pub beta_deg: Option<f64>,
    /// Distance travelled over the dive (m).
    pub distance_m: Option<f64>,
    /// The name `reckon run` gives this dive's file (`dive-YYYYMMDDTHHMMSSZ.csv`).
    pub file: String,
}

/// Comparison of the outputs recorded live with the replayed ones.
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct Determinism {
    pub nav_status_recorded: u64,
    pub nav_status_matched: u64,
    pub nav_status_mismatched: u64,
    /// Recorded statuses for which the replay produced no solution at that time.
    pub nav_status_unmatched: u64,
    pub calibration_recorded: u64,
    pub calibration_matched: u64,
    pub calibration_mismatched: u64,
    pub first_mismatch: Option<String>,
}

impl Determinism {
    /// True when something was compared and everything matched.
    pub fn identical(&self) -> bool {
        self.nav_status_mismatched == 0
            && self.nav_status_unmatched == 0
            && self.calibration_mismatched == 0
            && self.calibration_recorded == self.calibration_matched
    }
}

/// A point of the replayed track (decimated to ≥ 1 s spacing for plots/maps).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct TrackPoint {
    pub time_us: u64,
    pub lat_deg: f64,
    pub lon_deg: f64,
    pub depth_m: Option<f64>,
    pub horizontal_sigma_m: f64,
}

/// Everything `reckon replay --json` writes.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct ReplayReport {
    pub log: PathBuf,
    /// All files replayed, in order.
    pub logs: Vec<PathBuf>,
    pub reader: ReadStatsJson,
    pub records: u64,
    pub inputs: InputCounts,
    /// Frames neither fed to the navigator nor compared (other senders, other messages).
    pub other_frames: u64,
    pub time_map: Option<TimeMap>,
    /// reckon's identity `(system, component)` in the log.
    pub reckon_id: Option<(u8, u8)>,
    /// Whether every reckon sample gave the same time offset (a reckon tlog).
    pub time_map_exact: bool,
    /// Largest deviation of a sample's offset from the time map (µs).
    pub time_map_max_deviation_us: u64,
    pub first_time_us: Option<u64>,
    pub last_time_us: Option<u64>,
    pub duration_s: f64,
    /// Distance travelled over the whole log (m).
    pub distance_m: f64,
    pub solutions: u64,
    pub surfacings: Vec<Surfacing>,
    pub calibration: Vec<CalibrationPoint>,
    pub final_calibration: Option<CalibrationState>,
    pub final_solution: Option<NavSolution>,
    pub warnings: u64,
    /// Dead-reckoning resumes after a restart (`RECKON_RESUME` records) replayed.
    pub resumes: u64,
    pub determinism: Determinism,
    /// Messages the replay's `[outputs]` would have injected, by name.
    pub outputs: std::collections::BTreeMap<String, u64>,
    /// Messages reckon injected in the live run (other frames from reckon), by name.
    pub recorded_outputs: std::collections::BTreeMap<String, u64>,
    /// Displacement baselines the navigator formed (surface legs, dives).
    pub baselines_formed: u64,
    /// Every dive, in order, with its smoothing (only with
    /// [`ReplayOptions::smooth_dives`](super::ReplayOptions::smooth_dives); empty otherwise).
    pub dives: Vec<DiveSummary>,
    /// The smoothed dives (those of `dives` with `smoothed: true`, in order).
    #[serde(skip)]
    pub smoothed_dives: Vec<SmoothedDive>,
    #[serde(skip)]
    pub track: Vec<TrackPoint>,
    /// Every baseline of the log, for `reckon calibrate`'s batch identification.
    #[serde(skip)]
    pub baselines: Vec<crate::nav::calib::Baseline>,
}

/// [`ReadStats`] in the report.
pub type ReadStatsJson = ReadStats;
