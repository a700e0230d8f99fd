//! `uam-leader`: the leader's controller (eqs. 18-19, or the baseline) as its own process.
//! Opens only `leader/*`. `main` builds the law and hands it to the harness
//! (`uam_node::serve_controller`), whose loop holds the pacer.

use std::process::ExitCode;

use clap::Parser;

use uam_control::scenario::ScenarioKind;
use uam_control::{Leader, LeaderLaw, RunSpec};
use uam_msg::Role;
use uam_node::args::choice;
use uam_node::ControllerArgs;

#[derive(Parser, Debug)]
#[command(
    name = "uam-leader",
    about = "Leader controller process (started by `uam run`)"
)]
struct Args {
    #[command(flatten)]
    c: ControllerArgs,
    /// study1 | study2 | study3 | hover | step
    #[arg(long, default_value = "study1", value_parser = choice::<ScenarioKind>("scenario"))]
    scenario: ScenarioKind,
    /// Fly a trajectory file's path instead of the scenario (CSV `t,x,y,z,yaw` or TOML).
    #[arg(long)]
    trajectory: Option<std::path::PathBuf>,
    /// model | baseline
    #[arg(long, default_value = "model", value_parser = choice::<LeaderLaw>("controller"))]
    controller: LeaderLaw,
    /// Override the scenario's duration, s.
    #[arg(long)]
    duration: Option<f64>,
}

fn main() -> ExitCode {
    let a = Args::parse();
    uam_node::exit((|| {
        let p = a.c.p.read_params().map_err(anyhow::Error::msg)?;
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
        let mut ctrl = Leader::new(&p, spec.scenario(&p), a.controller);
        Ok(uam_node::serve_controller(
            &a.c,
            Role::Leader,
            &p,
            &mut ctrl,
        )?)
    })())
}
