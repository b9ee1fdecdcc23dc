//! `reckon replay`: re-run the navigator over a tlog, offline and far
//! faster than real time, with the recorded configuration or another one.
//!
//! The replay reads reckon's own messages (`RECKON_DVL_RAW`,
//! `RECKON_HEADING_RAW`: the samples exactly as the live navigator saw
//! them) and the autopilot's frames (GPS, depth, time), maps the tlog's Unix
//! timestamps back to reckon's host clock with a [`TimeMap`], feeds a fresh
//! [`Navigator`] in record order and collects a [`ReplayReport`]. Recorded
//! outputs (`RECKON_NAV_STATUS`, `RECKON_CALIBRATION`) are compared with the
//! replayed ones: in a reckon tlog replayed with the live configuration they
//! must all match ([`Determinism`]).

pub mod autopilot;
pub mod output;

use crate::link::config::AttitudeHeading;
use crate::nav::{CalibrationState, NavConfig, NavEvent, NavSolution, Navigator};
use crate::record::navlog::nav_status_of;
use crate::record::reckon_msgs::{
    CalibrationMsg, ReckonMsg, RECKON_DVL_RAW_ID, RECKON_HEADING_RAW_ID, RECKON_NAV_STATUS_ID,
};
use crate::record::{ReadStats, RecordRef, TlogReader};
use crate::sample::Input;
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
        let id = rec.header.msg_id;
        if id == RECKON_DVL_RAW_ID || id == RECKON_HEADING_RAW_ID {
            if let Some(t) = sample_time(&rec) {
                return Ok(LogScan {
                    time_map: TimeMap {
                        unix_offset_us: rec.time_unix_us as i64 - t as i64,
                    },
                    reckon: (rec.header.sys_id, rec.header.comp_id),
                });
            }
        }
    }
    Err(ReplayError::NoReckonSamples(path.to_path_buf()))
}

fn sample_time(rec: &RecordRef) -> Option<u64> {
    match ReckonMsg::decode(rec.header.msg_id, rec.payload())? {
        ReckonMsg::DvlRaw(s) => Some(s.time_us),
        ReckonMsg::HeadingRaw(s) => Some(s.time_us),
        _ => None,
    }
}

/// Counts of samples fed to the navigator.
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct InputCounts {
    pub dvl: u64,
    pub heading: u64,
    pub gps: u64,
    pub depth: u64,
    pub utc: u64,
}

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
    pub determinism: Determinism,
    /// Messages the replay's `[outputs]` would have injected, by name.
    pub outputs: std::collections::BTreeMap<String, u64>,
    /// Messages reckon injected in the live run (other frames from reckon), by name.
    pub recorded_outputs: std::collections::BTreeMap<String, u64>,
    /// Displacement baselines the navigator formed (surface legs, dives).
    pub baselines_formed: u64,
    #[serde(skip)]
    pub track: Vec<TrackPoint>,
    /// Every baseline of the log, for `reckon calibrate`'s batch identification.
    #[serde(skip)]
    pub baselines: Vec<crate::nav::calib::Baseline>,
}

/// [`ReadStats`] in the report.
pub type ReadStatsJson = ReadStats;

/// Observer of every event (for a full-rate CSV track, tests, …).
pub type EventHook<'a> = Box<dyn FnMut(&NavEvent) + 'a>;

/// Observer of every message the replay's outputs would inject, with its host time.
pub type OutputHook<'a> = Box<dyn FnMut(u64, &crate::link::dialect::AnyMessage) + 'a>;

/// The replay engine: feed it records in order.
pub struct Replayer<'a> {
    nav: Navigator,
    time_map: TimeMap,
    reckon: (u8, u8),
    /// Match reckon's frames on the component id only (its system id is the
    /// vehicle's, learned live, so it may change during a log).
    reckon_any_system: bool,
    autopilot: autopilot::AutopilotDecoder,
    attitude_heading: crate::link::config::AttitudeHeading,
    last_serial_heading_us: Option<u64>,
    outputs: Option<crate::link::outbound::Outputs>,
    utc: crate::link::gps_time::UtcClock,
    output_hook: Option<OutputHook<'a>>,
    report: ReplayReport,
    recent: VecDeque<NavSolution>,
    recent_cal: VecDeque<CalibrationMsg>,
    distance_before_reset_m: f64,
    last_track_us: Option<u64>,
    hook: Option<EventHook<'a>>,
}

