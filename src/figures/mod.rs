//! PNG figures from a run directory (`trajectory.csv`, `summary.json`), after the paper's
//! Figs. 7-11, and overlays comparing several runs (model vs baseline, beta sweep, sim vs run).
//!
//! One run (written into its directory):
//! - `tracking_leader.png`, `tracking_follower.png`: x, y, z, yaw reference vs response (Figs. 7/8)
//! - `path3d.png`: 3D path of both UAMs with the leader-follower line at a few instants (Fig. 9)
//! - `wrench.png`: gripper forces and torques of both UAMs, world frame (Figs. 10/11)
//! - `object.png`: force-sum check F_z^l + F_z^f vs expected, internal force, separation change
//! - `rotors.png`: rotor speeds, mixer saturation and failsafe shaded
//! - `joints.png`: arm joint angles
//!
//! Several runs (written into `out_dir`): `compare_tracking.png`, `compare_errors.png`,
//! `compare_forces.png`, `compare_rotors.png`, `compare_path3d.png`; a diverged run is drawn
//! clamped to the axes of the runs that held.
//!
//! Columns are found by header name, so extra columns written later do not break the reader.
//! Text is drawn with ab_glyph from a TTF loaded at run time (plotters embeds no font):
//! `DEFAULT_FONT` (Debian package `fonts-dejavu-core`) or the file named by `UAM_FONT`.

use anyhow::{anyhow, bail, Context, Result};
use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::register_font;
use std::fmt::Display;
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

/// Default font: Debian's `fonts-dejavu-core`. `UAM_FONT` overrides it.
pub const DEFAULT_FONT: &str = "/usr/share/fonts/truetype/dejavu/DejaVuSans.ttf";
const FONT: &str = "sans-serif";

pub use uam_plant::trajectory::Trajectory;

/// A run directory: its trajectory and (if present) its summary.
#[derive(Debug, Clone)]
pub struct Run {
    pub dir: PathBuf,
    /// The directory's last path component.
    pub name: String,
    pub summary: Option<serde_json::Value>,
    pub traj: Trajectory,
}

impl Run {
    pub fn load(dir: &Path) -> Result<Self> {
        let traj = Trajectory::read(&dir.join("trajectory.csv"))?;
        let summary = read_summary(dir)?;
        let name = dir
            .canonicalize()
            .unwrap_or_else(|_| dir.to_path_buf())
            .file_name()
            .map_or_else(
                || dir.display().to_string(),
                |s| s.to_string_lossy().into_owned(),
            );
        Ok(Self {
            dir: dir.to_path_buf(),
            name,
            summary,
            traj,
        })
    }

    pub fn summary_str(&self, key: &str) -> Option<String> {
        let v = self.summary.as_ref()?.get(key)?;
        match v {
            serde_json::Value::String(s) => Some(s.clone()),
            serde_json::Value::Null => None,
            other => Some(other.to_string()),
        }
    }

    pub fn summary_f64(&self, key: &str) -> Option<f64> {
        self.summary.as_ref()?.get(key)?.as_f64()
    }

    /// "Study I · model controller · rigid object · β = 1", from summary.json (dir name if absent).
    pub fn title(&self) -> String {
        let Some(scn) = self.summary_str("scenario") else {
            return self.name.clone();
        };
        let mut parts = vec![study_name(&scn)];
        if let Some(c) = self.summary_str("controller") {
            parts.push(format!("{c} controller"));
        }
        if let Some(o) = self.summary_str("object") {
            parts.push(format!("{o} object"));
        }
        if let Some(b) = self.summary_f64("beta") {
            parts.push(format!("β = {b}"));
        }
        if self
            .summary
            .as_ref()
            .and_then(|s| s.get("diverged"))
            .and_then(|d| d.as_bool())
            == Some(true)
        {
            parts.push("DIVERGED".into());
        }
        parts.join(" · ")
    }
}

/// Reads DIR/summary.json; absent is fine (plots still work), unreadable or invalid is an error.
pub fn read_summary(dir: &Path) -> Result<Option<serde_json::Value>> {
    let p = dir.join("summary.json");
    if !p.exists() {
        return Ok(None);
    }
    let text =
        std::fs::read_to_string(&p).map_err(|e| anyhow!("cannot read {}: {e}", p.display()))?;
    let v =
        serde_json::from_str(&text).map_err(|e| anyhow!("{}: invalid JSON: {e}", p.display()))?;
    Ok(Some(v))
}

/// The paper's study names for our scenario names.
pub fn study_name(scenario: &str) -> String {
    match scenario {
        "study1" => "Study I".into(),
        "study2" => "Study II".into(),
        "study3" => "Study III".into(),
        "trajectory" => "Trajectory file".into(),
        other => format!("scenario {other}"),
    }
}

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

