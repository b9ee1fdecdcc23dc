//! `reckon replay LOG.tlog`: re-run the navigator over a recorded tlog.

use crate::replay::output::{
    write_plots, write_smoothed_track, write_track, CsvTrack, TrackFormat,
};
use crate::replay::{load_config, load_outputs_config, EventHook, OutputHook, ReplayOptions};
use anyhow::Context;
use std::io::IsTerminal;
use std::path::PathBuf;
use std::process::ExitCode;

#[derive(clap::Args, Debug)]
pub struct Args {
    /// The tlog to replay (written by reckon, or by a GCS/MAVProxy with
    /// reckon's messages); several files of one run (rotated) or a directory
    /// of them are replayed in order as one stream.
    #[arg(value_name = "LOG.tlog", required = true)]
    pub tlog: Vec<PathBuf>,
    /// Configuration to replay with (its `[nav]` table); default: the built-in defaults.
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Write the JSON summary here (`-` for stdout).
    #[arg(long)]
    pub json: Option<PathBuf>,
    /// Write the track: `.csv` (every solution), `.geojson` or `.kml`.
    #[arg(long)]
    pub track: Option<PathBuf>,
    /// Write the smoothed track of every dive: `.csv` (the columns of
    /// `reckon run`'s `dive-*.csv` files, all dives in order under one
    /// header), `.geojson` or `.kml` (a line per dive).
    #[arg(long)]
    pub smoothed_track: Option<PathBuf>,
    /// Write `track.svg` and `error.svg` into this directory.
    #[arg(long)]
    pub plot: Option<PathBuf>,
    /// Autopilot identity SYS:COMP (default: the vehicle found from its HEARTBEAT).
    #[arg(long, value_parser = parse_ids)]
    pub autopilot: Option<(u8, u8)>,
    /// reckon's identity SYS:COMP (default: the sender of the first reckon sample).
    #[arg(long, value_parser = parse_ids)]
    pub reckon: Option<(u8, u8)>,
    /// Write what the replay's `[outputs]` (from `--config`) would have
    /// injected into this tlog (reckon's identity, host time mapped to Unix).
    #[arg(long)]
    pub outputs: Option<PathBuf>,
    /// Exit with status 1 if the replay differs from the outputs recorded live.
    #[arg(long)]
    pub check: bool,
}

pub(crate) fn parse_ids(s: &str) -> Result<(u8, u8), String> {
    let (a, b) = s.split_once(':').ok_or("expected SYS:COMP")?;
    Ok((
        a.parse().map_err(|e| format!("{e}"))?,
        b.parse().map_err(|e| format!("{e}"))?,
    ))
}

pub(crate) fn options(
    config: Option<&PathBuf>,
    autopilot: Option<(u8, u8)>,
    reckon: Option<(u8, u8)>,
) -> anyhow::Result<ReplayOptions> {
    let (nav, mavlink) = match config {
        Some(p) => load_config(p)?,
        None => Default::default(),
    };
    let outputs = match config {
        Some(p) => load_outputs_config(p)?,
        None => Default::default(),
    };
    Ok(ReplayOptions {
        nav,
        mavlink,
        outputs,
        autopilot,
        reckon,
        smooth_dives: false,
    })
}

