//! The sensor-to-actuation histogram picture of `uam-bench deadlines`.

use std::path::Path;

use anyhow::{anyhow, Context, Result};
use plotters::prelude::*;
use plotters::style::{register_font, FontStyle};
use uam_common::rt::Summary;

/// Installed by `apt-get install fonts-dejavu-core` (`.ci/run` does it).
const FONT: &str = "/usr/share/fonts/truetype/dejavu/DejaVuSans.ttf";

fn load_font() -> Result<()> {
    let bytes = std::fs::read(FONT).with_context(|| {
        format!("reading the plot font {FONT} (apt-get install -y fonts-dejavu-core)")
    })?;
    // plotters keeps the font for the life of the process: leak it once, deliberately.
    let bytes: &'static [u8] = Box::leak(bytes.into_boxed_slice());
    register_font("sans-serif", FontStyle::Normal, bytes)
        .map_err(|_| anyhow!("{FONT} is not a usable TrueType font"))
}

/// One line per series: fraction of samples per log-spaced latency bucket, both axes log.
/// `period_marks` draws a vertical line at each control period (us) for reference.
pub fn latency_png(
    path: &Path,
    title: &str,
    series: &[(String, &Summary)],
    period_marks: &[f64],
) -> Result<()> {
    load_font()?;
    let e = |e: &dyn std::fmt::Display| anyhow!("drawing {}: {e}", path.display());
    let pts: Vec<Vec<(f64, f64)>> = series
        .iter()
        .map(|(_, s)| {
            let n = s.count.max(1) as f64;
            s.buckets
                .iter()
                .map(|&(v, c)| ((v as f64 / 1e3).max(1.0), c as f64 / n))
                .collect()
        })
        .collect();
    let all = || pts.iter().flatten();
    let x_lo = all()
        .map(|p| p.0)
        .chain(period_marks.iter().copied())
        .fold(f64::INFINITY, f64::min)
        .clamp(1.0, 1e7)
        / 1.5;
    let x_hi = all()
        .map(|p| p.0)
        .chain(period_marks.iter().copied())
        .fold(10.0, f64::max)
        * 1.5;
    let y_lo = all().map(|p| p.1).fold(1.0, f64::min) / 2.0;
    let root = BitMapBackend::new(path, (1100, 650)).into_drawing_area();
    root.fill(&WHITE).map_err(|x| e(&x))?;
    let mut chart = ChartBuilder::on(&root)
        .caption(title, ("sans-serif", 24))
        .margin(12)
        .x_label_area_size(45)
        .y_label_area_size(70)
        .build_cartesian_2d((x_lo..x_hi).log_scale(), (y_lo..1.0).log_scale())
        .map_err(|x| e(&x))?;
    chart
        .configure_mesh()
        .x_desc("sensor-to-actuation latency (us)")
        .y_desc("fraction of samples per bucket")
        .draw()
        .map_err(|x| e(&x))?;
    for (i, ((label, _), p)) in series.iter().zip(&pts).enumerate() {
        let color = Palette99::pick(i).to_rgba();
        chart
            .draw_series(LineSeries::new(p.iter().copied(), color.stroke_width(2)))
            .map_err(|x| e(&x))?
            .label(label.clone())
            .legend(move |(x, y)| {
                PathElement::new(vec![(x, y), (x + 20, y)], color.stroke_width(2))
            });
    }
    for &m in period_marks {
        chart
            .draw_series(LineSeries::new(
                [(m, y_lo), (m, 1.0)],
                RED.mix(0.4).stroke_width(1),
            ))
            .map_err(|x| e(&x))?;
    }
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .position(SeriesLabelPosition::UpperLeft)
        .draw()
        .map_err(|x| e(&x))?;
    root.present().map_err(|x| e(&x))?;
    Ok(())
}