/// One run: its figures in its own dir. Several runs: overlay figures in `out_dir`.
/// Returns the paths written.
pub fn plot_runs(dirs: &[PathBuf], out_dir: &Path) -> Result<Vec<PathBuf>> {
    if dirs.is_empty() {
        bail!("no run directories to plot");
    }
    ensure_font()?;
    let runs = dirs
        .iter()
        .map(|d| Run::load(d))
        .collect::<Result<Vec<_>>>()?;
    for r in &runs {
        if r.traj.is_empty() {
            bail!("{}: no data rows", r.traj.source().display());
        }
    }
    if let [run] = runs.as_slice() {
        plot_single(run, &run.dir)
    } else {
        std::fs::create_dir_all(out_dir)
            .with_context(|| format!("cannot create {}", out_dir.display()))?;
        plot_compare(&runs, out_dir)
    }
}

// ---------------------------------------------------------------------------------------------
// Drawing primitives

type Area<'a> = DrawingArea<BitMapBackend<'a>, Shift>;
/// A point in plotters' 3D chart: (world x, world z, world y).
type P3 = (f64, f64, f64);

/// plotters' errors are not Send + Sync; keep their message.
fn pe<T, E: Display>(r: std::result::Result<T, E>) -> Result<T> {
    r.map_err(|e| anyhow!("plotting failed: {e}"))
}

const BLUE_T: RGBColor = RGBColor(31, 119, 180);
const ORANGE_T: RGBColor = RGBColor(255, 127, 14);
const GREEN_T: RGBColor = RGBColor(44, 160, 44);
const RED_T: RGBColor = RGBColor(214, 39, 40);
const PURPLE_T: RGBColor = RGBColor(148, 103, 189);
const BROWN_T: RGBColor = RGBColor(140, 86, 75);
const PINK_T: RGBColor = RGBColor(227, 119, 194);
const GRAY_T: RGBColor = RGBColor(127, 127, 127);
const OLIVE_T: RGBColor = RGBColor(188, 189, 34);
const CYAN_T: RGBColor = RGBColor(23, 190, 207);
const PALETTE: [RGBColor; 10] = [
    BLUE_T, ORANGE_T, GREEN_T, RED_T, PURPLE_T, BROWN_T, PINK_T, GRAY_T, OLIVE_T, CYAN_T,
];
/// x, y, z components.
const XYZ: [RGBColor; 3] = [RED_T, GREEN_T, BLUE_T];

#[derive(Clone, Copy, PartialEq)]
enum Stroke {
    Solid,
    Dashed,
}

struct Series<'a> {
    label: String,
    x: &'a [f64],
    y: Vec<f64>,
    color: RGBColor,
    stroke: Stroke,
    /// A diverged run in an overlay: kept out of the axis range and clamped to it, so the
    /// runs that held stay readable.
    clip: bool,
}

impl<'a> Series<'a> {
    fn solid(label: impl Into<String>, x: &'a [f64], y: Vec<f64>, color: RGBColor) -> Self {
        Self {
            label: label.into(),
            x,
            y,
            color,
            stroke: Stroke::Solid,
            clip: false,
        }
    }
    fn dashed(label: impl Into<String>, x: &'a [f64], y: Vec<f64>, color: RGBColor) -> Self {
        Self {
            label: label.into(),
            x,
            y,
            color,
            stroke: Stroke::Dashed,
            clip: false,
        }
    }
    fn clipped(mut self, clip: bool) -> Self {
        self.clip = clip;
        self
    }
    /// Finite points only: a diverged run's NaN/inf tail must not wreck the axes.
    fn points(&self) -> Vec<(f64, f64)> {
        self.x
            .iter()
            .zip(&self.y)
            .filter(|(a, b)| a.is_finite() && b.is_finite())
            .map(|(a, b)| (*a, *b))
            .collect()
    }
}

/// Shaded time intervals (mixer saturation, failsafe).
struct Spans {
    label: String,
    color: RGBColor,
    intervals: Vec<(f64, f64)>,
}

struct Panel<'a> {
    caption: String,
    y_label: String,
    series: Vec<Series<'a>>,
    spans: Vec<Spans>,
}

impl<'a> Panel<'a> {
    fn new(caption: impl Into<String>, y_label: impl Into<String>) -> Self {
        Self {
            caption: caption.into(),
            y_label: y_label.into(),
            series: Vec::new(),
            spans: Vec::new(),
        }
    }
    fn with(mut self, s: Series<'a>) -> Self {
        self.series.push(s);
        self
    }
}

