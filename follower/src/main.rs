//! `uam-follower`: the follower's controller (eqs. 21-23) as its own process. Opens only
//! `follower/*`: it never learns anything of the leader's. `main` builds the law and hands it
//! to the harness (`uam_node::serve_controller`), whose loop holds the pacer.

use std::process::ExitCode;

use clap::Parser;

use uam_control::Follower;
use uam_msg::Role;
use uam_node::ControllerArgs;

#[derive(Parser, Debug)]
#[command(
    name = "uam-follower",
    about = "Follower controller process (started by `uam run`)"
)]
struct Args {
    #[command(flatten)]
    c: ControllerArgs,
}

fn main() -> ExitCode {
    let a = Args::parse();
    uam_node::exit((|| {
        let p = a.c.p.read_params().map_err(anyhow::Error::msg)?;
        let mut ctrl = Follower::new(&p);
        Ok(uam_node::serve_controller(
            &a.c,
            Role::Follower,
            &p,
            &mut ctrl,
        )?)
    })())
}
