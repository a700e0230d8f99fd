//! `uam-leader`: the leader's controller (eqs. 18-19, or the baseline) as its own process.
//! Opens only `leader/*`.

use std::process::ExitCode;

use clap::Parser;

use uam_common::cli::{self, ControllerArgs};
use uam_common::control::{Leader, LeaderLaw};
use uam_common::ipc::End;
use uam_common::msg::Role;
use uam_common::scenario::ScenarioKind;
use uam_common::sim::RunSpec;

#[derive(Parser, Debug)]
#[command(
    name = "uam-leader",
    about = "Leader controller process (started by `uam run`)"
)]
struct Args {
    #[command(flatten)]
    c: ControllerArgs,
    /// study1 | study2 | study3 | hover | step
    #[arg(long, default_value = "study1")]
    scenario: ScenarioKind,
    /// Fly a trajectory file's path instead of the scenario (CSV `t,x,y,z,yaw` or TOML).
    #[arg(long)]
    trajectory: Option<std::path::PathBuf>,
    /// model | baseline
    #[arg(long, default_value = "model")]
    controller: LeaderLaw,
    /// Override the scenario's duration, s.
    #[arg(long)]
    duration: Option<f64>,
}

fn run(a: &Args) -> Result<End, String> {
    let p = a.c.params()?;
    let trajectory = match &a.trajectory {
        Some(f) => Some(
            uam_common::trajectory::Trajectory::load_for_run(f, &p).map_err(|e| e.to_string())?,
        ),
        None => None,
    };
    let spec = RunSpec {
        scenario: a.scenario,
        law: a.controller,
        duration_s: a.duration,
        trajectory,
    };
    let mut ctrl = Leader::new(&p, spec.scenario(&p), a.controller);
    a.c.serve(Role::Leader, &p, &mut ctrl)
        .map_err(|e| e.to_string())
}

fn main() -> ExitCode {
    cli::exit(run(&Args::parse()))
}