fn finite_range(vals: impl Iterator<Item = f64>) -> Option<(f64, f64)> {
    vals.filter(|v| v.is_finite())
        .fold(None, |acc, v| match acc {
            None => Some((v, v)),
            Some((lo, hi)) => Some((lo.min(v), hi.max(v))),
        })
}

/// Pads a data range so lines do not sit on the frame and a constant signal still has an axis.
fn padded((lo, hi): (f64, f64)) -> (f64, f64) {
    let span = hi - lo;
    let pad = if span <= 1e-12 * hi.abs().max(1.0) {
        (hi.abs() * 0.05).max(0.05)
    } else {
        span * 0.08
    };
    (lo - pad, hi + pad)
}

fn draw_panel(area: &Area, p: &Panel, x_label: &str) -> Result<()> {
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
    let columns = chart.plotting_area().dim_in_pixel().0 as usize;
    for s in &p.series {
        let mut pts = decimate(&s.points(), x_range, columns);
        if s.clip {
            pts.iter_mut().for_each(|q| q.1 = q.1.clamp(y0, y1));
        }
        if pts.is_empty() {
            continue;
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
                PathElement::new(vec![(x, y), (x + 8, y), (x + 12, y), (x + 20, y)], style)
                    .into_dyn()
            } else {
                PathElement::new(vec![(x, y), (x + 20, y)], style).into_dyn()
            }
        });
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

/// Whether a polyline turns back often (more than once per 40 points): a chattering signal.
fn zigzags(pts: &[(f64, f64)]) -> bool {
    let turns = pts
        .windows(3)
        .filter(|w| (w[1].1 - w[0].1) * (w[2].1 - w[1].1) < 0.0)
        .count();
    turns * 40 > pts.len()
}

/// A wide line drawn segment by segment: plotters joins a wide polyline with miters, which
/// spike far out of the axes on a zigzagging signal (a rotor chattering at saturation).
fn segments<C: Copy + 'static>(pts: &[C], style: ShapeStyle) -> Vec<PathElement<C>> {
    if pts.len() == 1 {
        return vec![PathElement::new(vec![pts[0]], style)];
    }
    pts.windows(2)
        .map(|w| PathElement::new(vec![w[0], w[1]], style))
        .collect()
}

