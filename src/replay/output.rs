//! Replay outputs: the track as CSV (every solution), GeoJSON or KML
//! (decimated to ≥ 1 s), and SVG plots of the track and the error curve.

use super::{ReplayReport, TrackPoint};
use crate::nav::smoother::SMOOTHED_CSV_HEADER;
use crate::nav::SurfaceState;
use crate::nav::{NavEvent, NavSolution};
use std::io::{self, Write};
use std::path::Path;

/// Columns of the CSV track, one row per navigator solution.
pub const CSV_HEADER: &str = "time_us,lat_deg,lon_deg,depth_m,north_m,east_m,velocity_north_m_s,velocity_east_m_s,heading_deg,horizontal_sigma_m,bottom_lock,surface_state,reset_counter,distance_since_reset_m,k,beta_deg";

/// Track file format, chosen by extension.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TrackFormat {
    Csv,
    GeoJson,
    Kml,
}

impl TrackFormat {
    pub fn from_path(p: &Path) -> Option<Self> {
        match p.extension()?.to_str()?.to_ascii_lowercase().as_str() {
            "csv" => Some(TrackFormat::Csv),
            "geojson" | "json" => Some(TrackFormat::GeoJson),
            "kml" => Some(TrackFormat::Kml),
            _ => None,
        }
    }
}

fn surface_name(s: SurfaceState) -> &'static str {
    match s {
        SurfaceState::Unknown => "unknown",
        SurfaceState::Submerged => "submerged",
        SurfaceState::Surfaced => "surfaced",
        SurfaceState::SurfacedGoodFix => "surfaced_good_fix",
    }
}

/// One CSV row of a solution.
pub fn csv_row(s: &NavSolution) -> String {
    format!(
        "{},{:.9},{:.9},{},{:.4},{:.4},{:.4},{:.4},{:.3},{:.3},{},{},{},{:.3},{:.6},{:.4}",
        s.time_us,
        s.lat_deg,
        s.lon_deg,
        s.depth_m.map(|d| format!("{d:.3}")).unwrap_or_default(),
        s.position_ned_m[0],
        s.position_ned_m[1],
        s.velocity_ned_m_s[0],
        s.velocity_ned_m_s[1],
        s.heading_deg,
        s.horizontal_sigma_m,
        s.velocity_valid as u8,
        surface_name(s.surface_state),
        s.reset_counter,
        s.distance_since_reset_m,
        s.k,
        s.beta_deg
    )
}

/// Streams solutions into a CSV file.
pub struct CsvTrack<W: Write> {
    out: W,
    pub error: Option<io::Error>,
}

impl<W: Write> CsvTrack<W> {
    pub fn new(mut out: W) -> io::Result<Self> {
        writeln!(out, "{CSV_HEADER}")?;
        Ok(CsvTrack { out, error: None })
    }
    pub fn event(&mut self, e: &NavEvent) {
        if let (NavEvent::Solution(s), None) = (e, &self.error) {
            if let Err(err) = writeln!(self.out, "{}", csv_row(s)) {
                self.error = Some(err);
            }
        }
    }
    pub fn finish(mut self) -> io::Result<()> {
        if let Some(e) = self.error.take() {
            return Err(e);
        }
        self.out.flush()
    }
}

/// Split the track at origin resets (time gaps > 1.5 s after a reset).
fn segments(track: &[TrackPoint]) -> Vec<&[TrackPoint]> {
    let mut out = Vec::new();
    let mut start = 0;
    for i in 1..track.len() {
        if track[i].time_us.saturating_sub(track[i - 1].time_us) > 60_000_000 {
            out.push(&track[start..i]);
            start = i;
        }
    }
    if start < track.len() {
        out.push(&track[start..]);
    }
    out
}

/// GeoJSON FeatureCollection: the track as a LineString, each surfacing as a Point.
pub fn geojson(report: &ReplayReport) -> serde_json::Value {
    use serde_json::json;
    let mut features = Vec::new();
    let coords: Vec<_> = report
        .track
        .iter()
        .map(|p| json!([p.lon_deg, p.lat_deg]))
        .collect();
    features.push(json!({
        "type": "Feature",
        "properties": {"name": "reckon track", "distance_m": report.distance_m, "points": report.track.len()},
        "geometry": {"type": "LineString", "coordinates": coords}
    }));
    for s in &report.surfacings {
        features.push(json!({
            "type": "Feature",
            "properties": {"name": format!("surfacing {}", s.reset_counter), "time_us": s.time_us,
                           "time_unix_us": s.time_unix_us, "dr_error_m": s.dr_error_m, "distance_m": s.distance_m},
            "geometry": {"type": "Point", "coordinates": [s.lon_deg, s.lat_deg]}
        }));
    }
    json!({"type": "FeatureCollection", "features": features})
}

fn xml_escape(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
}

