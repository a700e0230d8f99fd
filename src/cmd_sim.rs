//! `uam sim` and `uam plot`.

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::{Context, Result};
use clap::Args;

use uam_control::scenario::ScenarioKind;
use uam_control::LeaderLaw;
use uam_model::params::{ObjectModel, Params, SensorParams};
use uam_node::args::choice;
use {uam_control::RunSpec, uam_plant::pipeline as sim};

/// Options shared by `uam sim` and `uam run`: what to fly and with which parameters.
#[derive(Args, Debug, Clone)]
pub struct ScenarioArgs {
    /// study1 | study2 | study3 | hover | step
    #[arg(long, default_value = "study1", value_parser = choice::<ScenarioKind>("scenario"))]
    pub scenario: ScenarioKind,
    /// Leader law: model (eqs. 18-19) | baseline (RotorS Lee SE(3) + joint PD).
    #[arg(long, default_value = "model", value_parser = choice::<LeaderLaw>("controller"))]
    pub controller: LeaderLaw,
    /// Object model: rigid (44 states) | spring (the paper's 32) | none (the UAMs fly free).
    #[arg(long, value_parser = parse::<ObjectModel>)]
    pub object: Option<ObjectModel>,
    /// Follower admittance gain beta of eq. (21), m/s per N.
    #[arg(long)]
    pub beta: Option<f64>,
    /// Parameter preset: paper (Table 1) | rod.
    #[arg(long, default_value = "paper")]
    pub preset: String,
    /// TOML file overriding any subset of the preset.
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Override the scenario's duration, s.
    #[arg(long)]
    pub duration: Option<f64>,
    /// Fly the leader along a file's waypoints instead of a scenario: CSV `t,x,y,z,yaw` (yaw in
    /// degrees) or TOML `[[waypoint]]`, offsets from the start pose (examples/trajectories/).
    #[arg(long, conflicts_with = "scenario")]
    pub trajectory: Option<PathBuf>,
    /// What the state and wrench messages carry: ideal (the true values) | realistic (wrist
    /// F/T noise and bias, motion capture at 240 Hz with latency, IMU noise and bias, joint
    /// encoders; docs/MODEL.md). Replaces the `[sensors]` section of --config.
    #[arg(long, value_parser = parse_sensors)]
    pub sensors: Option<String>,
    /// Seed of the plant's sensor noise (sensors.seed).
    #[arg(long)]
    pub seed: Option<u64>,
}

fn parse_sensors(s: &str) -> Result<String, String> {
    SensorParams::preset(s).map(|_| s.to_string())
}

fn parse<T: std::str::FromStr<Err = String>>(s: &str) -> Result<T, String> {
    s.parse()
}

impl ScenarioArgs {
    pub fn study1() -> ScenarioArgs {
        ScenarioArgs {
            scenario: ScenarioKind::Study1,
            controller: LeaderLaw::Model,
            object: None,
            beta: None,
            preset: "paper".into(),
            config: None,
            duration: None,
            trajectory: None,
            sensors: None,
            seed: None,
        }
    }

    /// The resolved, validated parameters.
    pub fn params(&self) -> Result<Params> {
        let mut p = Params::load(&self.preset, self.config.as_deref())?;
        if let Some(o) = self.object {
            p.object.model = o;
        }
        if let Some(b) = self.beta {
            p.control.beta = b;
        }
        if let Some(s) = &self.sensors {
            p.sensors = SensorParams::preset(s).map_err(anyhow::Error::msg)?;
        }
        if let Some(seed) = self.seed {
            p.sensors.seed = seed;
        }
        if let Some(d) = self.duration {
            anyhow::ensure!(
                d.is_finite() && d > 0.0,
                "--duration: {d} must be a positive number of seconds"
            );
        }
        p.validate()?;
        Ok(p)
    }

    /// What to fly; a trajectory file is read and checked against the vehicles of `p`.
    pub fn spec(&self, p: &Params) -> Result<RunSpec> {
        let trajectory = match &self.trajectory {
            Some(f) => Some(uam_control::waypoints::Trajectory::load_for_run(f, p)?),
            None => None,
        };
        Ok(RunSpec {
            scenario: self.scenario,
            law: self.controller,
            duration_s: self.duration,
            trajectory,
        })
    }
}

#[derive(Args, Debug)]
pub struct SimArgs {
    #[command(flatten)]
    pub scenario: ScenarioArgs,
    /// Where trajectory.csv, summary.json, run.mcap and the figures go.
    #[command(flatten)]
    pub out_args: uam::outdir::OutArgs,
    /// The folder resolved from `out_args` (set before the run starts).
    #[arg(skip)]
    pub out: PathBuf,
    /// Open-loop: integrate the pair under inputs from a CSV (see docs/MODEL.md).
    #[arg(long)]
    pub open_loop: Option<PathBuf>,
    /// Skip the figures (the MCAP log is still written).
    #[arg(long)]
    pub no_plot: bool,
    #[command(flatten)]
    pub live: crate::cmd_live::LiveArgs,
    /// Replay run K of a sweep alone (its parameters, sensor seed and scenario):
    /// DIR/sweep.csv:K.
    #[arg(long, conflicts_with_all = ["config", "open_loop", "trajectory"])]
    pub sweep_row: Option<String>,
    #[command(flatten)]
    pub disk: crate::disk::DiskArgs,
}

