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

mod compare;
mod draw;
mod path3d;
mod single;

pub use compare::run_labels;
use compare::*;
use draw::*;
use path3d::*;
use single::*;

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