/// KML document: the track and the surfacings.
pub fn kml(report: &ReplayReport) -> String {
    let mut s = String::from(
        "<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n<kml xmlns=\"http://www.opengis.net/kml/2.2\">\n<Document>\n<name>reckon replay</name>\n",
    );
    s.push_str(&format!(
        "<Placemark><name>{}</name><LineString><tessellate>1</tessellate><coordinates>\n",
        xml_escape("reckon track")
    ));
    for p in &report.track {
        s.push_str(&format!(
            "{:.8},{:.8},{:.2}\n",
            p.lon_deg,
            p.lat_deg,
            -p.depth_m.unwrap_or(0.0)
        ));
    }
    s.push_str("</coordinates></LineString></Placemark>\n");
    for f in &report.surfacings {
        let err = f
            .dr_error_m
            .map(|e| format!(", DR error {e:.2} m"))
            .unwrap_or_default();
        s.push_str(&format!(
            "<Placemark><name>surfacing {}{}</name><Point><coordinates>{:.8},{:.8},0</coordinates></Point></Placemark>\n",
            f.reset_counter,
            xml_escape(&err),
            f.lon_deg,
            f.lat_deg
        ));
    }
    s.push_str("</Document>\n</kml>\n");
    s
}

/// Write the track in the format its extension names.
pub fn write_track(path: &Path, report: &ReplayReport) -> anyhow::Result<()> {
    use anyhow::Context;
    let text = match TrackFormat::from_path(path) {
        Some(TrackFormat::GeoJson) => serde_json::to_string_pretty(&geojson(report))?,
        Some(TrackFormat::Kml) => kml(report),
        Some(TrackFormat::Csv) => anyhow::bail!("CSV tracks are streamed during the replay"),
        None => anyhow::bail!(
            "{}: unknown track format (use .csv, .geojson or .kml)",
            path.display()
        ),
    };
    std::fs::write(path, text).with_context(|| format!("cannot write {}", path.display()))
}

/// `--smoothed-track`: every smoothed dive of the replay. CSV: one header
/// ([`SMOOTHED_CSV_HEADER`]), then each dive's rows in order — each dive's
/// part is byte for byte the file `reckon run` wrote for it. GeoJSON / KML:
/// one LineString per dive.
pub fn write_smoothed_track(path: &Path, report: &ReplayReport) -> anyhow::Result<()> {
    use anyhow::Context;
    let text = match TrackFormat::from_path(path) {
        Some(TrackFormat::Csv) => smoothed_csv(report),
        Some(TrackFormat::GeoJson) => serde_json::to_string_pretty(&smoothed_geojson(report))?,
        Some(TrackFormat::Kml) => smoothed_kml(report),
        None => anyhow::bail!(
            "{}: unknown track format (use .csv, .geojson or .kml)",
            path.display()
        ),
    };
    std::fs::write(path, text).with_context(|| format!("cannot write {}", path.display()))
}

/// The CSV of [`write_smoothed_track`].
pub fn smoothed_csv(report: &ReplayReport) -> String {
    let mut s = format!("{SMOOTHED_CSV_HEADER}\n");
    for d in &report.smoothed_dives {
        for row in d.to_csv_rows() {
            s.push_str(&row);
            s.push('\n');
        }
    }
    s
}

/// The smoothed dives of `report` with their summaries.
fn smoothed_with_summary(
    report: &ReplayReport,
) -> impl Iterator<Item = (&super::DiveSummary, &crate::nav::smoother::SmoothedDive)> {
    report
        .dives
        .iter()
        .filter(|d| d.smoothed)
        .zip(report.smoothed_dives.iter())
}

fn smoothed_geojson(report: &ReplayReport) -> serde_json::Value {
    use serde_json::json;
    let features: Vec<_> = smoothed_with_summary(report)
        .map(|(s, d)| {
            let coords: Vec<_> = d
                .points
                .iter()
                .map(|p| json!([p.lon_deg, p.lat_deg]))
                .collect();
            json!({
                "type": "Feature",
                "properties": {"name": format!("smoothed dive {}", s.file), "start_time_us": s.start_time_us,
                               "end_time_us": s.end_time_us, "closure_m": d.closure_m,
                               "max_correction_m": d.max_correction_m, "k": d.k, "beta_deg": d.beta_deg,
                               "distance_m": d.distance_m, "points": d.points.len()},
                "geometry": {"type": "LineString", "coordinates": coords}
            })
        })
        .collect();
    json!({"type": "FeatureCollection", "features": features})
}

fn smoothed_kml(report: &ReplayReport) -> String {
    let mut s = String::from(
        "<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n<kml xmlns=\"http://www.opengis.net/kml/2.2\">\n<Document>\n<name>reckon smoothed dives</name>\n",
    );
    for (sum, d) in smoothed_with_summary(report) {
        s.push_str(&format!(
            "<Placemark><name>{}</name><LineString><tessellate>1</tessellate><coordinates>\n",
            xml_escape(&format!(
                "smoothed dive {}, closure {:.2} m",
                sum.file, d.closure_m
            ))
        ));
        for p in &d.points {
            s.push_str(&format!("{:.8},{:.8},0\n", p.lon_deg, p.lat_deg));
        }
        s.push_str("</coordinates></LineString></Placemark>\n");
    }
    s.push_str("</Document>\n</kml>\n");
    s
}

