//! SVG plots like the paper's Fig. 4–7: dead-reckoned track against the true
//! track, and absolute error against distance travelled on the scored dive,
//! before and after calibration.

use super::run::{error_series, scored_dive, smoothed_track, Fix, RunResult};
use crate::geo::{Ellipsoid, GeoPoint};
use plotters::prelude::*;
use std::path::{Path, PathBuf};

type Series<'a> = (&'a str, RGBColor, Vec<(f64, f64)>);

fn chart(
    path: &Path,
    title: &str,
    x_desc: &str,
    y_desc: &str,
    series: &[Series],
    equal: bool,
) -> anyhow::Result<()> {
    let (w, h) = (900u32, 700u32);
    let root = SVGBackend::new(path, (w, h)).into_drawing_area();
    root.fill(&WHITE)?;
    let pts = series.iter().flat_map(|s| s.2.iter());
    let (mut x0, mut x1, mut y0, mut y1) = (f64::MAX, f64::MIN, f64::MAX, f64::MIN);
    for &(x, y) in pts {
        x0 = x0.min(x);
        x1 = x1.max(x);
        y0 = y0.min(y);
        y1 = y1.max(y);
    }
    if x0 > x1 {
        (x0, x1, y0, y1) = (0.0, 1.0, 0.0, 1.0);
    }
    if !equal {
        y0 = y0.min(0.0);
    }
    let pad = |a: f64, b: f64| {
        let d = ((b - a) * 0.05).max(1.0);
        (a - d, b + d)
    };
    (x0, x1) = pad(x0, x1);
    (y0, y1) = pad(y0, y1);
    if equal {
        // Same metres per pixel on both axes (plot area ≈ (w − 90) × (h − 100)).
        let sx = (x1 - x0) / (w as f64 - 90.0);
        let sy = (y1 - y0) / (h as f64 - 100.0);
        let s = sx.max(sy);
        let (cx, cy) = (0.5 * (x0 + x1), 0.5 * (y0 + y1));
        let (hx, hy) = (0.5 * s * (w as f64 - 90.0), 0.5 * s * (h as f64 - 100.0));
        (x0, x1, y0, y1) = (cx - hx, cx + hx, cy - hy, cy + hy);
    }
    let mut c = ChartBuilder::on(&root)
        .caption(title, ("sans-serif", 20))
        .margin(15)
        .x_label_area_size(40)
        .y_label_area_size(60)
        .build_cartesian_2d(x0..x1, y0..y1)?;
    c.configure_mesh().x_desc(x_desc).y_desc(y_desc).draw()?;
    for (name, color, data) in series {
        let color = *color;
        c.draw_series(LineSeries::new(data.iter().copied(), color.stroke_width(2)))?
            .label(*name)
            .legend(move |(x, y)| {
                PathElement::new(vec![(x, y), (x + 20, y)], color.stroke_width(2))
            });
    }
    c.configure_series_labels()
        .position(SeriesLabelPosition::UpperLeft)
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .draw()?;
    root.present()?;
    Ok(())
}

fn ne(origin: GeoPoint, p: GeoPoint) -> (f64, f64) {
    // East, north (m) for plotting only.
    let (n, e) = Ellipsoid::WGS84
        .local_ne_m(origin, p)
        .unwrap_or((f64::NAN, f64::NAN));
    (e, n)
}

fn decimate(fixes: &[Fix], every_us: u64) -> Vec<&Fix> {
    let mut out = Vec::new();
    let mut next = 0;
    for f in fixes {
        if f.time_us >= next {
            out.push(f);
            next = f.time_us + every_us;
        }
    }
    out
}

