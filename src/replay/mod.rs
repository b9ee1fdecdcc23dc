//! `reckon replay`: re-run the navigator over a tlog, offline and far
//! faster than real time, with the recorded configuration or another one.
//!
//! The replay reads reckon's own messages (`RECKON_DVL_RAW`,
//! `RECKON_HEADING_RAW`: the samples exactly as the live navigator saw
//! them) and the autopilot's frames (GPS, depth, time), maps the tlog's Unix
//! timestamps back to reckon's host clock with a [`TimeMap`], and drives the
//! live run's own [`Bridge`] in record order: autopilot frames become link
//! events by the link task's rule (`link::task::accept_frame`), samples
//! become sensor items, and the bridge applies every rule the live run
//! applies (the replay keeps none of its own). Recorded outputs
//! (`RECKON_NAV_STATUS`, `RECKON_CALIBRATION`) are compared with the
//! replayed ones: in a reckon tlog replayed with the live configuration they
//! must all match ([`Determinism`]).

mod check;
mod digest;
mod dispatch;
pub mod output;
mod report;

pub use report::{
    CalibrationPoint, Determinism, DiveSummary, ReadStatsJson, ReplayReport, Surfacing, TrackPoint,
};

use crate::app::bridge::{Action, Bridge, BridgeConfig};
use crate::link::dialect::{self, reckon, AnyMessage};
use crate::link::framing;
use crate::link::protocol::{LinkProtocol, ProtocolConfig};
use crate::nav::smoother::SmootherConfig;
use crate::nav::{NavConfig, NavEvent, NavSolution, Navigator};
use crate::record::{ReadStats, RecordRef, TlogReader};
use serde::{Deserialize, Serialize};
use std::collections::VecDeque;
use std::io;
use std::path::{Path, PathBuf};

/// Errors of a replay.
#[derive(Debug, thiserror::Error)]
pub enum ReplayError {
    #[error("{0}")]
    Io(#[from] io::Error),
    #[error("{0}: no reckon sample messages (RECKON_DVL_RAW / RECKON_HEADING_RAW) in this log")]
    NoReckonSamples(PathBuf),
    #[error("invalid navigator configuration: {0}")]
    Config(String),
}

/// How the replay is run.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct ReplayOptions {
    /// Navigator configuration (the live one, or another to see what would have happened).
    pub nav: NavConfig,
    /// The `[mavlink]` table (GPS instance, depth source, …) the live run used.
    pub mavlink: crate::link::config::MavlinkConfig,
    /// The `[outputs]` table: what the replay would inject (counted in the
    /// report, written by `--outputs`).
    pub outputs: crate::link::config::OutputsConfig,
    /// Autopilot identity `(system, component)`; default: the vehicle found
    /// from its HEARTBEAT, as the live link does.
    pub autopilot: Option<(u8, u8)>,
    /// reckon's identity; default: the sender of the first reckon sample message.
    pub reckon: Option<(u8, u8)>,
    /// Cut the log into dives and smooth each ([`ReplayReport::dives`],
    /// `--smoothed-track`); off by default so a plain replay stays as fast.
    #[serde(default)]
    pub smooth_dives: bool,
}

/// Mapping from the tlog's Unix timestamps to reckon's host clock:
/// `time_us = time_unix_us − unix_offset_us`.
///
/// The offset is taken from the first reckon sample message
/// (`record time − time_usec`). In a tlog written by reckon every sample
/// gives the same offset (`exact`); in a tlog written by another program
/// (MAVProxy, a GCS) it differs by the transport delay and the autopilot
/// samples' host times are approximate.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct TimeMap {
    pub unix_offset_us: i64,
}

impl TimeMap {
    pub fn host_us(&self, time_unix_us: u64) -> u64 {
        (time_unix_us as i64)
            .saturating_sub(self.unix_offset_us)
            .max(0) as u64
    }
    pub fn unix_us(&self, time_us: u64) -> u64 {
        (time_us as i64).saturating_add(self.unix_offset_us).max(0) as u64
    }
}

