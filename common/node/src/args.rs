//! What the controller binaries share around their control law: the command line the launcher
//! passes, the serve call, and the one-line error exit (RUST_BACKTRACE may be set: an error
//! is printed as its chain on one line, never as a backtrace).

use std::path::PathBuf;
use std::process::ExitCode;

use crate::{self as ipc, ControllerOpts, End, Mode};
use uam_control::Controller;
use uam_msg::Role;
use uam_rt::WaitStrategy;

/// The flags every process of a run takes, plant side and controllers alike (the launcher
/// passes them).
#[derive(clap::Args, Debug, Clone)]
pub struct ProcessArgs {
    /// Run instance: services under uam/<instance>/, iceoryx2 prefix uam_<instance>_.
    #[arg(long)]
    pub instance: String,
    /// Resolved parameters (TOML written by the launcher).
    #[arg(long)]
    pub params: PathBuf,
    /// lockstep | realtime
    #[arg(long, default_value = "lockstep")]
    pub mode: Mode,
    /// Realtime wait: sleep | spin | spin:NS | event (event: lockstep waits block on events).
    #[arg(long, default_value = "sleep")]
    pub strategy: WaitStrategy,
    /// Stats file written at exit.
    #[arg(long)]
    pub stats: Option<PathBuf>,
    /// Pin to this CPU.
    #[arg(long)]
    pub cpu: Option<usize>,
    /// SCHED_FIFO priority in realtime (default: plant side 80, controllers 70).
    #[arg(long)]
    pub fifo_priority: Option<i32>,
    /// Do not ask for SCHED_FIFO/mlockall in realtime.
    #[arg(long)]
    pub no_rt: bool,
    /// Give up if the peers (and a backend's bring-up) are not there within this, ms.
    #[arg(long, default_value_t = 20_000)]
    pub startup_timeout_ms: u64,
    /// Give up if a peer falls silent for this long, ms.
    #[arg(long, default_value_t = 2_000)]
    pub peer_timeout_ms: u64,
    /// Lockstep: yield-poll this long before sleeping, us (longer: faster on an idle machine,
    /// slower on a loaded one).
    #[arg(long, default_value_t = ipc::LOCKSTEP_SPIN_NS / 1000)]
    pub spin_us: u64,
}

impl ProcessArgs {
    /// Reads and validates the launcher's parameter file.
    pub fn read_params(&self) -> Result<uam_model::params::Params, String> {
        ipc::read_params(&self.params).map_err(|e| format!("parameters: {e}"))
    }

    /// The RT knobs to ask for, with `fifo_default` unless a priority was given.
    pub fn knobs(&self, fifo_default: i32) -> uam_rt::RtKnobs {
        ipc::knobs_for(
            self.mode,
            !self.no_rt,
            self.fifo_priority.unwrap_or(fifo_default),
            self.cpu,
        )
    }
}

/// The flags of a controller process.
#[derive(clap::Args, Debug, Clone)]
pub struct ControllerArgs {
    #[command(flatten)]
    pub p: ProcessArgs,
    /// Realtime phase after the plant's tick, us (default: half a period; 0 with event).
    #[arg(long)]
    pub offset_us: Option<u64>,
}

impl ControllerArgs {
    pub fn params(&self) -> Result<uam_model::params::Params, String> {
        self.p.read_params()
    }

    /// Runs `ctrl` as the `role` process of the instance until the plant's last state, a
    /// signal, or a lost peer (`ipc::serve_controller`).
    pub fn serve<C: Controller>(
        &self,
        role: Role,
        p: &uam_model::params::Params,
        ctrl: &mut C,
    ) -> Result<End, ipc::LoopError> {
        let a = &self.p;
        let o = ControllerOpts::new(
            role,
            p,
            a.mode,
            a.strategy,
            self.offset_us,
            a.startup_timeout_ms,
            a.peer_timeout_ms,
            a.spin_us,
        );
        ipc::serve_controller(ctrl, &o, &a.instance, a.stats.as_deref(), &a.knobs(70))
    }
}

/// A controller binary's exit: success when the run completed or was stopped, else the error
/// as one line on stderr and a failure code.
pub fn exit<E: std::fmt::Display>(r: Result<End, E>) -> ExitCode {
    match r {
        Ok(End::Completed) | Ok(End::Stopped) => ExitCode::SUCCESS,
        Ok(End::Failed(e)) => {
            eprintln!("error: {e}");
            ExitCode::FAILURE
        }
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::FAILURE
        }
    }
}
