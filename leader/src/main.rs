//! `uam-leader`: the leader's controller (eqs. 18-19, or the baseline) as its own process.
//! Opens only `leader/*`. `main` builds the law and hands it to the harness
//! (`uam_node::serve_controller`), whose loop holds the pacer.
//!
//!     uam-leader --plan RUN/run.plan.toml            (as `uam run` starts it)
//!     uam-leader --instance X --params P [--scenario S | --trajectory F] [loop flags]

use std::process::ExitCode;

use anyhow::Result;
use clap::Parser;

use uam_control::Leader;
use uam_msg::Role;
use uam_node::{ControllerArgs, End, FlightArgs};

#[derive(Parser, Debug)]
#[command(
    name = "uam-leader",
    about = "Leader controller process (started by `uam run`)"
)]
struct Args {
    #[command(flatten)]
    c: ControllerArgs,
    #[command(flatten)]
    flight: FlightArgs,
}

fn run(mut a: Args) -> Result<End> {
    if let Some(plan) = a.c.apply_plan(Role::Leader).map_err(anyhow::Error::msg)? {
        a.flight = plan.flight;
    }
    let p = a.c.p.read_params().map_err(anyhow::Error::msg)?;
    let spec = a.flight.spec(&p)?;
    let mut ctrl = Leader::new(&p, spec.scenario(&p), a.flight.controller);
    Ok(uam_node::serve_controller(
        &a.c,
        Role::Leader,
        &p,
        &mut ctrl,
    )?)
}

fn main() -> ExitCode {
    uam_node::exit(run(Args::parse()))
}