/// What a first look at a log tells: the time map and reckon's identity.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct LogScan {
    pub time_map: TimeMap,
    pub reckon: (u8, u8),
}

/// Read up to the first reckon sample message.
pub fn scan(path: &Path) -> Result<LogScan, ReplayError> {
    let mut r = TlogReader::open(path)?;
    while let Some(rec) = r.next_record()? {
        if let Some(t) = sample_time(&rec) {
            return Ok(LogScan {
                time_map: TimeMap {
                    unix_offset_us: rec.time_unix_us as i64 - t as i64,
                },
                reckon: (rec.header.sys_id, rec.header.comp_id),
            });
        }
    }
    Err(ReplayError::NoReckonSamples(path.to_path_buf()))
}

/// The time of a reckon sample message (`RECKON_DVL_RAW` / `RECKON_HEADING_RAW`).
fn sample_time(rec: &RecordRef) -> Option<u64> {
    if !dialect::is_reckon_id(rec.header.msg_id) {
        return None;
    }
    match framing::decode(&rec.header, rec.frame)? {
        AnyMessage::Reckon(reckon::MavMessage::RECKON_DVL_RAW(m)) => Some(m.time_usec),
        AnyMessage::Reckon(reckon::MavMessage::RECKON_HEADING_RAW(m)) => Some(m.time_usec),
        _ => None,
    }
}

/// Counts of samples fed to the navigator.
pub use crate::app::bridge::InputCounts;

/// Observer of every event (for a full-rate CSV track, tests, …).
pub type EventHook<'a> = Box<dyn FnMut(&NavEvent) + 'a>;

/// Observer of every message the replay's outputs would inject, with its host time.
pub type OutputHook<'a> = Box<dyn FnMut(u64, &crate::link::dialect::AnyMessage) + 'a>;

/// The replay engine: feed it records in order.
pub struct Replayer<'a> {
    bridge: Bridge,
    /// The link task's protocol state (vehicle tracking, reboots).
    protocol: LinkProtocol,
    /// Take only this sender as the autopilot (`--autopilot`).
    fixed_autopilot: Option<(u8, u8)>,
    time_map: TimeMap,
    reckon: (u8, u8),
    /// Match reckon's frames on the component id only (its system id is the
    /// vehicle's, learned live, so it may change during a log).
    reckon_any_system: bool,
    utc_seeded: bool,
    /// A restored calibration was installed from the log.
    restored_calibration: bool,
    actions: Vec<Action>,
    /// The bridge's events of one record (reused: no allocation per record).
    events: Vec<NavEvent>,
    output_hook: Option<OutputHook<'a>>,
    /// The last tick of the simulated outputs' clock (host µs).
    last_tick_us: Option<u64>,
    report: ReplayReport,
    recent: VecDeque<NavSolution>,
    recent_cal: VecDeque<reckon::RECKON_CALIBRATION_DATA>,
    distance_before_reset_m: f64,
    last_track_us: Option<u64>,
    hook: Option<EventHook<'a>>,
    /// With [`ReplayOptions::smooth_dives`]: the smoother's settings.
    smoother: Option<SmootherConfig>,
}

const RECENT: usize = 512;

/// One more `name` (allocating the key only the first time).
fn count(map: &mut std::collections::BTreeMap<String, u64>, name: &str) {
    match map.get_mut(name) {
        Some(n) => *n += 1,
        None => {
            map.insert(name.to_string(), 1);
        }
    }
}

