//! What the controller binaries share around their control law: the command line the launcher
//! passes, the serve call, and the one-line error exit (RUST_BACKTRACE may be set: an error
//! is printed as its chain on one line, never as a backtrace).

use std::path::PathBuf;
use std::process::ExitCode;

use crate::control::Controller;
use crate::ipc::{self, ControllerOpts, End, Mode};
use crate::msg::Role;
use crate::rt::WaitStrategy;

/// The flags both controller processes take (the launcher passes them).
#[derive(clap::Args, Debug, Clone)]
pub struct ControllerArgs {
    /// Run instance: services under uam/<instance>/, iceoryx2 prefix uam_<instance>_.
    #[arg(long)]
    pub instance: String,
    /// Resolved parameters (TOML written by the launcher).
    #[arg(long)]
    pub params: PathBuf,
    /// lockstep | realtime
    #[arg(long, default_value = "lockstep")]
    pub mode: Mode,
    /// Realtime wait: sleep | spin | spin:NS | event.
    #[arg(long, default_value = "sleep")]
    pub strategy: WaitStrategy,
    /// Realtime phase after the plant's tick, us (default: half a period; 0 with event).
    #[arg(long)]
    pub offset_us: Option<u64>,
    /// Stats file written at exit.
    #[arg(long)]
    pub stats: Option<PathBuf>,
    /// Pin to this CPU.
    #[arg(long)]
    pub cpu: Option<usize>,
    /// SCHED_FIFO priority in realtime (below the plant's 80).
    #[arg(long, default_value_t = 70)]
    pub fifo_priority: i32,
    /// Do not ask for SCHED_FIFO/mlockall in realtime.
    #[arg(long)]
    pub no_rt: bool,
    /// Give up if no state arrives within this, ms.
    #[arg(long, default_value_t = 20_000)]
    pub startup_timeout_ms: u64,
    /// Give up if states stop for this long, ms.
    #[arg(long, default_value_t = 2_000)]
    pub peer_timeout_ms: u64,
    /// Lockstep: yield-poll this long before sleeping, us (longer: faster on an idle machine,
    /// slower on a loaded one).
    #[arg(long, default_value_t = ipc::LOCKSTEP_SPIN_NS / 1000)]
    pub spin_us: u64,
}

impl ControllerArgs {
    /// Reads and validates the launcher's parameter file.
    pub fn params(&self) -> Result<crate::config::Params, String> {
        ipc::read_params(&self.params).map_err(|e| format!("parameters: {e}"))
    }

    /// Runs `ctrl` as the `role` process of the instance until the plant's last state, a
    /// signal, or a lost peer (`ipc::serve_controller`).
    pub fn serve<C: Controller>(
        &self,
        role: Role,
        p: &crate::config::Params,
        ctrl: &mut C,
    ) -> Result<End, ipc::LoopError> {
        let o = ControllerOpts::new(
            role,
            p,
            self.mode,
            self.strategy,
            self.offset_us,
            self.startup_timeout_ms,
            self.peer_timeout_ms,
            self.spin_us,
        );
        let knobs = ipc::knobs_for(self.mode, !self.no_rt, self.fifo_priority, self.cpu);
        ipc::serve_controller(ctrl, &o, &self.instance, self.stats.as_deref(), &knobs)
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