/// Min, max, first and last point per pixel column (M4): a dense signal keeps its envelope
/// with at most four points per column, so drawing cost no longer grows with the run length.
fn decimate(pts: &[(f64, f64)], (x0, x1): (f64, f64), columns: usize) -> Vec<(f64, f64)> {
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
fn tick_formatter(step: f64) -> impl Fn(&f64) -> String {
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
fn legend_corner(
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
fn figure(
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
fn flag_intervals(t: &[f64], flag: &[f64], merge: f64) -> Vec<(f64, f64)> {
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

fn fraction_set(flag: &[f64]) -> f64 {
    if flag.is_empty() {
        0.0
    } else {
        flag.iter().filter(|&&f| f > 0.5).count() as f64 / flag.len() as f64
    }
}

const SIDES: [(&str, &str); 2] = [("l_", "leader"), ("f_", "follower")];

fn deg(v: &[f64]) -> Vec<f64> {
    v.iter().map(|x| x.to_degrees()).collect()
}

/// Separation of the two UAVs minus its initial value (m): how much the formation stretched.
fn separation_change(tr: &Trajectory) -> Result<Vec<f64>> {
    let l = [tr.col("l_x")?, tr.col("l_y")?, tr.col("l_z")?];
    let f = [tr.col("f_x")?, tr.col("f_y")?, tr.col("f_z")?];
    let d: Vec<f64> = (0..tr.len())
        .map(|i| {
            ((f[0][i] - l[0][i]).powi(2)
                + (f[1][i] - l[1][i]).powi(2)
                + (f[2][i] - l[2][i]).powi(2))
            .sqrt()
        })
        .collect();
    let d0 = d.first().copied().unwrap_or(0.0);
    Ok(d.iter().map(|x| x - d0).collect())
}

/// ‖p − p_ref‖ for one UAV (m).
fn position_error(tr: &Trajectory, p: &str) -> Result<Vec<f64>> {
    let a = [
        tr.col(&format!("{p}x"))?,
        tr.col(&format!("{p}y"))?,
        tr.col(&format!("{p}z"))?,
    ];
    let r = [
        tr.col(&format!("{p}xr"))?,
        tr.col(&format!("{p}yr"))?,
        tr.col(&format!("{p}zr"))?,
    ];
    Ok((0..tr.len())
        .map(|i| {
            ((a[0][i] - r[0][i]).powi(2)
                + (a[1][i] - r[1][i]).powi(2)
                + (a[2][i] - r[2][i]).powi(2))
            .sqrt()
        })
        .collect())
}

fn max_rotor(tr: &Trajectory, p: &str) -> Result<Vec<f64>> {
    let r = (1..=4)
        .map(|i| tr.col(&format!("{p}rotor{i}")))
        .collect::<Result<Vec<_>>>()?;
    Ok((0..tr.len())
        .map(|i| r.iter().map(|c| c[i]).fold(f64::NEG_INFINITY, f64::max))
        .collect())
}

// ---------------------------------------------------------------------------------------------
// One run

fn plot_single(run: &Run, out: &Path) -> Result<Vec<PathBuf>> {
    let tr = &run.traj;
    let t = tr.col("t")?;
    let title = run.title();
    let xl = "time (s)";
    let mut written = Vec::new();

    // Figs. 7/8: reference vs response per axis.
    for (p, who) in SIDES {
        let mut panels = Vec::new();
        for (axis, unit) in [("x", "m"), ("y", "m"), ("z", "m")] {
            panels.push(
                Panel::new(format!("{who} {axis}"), format!("{axis} ({unit})"))
                    .with(Series::dashed(
                        "reference",
                        t,
                        tr.col(&format!("{p}{axis}r"))?.to_vec(),
                        BLACK,
                    ))
                    .with(Series::solid(
                        "response",
                        t,
                        tr.col(&format!("{p}{axis}"))?.to_vec(),
                        BLUE_T,
                    )),
            );
        }
        panels.push(
            Panel::new(format!("{who} yaw"), "yaw (deg)")
                .with(Series::dashed(
                    "reference",
                    t,
                    deg(tr.col(&format!("{p}yawr"))?),
                    BLACK,
                ))
                .with(Series::solid(
                    "response",
                    t,
                    deg(tr.col(&format!("{p}yaw"))?),
                    BLUE_T,
                )),
        );
        let path = out.join(format!("tracking_{who}.png"));
        written.push(figure(
            &path,
            (1200, 1300),
            &format!("{title}: {who} reference vs response"),
            (4, 1),
            &panels,
            xl,
        )?);
    }

    written.push(path3d(
        &[run],
        &out.join("path3d.png"),
        &format!("{title}: 3D path of both UAMs"),
    )?);

    // Figs. 10/11: gripper wrench (force on the gripper by the object, world frame).
    let mut panels = Vec::new();
    for (kind, comps, unit, name) in [
        ("f", ["fx", "fy", "fz"], "N", "force"),
        ("t", ["tx", "ty", "tz"], "N m", "torque"),
    ] {
        for (p, who) in SIDES {
            let mut panel = Panel::new(format!("{who} gripper {name}"), format!("{name} ({unit})"));
            for ((comp, axis), color) in comps.iter().zip(["x", "y", "z"]).zip(XYZ) {
                panel = panel.with(Series::solid(
                    format!("{kind}_{axis}"),
                    t,
                    tr.col(&format!("{p}{comp}"))?.to_vec(),
                    color,
                ));
            }
            panels.push(panel);
        }
    }
    let path = out.join("wrench.png");
    written.push(figure(
        &path,
        (1500, 1000),
        &format!("{title}: wrench on the grippers by the object (world)"),
        (2, 2),
        &panels,
        xl,
    )?);

    // Object: Fig. 11's force-sum check, internal force, formation stretch.
    let panels = vec![
        Panel::new("force sum check: F_z^l + F_z^f", "force (N)")
            .with(Series::solid(
                "measured F_z^l + F_z^f",
                t,
                tr.col("force_sum_z")?.to_vec(),
                BLUE_T,
            ))
            .with(Series::dashed(
                "expected",
                t,
                tr.col("force_sum_expected_z")?.to_vec(),
                BLACK,
            )),
        Panel::new("internal force in the beam (tension positive)", "force (N)").with(
            Series::solid(
                "internal force",
                t,
                tr.col("internal_force")?.to_vec(),
                PURPLE_T,
            ),
        ),
        Panel::new(
            "formation: UAV separation change ‖p_f − p_l‖ − d₀",
            "change (m)",
        )
        .with(Series::solid(
            "separation change",
            t,
            separation_change(tr)?,
            ORANGE_T,
        )),
    ];
    let path = out.join("object.png");
    written.push(figure(
        &path,
        (1200, 1100),
        &format!("{title}: object forces and formation"),
        (3, 1),
        &panels,
        xl,
    )?);

    // Rotor speeds with mixer saturation and failsafe shaded.
    let mut panels = Vec::new();
    for (p, who) in SIDES {
        let sat = tr.col(&format!("{p}sat"))?;
        let fs = tr.col(&format!("{p}failsafe"))?;
        let merge = (t[t.len() - 1] - t[0]) * 0.002;
        let mut panel = Panel::new(
            format!(
                "{who} rotor speeds (mixer limited in {:.1}% of periods)",
                100.0 * fraction_set(sat)
            ),
            "rotor speed (rad/s)",
        );
        for i in 1..=4 {
            panel = panel.with(Series::solid(
                format!("rotor {i}"),
                t,
                tr.col(&format!("{p}rotor{i}"))?.to_vec(),
                PALETTE[i - 1],
            ));
        }
        panel.spans.push(Spans {
            label: "mixer limited".into(),
            color: RED_T,
            intervals: flag_intervals(t, sat, merge),
        });
        panel.spans.push(Spans {
            label: "failsafe".into(),
            color: GRAY_T,
            intervals: flag_intervals(t, fs, merge),
        });
        panels.push(panel);
    }
    let path = out.join("rotors.png");
    written.push(figure(
        &path,
        (1200, 900),
        &format!("{title}: rotor speeds"),
        (2, 1),
        &panels,
        xl,
    )?);

    // Joint angles.
    let mut panels = Vec::new();
    for (p, who) in SIDES {
        let mut panel = Panel::new(format!("{who} arm joints"), "joint angle (deg)");
        for i in 1..=tr.joints(p) {
            panel = panel.with(Series::solid(
                format!("q{i}"),
                t,
                deg(tr.col(&format!("{p}q{i}"))?),
                PALETTE[(i - 1) % PALETTE.len()],
            ));
        }
        panels.push(panel);
    }
    let path = out.join("joints.png");
    written.push(figure(
        &path,
        (1200, 900),
        &format!("{title}: arm joint angles"),
        (2, 1),
        &panels,
        xl,
    )?);

    Ok(written)
}

/// Fig. 9: 3D path of both UAMs. plotters' 3D y axis is vertical, so world z is drawn on it.
fn path3d(runs: &[&Run], path: &Path, title: &str) -> Result<PathBuf> {
    let mut xs = Vec::new();
    let mut ys = Vec::new();
    let mut zs = Vec::new();
    for r in runs {
        for p in ["l_", "f_"] {
            xs.extend_from_slice(r.traj.col(&format!("{p}x"))?);
            ys.extend_from_slice(r.traj.col(&format!("{p}y"))?);
            zs.extend_from_slice(r.traj.col(&format!("{p}z"))?);
        }
    }
    // Equal spans in x and y so the horizontal path is not distorted; z gets its own range
    // (at least 1 m) because the studies move far less vertically.
    let rx = finite_range(xs.into_iter()).unwrap_or((0.0, 1.0));
    let ry = finite_range(ys.into_iter()).unwrap_or((0.0, 1.0));
    let rz = finite_range(zs.into_iter()).unwrap_or((0.0, 1.0));
    let half = [rx, ry].iter().map(|r| r.1 - r.0).fold(0.5, f64::max) * 0.55;
    let half_z = ((rz.1 - rz.0) * 0.55).max(0.5);
    let mid = |r: (f64, f64)| (r.0 + r.1) / 2.0;
    let (cx, cy, cz) = (mid(rx), mid(ry), mid(rz));
    let (x0, x1, y0, y1, z0, z1) = (
        cx - half,
        cx + half,
        cy - half,
        cy + half,
        cz - half_z,
        cz + half_z,
    );

    {
        let root = BitMapBackend::new(path, (1200, 1000)).into_drawing_area();
        pe(root.fill(&WHITE))?;
        let mut chart = pe(ChartBuilder::on(&root)
            .caption(title, (FONT, 24))
            .margin(20)
            .build_cartesian_3d(x0..x1, z0..z1, y0..y1))?;
        chart.with_projection(|mut pb| {
            pb.yaw = 0.6;
            pb.pitch = 0.35;
            pb.scale = 0.85;
            pb.into_matrix()
        });
        // About 10 ticks per axis (plotters' default count).
        let fx = tick_formatter((x1 - x0) / 10.0);
        let fy = tick_formatter((y1 - y0) / 10.0);
        let fz = tick_formatter((z1 - z0) / 10.0);
        pe(chart
            .configure_axes()
            .x_formatter(&fx)
            .y_formatter(&fz)
            .z_formatter(&fy)
            .label_style((FONT, 13))
            .light_grid_style(RGBColor(235, 235, 235))
            .bold_grid_style(RGBColor(200, 200, 200))
            .max_light_lines(3)
            .draw())?;
        // 3D axes have no descriptions in plotters: put the names beside the tick labels,
        // which for this view run along (x, z_min, y_max), (x_max, z_min, y) and (x_min, z, y_max).
        let lab = (FONT, 17).into_font().color(&BLACK);
        for (text, at, dx, dy) in [
            ("x (m)", ((x0 + x1) / 2.0, z0, y1), -60, 30),
            ("y (m)", (x1, z0, (y0 + y1) / 2.0), 40, 30),
            ("z (m)", (x0, z1, y1), -20, -30),
        ] {
            pe(chart.draw_series(std::iter::once(
                EmptyElement::at(at) + Text::new(text, (dx, dy), lab.clone()),
            )))?;
        }

        let single = runs.len() == 1;
        for (k, r) in runs.iter().enumerate() {
            let tr = &r.traj;
            let pts = |p: &str, suffix: &str| -> Result<Vec<(f64, f64, f64)>> {
                let x = tr.col(&format!("{p}x{suffix}"))?;
                let y = tr.col(&format!("{p}y{suffix}"))?;
                let z = tr.col(&format!("{p}z{suffix}"))?;
                // A few thousand points are plenty for a path drawn across ~1000 pixels.
                let stride = (tr.len() / 4000).max(1);
                Ok((0..tr.len())
                    .step_by(stride)
                    .filter(|&i| x[i].is_finite() && y[i].is_finite() && z[i].is_finite())
                    .map(|i| (x[i], z[i], y[i]))
                    .collect())
            };
            let (cl, cf) = if single {
                (BLUE_T, ORANGE_T)
            } else {
                (PALETTE[k % PALETTE.len()], PALETTE[k % PALETTE.len()])
            };
            let tag = if single {
                String::new()
            } else {
                format!(" ({})", r.name)
            };
            if k == 0 {
                let style = ShapeStyle {
                    color: BLACK.to_rgba(),
                    filled: false,
                    stroke_width: 1,
                };
                pe(chart.draw_series(DashedLineSeries::new(pts("l_", "r")?, 6, 5, style)))?
                    .label("leader reference")
                    .legend(move |(x, y)| {
                        PathElement::new(vec![(x, y), (x + 8, y), (x + 12, y), (x + 20, y)], style)
                    });
            }
            let ls = ShapeStyle {
                color: cl.to_rgba(),
                filled: false,
                stroke_width: 2,
            };
            let fs = ShapeStyle {
                color: cf.mix(if single { 1.0 } else { 0.55 }),
                filled: false,
                stroke_width: 2,
            };
            pe(chart.draw_series(segments(&pts("l_", "")?, ls)))?
                .label(format!("leader{tag}"))
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], ls));
            pe(chart.draw_series(segments(&pts("f_", "")?, fs)))?
                .label(format!("follower{tag}"))
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], fs));

            // The beam's span between the two UAVs at a few instants shows the formation.
            if single {
                // Pairs at the same instant, both finite (a diverged tail may be NaN).
                let col = |name: &str| tr.col(name);
                let (lx, ly, lz) = (col("l_x")?, col("l_y")?, col("l_z")?);
                let (fx, fy, fz) = (col("f_x")?, col("f_y")?, col("f_z")?);
                let pairs: Vec<(P3, P3)> = (0..tr.len())
                    .map(|i| ((lx[i], lz[i], ly[i]), (fx[i], fz[i], fy[i])))
                    .filter(|(a, b)| [a.0, a.1, a.2, b.0, b.1, b.2].iter().all(|v| v.is_finite()))
                    .collect();
                let Some(&first) = pairs.first() else {
                    continue;
                };
                let last = pairs[pairs.len() - 1];
                let every = (pairs.len() / 8).max(1);
                let beam = ShapeStyle {
                    color: GRAY_T.mix(0.8),
                    filled: false,
                    stroke_width: 2,
                };
                pe(chart.draw_series(
                    pairs
                        .iter()
                        .step_by(every)
                        .chain(std::iter::once(&last))
                        .map(|&(a, b)| PathElement::new(vec![a, b], beam)),
                ))?
                .label("leader–follower line (8 instants)")
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], beam));
                let start = ShapeStyle {
                    color: BLACK.to_rgba(),
                    filled: true,
                    stroke_width: 1,
                };
                pe(chart.draw_series(
                    [first.0, first.1]
                        .into_iter()
                        .map(|p| Circle::new(p, 5, start)),
                ))?
                .label("start")
                .legend(move |(x, y)| Circle::new((x + 10, y), 5, start));
            }
        }
        pe(chart
            .configure_series_labels()
            .position(SeriesLabelPosition::UpperRight)
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK.mix(0.4))
            .label_font((FONT, 15))
            .draw())?;
        pe(root.present())?;
    }
    Ok(path.to_path_buf())
}

