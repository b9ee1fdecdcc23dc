//! `reckon decode --format FORMAT [FILE]`: decode a sensor byte stream and
//! print one JSON object per decoded sample on stdout; a summary of samples
//! and rejects by reason goes to stderr. See `docs/sensors.md` for the keys.

use crate::sensors::{
    build_decoder, Decoded, Decoder, DecoderOptions, Format, Mounting, NmeaConfig, Report,
};
use anyhow::Context;
use serde_json::{json, Map, Value};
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

fn put(m: &mut Map<String, Value>, key: &str, v: Option<impl Into<Value>>) {
    if let Some(v) = v {
        m.insert(key.to_string(), v.into());
    }
}

fn finite(v: f64) -> Option<f64> {
    v.is_finite().then_some(v)
}

fn dvl_json(kind: &str, s: &crate::sample::DvlSample) -> Value {
    let mut m = Map::new();
    m.insert("type".into(), kind.into());
    m.insert("velocity_frd_m_s".into(), json!(s.velocity_frd_m_s));
    m.insert("valid".into(), s.valid.into());
    put(&mut m, "fom_m_s", s.fom_m_s);
    put(&mut m, "covariance_frd", s.covariance_frd.map(|c| json!(c)));
    put(&mut m, "altitude_m", s.altitude_m);
    put(&mut m, "time_of_validity_us", s.device_time_of_validity_us);
    Value::Object(m)
}

/// The JSON object printed for an item (`None`: not printed without `--all`).
pub fn to_json(d: &Decoded, all: bool) -> Option<Value> {
    let v = match d {
        Decoded::Dvl(s) => dvl_json("dvl", s),
        Decoded::Heading(h) => {
            let mut m = Map::new();
            m.insert("type".into(), "heading".into());
            m.insert("heading_deg".into(), h.heading_deg.into());
            m.insert("valid".into(), h.valid.into());
            put(&mut m, "roll_deg", h.roll_deg);
            put(&mut m, "pitch_deg", h.pitch_deg);
            Value::Object(m)
        }
        Decoded::Gps(g) => {
            let mut m = Map::new();
            m.insert("type".into(), "gps".into());
            m.insert("lat_deg".into(), g.lat_deg.into());
            m.insert("lon_deg".into(), g.lon_deg.into());
            put(&mut m, "alt_m", finite(g.alt_m));
            m.insert("fix_type".into(), g.fix_type.into());
            put(&mut m, "hdop", g.hdop);
            put(&mut m, "satellites", g.satellites);
            Value::Object(m)
        }
        Decoded::Other(_) if !all => return None,
        Decoded::Other(r) => match r {
            Report::Reply { kind, fields, .. } => {
                json!({"type": "reply", "kind": kind, "fields": fields})
            }
            Report::Transducer {
                beam,
                velocity_m_s,
                distance_m,
                rssi_dbm,
                nsd_dbm,
                ..
            } => json!({"type": "transducer", "beam": beam, "velocity_m_s": velocity_m_s,
                        "distance_m": distance_m, "rssi_dbm": rssi_dbm, "nsd_dbm": nsd_dbm}),
            Report::BeamDistances { distances_m, .. } => {
                json!({"type": "beam_distances", "distances_m": distances_m})
            }
            Report::DeadReckoning {
                device_time_stamp,
                position_frd_m,
                position_std_m,
                roll_deg,
                pitch_deg,
                yaw_deg,
                status,
                ..
            } => json!({"type": "dead_reckoning", "device_time_stamp": device_time_stamp,
                        "position_frd_m": position_frd_m, "position_std_m": position_std_m,
                        "roll_deg": roll_deg, "pitch_deg": pitch_deg, "yaw_deg": yaw_deg,
                        "status": status}),
            Report::WaterTrack(s) => dvl_json("water_track", s),
            Report::Attitude {
                heading_deg,
                roll_deg,
                pitch_deg,
                ..
            } => {
                let mut m = Map::new();
                m.insert("type".into(), "attitude".into());
                put(&mut m, "heading_deg", *heading_deg);
                put(&mut m, "roll_deg", *roll_deg);
                put(&mut m, "pitch_deg", *pitch_deg);
                Value::Object(m)
            }
            Report::MagneticHeading {
                heading_magnetic_deg,
                ..
            } => json!({"type": "magnetic_heading", "heading_magnetic_deg": heading_magnetic_deg}),
            Report::Environment {
                temperature_c,
                depth_m,
                sound_speed_m_s,
                salinity_ppt,
                ..
            } => {
                let mut m = Map::new();
                m.insert("type".into(), "environment".into());
                put(&mut m, "temperature_c", *temperature_c);
                put(&mut m, "depth_m", *depth_m);
                put(&mut m, "sound_speed_m_s", *sound_speed_m_s);
                put(&mut m, "salinity_ppt", *salinity_ppt);
                Value::Object(m)
            }
        },
    };
    Some(v)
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
