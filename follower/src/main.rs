//! `uam-follower`: the follower's controller (eqs. 21-23) as its own process. Opens only
//! `follower/*`: it never learns anything of the leader's. `main` builds the law and hands it
//! to the harness (`uam_node::serve_controller`), whose loop holds the pacer.
//!
//!     uam-follower --plan RUN/run.plan.toml          (as `uam run` starts it)
//!     uam-follower --instance X --params P [loop flags]

use std::process::ExitCode;

use anyhow::Result;
use clap::Parser;

use uam_control::Follower;
use uam_msg::Role;
use uam_node::{ControllerArgs, End};

#[derive(Parser, Debug)]
#[command(
    name = "uam-follower",
    about = "Follower controller process (started by `uam run`)"
)]
struct Args {
    #[command(flatten)]
    c: ControllerArgs,
}

fn run(mut a: Args) -> Result<End> {
    a.c.apply_plan(Role::Follower).map_err(anyhow::Error::msg)?;
    let p = a.c.p.read_params().map_err(anyhow::Error::msg)?;
    let mut ctrl = Follower::new(&p);
    Ok(uam_node::serve_controller(
        &a.c,
        Role::Follower,
        &p,
        &mut ctrl,
    )?)
}

fn main() -> ExitCode {
    uam_node::exit(run(Args::parse()))
}