/// Local north/east (m) of a point relative to an origin (equirectangular, plots only).
fn local_ne(lat0: f64, lon0: f64, lat: f64, lon: f64) -> (f64, f64) {
    const R: f64 = 6_371_000.0;
    let n = (lat - lat0).to_radians() * R;
    let e = (lon - lon0).to_radians() * R * lat0.to_radians().cos();
    (n, e)
}

/// `track.svg` (east/north, m) and `error.svg` (DR error at each surfacing
/// and the 1σ horizontal uncertainty over time) in `dir`.
///
/// Long by design: two plots, each a straight sequence of plotters calls.
pub fn write_plots(dir: &Path, report: &ReplayReport) -> anyhow::Result<()> {
    use anyhow::Context;
    use plotters::prelude::*;
    std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
    let (lat0, lon0) = report
        .track
        .first()
        .map_or((0.0, 0.0), |p| (p.lat_deg, p.lon_deg));

    // Track.
    let track_path = dir.join("track.svg");
    {
        let pts: Vec<(f64, f64)> = report
            .track
            .iter()
            .map(|p| {
                let (n, e) = local_ne(lat0, lon0, p.lat_deg, p.lon_deg);
                (e, n)
            })
            .collect();
        let fixes: Vec<(f64, f64)> = report
            .surfacings
            .iter()
            .map(|s| {
                let (n, e) = local_ne(lat0, lon0, s.lat_deg, s.lon_deg);
                (e, n)
            })
            .collect();
        let all = pts.iter().chain(fixes.iter());
        let (mut x0, mut x1, mut y0, mut y1) = (-1.0f64, 1.0f64, -1.0f64, 1.0f64);
        for (x, y) in all {
            x0 = x0.min(*x);
            x1 = x1.max(*x);
            y0 = y0.min(*y);
            y1 = y1.max(*y);
        }
        let root = SVGBackend::new(&track_path, (800, 800)).into_drawing_area();
        root.fill(&WHITE)?;
        let mut chart = ChartBuilder::on(&root)
            .caption("reckon replay: track", ("sans-serif", 20))
            .margin(10)
            .x_label_area_size(40)
            .y_label_area_size(60)
            .build_cartesian_2d(x0..x1, y0..y1)?;
        chart
            .configure_mesh()
            .x_desc("east (m)")
            .y_desc("north (m)")
            .draw()?;
        for seg in segments(&report.track) {
            let line: Vec<(f64, f64)> = seg
                .iter()
                .map(|p| {
                    let (n, e) = local_ne(lat0, lon0, p.lat_deg, p.lon_deg);
                    (e, n)
                })
                .collect();
            chart.draw_series(LineSeries::new(line, &BLUE))?;
        }
        chart.draw_series(fixes.iter().map(|p| Circle::new(*p, 4, RED.filled())))?;
        root.present()?;
    }

    // Error curve.
    let err_path = dir.join("error.svg");
    {
        let t0 = report.first_time_us.unwrap_or(0);
        let sigma: Vec<(f64, f64)> = report
            .track
            .iter()
            .map(|p| {
                (
                    p.time_us.saturating_sub(t0) as f64 * 1e-6,
                    p.horizontal_sigma_m,
                )
            })
            .collect();
        let errs: Vec<(f64, f64)> = report
            .surfacings
            .iter()
            .filter_map(|s| {
                s.dr_error_m
                    .map(|e| (s.time_us.saturating_sub(t0) as f64 * 1e-6, e))
            })
            .collect();
        let x1 = report.duration_s.max(1.0);
        let y1 = sigma
            .iter()
            .chain(errs.iter())
            .map(|p| p.1)
            .fold(1.0f64, f64::max)
            * 1.1;
        let root = SVGBackend::new(&err_path, (900, 500)).into_drawing_area();
        root.fill(&WHITE)?;
        let mut chart = ChartBuilder::on(&root)
            .caption(
                "reckon replay: DR error at surfacings (red) and 1σ (blue)",
                ("sans-serif", 18),
            )
            .margin(10)
            .x_label_area_size(40)
            .y_label_area_size(60)
            .build_cartesian_2d(0.0..x1, 0.0..y1)?;
        chart
            .configure_mesh()
            .x_desc("time (s)")
            .y_desc("m")
            .draw()?;
        chart.draw_series(LineSeries::new(sigma, &BLUE))?;
        chart.draw_series(errs.iter().map(|p| Circle::new(*p, 4, RED.filled())))?;
        root.present()?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `--smoothed-track` CSV: the `--track` columns, then the smoothed σ
    /// and the correction (issue 13's contract).
    #[test]
    fn smoothed_track_columns_are_the_track_columns_plus_the_smoothed_sigma() {
        let rest = SMOOTHED_CSV_HEADER
            .strip_prefix(CSV_HEADER)
            .expect("starts with the --track columns");
        assert_eq!(rest, ",smoothed_sigma_m,correction_m");
    }
}
