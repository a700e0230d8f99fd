//! Drawing primitives shared by every figure: the font, the palette, series, panels, legends,
//! flag spans.

use std::fmt::Display;
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use anyhow::{anyhow, Result};
use plotters::coord::types::RangedCoordf64;
use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::register_font;

/// Default font: Debian's `fonts-dejavu-core`. `UAM_FONT` overrides it.
pub const DEFAULT_FONT: &str = "/usr/share/fonts/truetype/dejavu/DejaVuSans.ttf";
pub(super) const FONT: &str = "sans-serif";

/// Registers the TTF with plotters once per process; a missing font is a one-line error.
pub fn ensure_font() -> Result<()> {
    static DONE: OnceLock<std::result::Result<(), String>> = OnceLock::new();
    DONE.get_or_init(|| {
        let path = std::env::var("UAM_FONT").unwrap_or_else(|_| DEFAULT_FONT.to_string());
        let bytes = std::fs::read(&path).map_err(|e| {
            format!("font {path} not readable ({e}): install the Debian package fonts-dejavu-core or set UAM_FONT to a TTF")
        })?;
        // plotters keeps fonts for the life of the process and wants 'static bytes.
        let bytes: &'static [u8] = Box::leak(bytes.into_boxed_slice());
        register_font(FONT, FontStyle::Normal, bytes).map_err(|_| format!("font {path} is not a valid TTF/OTF"))
    })
    .clone()
    .map_err(|e| anyhow!(e))
}

pub(super) type Area<'a> = DrawingArea<BitMapBackend<'a>, Shift>;
/// A point in plotters' 3D chart: (world x, world z, world y).
pub(super) type P3 = (f64, f64, f64);

/// plotters' errors are not Send + Sync; keep their message.
pub(super) fn pe<T, E: Display>(r: std::result::Result<T, E>) -> Result<T> {
    r.map_err(|e| anyhow!("plotting failed: {e}"))
}

pub(super) const BLUE_T: RGBColor = RGBColor(31, 119, 180);
pub(super) const ORANGE_T: RGBColor = RGBColor(255, 127, 14);
pub(super) const GREEN_T: RGBColor = RGBColor(44, 160, 44);
pub(super) const RED_T: RGBColor = RGBColor(214, 39, 40);
pub(super) const PURPLE_T: RGBColor = RGBColor(148, 103, 189);
pub(super) const BROWN_T: RGBColor = RGBColor(140, 86, 75);
pub(super) const PINK_T: RGBColor = RGBColor(227, 119, 194);
pub(super) const GRAY_T: RGBColor = RGBColor(127, 127, 127);
pub(super) const OLIVE_T: RGBColor = RGBColor(188, 189, 34);
pub(super) const CYAN_T: RGBColor = RGBColor(23, 190, 207);
pub(super) const PALETTE: [RGBColor; 10] = [
    BLUE_T, ORANGE_T, GREEN_T, RED_T, PURPLE_T, BROWN_T, PINK_T, GRAY_T, OLIVE_T, CYAN_T,
];
/// x, y, z components.
pub(super) const XYZ: [RGBColor; 3] = [RED_T, GREEN_T, BLUE_T];

#[derive(Clone, Copy, PartialEq)]
pub(super) enum Stroke {
    Solid,
    Dashed,
}

pub(super) struct Series<'a> {
    pub(super) label: String,
    pub(super) x: &'a [f64],
    pub(super) y: Vec<f64>,
    pub(super) color: RGBColor,
    pub(super) stroke: Stroke,
    /// A diverged run in an overlay: kept out of the axis range and clamped to it, so the
    /// runs that held stay readable.
    pub(super) clip: bool,
}

impl<'a> Series<'a> {
    pub(super) fn solid(
        label: impl Into<String>,
        x: &'a [f64],
        y: Vec<f64>,
        color: RGBColor,
    ) -> Self {
        Self {
            label: label.into(),
            x,
            y,
            color,
            stroke: Stroke::Solid,
            clip: false,
        }
    }
    pub(super) fn dashed(
        label: impl Into<String>,
        x: &'a [f64],
        y: Vec<f64>,
        color: RGBColor,
    ) -> Self {
        Self {
            stroke: Stroke::Dashed,
            ..Self::solid(label, x, y, color)
        }
    }
    pub(super) fn clipped(mut self, clip: bool) -> Self {
        self.clip = clip;
        self
    }
    /// Finite points only: a diverged run's NaN/inf tail must not wreck the axes.
    pub(super) fn points(&self) -> Vec<(f64, f64)> {
        self.x
            .iter()
            .zip(&self.y)
            .filter(|(a, b)| a.is_finite() && b.is_finite())
            .map(|(a, b)| (*a, *b))
            .collect()
    }
}

