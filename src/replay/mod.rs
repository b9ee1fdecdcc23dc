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

pub mod output;

use crate::app::bridge::{Action, Bridge, BridgeConfig};
use crate::link::dialect::{self, reckon, AnyMessage};
use crate::link::framing;
use crate::link::protocol::{LinkProtocol, ProtocolConfig};
use crate::link::task::accept_frame;
use crate::nav::smoother::{smooth_dive, DiveRecord, SmoothedDive, SmootherConfig};
use crate::nav::{CalibrationState, NavConfig, NavEvent, NavSolution, Navigator};
use crate::record::{ReadStats, RecordRef, TlogReader};
use crate::sample::UtcSample;
use crate::sensors::Decoded;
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
    /// [`ReplayOptions::smooth_dives`]; empty otherwise).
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

    /// Process one record.
    pub fn push_record(&mut self, rec: &RecordRef) {
        self.report.records += 1;
        let h = rec.header;
        let Some(msg) = framing::decode(&h, rec.frame) else {
            self.report.other_frames += 1;
            return;
        };
        let t = self.time_map.host_us(rec.time_unix_us);
        if !self.utc_seeded {
            // As the live bridge: host UTC until SYSTEM_TIME arrives.
            self.utc_seeded = true;
            self.bridge.seed_utc(UtcSample {
                time_us: t,
                unix_time_us: rec.time_unix_us,
            });
        }
        self.tick_outputs(t);
        let inputs_before = self.bridge.stats.inputs.total();
        let ours =
            h.comp_id == self.reckon.1 && (self.reckon_any_system || h.sys_id == self.reckon.0);
        if ours {
            self.push_ours(rec.time_unix_us, &msg);
        } else if dialect::is_reckon_id(h.msg_id) {
            self.report.other_frames += 1;
        } else {
            self.route_autopilot_frame(t, rec, &msg);
            if self.bridge.stats.inputs.total() == inputs_before {
                self.report.other_frames += 1;
            }
        }
        if self.bridge.stats.inputs.total() > inputs_before {
            self.report.first_time_us.get_or_insert(t);
            self.report.last_time_us = Some(self.report.last_time_us.map_or(t, |l| l.max(t)));
        }
        self.digest_bridge(t);
    }

    /// The outputs' own clock, simulated: every output deadline up to host
    /// time `t` (the next record's) is ticked at its own time, as the live
    /// run loop does, at the `[outputs]` rates — from the first record on,
    /// restarting when the host clock goes back (a log of a later run).
    /// The messages are counted and shown to the output hook with their
    /// tick time. Navigation does not depend on these ticks.
    fn tick_outputs(&mut self, t: u64) {
        match self.last_tick_us {
            // A new host time base (more than 1 s back; records may be a
            // little out of order): the schedule restarts at `t`.
            Some(prev) if t.saturating_add(1_000_000) < prev => {
                self.bridge.on_output_tick(t, &mut self.actions);
                self.drain_tick(t);
                self.last_tick_us = Some(t);
            }
            Some(_) => {}
            None => self.last_tick_us = Some(t),
        }
        while let Some(due) = self.bridge.next_output_due_us() {
            if due > t {
                break;
            }
            let at = due.max(self.last_tick_us.unwrap_or(t));
            self.bridge.on_output_tick(at, &mut self.actions);
            self.drain_tick(at);
            self.last_tick_us = Some(at);
        }
    }

    fn drain_tick(&mut self, at: u64) {
        for a in self.actions.drain(..) {
            if let Action::Send(m) = a {
                count(&mut self.report.outputs, crate::link::protocol::name(&m));
                if let Some(h) = self.output_hook.as_mut() {
                    h(at, &m);
                }
            }
        }
    }

    /// Give the bridge the link events the live link task made of this
    /// autopilot frame, the frame by reference (it is large).
    fn route_autopilot_frame(&mut self, t: u64, rec: &RecordRef, msg: &AnyMessage) {
        let h = rec.header;
        let accepted = match self.fixed_autopilot {
            Some(id) => id == (h.sys_id, h.comp_id),
            None => {
                let (bridge, actions) = (&mut self.bridge, &mut self.actions);
                let accepted = accept_frame(&mut self.protocol, t, &h.mav_header(), msg, |ev| {
                    bridge.on_link(ev, actions)
                });
                // The live link task sends its TIMESYNC replies at once; the
                // replay has no one to send them to (and must not keep them).
                self.protocol.take_replies();
                accepted
            }
        };
        if accepted {
            self.bridge.on_autopilot_frame(t, msg, &mut self.actions);
        }
    }

    /// One of reckon's own frames: a sample, a record to compare, or an output.
    fn push_ours(&mut self, time_unix_us: u64, msg: &AnyMessage) {
        use reckon::MavMessage as R;
        match msg {
            AnyMessage::Reckon(R::RECKON_DVL_RAW(m)) => {
                self.check_offset(time_unix_us, m.time_usec);
                self.bridge
                    .on_sensor(Decoded::Dvl(m.into()), &mut self.actions);
            }
            AnyMessage::Reckon(R::RECKON_HEADING_RAW(m)) => {
                self.check_offset(time_unix_us, m.time_usec);
                self.bridge
                    .on_sensor(Decoded::Heading(m.into()), &mut self.actions);
            }
            AnyMessage::Reckon(R::RECKON_NAV_STATUS(n)) => self.compare_status(n),
            // The calibration the live run restored from its state file:
            // installed as it did (the first record, logged at its start;
            // the copy it announced later changes nothing).
            AnyMessage::Reckon(R::RECKON_CALIBRATION(c))
                if c.adopted == dialect::CALIBRATION_RESTORED =>
            {
                if !self.restored_calibration {
                    self.restored_calibration = true;
                    self.bridge.restore_calibration(CalibrationState {
                        k: f64::from(c.k),
                        beta_deg: f64::from(c.beta),
                        k_sigma: f64::from(c.k_sigma),
                        beta_sigma_deg: f64::from(c.beta_sigma),
                        baselines: c.baselines,
                    });
                }
            }
            AnyMessage::Reckon(R::RECKON_CALIBRATION(c)) => self.compare_calibration(c),
            // The live run resumed dead reckoning after a restart: so does
            // the replay, with the recorded values.
            AnyMessage::Reckon(R::RECKON_RESUME(m)) => {
                self.report.resumes += 1;
                self.bridge.resume(&dialect::Resume::from(m));
            }
            // Other frames of reckon's: what it injected (not inputs).
            other => {
                self.report.other_frames += 1;
                count(
                    &mut self.report.recorded_outputs,
                    crate::link::protocol::name(other),
                );
            }
        }
    }

    fn check_offset(&mut self, time_unix_us: u64, time_us: u64) {
        let off = time_unix_us as i64 - time_us as i64;
        let dev = off.abs_diff(self.time_map.unix_offset_us);
        if dev != 0 {
            self.report.time_map_exact = false;
            self.report.time_map_max_deviation_us = self.report.time_map_max_deviation_us.max(dev);
        }
    }

    /// What the bridge did with the record: events into the report, the
    /// messages it would send counted (and shown to the output hook).
    fn digest_bridge(&mut self, t: u64) {
        // The bridge's kept events, taken by swapping buffers (no copy).
        let mut events = std::mem::take(&mut self.events);
        self.bridge.swap_events(&mut events);
        for e in &events {
            self.digest(e);
            if let Some(h) = self.hook.as_mut() {
                h(e);
            }
        }
        events.clear();
        self.events = events;
        if self.smoother.is_some() {
            for rec in self.bridge.take_dives() {
                self.smooth(&rec);
            }
        }
        if let Some(b) = self.bridge.navigator().baselines().last() {
            if self.report.baselines.last() != Some(b) {
                self.report.baselines.push(*b);
                self.report.baselines_formed += 1;
            }
        }
        // By reference: a message is large, and only counted and shown.
        for a in &self.actions {
            if let Action::Send(m) = a {
                count(&mut self.report.outputs, crate::link::protocol::name(m));
                if let Some(h) = self.output_hook.as_mut() {
                    h(t, m);
                }
            }
        }
        self.actions.clear();
    }

    /// Smooth one dive as `reckon run` does, into the report.
    fn smooth(&mut self, rec: &DiveRecord) {
        let Some(cfg) = &self.smoother else {
            return;
        };
        let file =
            crate::record::time::dive_file_name(self.time_map.unix_us(rec.start_fix.time_us));
        let mut summary = DiveSummary {
            start_time_us: rec.start_fix.time_us,
            end_time_us: rec.end_fix.map(|f| f.time_us),
            smoothed: false,
            reason: None,
            closure_m: None,
            max_correction_m: None,
            k: None,
            beta_deg: None,
            distance_m: None,
            file,
        };
        match smooth_dive(rec, cfg) {
            Ok(d) => {
                summary.smoothed = true;
                summary.closure_m = Some(d.closure_m);
                summary.max_correction_m = Some(d.max_correction_m);
                summary.k = Some(d.k);
                summary.beta_deg = Some(d.beta_deg);
                summary.distance_m = Some(d.distance_m);
                self.report.smoothed_dives.push(d);
            }
            Err(r) => summary.reason = Some(r.to_string()),
        }
        self.report.dives.push(summary);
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
                    .push_back(dialect::calibration_data(*time_us, estimate, *adopted));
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

    fn compare_status(&mut self, n: &reckon::RECKON_NAV_STATUS_DATA) {
        let d = &mut self.report.determinism;
        d.nav_status_recorded += 1;
        match self.recent.iter().rev().find(|s| s.time_us == n.time_usec) {
            Some(s) => {
                let mine = reckon::RECKON_NAV_STATUS_DATA::from(s);
                if mine == *n {
                    d.nav_status_matched += 1;
                } else {
                    d.nav_status_mismatched += 1;
                    self.mismatch(format!(
                        "RECKON_NAV_STATUS at {}: recorded {n:?}, replayed {mine:?}",
                        n.time_usec
                    ));
                }
            }
            None => {
                d.nav_status_unmatched += 1;
                self.mismatch(format!(
                    "RECKON_NAV_STATUS at {}: no replayed solution at that time",
                    n.time_usec
                ));
            }
        }
    }

    fn compare_calibration(&mut self, c: &reckon::RECKON_CALIBRATION_DATA) {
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
            .find(|m| m.time_usec == c.time_usec)
            .cloned();
        self.report.determinism.calibration_mismatched += 1;
        self.mismatch(format!(
            "RECKON_CALIBRATION at {}: recorded {c:?}, replayed {other:?}",
            c.time_usec
        ));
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
