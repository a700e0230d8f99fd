//! `uam-plant`: the plant process. Publishes each UAM's state on `uam/<instance>/<role>/state`
//! and takes the commands from `<role>/command` (the loop in `uam_node::serve`); what stands
//! behind them is a backend: the simulated pair (default) or a recorded run (`replay`).
//!
//! lockstep: the plant is the clock; every tick waits (bounded) for both answers, so the run is
//! bit-identical to `uam sim`. realtime: an absolute-deadline loop at the control rate that
//! takes whatever command arrived (latest value) and lets the backend's failsafe handle silence.

mod replay;
mod sim;

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::{Context, Result};
use clap::{Parser, ValueEnum};

use crate::replay::ReplayBackend;
use crate::sim::SimBackend;
use uam_control::scenario::ScenarioKind;
use uam_control::LeaderLaw;
use uam_control::RunSpec;
use uam_node::args::choice;
use uam_node::End;
use uam_node::{Backend, LoopArgs};

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
enum Kind {
    /// The simulated pair.
    Sim,
    /// A recorded trajectory.csv played to the controllers (needs --replay).
    Replay,
}

#[derive(Parser, Debug)]
#[command(name = "uam-plant", about = "Plant process (started by `uam run`)")]
struct Args {
    #[command(flatten)]
    lp: LoopArgs,
    /// What produces the states: sim | replay.
    #[arg(long, value_enum, default_value = "sim")]
    backend: Kind,
    /// replay: the trajectory.csv to play.
    #[arg(long, required_if_eq("backend", "replay"))]
    replay: Option<PathBuf>,
    /// study1 | study2 | study3 | hover | step (for the summary's metrics and duration).
    #[arg(long, default_value = "study1", value_parser = choice::<ScenarioKind>("scenario"))]
    scenario: ScenarioKind,
    /// Fly a trajectory file's path instead of the scenario (CSV `t,x,y,z,yaw` or TOML).
    #[arg(long)]
    trajectory: Option<PathBuf>,
    /// model | baseline (named in the summary).
    #[arg(long, default_value = "model", value_parser = choice::<LeaderLaw>("controller"))]
    controller: LeaderLaw,
    /// Override the scenario's (or the recording's) duration, s.
    #[arg(long)]
    duration: Option<f64>,
    /// Write one trajectory row in this many periods (long soaks).
    #[arg(long, default_value_t = 1)]
    log_every: u64,
    /// Trajectory rows the logger queue holds (preallocated).
    #[arg(long, default_value_t = 8192)]
    log_queue: usize,
    /// Lockstep: pace the run to this many sim seconds per wall second (1.0: real time).
    #[arg(long)]
    pace: Option<f64>,
}

fn run(a: &Args) -> Result<End> {
    let p = a.lp.p.read_params().map_err(anyhow::Error::msg)?;
    let mut backend: Box<dyn Backend> = match a.backend {
        Kind::Sim => {
            let trajectory = match &a.trajectory {
                Some(f) => Some(uam_control::waypoints::Trajectory::load_for_run(f, &p)?),
                None => None,
            };
            let spec = RunSpec {
                scenario: a.scenario,
                law: a.controller,
                duration_s: a.duration,
                trajectory,
            };
            Box::new(
                SimBackend::new(&p, spec, a.lp.p.mode, &a.lp.out, a.log_every, a.log_queue)?
                    .with_pace(a.pace),
            )
        }
        Kind::Replay => {
            let src = a.replay.as_deref().context("--replay FILE is required")?;
            Box::new(
                ReplayBackend::new(&p, src, a.duration, a.lp.p.mode, &a.lp.out)
                    .context("replay")?,
            )
        }
    };
    uam_node::serve("uam-plant", &a.lp, backend.as_mut())
}

fn main() -> ExitCode {
    uam_node::exit(run(&Args::parse()))
}