const RECENT: usize = 512;
/// Same as the live bridge's: a serial heading younger than this suppresses
/// the ATTITUDE fallback.
const SERIAL_HEADING_FRESH_US: u64 = 1_000_000;

impl<'a> Replayer<'a> {
    pub fn new(opts: &ReplayOptions, scan: LogScan) -> Result<Self, ReplayError> {
        let nav =
            Navigator::new(opts.nav.clone()).map_err(|e| ReplayError::Config(e.to_string()))?;
        let reckon = opts.reckon.unwrap_or(scan.reckon);
        let autopilot =
            autopilot::AutopilotDecoder::new(opts.mavlink.clone(), reckon, opts.autopilot);
        Ok(Replayer {
            nav,
            time_map: scan.time_map,
            reckon,
            reckon_any_system: opts.reckon.is_none(),
            autopilot,
            attitude_heading: opts.mavlink.attitude_heading,
            last_serial_heading_us: None,
            outputs: opts
                .outputs
                .any_enabled()
                .then(|| crate::link::outbound::Outputs::new(opts.outputs.clone())),
            utc: Default::default(),
            output_hook: None,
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
        })
    }

    /// Call `hook` for every message the outputs would inject.
    pub fn on_output(&mut self, hook: OutputHook<'a>) {
        self.output_hook = Some(hook);
    }

    /// Call `hook` for every navigator event.
    pub fn on_event(&mut self, hook: EventHook<'a>) {
        self.hook = Some(hook);
    }

    pub fn navigator(&self) -> &Navigator {
        &self.nav
    }

    /// Process one record.
    pub fn push_record(&mut self, rec: &RecordRef) {
        self.report.records += 1;
        let h = rec.header;
        let ours =
            h.comp_id == self.reckon.1 && (self.reckon_any_system || h.sys_id == self.reckon.0);
        if ours {
            if let Some(m) = ReckonMsg::decode(h.msg_id, rec.payload()) {
                match m {
                    ReckonMsg::DvlRaw(s) => {
                        self.check_offset(rec.time_unix_us, s.time_us);
                        self.report.inputs.dvl += 1;
                        self.feed(&Input::Dvl(s));
                    }
                    ReckonMsg::HeadingRaw(s) => {
                        self.check_offset(rec.time_unix_us, s.time_us);
                        // As the live bridge: the serial heading is not used
                        // when ATTITUDE is the heading source.
                        self.last_serial_heading_us = Some(s.time_us);
                        if self.attitude_heading != AttitudeHeading::Always {
                            self.report.inputs.heading += 1;
                            self.feed(&Input::Heading(s));
                        }
                    }
                    ReckonMsg::NavStatus(n) => self.compare_status(&n),
                    ReckonMsg::Calibration(c) => self.compare_calibration(&c),
                }
                return;
            }
            // Other frames of reckon's: what it injected (not inputs).
            self.report.other_frames += 1;
            {
                use mavlink::Message;
                let name = crate::link::dialect::AnyMessage::default_message_from_id(h.msg_id)
                    .map(|m| m.message_name().to_string())
                    .unwrap_or_else(|| format!("UNKNOWN_{}", h.msg_id));
                *self.report.recorded_outputs.entry(name).or_insert(0) += 1;
            }
            return;
        }
        if !matches!(h.msg_id, RECKON_DVL_RAW_ID..=RECKON_NAV_STATUS_ID) {
            let t = self.time_map.host_us(rec.time_unix_us);
            let (mut inputs, news) = self.autopilot.decode_all(t, &h, rec.payload());
            if let Some(o) = self.outputs.as_mut() {
                for n in news {
                    match n {
                        autopilot::AutopilotNews::EkfOrigin(origin) => o.on_ekf_origin(origin),
                        autopilot::AutopilotNews::Rebooted => o.on_reboot(),
                    }
                }
            }
            // ATTITUDE as heading, by the live bridge's rule.
            if let Some(att) = inputs.iter().position(|i| matches!(i, Input::Heading(_))) {
                let Input::Heading(hd) = inputs[att] else {
                    unreachable!()
                };
                let use_it = match self.attitude_heading {
                    AttitudeHeading::Off => false,
                    AttitudeHeading::Always => true,
                    AttitudeHeading::Fallback => self
                        .last_serial_heading_us
                        .is_none_or(|l| hd.time_us.saturating_sub(l) > SERIAL_HEADING_FRESH_US),
                };
                if use_it {
                    self.report.inputs.heading += 1;
                } else {
                    inputs.remove(att);
                }
            }
            if inputs.is_empty() {
                self.report.other_frames += 1;
            }
            for i in inputs {
                match i {
                    Input::Gps(_) => self.report.inputs.gps += 1,
                    Input::Depth(_) => self.report.inputs.depth += 1,
                    Input::Utc(_) => self.report.inputs.utc += 1,
                    _ => {}
                }
                self.feed(&i);
            }
            return;
        }
        self.report.other_frames += 1;
    }