/// Write `fig4_track_before.svg`, `fig5_error_before.svg`,
/// `fig6_track_after.svg`, `fig7_error_after.svg` and, when the scored dive
/// was smoothed, `fig8_track_smoothed.svg` and `fig9_error_smoothed.svg` into
/// `dir`; returns the paths.
pub fn write_plots(r: &RunResult, dir: &Path) -> anyhow::Result<Vec<PathBuf>> {
    std::fs::create_dir_all(dir)?;
    let (t0, t1, _, _, _) = scored_dive(r)?;
    let origin = r.truth[0].position();
    let truth: Vec<(f64, f64)> = r
        .truth
        .iter()
        .step_by(10)
        .map(|s| ne(origin, s.position()))
        .collect();
    let mut out = Vec::new();
    for (label, fig_t, fig_e, track, color) in [
        (
            "before calibration",
            "fig4_track_before.svg",
            "fig5_error_before.svg",
            &r.uncalibrated,
            RED,
        ),
        (
            "after calibration",
            "fig6_track_after.svg",
            "fig7_error_after.svg",
            &r.calibrated,
            BLUE,
        ),
    ] {
        let dr: Vec<(f64, f64)> = decimate(track, 1_000_000)
            .iter()
            .map(|f| ne(origin, f.position()))
            .collect();
        let p = dir.join(fig_t);
        chart(
            &p,
            &format!("{}: dead-reckoned vs true track, {label}", r.scenario.name),
            "east (m)",
            "north (m)",
            &[
                ("true track", BLACK, truth.clone()),
                ("dead reckoning", color, dr),
            ],
            true,
        )?;
        out.push(p);
        let err: Vec<(f64, f64)> = error_series(&r.truth, track, t0, t1)
            .into_iter()
            .step_by(4)
            .map(|(_, d, e)| (d, e))
            .collect();
        let p = dir.join(fig_e);
        chart(
            &p,
            &format!(
                "{}: absolute error on the scored dive, {label}",
                r.scenario.name
            ),
            "distance travelled on the dive (m)",
            "absolute error (m)",
            &[("absolute error", color, err)],
            false,
        )?;
        out.push(p);
    }
    // The closure smoother: real-time (after calibration) and smoothed
    // tracks of the scored dive with the truth, and their errors.
    let smoothed = r.smoothed_dives.iter().find_map(|d| {
        d.as_ref()
            .ok()
            .filter(|s| s.closed_by.start.time_us <= t1 && s.closed_by.end.time_us >= t1)
    });
    if let Some(s) = smoothed {
        let sm = smoothed_track(s);
        let in_dive = |f: &&Fix| f.time_us >= t0 && f.time_us <= t1;
        let truth_dive: Vec<(f64, f64)> = r
            .truth
            .iter()
            .filter(|s| s.time_us >= t0 && s.time_us <= t1)
            .step_by(10)
            .map(|s| ne(origin, s.position()))
            .collect();
        let line = |track: &[Fix]| -> Vec<(f64, f64)> {
            decimate(track, 1_000_000)
                .into_iter()
                .filter(in_dive)
                .map(|f| ne(origin, f.position()))
                .collect()
        };
        let p = dir.join("fig8_track_smoothed.svg");
        chart(
            &p,
            &format!("{}: scored dive, real-time and smoothed", r.scenario.name),
            "east (m)",
            "north (m)",
            &[
                ("true track", BLACK, truth_dive),
                ("real-time (after calibration)", BLUE, line(&r.calibrated)),
                ("smoothed after resurfacing", GREEN, line(&sm)),
            ],
            true,
        )?;
        out.push(p);
        let err = |track: &[Fix]| -> Vec<(f64, f64)> {
            error_series(&r.truth, track, t0, t1)
                .into_iter()
                .step_by(4)
                .map(|(_, d, e)| (d, e))
                .collect()
        };
        let d0 = super::run::truth_at(&r.truth, t0).distance_m;
        let sigma: Vec<(f64, f64)> = s
            .points
            .iter()
            .filter(|p| p.time_us >= t0 && p.time_us <= t1)
            .step_by(4)
            .map(|p| {
                (
                    super::run::truth_at(&r.truth, p.time_us).distance_m - d0,
                    2.45 * p.sigma_m,
                )
            })
            .collect();
        let p = dir.join("fig9_error_smoothed.svg");
        chart(
            &p,
            &format!(
                "{}: absolute error on the scored dive, real-time and smoothed",
                r.scenario.name
            ),
            "distance travelled on the dive (m)",
            "absolute error (m)",
            &[
                ("real-time (after calibration)", BLUE, err(&r.calibrated)),
                ("smoothed", GREEN, err(&sm)),
                ("smoothed 2.45 σ (95 %)", RGBColor(150, 150, 150), sigma),
            ],
            false,
        )?;
        out.push(p);
    }
    Ok(out)
}
