//! The sensor-to-actuation histogram picture of `uam-bench deadlines`: one panel per rate,
//! one line per wait strategy.

use std::path::Path;

use anyhow::{anyhow, Context, Result};
use plotters::prelude::*;
use plotters::style::{register_font, FontStyle};
use uam_rt::LatencySummary;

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

/// One panel of the picture: a title, a vertical mark (us, e.g. the period) and its lines.
pub struct Panel<'a> {
    pub title: String,
    pub mark_us: f64,
    pub series: Vec<(String, &'a LatencySummary)>,
}

/// Fraction of samples per log-spaced latency bucket, both axes logarithmic.
pub fn latency_png(path: &Path, title: &str, panels: &[Panel]) -> Result<()> {
    load_font()?;
    let e = |e: &dyn std::fmt::Display| anyhow!("drawing {}: {e}", path.display());
    let cols = if panels.len() > 3 { 2 } else { 1 };
    let rows = panels.len().div_ceil(cols).max(1);
    let root = BitMapBackend::new(path, (1200, 60 + 360 * rows as u32)).into_drawing_area();
    root.fill(&WHITE).map_err(|x| e(&x))?;
    let root = root.titled(title, ("sans-serif", 26)).map_err(|x| e(&x))?;
    let areas = root.split_evenly((rows, cols));
    for (panel, area) in panels.iter().zip(areas.iter()) {
        let pts: Vec<Vec<(f64, f64)>> = panel
            .series
            .iter()
            .map(|(_, s)| {
                let n = s.count.max(1) as f64;
                s.buckets
                    .iter()
                    .map(|&(v, c)| ((v as f64 / 1e3).max(1.0), c as f64 / n))
                    .collect()
            })
            .collect();
        let xs = || pts.iter().flatten().map(|p| p.0).chain([panel.mark_us]);
        let x_lo = xs().fold(f64::INFINITY, f64::min).clamp(1.0, 1e7) / 1.5;
        let x_hi = xs().fold(10.0, f64::max) * 1.5;
        let y_lo = pts.iter().flatten().map(|p| p.1).fold(1.0, f64::min) / 2.0;
        let mut chart = ChartBuilder::on(area)
            .caption(&panel.title, ("sans-serif", 18))
            .margin(10)
            .x_label_area_size(35)
            .y_label_area_size(60)
            .build_cartesian_2d((x_lo..x_hi).log_scale(), (y_lo..1.0).log_scale())
            .map_err(|x| e(&x))?;
        chart
            .configure_mesh()
            .x_desc("sensor-to-actuation latency (us)")
            .y_desc("fraction per bucket")
            .draw()
            .map_err(|x| e(&x))?;
        chart
            .draw_series(LineSeries::new(
                [(panel.mark_us, y_lo), (panel.mark_us, 1.0)],
                RED.mix(0.5),
            ))
            .map_err(|x| e(&x))?
            .label("one period")
            .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], RED.mix(0.5)));
        for (i, ((label, _), p)) in panel.series.iter().zip(&pts).enumerate() {
            let color = Palette99::pick(i).to_rgba();
            chart
                .draw_series(LineSeries::new(p.iter().copied(), color.stroke_width(2)))
                .map_err(|x| e(&x))?
                .label(label.clone())
                .legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 20, y)], color.stroke_width(2))
                });
        }
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .position(SeriesLabelPosition::UpperRight)
            .draw()
            .map_err(|x| e(&x))?;
    }
    root.present().map_err(|x| e(&x))?;
    Ok(())
}