    fn check_offset(&mut self, time_unix_us: u64, time_us: u64) {
        let off = time_unix_us as i64 - time_us as i64;
        let dev = off.abs_diff(self.time_map.unix_offset_us);
        if dev != 0 {
            self.report.time_map_exact = false;
            self.report.time_map_max_deviation_us = self.report.time_map_max_deviation_us.max(dev);
        }
    }

    /// Feed one sample to the navigator and digest its events.
    pub fn feed(&mut self, input: &Input) {
        let t = input.time_us();
        if self.report.first_time_us.is_none() {
            // As the live bridge: host UTC until SYSTEM_TIME arrives.
            self.utc.update(crate::sample::UtcSample {
                time_us: t,
                unix_time_us: self.time_map.unix_us(t),
            });
        }
        if let Input::Utc(u) = input {
            self.utc.update(*u);
        }
        self.report.first_time_us.get_or_insert(t);
        self.report.last_time_us = Some(self.report.last_time_us.map_or(t, |l| l.max(t)));
        let events = self.nav.push(input);
        if let Some(b) = self.nav.baselines().last() {
            if self.report.baselines.last() != Some(b) {
                self.report.baselines.push(*b);
                self.report.baselines_formed += 1;
            }
        }
        for e in &events {
            self.digest(e);
            if let Some(h) = self.hook.as_mut() {
                h(e);
            }
        }
    }

    fn digest(&mut self, e: &NavEvent) {
        match e {
            NavEvent::Solution(s) => {
                self.report.solutions += 1;
                if self.recent.len() == RECENT {
                    self.recent.pop_front();
                }
                self.recent.push_back(*s);
                if self
                    .last_track_us
                    .is_none_or(|l| s.time_us >= l + 1_000_000)
                {
                    self.last_track_us = Some(s.time_us);
                    self.report.track.push(TrackPoint {
                        time_us: s.time_us,
                        lat_deg: s.lat_deg,
                        lon_deg: s.lon_deg,
                        depth_m: s.depth_m,
                        horizontal_sigma_m: s.horizontal_sigma_m,
                    });
                }
                self.report.final_solution = Some(*s);
                if let Some(o) = self.outputs.as_mut() {
                    let ctx = crate::link::outbound::AutopilotContext {
                        vehicle_system_id: self.autopilot.vehicle_system_id(),
                        unix_time_us: self.utc.unix_us_at(s.time_us),
                    };
                    for m in o.on_solution(s, &ctx) {
                        *self
                            .report
                            .outputs
                            .entry(crate::link::protocol::name(&m).to_string())
                            .or_insert(0) += 1;
                        if let Some(h) = self.output_hook.as_mut() {
                            h(s.time_us, &m);
                        }
                    }
                }
            }
            NavEvent::OriginReset {
                time_us,
                lat_deg,
                lon_deg,
                reset_counter,
                dr_error_m,
                distance_m,
            } => {
                self.distance_before_reset_m += distance_m;
                let pct = dr_error_m
                    .filter(|_| *distance_m > 0.0)
                    .map(|e| 100.0 * e / distance_m);
                self.report.surfacings.push(Surfacing {
                    time_us: *time_us,
                    time_unix_us: self.time_map.unix_us(*time_us),
                    lat_deg: *lat_deg,
                    lon_deg: *lon_deg,
                    reset_counter: *reset_counter,
                    dr_error_m: *dr_error_m,
                    distance_m: *distance_m,
                    dr_error_pct: pct,
                });
                // Break the track at a reset so maps show the jump.
                self.last_track_us = None;
            }
            NavEvent::Calibration {
                time_us,
                estimate,
                adopted,
                reason,
            } => {
                self.recent_cal
                    .push_back(CalibrationMsg::new(*time_us, estimate, *adopted));
                self.report.calibration.push(CalibrationPoint {
                    time_us: *time_us,
                    k: estimate.k,
                    beta_deg: estimate.beta_deg,
                    k_sigma: estimate.k_sigma,
                    beta_sigma_deg: estimate.beta_sigma_deg,
                    baselines: estimate.baselines,
                    adopted: *adopted,
                    reason: reason.clone(),
                });
            }
            NavEvent::Warning { .. } => self.report.warnings += 1,
            NavEvent::SurfaceState { .. } => {}
        }
    }

