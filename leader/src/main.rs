//! `uam-leader`: the leader's controller (eqs. 18-19, or the baseline) as its own process.
//! Opens only `leader/*`.

use std::process::ExitCode;

use clap::Parser;

use uam_control::scenario::ScenarioKind;
use uam_control::RunSpec;
use uam_control::{Leader, LeaderLaw};
use uam_msg::Role;
use uam_node::args::{self as cli, ControllerArgs};
use uam_node::End;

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
    /// model | baseline
    #[arg(long, default_value = "model")]
    controller: LeaderLaw,
    /// Override the scenario's duration, s.
    #[arg(long)]
    duration: Option<f64>,
}

fn run(a: &Args) -> Result<End, String> {
    let p = a.c.params()?;
    let spec = RunSpec {
        scenario: a.scenario,
        law: a.controller,
        duration_s: a.duration,
    };
    let mut ctrl = Leader::new(&p, spec.scenario(&p), a.controller);
    a.c.serve(Role::Leader, &p, &mut ctrl)
        .map_err(|e| e.to_string())
}

fn main() -> ExitCode {
    cli::exit(run(&Args::parse()))
}