pub fn run(mut a: SimArgs) -> Result<ExitCode> {
    let p = match &a.sweep_row {
        Some(row) => {
            let (p, meta, k) = uam::sweep::row_params(row)?;
            a.scenario.scenario =
                choice::<ScenarioKind>("scenario")(&meta.scenario).map_err(anyhow::Error::msg)?;
            a.scenario.controller =
                clap::ValueEnum::from_str(&meta.controller, false).map_err(anyhow::Error::msg)?;
            a.scenario.duration = meta.duration_s;
            outln!(
                "run {k} of the sweep: {} ({} controller), sensors seed {}",
                meta.scenario,
                meta.controller,
                p.sensors.seed
            );
            a.out = a.out_args.prepare(Path::new("out/sim"))?;
            std::fs::write(a.out.join("params.toml"), p.to_toml())?;
            p
        }
        None => {
            let p = a.scenario.params()?;
            a.out = a.out_args.prepare(Path::new("out/sim"))?;
            p
        }
    };
    if let Some(inputs) = &a.open_loop {
        let d = a
            .scenario
            .duration
            .context("--open-loop needs --duration")?;
        let step = uam_plant::step::resolve(&p).context("physics step")?;
        uam_plant::open_loop::run(&p, step, inputs, d, &a.out)
            .map_err(|e| anyhow::anyhow!("{e}"))?;
        outln!(
            "open-loop trajectory written to {}",
            a.out.join("trajectory.csv").display()
        );
        return Ok(ExitCode::SUCCESS);
    }
    let spec = a.scenario.spec(&p)?;
    let ticks = (spec.scenario(&p).duration_s * 1e9 / p.control_period_ns() as f64).round() as u64;
    crate::disk::check(
        &a.disk,
        &a.out,
        crate::disk::estimate(ticks, p.n_joints(), !a.no_plot, 0.0),
        "run shorter (--duration), or through the processes writing one row in N \
         (uam run --log-every N)",
    )?;
    let pace = a.live.pace()?;
    let start = std::time::SystemTime::now();
    let live = a.live.start(&a.out, &p, start)?;
    let summary = with_progress(&p, &spec, &a.out, pace);
    crate::cmd_live::finish(live);
    let summary = summary?;
    outln!("{}", summary.human());
    after_run(&a.out, &p, start, !a.no_plot);
    Ok(if summary.diverged {
        ExitCode::from(2)
    } else {
        ExitCode::SUCCESS
    })
}

/// The pipeline on a thread of its own while this one shows its progress.
fn with_progress(
    p: &Params,
    spec: &RunSpec,
    out: &Path,
    pace: Option<f64>,
) -> Result<uam_plant::record::RunSummary> {
    use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
    let period_ns = p.control_period_ns();
    let total = (spec.scenario(p).duration_s * 1e9 / period_ns as f64).round() as u64;
    let (done, finished) = (AtomicU64::new(0), AtomicBool::new(false));
    let step = uam_plant::step::resolve(p).context("physics step")?;
    let summary = std::thread::scope(|s| {
        let worker = s.spawn(|| {
            let opts = sim::RunOptions {
                pace,
                done: Some(&done),
            };
            let r = sim::run_with(p, step, spec, Some(out), &opts);
            finished.store(true, Ordering::Relaxed);
            r
        });
        let mut progress = crate::progress::Progress::new("uam sim", total, period_ns);
        while !finished.load(Ordering::Relaxed) {
            std::thread::sleep(std::time::Duration::from_millis(200));
            progress.update(done.load(Ordering::Relaxed));
        }
        progress.finish();
        worker.join()
    });
    match summary {
        Ok(r) => Ok(r?),
        Err(e) => std::panic::resume_unwind(e),
    }
}

/// The MCAP log of a finished run (log times from its wall-clock `start`), and its figures
/// unless `--no-plot`; failures here are reported, not fatal.
pub fn after_run(dir: &Path, p: &Params, start: std::time::SystemTime, figures: bool) {
    if figures {
        match uam::figures::plot_runs(&[dir.to_path_buf()], dir) {
            Ok(figs) => outln!("{} figures in {}", figs.len(), dir.display()),
            Err(e) => errln!("warning: figures not written: {e:#}"),
        }
    }
    match uam::mcap_log::write_mcap(dir, p, uam::mcap_log::unix_ns(start)) {
        Ok(p) => outln!("MCAP log {}", p.display()),
        Err(e) => errln!("warning: MCAP log not written: {e:#}"),
    }
}

pub fn plot(dirs: &[PathBuf], out: Option<&Path>) -> Result<ExitCode> {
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
pub fn plot_scene(dirs: &[PathBuf], out: Option<&Path>, t: f64, preset: &str) -> Result<ExitCode> {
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