    fn mismatch(&mut self, what: String) {
        if self.report.determinism.first_mismatch.is_none() {
            self.report.determinism.first_mismatch = Some(what);
        }
    }

    fn compare_status(&mut self, n: &crate::record::reckon_msgs::NavStatusMsg) {
        let d = &mut self.report.determinism;
        d.nav_status_recorded += 1;
        match self.recent.iter().rev().find(|s| s.time_us == n.time_us) {
            Some(s) => {
                let mine = nav_status_of(s);
                if mine == *n {
                    d.nav_status_matched += 1;
                } else {
                    d.nav_status_mismatched += 1;
                    self.mismatch(format!(
                        "RECKON_NAV_STATUS at {}: recorded {n:?}, replayed {mine:?}",
                        n.time_us
                    ));
                }
            }
            None => {
                d.nav_status_unmatched += 1;
                self.mismatch(format!(
                    "RECKON_NAV_STATUS at {}: no replayed solution at that time",
                    n.time_us
                ));
            }
        }
    }

    fn compare_calibration(&mut self, c: &CalibrationMsg) {
        self.report.determinism.calibration_recorded += 1;
        // Matched by content among the recent replayed events (the live run
        // may record one event more than once: sent and watched).
        if self.recent_cal.iter().rev().any(|m| m == c) {
            self.report.determinism.calibration_matched += 1;
            return;
        }
        let other = self
            .recent_cal
            .iter()
            .rev()
            .find(|m| m.time_us == c.time_us)
            .copied();
        self.report.determinism.calibration_mismatched += 1;
        self.mismatch(format!(
            "RECKON_CALIBRATION at {}: recorded {c:?}, replayed {other:?}",
            c.time_us
        ));
    }

    /// Close the replay.
    pub fn finish(mut self, reader: ReadStats) -> ReplayReport {
        let r = &mut self.report;
        r.reader = reader;
        r.duration_s = match (r.first_time_us, r.last_time_us) {
            (Some(a), Some(b)) => (b - a) as f64 * 1e-6,
            _ => 0.0,
        };
        r.distance_m = self.distance_before_reset_m
            + r.final_solution.map_or(0.0, |s| s.distance_since_reset_m);
        r.final_calibration = Some(self.nav.calibration());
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
/// (other tables are ignored here); missing tables give the defaults.
pub fn load_config(path: &Path) -> anyhow::Result<(NavConfig, crate::link::config::MavlinkConfig)> {
    use anyhow::Context;
    let text =
        std::fs::read_to_string(path).with_context(|| format!("cannot read {}", path.display()))?;
    let value: toml::Table =
        toml::from_str(&text).with_context(|| format!("{}: invalid TOML", path.display()))?;
    let nav = match value.get("nav") {
        Some(v) => v
            .clone()
            .try_into()
            .with_context(|| format!("{}: invalid [nav] table", path.display()))?,
        None => NavConfig::default(),
    };
    let mavlink = match value.get("mavlink") {
        Some(v) => v
            .clone()
            .try_into()
            .with_context(|| format!("{}: invalid [mavlink] table", path.display()))?,
        None => Default::default(),
    };
    Ok((nav, mavlink))
}

/// The `[outputs]` table of a reckon TOML configuration (defaults if absent).
pub fn load_outputs_config(path: &Path) -> anyhow::Result<crate::link::config::OutputsConfig> {
    use anyhow::Context;
    let text =
        std::fs::read_to_string(path).with_context(|| format!("cannot read {}", path.display()))?;
    let value: toml::Table =
        toml::from_str(&text).with_context(|| format!("{}: invalid TOML", path.display()))?;
    match value.get("outputs") {
        Some(v) => v
            .clone()
            .try_into()
            .with_context(|| format!("{}: invalid [outputs] table", path.display())),
        None => Ok(Default::default()),
    }
}
