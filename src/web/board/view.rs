//! The board's JSON model: what `/api/status`, `/api/track` and
//! `/api/calibration` serve ([`StatusView`] and its parts).

use crate::nav::CalibrationState;
use serde::Serialize;
use std::collections::BTreeMap;

/// k and β with their 1σ (`/api/status` `calibration`, `/api/calibration` `current`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct CalibrationNow {
    pub k: f64,
    pub beta_deg: f64,
    pub k_sigma: f64,
    pub beta_sigma_deg: f64,
    pub baselines: u32,
}

impl From<CalibrationState> for CalibrationNow {
    fn from(c: CalibrationState) -> Self {
        CalibrationNow {
            k: c.k,
            beta_deg: c.beta_deg,
            k_sigma: c.k_sigma,
            beta_sigma_deg: c.beta_sigma_deg,
            baselines: c.baselines,
        }
    }
}

/// One identification (`/api/calibration` `history`).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct CalibrationEntry {
    pub time_us: u64,
    /// Origin resets before this estimate (the surfacing it belongs to).
    pub surfacing: u32,
    pub k: f64,
    pub beta_deg: f64,
    pub k_sigma: f64,
    pub beta_sigma_deg: f64,
    pub baselines: u32,
    pub adopted: bool,
    pub reason: String,
}

/// One origin reset (`surfacings`).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Surfacing {
    /// 1, 2, … in order of the run.
    pub index: u32,
    pub time_us: u64,
    pub lat_deg: f64,
    pub lon_deg: f64,
    /// The fix in the track's local frame (m).
    pub north_m: f64,
    pub east_m: f64,
    pub reset_counter: u8,
    /// DR position just before the reset against the fix (m); `null` for the first origin.
    pub dr_error_m: Option<f64>,
    /// Distance travelled since the previous reset (m).
    pub distance_m: f64,
}

/// One point of the track (`/api/track` `points`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct TrackPoint {
    pub seq: u64,
    pub time_us: u64,
    /// Local metres from the track's reference (the first DR origin).
    pub north_m: f64,
    pub east_m: f64,
    pub sigma_m: Option<f64>,
    pub state: &'static str,
    pub bottom_lock: bool,
}

/// One announcement of the bridge (`messages`): episodes, not samples.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Message {
    pub time_us: u64,
    pub age_s: f64,
    /// `statustext` (sent to the autopilot), `held_back` (by the rate
    /// limit, or with `[outputs.announce] statustext = false`) or `link`
    /// (the autopilot link: several autopilots, another one heard).
    pub kind: &'static str,
    pub severity: &'static str,
    pub text: String,
    /// How many times in a row it came (1 = once).
    pub count: u32,
}

/// A sensor port (`sensors[]`).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PortStatus {
    pub name: String,
    pub device: String,
    pub protocol: String,
    /// The format being read: what `auto` detection found, or the configured
    /// one once a sample decoded; `null` before.
    pub detected: Option<String>,
    /// `opening`, `open`, `receiving`, `silent`, `disconnected`.
    pub state: &'static str,
    pub samples: u64,
    pub samples_per_s: f64,
    pub rejects: u64,
    pub rejects_by_reason: BTreeMap<&'static str, u64>,
    pub bytes: u64,
    pub opens: u64,
    pub last_sample_age_s: Option<f64>,
    pub last_error: Option<String>,
}

/// The autopilot link (`link`).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct LinkStatus {
    pub connected: bool,
    pub peer: Option<String>,
    pub system_id: Option<u8>,
    pub heartbeat_age_s: Option<f64>,
    /// Autopilot reboots seen.
    pub reboots: u32,
    pub frames: u64,
    /// Messages per second from the autopilot, by name.
    pub rates_hz: BTreeMap<&'static str, f64>,
    pub last_disconnect: Option<String>,
    /// What the link met besides the vehicle's frames: bytes skipped,
    /// candidates and frames rejected, other systems' frames ignored.
    pub counters: crate::link::task::LinkStats,
    /// With `[mavlink] system_id` unset: the autopilots heard in the start
    /// window when there was more than one (reckon then binds to none).
    pub refused_autopilots: Vec<AutopilotId>,
    /// Autopilots heard besides the vehicle: never used.
    pub other_autopilots: Vec<AutopilotId>,
}

/// An autopilot heard on the link (`link.refused_autopilots`, `link.other_autopilots`).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct AutopilotId {
    pub system_id: u8,
    pub component_id: u8,
}

impl From<&crate::link::protocol::Vehicle> for AutopilotId {
    fn from(v: &crate::link::protocol::Vehicle) -> Self {
        AutopilotId {
            system_id: v.system_id,
            component_id: v.component_id,
        }
    }
}

/// The flight recorder (`recorder`); the web side adds the current file.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RecorderStatus {
    pub enabled: bool,
    /// Records dropped because the disk could not keep up.
    pub dropped: u64,
    /// Newest log in the recorder's directory (filled by the web server).
    pub current_file: Option<String>,
    pub bytes: Option<u64>,
}

/// The current position (`position`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Position {
    pub lat_deg: f64,
    pub lon_deg: f64,
    pub north_m: f64,
    pub east_m: f64,
    pub depth_m: Option<f64>,
    pub heading_deg: f64,
    pub speed_m_s: Option<f64>,
}

/// `GET /api/status`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct StatusSnapshot {
    pub version: &'static str,
    pub time_us: u64,
    pub uptime_s: f64,
    /// `unknown`, `submerged`, `surfaced` (no good fix yet), `good_fix`.
    pub state: &'static str,
    pub bottom_lock: Option<bool>,
    /// 1σ per-axis horizontal accuracy being injected (m).
    pub horizontal_sigma_m: Option<f64>,
    pub distance_since_reset_m: Option<f64>,
    pub reset_counter: Option<u8>,
    pub solution_age_s: Option<f64>,
    pub solutions_per_s: f64,
    /// Messages sent to the autopilot per second.
    pub outputs_per_s: f64,
    pub position: Option<Position>,
    pub calibration: CalibrationNow,
    pub surfacings: Vec<Surfacing>,
    pub sensors: Vec<PortStatus>,
    pub link: LinkStatus,
    pub recorder: RecorderStatus,
    /// Newest first.
    pub messages: Vec<Message>,
    /// STATUSTEXT sent, held back by the rate limit, episodes by kind.
    pub announcements: crate::link::outbound::AnnounceCounts,
}

/// `GET /api/calibration`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct CalibrationView {
    pub current: CalibrationNow,
    pub history: Vec<CalibrationEntry>,
}

/// Everything the web task serves, published once a second.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct StatusView {
    pub status: StatusSnapshot,
    pub track: Vec<TrackPoint>,
    pub calibration: CalibrationView,
}