// ---------------------------------------------------------------------------------------------
// Several runs

/// Legend labels: the summary fields that differ between the runs (controller, beta, ...) when
/// they tell the runs apart, else the directory names (e.g. sim vs run of one scenario).
pub fn run_labels(runs: &[Run]) -> Vec<String> {
    let keys = ["scenario", "controller", "object", "beta"];
    let differing: Vec<&str> = keys
        .iter()
        .copied()
        .filter(|k| {
            let vals: Vec<Option<String>> = runs.iter().map(|r| r.summary_str(k)).collect();
            vals.iter().any(|v| v != &vals[0])
        })
        .collect();
    let labels: Vec<String> = runs
        .iter()
        .map(|r| {
            differing
                .iter()
                .filter_map(|k| {
                    let v = r.summary_str(k)?;
                    Some(match *k {
                        "beta" => format!("β = {v}"),
                        "scenario" => study_name(&v),
                        "object" => format!("{v} object"),
                        _ => v,
                    })
                })
                .collect::<Vec<_>>()
                .join(", ")
        })
        .collect();
    let unique = labels
        .iter()
        .enumerate()
        .all(|(i, a)| !a.is_empty() && labels[..i].iter().all(|b| b != a));
    if unique && !differing.is_empty() {
        labels
    } else {
        runs.iter().map(|r| r.name.clone()).collect()
    }
}