pub(crate) fn progress_bar() -> indicatif::ProgressBar {
    if !std::io::stderr().is_terminal() {
        return indicatif::ProgressBar::hidden();
    }
    let pb = indicatif::ProgressBar::new(0);
    pb.set_style(
        indicatif::ProgressStyle::with_template(
            "{bar:40} {bytes}/{total_bytes} {bytes_per_sec} eta {eta}",
        )
        .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    pb
}

pub fn main(args: Args) -> anyhow::Result<ExitCode> {
    let mut opts = options(args.config.as_ref(), args.autopilot, args.reckon)?;
    if let Some(p) = &args.smoothed_track {
        if TrackFormat::from_path(p).is_none() {
            anyhow::bail!(
                "{}: unknown smoothed track format (use .csv, .geojson or .kml)",
                p.display()
            );
        }
    }
    opts.smooth_dives = args.smoothed_track.is_some() || args.json.is_some();
    let csv_path = args
        .track
        .as_ref()
        .filter(|p| TrackFormat::from_path(p) == Some(TrackFormat::Csv));
    if let Some(p) = &args.track {
        if TrackFormat::from_path(p).is_none() {
            anyhow::bail!(
                "{}: unknown track format (use .csv, .geojson or .kml)",
                p.display()
            );
        }
    }
    let mut csv = match csv_path {
        Some(p) => Some(CsvTrack::new(std::io::BufWriter::new(
            std::fs::File::create(p).with_context(|| format!("cannot create {}", p.display()))?,
        ))?),
        None => None,
    };
    let pb = progress_bar();
    let started = std::time::Instant::now();
    let hook: Option<EventHook> = csv
        .as_mut()
        .map(|c| Box::new(move |e: &_| c.event(e)) as EventHook);
    let out_msgs = std::cell::RefCell::new(Vec::new());
    let output_hook: Option<OutputHook> = args.outputs.as_ref().map(|_| {
        let sink = &out_msgs;
        Box::new(move |t: u64, m: &crate::link::dialect::AnyMessage| {
            sink.borrow_mut().push((t, m.clone()))
        }) as OutputHook
    });
    let files = crate::replay::expand_logs(&args.tlog)?;
    let report = crate::replay::replay_files(&files, &opts, hook, output_hook, |done, len| {
        pb.set_length(len);
        pb.set_position(done);
    })?;
    pb.finish_and_clear();
    let elapsed = started.elapsed().as_secs_f64();
    if let Some(c) = csv {
        c.finish().context("cannot write the CSV track")?;
    }
    if let Some(p) = &args.track {
        if TrackFormat::from_path(p) != Some(TrackFormat::Csv) {
            write_track(p, &report)?;
        }
    }
    if let Some(p) = &args.smoothed_track {
        write_smoothed_track(p, &report)?;
    }
    if let Some(p) = &args.outputs {
        write_outputs(p, &report, &out_msgs.into_inner())?;
    }
    if let Some(dir) = &args.plot {
        write_plots(dir, &report)?;
    }
    if let Some(p) = &args.json {
        let text = serde_json::to_string_pretty(&report)?;
        if p.as_os_str() == "-" {
            println!("{text}");
        } else {
            std::fs::write(p, text).with_context(|| format!("cannot write {}", p.display()))?;
        }
    }
    print_summary(&report, elapsed);
    let d = &report.determinism;
    if args.check && !d.identical() {
        return Ok(ExitCode::from(1));
    }
    Ok(ExitCode::SUCCESS)
}

/// `--outputs`: what the replay would have injected, as a tlog.
fn write_outputs(
    p: &std::path::Path,
    report: &crate::replay::ReplayReport,
    msgs: &[(u64, crate::link::dialect::AnyMessage)],
) -> anyhow::Result<()> {
    let tm = report
        .time_map
        .unwrap_or(crate::replay::TimeMap { unix_offset_us: 0 });
    let (sys, comp) = report.reckon_id.unwrap_or((1, 191));
    let mut bytes = Vec::new();
    for (i, (t, m)) in msgs.iter().enumerate() {
        bytes.extend_from_slice(&tm.unix_us(*t).to_be_bytes());
        let header = mavlink::MavHeader {
            system_id: sys as u32,
            component_id: comp,
            sequence: i as u8,
        };
        bytes.extend(crate::link::dialect::encode_v2(header, m));
    }
    std::fs::write(p, bytes).with_context(|| format!("cannot write {}", p.display()))
}

/// The summary on stderr.
fn print_summary(report: &crate::replay::ReplayReport, elapsed: f64) {
    let d = &report.determinism;
    let st = &report.reader;
    eprintln!(
        "replayed {} records in {:.2} s ({:.0} records/s): {} DVL, {} heading, {} GPS, {} depth samples; {} solutions, {} surfacings, distance {:.1} m",
        report.records,
        elapsed,
        report.records as f64 / elapsed.max(1e-9),
        report.inputs.dvl,
        report.inputs.heading,
        report.inputs.gps,
        report.inputs.depth,
        report.solutions,
        report.surfacings.len(),
        report.distance_m
    );
    for s in &report.surfacings {
        if let Some(e) = s.dr_error_m {
            eprintln!(
                "  surfacing {}: DR error {:.2} m over {:.1} m",
                s.reset_counter, e, s.distance_m
            );
        }
    }
    for d in &report.dives {
        match (d.smoothed, d.closure_m, d.max_correction_m) {
            (true, Some(c), Some(m)) => eprintln!(
                "  dive {}: smoothed, closure {c:.2} m, largest correction {m:.2} m",
                d.file
            ),
            _ => eprintln!(
                "  dive {}: not smoothed ({})",
                d.file,
                d.reason.as_deref().unwrap_or("?")
            ),
        }
    }
    if st.corrupt > 0 || st.garbage_bytes > 0 {
        eprintln!(
            "  reader: skipped {} corrupt candidates, {} garbage bytes",
            st.corrupt, st.garbage_bytes
        );
    }
    if let Some(n) = st.truncated_tail_bytes {
        eprintln!("  reader: the log ends with a truncated record ({n} bytes), replayed up to the last whole record");
    }
    eprintln!(
        "  live vs replay: {}/{} nav status and {}/{} calibration records identical{}",
        d.nav_status_matched,
        d.nav_status_recorded,
        d.calibration_matched,
        d.calibration_recorded,
        d.first_mismatch
            .as_ref()
            .map(|m| format!("; first difference: {m}"))
            .unwrap_or_default()
    );
}
