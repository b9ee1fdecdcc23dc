//! `reckon decode --format FORMAT [FILE]`: decode a sensor byte stream and
//! print one JSON object per decoded sample on stdout; a summary of samples
//! and rejects by reason goes to stderr. See `docs/sensors.md` for the keys.

use crate::sample::DvlSample;
use crate::sensors::ReplyKind;
use crate::sensors::{
    build_decoder, Decoded, Decoder, DecoderOptions, Format, Mounting, NmeaConfig, Report,
};
use anyhow::Context;
use serde::Serialize;
use serde_json::Value;
use std::io::{Read, Write};
use std::path::PathBuf;
use std::process::ExitCode;

#[derive(clap::Args, Debug)]
pub struct Args {
    /// Wire format of the input.
    #[arg(long, value_enum)]
    pub format: Format,
    /// Input file; standard input when absent.
    pub file: Option<PathBuf>,
    /// DVL mounting yaw offset: degrees clockwise from vehicle forward to DVL forward.
    #[arg(long, default_value_t = 0.0, allow_negative_numbers = true)]
    pub mounting_yaw_deg: f64,
    /// Magnetic variation (degrees, east positive) to make HDM/HDG headings true.
    #[arg(long, allow_negative_numbers = true)]
    pub magnetic_variation_deg: Option<f64>,
    /// Also print non-sample items (replies, transducer, dead-reckoning,
    /// water-track, attitude, magnetic-heading and environment reports).
    #[arg(long)]
    pub all: bool,
}

/// A DVL report as printed (bottom track, or water track with `--all`).
#[derive(Serialize)]
struct DvlLine {
    velocity_frd_m_s: [f64; 3],
    valid: bool,
    #[serde(skip_serializing_if = "Option::is_none")]
    fom_m_s: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    covariance_frd: Option<[f64; 9]>,
    #[serde(skip_serializing_if = "Option::is_none")]
    altitude_m: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    time_of_validity_us: Option<u64>,
}

impl From<&DvlSample> for DvlLine {
    fn from(s: &DvlSample) -> Self {
        DvlLine {
            velocity_frd_m_s: s.velocity_frd_m_s,
            valid: s.valid,
            fom_m_s: s.fom_m_s,
            covariance_frd: s.covariance_frd,
            altitude_m: s.altitude_m,
            time_of_validity_us: s.device_time_of_validity_us,
        }
    }
}

/// One printed line: the JSON contract of `reckon decode` (docs/sensors.md).
/// `type` names the item; absent values are left out.
#[derive(Serialize)]
#[serde(tag = "type", rename_all = "snake_case")]
enum Line<'a> {
    Dvl(DvlLine),
    Heading {
        heading_deg: f64,
        valid: bool,
        #[serde(skip_serializing_if = "Option::is_none")]
        roll_deg: Option<f64>,
        #[serde(skip_serializing_if = "Option::is_none")]
        pitch_deg: Option<f64>,
    },
    Gps {
        lat_deg: f64,
        lon_deg: f64,
        #[serde(skip_serializing_if = "Option::is_none")]
        alt_m: Option<f64>,
        fix_type: u8,
        #[serde(skip_serializing_if = "Option::is_none")]
        hdop: Option<f64>,
        #[serde(skip_serializing_if = "Option::is_none")]
        satellites: Option<u8>,
    },
    Reply {
        kind: &'a ReplyKind,
        fields: &'a str,
    },
    Transducer {
        beam: u8,
        velocity_m_s: f64,
        distance_m: f64,
        rssi_dbm: f64,
        nsd_dbm: f64,
    },
    BeamDistances {
        distances_m: [f64; 4],
    },
    DeadReckoning {
        device_time_stamp: f64,
        position_frd_m: [f64; 3],
        position_std_m: f64,
        roll_deg: f64,
        pitch_deg: f64,
        yaw_deg: f64,
        status: i64,
    },
    WaterTrack(DvlLine),
    Attitude {
        #[serde(skip_serializing_if = "Option::is_none")]
        heading_deg: Option<f64>,
        #[serde(skip_serializing_if = "Option::is_none")]
        roll_deg: Option<f64>,
        #[serde(skip_serializing_if = "Option::is_none")]
        pitch_deg: Option<f64>,
    },
    MagneticHeading {
        heading_magnetic_deg: f64,
    },
    Environment {
        #[serde(skip_serializing_if = "Option::is_none")]
        temperature_c: Option<f64>,
        #[serde(skip_serializing_if = "Option::is_none")]
        depth_m: Option<f64>,
        #[serde(skip_serializing_if = "Option::is_none")]
        sound_speed_m_s: Option<f64>,
        #[serde(skip_serializing_if = "Option::is_none")]
        salinity_ppt: Option<f64>,
    },
}

fn report_line(r: &Report) -> Line<'_> {
    match r {
        Report::Reply { kind, fields, .. } => Line::Reply { kind, fields },
        &Report::Transducer {
            beam,
            velocity_m_s,
            distance_m,
            rssi_dbm,
            nsd_dbm,
            ..
        } => Line::Transducer {
            beam,
            velocity_m_s,
            distance_m,
            rssi_dbm,
            nsd_dbm,
        },
        &Report::BeamDistances { distances_m, .. } => Line::BeamDistances { distances_m },
        &Report::DeadReckoning {
            device_time_stamp,
            position_frd_m,
            position_std_m,
            roll_deg,
            pitch_deg,
            yaw_deg,
            status,
            ..
        } => Line::DeadReckoning {
            device_time_stamp,
            position_frd_m,
            position_std_m,
            roll_deg,
            pitch_deg,
            yaw_deg,
            status,
        },
        Report::WaterTrack(s) => Line::WaterTrack(s.into()),
        &Report::Attitude {
            heading_deg,
            roll_deg,
            pitch_deg,
            ..
        } => Line::Attitude {
            heading_deg,
            roll_deg,
            pitch_deg,
        },
        &Report::MagneticHeading {
            heading_magnetic_deg,
            ..
        } => Line::MagneticHeading {
            heading_magnetic_deg,
        },
        &Report::Environment {
            temperature_c,
            depth_m,
            sound_speed_m_s,
            salinity_ppt,
            ..
        } => Line::Environment {
            temperature_c,
            depth_m,
            sound_speed_m_s,
            salinity_ppt,
        },
    }
}