impl<'a> Replayer<'a> {
    pub fn new(opts: &ReplayOptions, scan: LogScan) -> Result<Self, ReplayError> {
        let cfg = BridgeConfig {
            nav: opts.nav.clone(),
            mavlink: opts.mavlink.clone(),
            outputs: opts.outputs.clone(),
        };
        let mut bridge = Bridge::new(&cfg, None).map_err(|e| ReplayError::Config(e.to_string()))?;
        bridge.keep_events(true);
        bridge.collect_dives(opts.smooth_dives);
        let reckon = opts.reckon.unwrap_or(scan.reckon);
        let protocol = LinkProtocol::new(ProtocolConfig {
            system_id: opts.mavlink.system_id,
            component_id: reckon.1,
            heartbeat_period_us: 1_000_000,
            stream_interval_us: 200_000,
            // The log holds only the frames the live run took: its first
            // autopilot HEARTBEAT is the one it bound on.
            bind_window_us: 0,
        });
        Ok(Replayer {
            bridge,
            protocol,
            fixed_autopilot: opts.autopilot,
            time_map: scan.time_map,
            reckon,
            reckon_any_system: opts.reckon.is_none(),
            utc_seeded: false,
            restored_calibration: false,
            actions: Vec::new(),
            events: Vec::new(),
            output_hook: None,
            last_tick_us: None,
            report: ReplayReport {
                time_map: Some(scan.time_map),
                reckon_id: Some(reckon),
                time_map_exact: true,
                ..Default::default()
            },
            recent: VecDeque::with_capacity(RECENT),
            recent_cal: VecDeque::new(),
            distance_before_reset_m: 0.0,
            last_track_us: None,
            hook: None,
            smoother: opts
                .smooth_dives
                .then(|| SmootherConfig::from_nav(&opts.nav)),
        })
    }

    /// Call `hook` for every message the bridge would send.
    pub fn on_output(&mut self, hook: OutputHook<'a>) {
        self.output_hook = Some(hook);
    }

    /// Call `hook` for every navigator event.
    pub fn on_event(&mut self, hook: EventHook<'a>) {
        self.hook = Some(hook);
    }

    pub fn navigator(&self) -> &Navigator {
        self.bridge.navigator()
    }

    /// Close the replay.
    pub fn finish(mut self, reader: ReadStats) -> ReplayReport {
        if let Some(rec) = self.bridge.finish_dives() {
            self.smooth(&rec);
        }
        let r = &mut self.report;
        r.reader = reader;
        r.duration_s = match (r.first_time_us, r.last_time_us) {
            (Some(a), Some(b)) => (b - a) as f64 * 1e-6,
            _ => 0.0,
        };
        r.distance_m = self.distance_before_reset_m
            + r.final_solution.map_or(0.0, |s| s.distance_since_reset_m);
        r.final_calibration = Some(self.bridge.navigator().calibration());
        r.inputs = self.bridge.stats.inputs;
        if let Some(s) = r.final_solution {
            if r.track.last().is_none_or(|p| p.time_us != s.time_us) {
                r.track.push(TrackPoint {
                    time_us: s.time_us,
                    lat_deg: s.lat_deg,
                    lon_deg: s.lon_deg,
                    depth_m: s.depth_m,
                    horizontal_sigma_m: s.horizontal_sigma_m,
                });
            }
        }
        self.report
    }
}

/// Replay a whole file. `progress` is called with (bytes read, file length)
/// every few thousand records.
pub fn replay_file<'a>(
    path: &Path,
    opts: &ReplayOptions,
    hook: Option<EventHook<'a>>,
    progress: impl FnMut(u64, u64),
) -> Result<ReplayReport, ReplayError> {
    replay_file_with_outputs(path, opts, hook, None, progress)
}

/// [`replay_file`], also observing the messages the outputs would inject.
pub fn replay_file_with_outputs<'a>(
    path: &Path,
    opts: &ReplayOptions,
    hook: Option<EventHook<'a>>,
    output_hook: Option<OutputHook<'a>>,
    progress: impl FnMut(u64, u64),
) -> Result<ReplayReport, ReplayError> {
    replay_files(&[path.to_path_buf()], opts, hook, output_hook, progress)
}

