//! `uam-follower`: the follower's controller as its own process. Opens only `follower/*`:
//! it never learns anything of the leader's (SPEC 5).

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::{Context, Result};
use clap::Parser;

use uam_common::control::Follower;
use uam_common::ipc::{self, ControllerOpts, End, Mode};
use uam_common::msg::Role;
use uam_common::rt::WaitStrategy;

#[derive(Parser, Debug)]
#[command(
    name = "uam-follower",
    about = "Follower controller process (started by `uam run`)"
)]
struct Args {
    /// Run instance: services under uam/<instance>/, iceoryx2 prefix uam_<instance>_.
    #[arg(long)]
    instance: String,
    /// Resolved parameters (TOML written by the launcher).
    #[arg(long)]
    params: PathBuf,
    /// lockstep | realtime
    #[arg(long, default_value = "lockstep")]
    mode: Mode,
    /// Realtime wait: sleep | spin | spin:NS | event.
    #[arg(long, default_value = "sleep")]
    strategy: WaitStrategy,
    /// Realtime phase after the plant's tick, us (default: half a period; 0 with event).
    #[arg(long)]
    offset_us: Option<u64>,
    /// Stats file written at exit.
    #[arg(long)]
    stats: Option<PathBuf>,
    /// Pin to this CPU.
    #[arg(long)]
    cpu: Option<usize>,
    /// SCHED_FIFO priority in realtime.
    #[arg(long, default_value_t = 70)]
    fifo_priority: i32,
    /// Do not ask for SCHED_FIFO/mlockall in realtime.
    #[arg(long)]
    no_rt: bool,
    /// Give up if no state arrives within this, ms.
    #[arg(long, default_value_t = 20_000)]
    startup_timeout_ms: u64,
    /// Give up if states stop for this long, ms.
    #[arg(long, default_value_t = 2_000)]
    peer_timeout_ms: u64,
    /// Lockstep: yield-poll this long before sleeping, us (longer: faster on an idle machine,
    /// slower on a loaded one).
    #[arg(long, default_value_t = ipc::LOCKSTEP_SPIN_NS / 1000)]
    spin_us: u64,
}

fn run(a: Args) -> Result<End> {
    let p = ipc::read_params(&a.params)
        .map_err(anyhow::Error::msg)
        .context("parameters")?;
    let mut ctrl = Follower::new(&p);
    let o = ControllerOpts::new(
        Role::Follower,
        &p,
        a.mode,
        a.strategy,
        a.offset_us,
        a.startup_timeout_ms,
        a.peer_timeout_ms,
        a.spin_us,
    );
    let knobs = ipc::knobs_for(a.mode, !a.no_rt, a.fifo_priority, a.cpu);
    Ok(ipc::serve_controller(
        &mut ctrl,
        &o,
        &a.instance,
        a.stats.as_deref(),
        &knobs,
    )?)
}

fn main() -> ExitCode {
    match run(Args::parse()) {
        Ok(End::Completed) | Ok(End::Stopped) => ExitCode::SUCCESS,
        Ok(End::Failed(e)) => {
            eprintln!("error: {e}");
            ExitCode::FAILURE
        }
        Err(e) => {
            // One line, the whole chain; never a backtrace.
            let chain: Vec<String> = e.chain().map(|c| c.to_string()).collect();
            eprintln!("error: {}", chain.join(": "));
            ExitCode::FAILURE
        }
    }
}
