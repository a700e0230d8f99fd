//! `uam-leader`: the leader's controller (eqs. 18-19, or the baseline) as its own process.
//! Opens only `leader/*`. `main` builds the law and hands it to the harness
//! (`uam_node::serve_controller`), whose loop holds the pacer.
//!
//!     uam-leader --plan RUN/run.plan.toml            (as `uam run` starts it)
//!     uam-leader --instance X --params P [--scenario S | --trajectory F] [loop flags]

mod steer;

use std::process::ExitCode;

use anyhow::Result;
use clap::Parser;

use uam_control::scenario::ScenarioKind;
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
    let leader = Leader::new(&p, spec.scenario(&p), a.flight.controller);
    if spec.scenario != ScenarioKind::Setpoint {
        let mut ctrl = leader;
        return Ok(uam_node::serve_controller(
            &a.c,
            Role::Leader,
            &p,
            &mut ctrl,
        )?);
    }
    // The setpoints' own node: the harness opens the loop's ports on its node.
    let instance = &a.c.p.instance;
    let (node, _) = uam_node::node(instance, "uam-leader-setpoint")?;
    let mut ctrl = steer::Steered::new(leader, &node, instance, &p)?;
    let end = uam_node::serve_controller(&a.c, Role::Leader, &p, &mut ctrl)?;
    uam_node::outln!(
        "uam-leader: setpoints accepted {}, refused {}",
        ctrl.accepted,
        ctrl.refused
    );
    uam_node::outln!(
        "uam-leader: paths accepted {}, refused {}",
        ctrl.paths_accepted,
        ctrl.paths_refused
    );
    Ok(end)
}

fn main() -> ExitCode {
    uam_node::exit(run(Args::parse()))
}