/// Shaded time intervals (mixer saturation, failsafe).
pub(super) struct Spans {
    pub(super) label: String,
    pub(super) color: RGBColor,
    pub(super) intervals: Vec<(f64, f64)>,
}

pub(super) struct Panel<'a> {
    pub(super) caption: String,
    pub(super) y_label: String,
    pub(super) series: Vec<Series<'a>>,
    pub(super) spans: Vec<Spans>,
}

impl<'a> Panel<'a> {
    pub(super) fn new(caption: impl Into<String>, y_label: impl Into<String>) -> Self {
        Self {
            caption: caption.into(),
            y_label: y_label.into(),
            series: Vec::new(),
            spans: Vec::new(),
        }
    }
    pub(super) fn with(mut self, s: Series<'a>) -> Self {
        self.series.push(s);
        self
    }
}

pub(super) fn finite_range(vals: impl Iterator<Item = f64>) -> Option<(f64, f64)> {
    vals.filter(|v| v.is_finite())
        .fold(None, |acc, v| match acc {
            None => Some((v, v)),
            Some((lo, hi)) => Some((lo.min(v), hi.max(v))),
        })
}

/// Pads a data range so lines do not sit on the frame and a constant signal still has an axis.
pub(super) fn padded((lo, hi): (f64, f64)) -> (f64, f64) {
    let span = hi - lo;
    let pad = if span <= 1e-12 * hi.abs().max(1.0) {
        (hi.abs() * 0.05).max(0.05)
    } else {
        span * 0.08
    };
    (lo - pad, hi + pad)
}

/// A time plot's drawing area.
type Chart2<'a, 'b> =
    ChartContext<'a, BitMapBackend<'b>, Cartesian2d<RangedCoordf64, RangedCoordf64>>;

/// One panel: its axes from the data, the shaded spans, each series, the legend.
pub(super) fn draw_panel(area: &Area, p: &Panel, x_label: &str) -> Result<()> {
    let (x_range, y_data) = data_ranges(p);
    let (y0, y1) = padded(y_data.unwrap_or((-1.0, 1.0)));
    let caption = if y_data.is_none() {
        format!("{} (no finite data)", p.caption)
    } else {
        p.caption.clone()
    };

    let mut chart = pe(ChartBuilder::on(area)
        .caption(caption, (FONT, 19))
        .margin(8)
        .margin_right(18)
        .x_label_area_size(42)
        .y_label_area_size(78)
        .build_cartesian_2d(x_range.0..x_range.1, y0..y1))?;
    let (x_labels, y_labels) = (10, 6);
    let x_fmt = tick_formatter((x_range.1 - x_range.0) / x_labels as f64);
    let y_fmt = tick_formatter((y1 - y0) / y_labels as f64);
    pe(chart
        .configure_mesh()
        .x_desc(x_label)
        .y_desc(p.y_label.as_str())
        .label_style((FONT, 14))
        .axis_desc_style((FONT, 15))
        .bold_line_style(RGBColor(215, 215, 215))
        .light_line_style(RGBColor(240, 240, 240))
        .x_labels(x_labels)
        .y_labels(y_labels)
        .x_label_formatter(&x_fmt)
        .y_label_formatter(&y_fmt)
        .draw())?;
    let legend_pos = legend_corner(
        p,
        (x_range.0, x_range.1, y0, y1),
        chart.plotting_area().dim_in_pixel(),
    );
    draw_spans(&mut chart, p, (y0, y1))?;
    let columns = chart.plotting_area().dim_in_pixel().0 as usize;
    for s in &p.series {
        draw_series(&mut chart, s, x_range, (y0, y1), columns)?;
    }
    pe(chart
        .configure_series_labels()
        .position(legend_pos)
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK.mix(0.4))
        .label_font((FONT, 14))
        .draw())?;
    Ok(())
}

/// The x range of every series (at least 1 wide) and the y range of those that set it (a
/// clipped series does not, unless all are).
fn data_ranges(p: &Panel) -> ((f64, f64), Option<(f64, f64)>) {
    let x_range =
        finite_range(p.series.iter().flat_map(|s| s.x.iter().copied())).unwrap_or((0.0, 1.0));
    let x_range = if x_range.1 > x_range.0 {
        x_range
    } else {
        (x_range.0, x_range.0 + 1.0)
    };
    let all_clipped = p.series.iter().all(|s| s.clip);
    let y_data = finite_range(
        p.series
            .iter()
            .filter(|s| all_clipped || !s.clip)
            .flat_map(|s| s.points().into_iter().map(|q| q.1)),
    );
    (x_range, y_data)
}