/// Title for an overlay: the study and what is compared.
fn compare_title(runs: &[Run]) -> String {
    let scen: Vec<Option<String>> = runs.iter().map(|r| r.summary_str("scenario")).collect();
    let study = match &scen[0] {
        Some(s) if scen.iter().all(|x| x == &scen[0]) => study_name(s),
        _ => "comparison".into(),
    };
    let labels = run_labels(runs);
    let joined = labels.join(" vs ");
    // Long legends would run off the title line; the legend names the runs anyway.
    if joined.chars().count() > 60 {
        format!("{study}: {} runs", runs.len())
    } else {
        format!("{study}: {joined}")
    }
}

fn plot_compare(runs: &[Run], out: &Path) -> Result<Vec<PathBuf>> {
    let title = compare_title(runs);
    let diverged: Vec<bool> = runs
        .iter()
        .map(|r| {
            r.summary
                .as_ref()
                .and_then(|s| s.get("diverged"))
                .and_then(|d| d.as_bool())
                == Some(true)
        })
        .collect();
    let labels: Vec<String> = run_labels(runs)
        .into_iter()
        .zip(&diverged)
        .map(|(l, &d)| {
            if d {
                format!("{l} (diverged, clipped)")
            } else {
                l
            }
        })
        .collect();
    let xl = "time (s)";
    let color = |k: usize| PALETTE[k % PALETTE.len()];
    // The reference is drawn once, from the longest run that did not diverge (a diverged
    // run stops early).
    let reference_run = runs
        .iter()
        .zip(&diverged)
        .filter(|(_, &d)| !d)
        .map(|(r, _)| r)
        .max_by_key(|r| r.traj.len())
        .unwrap_or(&runs[0]);
    // One run's line in an overlay.
    let rs = |k: usize, x, y| Series::solid(labels[k].clone(), x, y, color(k)).clipped(diverged[k]);
    let mut written = Vec::new();

    // Tracking: leader (with the reference) and follower responses.
    let mut panels = Vec::new();
    for (axis, unit) in [("x", "m"), ("y", "m"), ("z", "m"), ("yaw", "deg")] {
        for (p, who) in SIDES {
            let mut panel = Panel::new(format!("{who} {axis}"), format!("{axis} ({unit})"));
            let conv = |v: &[f64]| if axis == "yaw" { deg(v) } else { v.to_vec() };
            if p == "l_" {
                let r0 = &reference_run.traj;
                panel = panel.with(Series::dashed(
                    "reference",
                    r0.col("t")?,
                    conv(r0.col(&format!("l_{axis}r"))?),
                    BLACK,
                ));
            }
            for (k, r) in runs.iter().enumerate() {
                panel = panel.with(rs(
                    k,
                    r.traj.col("t")?,
                    conv(r.traj.col(&format!("{p}{axis}"))?),
                ));
            }
            panels.push(panel);
        }
    }
    let path = out.join("compare_tracking.png");
    written.push(figure(
        &path,
        (1600, 1400),
        &format!("{title}: tracking"),
        (4, 2),
        &panels,
        xl,
    )?);

    // Errors: leader tracking error and formation stretch.
    let mut e_l = Panel::new("leader position error ‖p_l − p_l,ref‖", "error (m)");
    let mut e_f = Panel::new(
        "formation: UAV separation change ‖p_f − p_l‖ − d₀",
        "change (m)",
    );
    let mut fi = Panel::new("internal force in the beam (tension positive)", "force (N)");
    let mut fs = Panel::new("force sum error (F_z^l + F_z^f) − expected", "force (N)");
    for (k, r) in runs.iter().enumerate() {
        let tr = &r.traj;
        let t = tr.col("t")?;
        e_l = e_l.with(rs(k, t, position_error(tr, "l_")?));
        e_f = e_f.with(rs(k, t, separation_change(tr)?));
        fi = fi.with(rs(k, t, tr.col("internal_force")?.to_vec()));
        let s = tr.col("force_sum_z")?;
        let e = tr.col("force_sum_expected_z")?;
        fs = fs.with(rs(k, t, s.iter().zip(e).map(|(a, b)| a - b).collect()));
    }
    let path = out.join("compare_errors.png");
    written.push(figure(
        &path,
        (1200, 900),
        &format!("{title}: errors"),
        (2, 1),
        &[e_l, e_f],
        xl,
    )?);
    let path = out.join("compare_forces.png");
    written.push(figure(
        &path,
        (1200, 900),
        &format!("{title}: object forces"),
        (2, 1),
        &[fi, fs],
        xl,
    )?);

    // Rotors: the fastest rotor per period, with each run's saturation share in the legend.
    let mut panels = Vec::new();
    for (p, who) in SIDES {
        let mut panel = Panel::new(format!("{who}: fastest rotor"), "rotor speed (rad/s)");
        for (k, r) in runs.iter().enumerate() {
            let tr = &r.traj;
            let sat = fraction_set(tr.col(&format!("{p}sat"))?);
            panel = panel.with(
                Series::solid(
                    format!("{} (limited {:.1}%)", labels[k], 100.0 * sat),
                    tr.col("t")?,
                    max_rotor(tr, p)?,
                    color(k),
                )
                .clipped(diverged[k]),
            );
        }
        panels.push(panel);
    }
    let path = out.join("compare_rotors.png");
    written.push(figure(
        &path,
        (1200, 900),
        &format!("{title}: rotor speeds"),
        (2, 1),
        &panels,
        xl,
    )?);

    let refs: Vec<&Run> = runs.iter().collect();
    written.push(path3d(
        &refs,
        &out.join("compare_path3d.png"),
        &format!("{title}: 3D paths"),
    )?);
    Ok(written)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tmp(name: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("uam-plot-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).unwrap();
        d
    }

    #[test]
    fn reads_by_header_and_reports_missing_column() {
        let d = tmp("hdr");
        let p = d.join("trajectory.csv");
        std::fs::write(&p, "t,extra,l_q1,l_q2\n0,1,0.5,0.25\n0.001,2,0.5,0.25\n").unwrap();
        let tr = Trajectory::read(&p).unwrap();
        assert_eq!(tr.len(), 2);
        assert_eq!(tr.col("extra").unwrap(), &[1.0, 2.0]);
        assert_eq!(tr.joints("l_"), 2);
        let e = tr.col("l_x").unwrap_err().to_string();
        assert!(e.ends_with("no column `l_x`"), "{e}");
        assert!(!e.contains('\n'));
        let _ = std::fs::remove_dir_all(&d);
    }

    #[test]
    fn bad_number_is_one_line_error() {
        let d = tmp("bad");
        let p = d.join("trajectory.csv");
        std::fs::write(&p, "t,a\n0,1\n0.001,abc\n").unwrap();
        let e = Trajectory::read(&p).unwrap_err().to_string();
        assert!(
            e.contains("line 3, column `a`: `abc` is not a number"),
            "{e}"
        );
        let e = Trajectory::read(&d.join("nope.csv"))
            .unwrap_err()
            .to_string();
        assert!(e.starts_with("cannot read"), "{e}");
        let _ = std::fs::remove_dir_all(&d);
    }

    #[test]
    fn intervals_merge_and_fraction() {
        let t: Vec<f64> = (0..10).map(|i| i as f64 * 0.1).collect();
        let f = [0., 1., 1., 0., 1., 0., 0., 0., 1., 1.];
        let iv = flag_intervals(&t, &f, 0.15);
        assert_eq!(iv.len(), 2);
        assert!((iv[0].0 - 0.1).abs() < 1e-12 && (iv[0].1 - 0.5).abs() < 1e-9);
        assert!((fraction_set(&f) - 0.5).abs() < 1e-12);
    }
}