/// The JSON object printed for an item (`None`: not printed without `--all`).
/// Keys come out sorted (serde_json's map), as they always have.
pub fn to_json(d: &Decoded, all: bool) -> Option<Value> {
    let line = match d {
        Decoded::Dvl(s) => Line::Dvl(s.into()),
        Decoded::Heading(h) => Line::Heading {
            heading_deg: h.heading_deg,
            valid: h.valid,
            roll_deg: h.roll_deg,
            pitch_deg: h.pitch_deg,
        },
        Decoded::Gps(g) => Line::Gps {
            lat_deg: g.lat_deg,
            lon_deg: g.lon_deg,
            alt_m: g.alt_m.is_finite().then_some(g.alt_m),
            fix_type: g.fix_type,
            hdop: g.hdop,
            satellites: g.satellites,
        },
        Decoded::Other(_) if !all => return None,
        Decoded::Other(r) => report_line(r),
    };
    serde_json::to_value(line).ok()
}

#[derive(Default)]
struct Counts {
    dvl: u64,
    heading: u64,
    gps: u64,
    other: u64,
}

pub fn main(args: Args) -> anyhow::Result<ExitCode> {
    let mut input: Box<dyn Read> = match &args.file {
        Some(path) => Box::new(
            std::fs::File::open(path)
                .with_context(|| format!("cannot open input file {}", path.display()))?,
        ),
        None => Box::new(std::io::stdin().lock()),
    };
    let mounting =
        Mounting::new(args.mounting_yaw_deg, [1, 1, 1]).map_err(|e| anyhow::anyhow!(e))?;
    let options = DecoderOptions {
        mounting,
        nmea: NmeaConfig {
            magnetic_variation_deg: args.magnetic_variation_deg,
            ..NmeaConfig::default()
        },
        ..DecoderOptions::default()
    };
    let mut decoder: Box<dyn Decoder> = build_decoder(args.format, &options);

    let stdout = std::io::stdout();
    let mut stdout = std::io::BufWriter::new(stdout.lock());
    let mut counts = Counts::default();
    let mut buf = vec![0u8; 64 * 1024];
    let mut out = Vec::new();
    let mut offset: u64 = 0;
    let mut broken_pipe = false;
    loop {
        let n = match input.read(&mut buf) {
            Ok(0) => break,
            Ok(n) => n,
            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => continue,
            Err(e) => return Err(e).context("reading input"),
        };
        out.clear();
        // No receive clock for a file: stamp with the byte offset.
        decoder.push_into(&buf[..n], offset, &mut out);
        offset += n as u64;
        if !emit(&mut stdout, &out, args.all, &mut counts)? {
            broken_pipe = true;
            break;
        }
    }
    if !broken_pipe {
        out.clear();
        decoder.flush(&mut out);
        emit(&mut stdout, &out, args.all, &mut counts)?;
        match stdout.flush() {
            Err(e) if e.kind() != std::io::ErrorKind::BrokenPipe => return Err(e.into()),
            _ => {}
        }
    }
    let r = decoder.rejects();
    let reasons: Vec<String> = r
        .by_reason()
        .iter()
        .map(|(k, v)| format!("{k}={v}"))
        .collect();
    eprintln!(
        "reckon decode: format={}{} samples={} (dvl={} heading={} gps={}) other={} rejected={} ({}) junk_bytes={} resyncs={}",
        format_name(args.format),
        match decoder.detected_format() {
            Some(f) if args.format == Format::Auto => format!(" (detected {})", format_name(f)),
            None if args.format == Format::Auto => " (nothing detected)".to_string(),
            _ => String::new(),
        },
        counts.dvl + counts.heading + counts.gps,
        counts.dvl,
        counts.heading,
        counts.gps,
        counts.other,
        r.total(),
        reasons.join(" "),
        r.junk_bytes,
        r.resyncs
    );
    Ok(ExitCode::SUCCESS)
}

fn format_name(f: Format) -> String {
    serde_json::to_value(f)
        .ok()
        .and_then(|v| v.as_str().map(str::to_string))
        .unwrap_or_default()
}

/// Print the items; false if stdout was closed.
fn emit(
    w: &mut impl Write,
    items: &[Decoded],
    all: bool,
    counts: &mut Counts,
) -> anyhow::Result<bool> {
    for d in items {
        match d {
            Decoded::Dvl(_) => counts.dvl += 1,
            Decoded::Heading(_) => counts.heading += 1,
            Decoded::Gps(_) => counts.gps += 1,
            Decoded::Other(_) => counts.other += 1,
        }
        if let Some(v) = to_json(d, all) {
            match writeln!(w, "{v}") {
                Ok(()) => {}
                Err(e) if e.kind() == std::io::ErrorKind::BrokenPipe => return Ok(false),
                Err(e) => return Err(e.into()),
            }
        }
    }
    Ok(true)
}