/// The shaded time spans (mixer limited, failsafe) over the whole height.
fn draw_spans(chart: &mut Chart2, p: &Panel, (y0, y1): (f64, f64)) -> Result<()> {
    for sp in &p.spans {
        if sp.intervals.is_empty() {
            continue;
        }
        let fill = sp.color.mix(0.22).filled();
        let legend = sp.color.mix(0.4).filled();
        pe(chart.draw_series(
            sp.intervals
                .iter()
                .map(|&(a, b)| Rectangle::new([(a, y0), (b, y1)], fill)),
        ))?
        .label(sp.label.as_str())
        .legend(move |(x, y)| Rectangle::new([(x, y - 6), (x + 20, y + 6)], legend));
    }
    Ok(())
}

/// One series, decimated to the panel's pixel columns, with its legend entry.
fn draw_series<'a>(
    chart: &mut Chart2<'a, 'a>,
    s: &Series,
    x_range: (f64, f64),
    (y0, y1): (f64, f64),
    columns: usize,
) -> Result<()> {
    let mut pts = decimate(&s.points(), x_range, columns);
    if s.clip {
        pts.iter_mut().for_each(|q| q.1 = q.1.clamp(y0, y1));
    }
    if pts.is_empty() {
        return Ok(());
    }
    let color = s.color;
    let style = ShapeStyle {
        color: color.to_rgba(),
        filled: false,
        stroke_width: 2,
    };
    // Dashes on a chattering signal turn to noise: draw such a reference thin and solid.
    let dashed = s.stroke == Stroke::Dashed && !zigzags(&pts);
    let style = if s.stroke == Stroke::Dashed && !dashed {
        ShapeStyle {
            stroke_width: 1,
            ..style
        }
    } else {
        style
    };
    let anno = if dashed {
        pe(chart.draw_series(DashedLineSeries::new(pts, 7, 5, style)))?
    } else {
        pe(chart.draw_series(segments(&pts, style)))?
    };
    anno.label(s.label.as_str()).legend(move |(x, y)| {
        if dashed {
            PathElement::new(vec![(x, y), (x + 8, y), (x + 12, y), (x + 20, y)], style).into_dyn()
        } else {
            PathElement::new(vec![(x, y), (x + 20, y)], style).into_dyn()
        }
    });
    Ok(())
}

/// Whether a polyline turns back often (more than once per 40 points): a chattering signal.
pub(super) fn zigzags(pts: &[(f64, f64)]) -> bool {
    let turns = pts
        .windows(3)
        .filter(|w| (w[1].1 - w[0].1) * (w[2].1 - w[1].1) < 0.0)
        .count();
    turns * 40 > pts.len()
}

/// A wide line drawn segment by segment: plotters joins a wide polyline with miters, which
/// spike far out of the axes on a zigzagging signal (a rotor chattering at saturation).
pub(super) fn segments<C: Copy + 'static>(pts: &[C], style: ShapeStyle) -> Vec<PathElement<C>> {
    if pts.len() == 1 {
        return vec![PathElement::new(vec![pts[0]], style)];
    }
    pts.windows(2)
        .map(|w| PathElement::new(vec![w[0], w[1]], style))
        .collect()
}

/// Min, max, first and last point per pixel column (M4): a dense signal keeps its envelope
/// with at most four points per column, so drawing cost no longer grows with the run length.
pub(super) fn decimate(
    pts: &[(f64, f64)],
    (x0, x1): (f64, f64),
    columns: usize,
) -> Vec<(f64, f64)> {
    if pts.len() <= 4 * columns.max(1) || x1 <= x0 {
        return pts.to_vec();
    }
    let col = |x: f64| (((x - x0) / (x1 - x0)) * columns as f64).floor() as i64;
    let mut out = Vec::with_capacity(4 * columns);
    let mut i = 0;
    while i < pts.len() {
        let c = col(pts[i].0);
        let mut j = i;
        let (mut lo, mut hi) = (i, i);
        while j < pts.len() && col(pts[j].0) == c {
            if pts[j].1 < pts[lo].1 {
                lo = j;
            }
            if pts[j].1 > pts[hi].1 {
                hi = j;
            }
            j += 1;
        }
        let mut keep = [i, lo, hi, j - 1];
        keep.sort_unstable();
        for (k, &idx) in keep.iter().enumerate() {
            if k == 0 || idx != keep[k - 1] {
                out.push(pts[idx]);
            }
        }
        i = j;
    }
    out
}

