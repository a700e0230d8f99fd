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

use std::path::{Path, PathBuf};

use anyhow::{bail, Context, Result};

mod compare;
mod draw;
mod path3d;
mod run;
mod scene3d;
mod single;

pub use compare::run_labels;
pub use draw::{ensure_font, DEFAULT_FONT};
pub use run::{read_summary, study_name, Run};
pub use scene3d::scene_png;
pub use uam_plant::trajectory::Trajectory;

use compare::plot_compare;
use single::plot_single;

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