/// Replay the files of one run in the order given (e.g. the rotated
/// `reckon-*.tlog` of a directory, sorted by name) as one stream through one
/// navigator. Each file's time map is taken from its own first reckon sample.
pub fn replay_files<'a>(
    paths: &[PathBuf],
    opts: &ReplayOptions,
    hook: Option<EventHook<'a>>,
    output_hook: Option<OutputHook<'a>>,
    mut progress: impl FnMut(u64, u64),
) -> Result<ReplayReport, ReplayError> {
    let mut total = 0u64;
    for p in paths {
        total += std::fs::metadata(p)
            .map_err(|e| {
                io::Error::new(e.kind(), format!("cannot open tlog {}: {e}", p.display()))
            })?
            .len();
    }
    let mut first_scan = None;
    for p in paths {
        match scan(p) {
            Ok(s) => {
                first_scan = Some(s);
                break;
            }
            Err(ReplayError::NoReckonSamples(_)) => continue,
            Err(e) => return Err(e),
        }
    }
    let Some(first_scan) = first_scan else {
        return Err(ReplayError::NoReckonSamples(
            paths.first().cloned().unwrap_or_default(),
        ));
    };
    let mut rp = Replayer::new(opts, first_scan)?;
    if let Some(h) = hook {
        rp.on_event(h);
    }
    if let Some(h) = output_hook {
        rp.on_output(h);
    }
    let mut stats = ReadStats::default();
    let mut done = 0u64;
    let mut n = 0u64;
    for (k, p) in paths.iter().enumerate() {
        if k > 0 {
            if let Ok(s) = scan(p) {
                rp.time_map = s.time_map;
            }
        }
        let mut reader = TlogReader::open(p)?;
        while let Some(rec) = reader.next_record()? {
            rp.push_record(&rec);
            n += 1;
            if n.is_multiple_of(4096) {
                progress(done + reader.bytes_read(), total);
            }
        }
        done += reader.bytes_read();
        let st = reader.stats();
        stats.records += st.records;
        stats.unverified += st.unverified;
        stats.corrupt += st.corrupt;
        stats.garbage_bytes += st.garbage_bytes;
        stats.resyncs += st.resyncs;
        if st.truncated_tail_bytes.is_some() {
            stats.truncated_tail_bytes = st.truncated_tail_bytes;
        }
    }
    progress(total, total);
    let mut report = rp.finish(stats);
    report.log = paths[0].clone();
    report.logs = paths.to_vec();
    Ok(report)
}

/// The reckon tlogs of a directory, oldest first; a file stays itself.
pub fn expand_logs(paths: &[PathBuf]) -> io::Result<Vec<PathBuf>> {
    let mut out = Vec::new();
    for p in paths {
        if p.is_dir() {
            let before = out.len();
            for (f, _) in crate::record::writer::list_logs(p)? {
                if f.extension()
                    .is_some_and(|x| x == crate::record::writer::TLOG_EXT)
                {
                    out.push(f);
                }
            }
            if out.len() == before {
                return Err(io::Error::new(
                    io::ErrorKind::NotFound,
                    format!("no reckon-*.tlog in {}", p.display()),
                ));
            }
        } else {
            out.push(p.clone());
        }
    }
    Ok(out)
}

/// Load the `[nav]` and `[mavlink]` tables of a reckon TOML configuration
/// (`app::config::load_bridge_config`: missing tables give the defaults).
pub fn load_config(path: &Path) -> anyhow::Result<(NavConfig, crate::link::config::MavlinkConfig)> {
    let c = crate::app::config::load_bridge_config(path)?;
    Ok((c.nav, c.mavlink))
}

/// The `[outputs]` table of a reckon TOML configuration (defaults if absent).
pub fn load_outputs_config(path: &Path) -> anyhow::Result<crate::link::config::OutputsConfig> {
    Ok(crate::app::config::load_bridge_config(path)?.outputs)
}
