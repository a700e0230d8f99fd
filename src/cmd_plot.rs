//! `uam plot`: the figures of one run or comparison overlays of several, or one run's 3D
//! scene at a time.

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::Result;
use clap::Args;

use uam_model::params::Params;

#[derive(Args, Debug)]
pub struct PlotArgs {
    /// Run directories (each with trajectory.csv and summary.json).
    #[arg(required = true)]
    pub dirs: Vec<PathBuf>,
    /// Where comparison figures go (default: the first directory).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Instead: draw the 3D scene the MCAP holds (what Foxglove's 3D panel is given) at
    /// this time, s, into DIR/scene_<t>.png (geometry from DIR/params.toml, else --preset).
    #[arg(long, value_name = "T")]
    pub scene_at: Option<f64>,
    /// With --scene-at and no params.toml: the parameter preset.
    #[arg(long, default_value = "paper")]
    pub preset: String,
}

pub fn run(a: PlotArgs) -> Result<ExitCode> {
    match a.scene_at {
        Some(t) => plot_scene(&a.dirs, a.out.as_deref(), t, &a.preset),
        None => plot(&a.dirs, a.out.as_deref()),
    }
}

fn plot(dirs: &[PathBuf], out: Option<&Path>) -> Result<ExitCode> {
    let out = out
        .map(Path::to_path_buf)
        .unwrap_or_else(|| dirs[0].clone());
    let figs = uam::figures::plot_runs(dirs, &out)?;
    for f in &figs {
        outln!("{}", f.display());
    }
    Ok(ExitCode::SUCCESS)
}

/// `uam plot --scene-at T DIR...`: each run's 3D scene at T.
fn plot_scene(dirs: &[PathBuf], out: Option<&Path>, t: f64, preset: &str) -> Result<ExitCode> {
    anyhow::ensure!(t.is_finite(), "--scene-at: {t} is not a time");
    for d in dirs {
        let pt = d.join("params.toml");
        let p = if pt.is_file() {
            uam_node::read_params(&pt).map_err(anyhow::Error::msg)?
        } else {
            Params::load(preset, None)?
        };
        let dest = out.unwrap_or(d).join(format!("scene_{t}.png"));
        outln!("{}", uam::figures::scene_png(d, &p, t, &dest)?.display());
    }
    Ok(ExitCode::SUCCESS)
}
