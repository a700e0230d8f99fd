//! `uam-follower`: the follower's controller (eqs. 21-23) as its own process. Opens only
//! `follower/*`: it never learns anything of the leader's (SPEC 5).

use std::process::ExitCode;

use clap::Parser;

use uam_control::Follower;
use uam_msg::Role;
use uam_node::args::{self as cli, ControllerArgs};
use uam_node::End;

#[derive(Parser, Debug)]
#[command(
    name = "uam-follower",
    about = "Follower controller process (started by `uam run`)"
)]
struct Args {
    #[command(flatten)]
    c: ControllerArgs,
}

fn run(a: &Args) -> Result<End, String> {
    let p = a.c.params()?;
    let mut ctrl = Follower::new(&p);
    a.c.serve(Role::Follower, &p, &mut ctrl)
        .map_err(|e| e.to_string())
}

fn main() -> ExitCode {
    cli::exit(run(&Args::parse()))
}