/// Tick labels with as many decimals as the tick step needs, and no "-0".
pub(super) fn tick_formatter(step: f64) -> impl Fn(&f64) -> String {
    let decimals = if step > 0.0 && step.is_finite() {
        (-step.log10()).ceil().clamp(0.0, 6.0) as usize
    } else {
        2
    };
    move |v: &f64| {
        if step.is_finite() && step > 0.0 && step < 1e-6 {
            return format!("{v:.2e}");
        }
        let s = format!("{v:.decimals$}");
        if s.starts_with('-') && s[1..].chars().all(|c| c == '0' || c == '.') {
            s[1..].to_string()
        } else {
            s
        }
    }
}

/// The legend corner that covers the fewest data points, estimated from the legend's size.
pub(super) fn legend_corner(
    p: &Panel,
    (x0, x1, y0, y1): (f64, f64, f64, f64),
    (w, h): (u32, u32),
) -> SeriesLabelPosition {
    let entries = p.series.len() + p.spans.iter().filter(|s| !s.intervals.is_empty()).count();
    let longest = p
        .series
        .iter()
        .map(|s| s.label.chars().count())
        .chain(p.spans.iter().map(|s| s.label.chars().count()))
        .max()
        .unwrap_or(0);
    // Pixels: swatch and padding plus about 8 px per character at 14 px; 20 px per row.
    let bw = (50.0 + 8.0 * longest as f64) / w.max(1) as f64;
    let bh = (20.0 * entries as f64 + 16.0) / h.max(1) as f64;
    let corners = [
        (
            SeriesLabelPosition::UpperRight,
            1.0 - bw,
            1.0,
            1.0 - bh,
            1.0,
        ),
        (SeriesLabelPosition::UpperLeft, 0.0, bw, 1.0 - bh, 1.0),
        (SeriesLabelPosition::LowerRight, 1.0 - bw, 1.0, 0.0, bh),
        (SeriesLabelPosition::LowerLeft, 0.0, bw, 0.0, bh),
    ];
    let mut counts = [0usize; 4];
    for s in &p.series {
        // Every few points is enough to see which corner is crowded.
        let step = (s.x.len() / 2000).max(1);
        for (x, y) in s.x.iter().zip(&s.y).step_by(step) {
            let u = (x - x0) / (x1 - x0);
            let v = (y - y0) / (y1 - y0);
            for (k, c) in corners.iter().enumerate() {
                if u >= c.1 && u <= c.2 && v >= c.3 && v <= c.4 {
                    counts[k] += 1;
                }
            }
        }
    }
    let best = (0..4).min_by_key(|&k| counts[k]).unwrap_or(0);
    corners
        .into_iter()
        .nth(best)
        .map_or(SeriesLabelPosition::UpperRight, |c| c.0)
}

/// A figure of panels on a grid (row-major), with a title naming the study.
pub(super) fn figure(
    path: &Path,
    size: (u32, u32),
    title: &str,
    grid: (usize, usize),
    panels: &[Panel],
    x_label: &str,
) -> Result<PathBuf> {
    {
        let root = BitMapBackend::new(path, size).into_drawing_area();
        pe(root.fill(&WHITE))?;
        let body = pe(root.titled(title, (FONT, 24)))?;
        for (area, p) in body.split_evenly(grid).iter().zip(panels) {
            draw_panel(area, p, x_label)?;
        }
        pe(root.present())?;
    }
    Ok(path.to_path_buf())
}

/// Intervals where a 0/1 flag column is set; gaps shorter than `merge` are bridged so a
/// flickering flag draws a few bands rather than thousands.
pub(super) fn flag_intervals(t: &[f64], flag: &[f64], merge: f64) -> Vec<(f64, f64)> {
    let dt = if t.len() > 1 {
        (t[t.len() - 1] - t[0]) / (t.len() - 1) as f64
    } else {
        0.0
    };
    let mut out: Vec<(f64, f64)> = Vec::new();
    for (&ti, &f) in t.iter().zip(flag) {
        if f > 0.5 {
            match out.last_mut() {
                Some(last) if ti - last.1 <= merge.max(dt * 1.5) => last.1 = ti + dt,
                _ => out.push((ti, ti + dt)),
            }
        }
    }
    out
}

pub(super) fn fraction_set(flag: &[f64]) -> f64 {
    if flag.is_empty() {
        0.0
    } else {
        flag.iter().filter(|&&f| f > 0.5).count() as f64 / flag.len() as f64
    }
}
