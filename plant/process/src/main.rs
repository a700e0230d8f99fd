//! `uam-plant`: the plant process. Publishes each UAM's state on `uam/<instance>/<role>/state`
//! and takes the commands from `<role>/command` (the loop in `uam_node::serve`); what stands
//! behind them is a backend: the simulated pair (default) or a recorded run (`replay`).
//!
//! lockstep: the plant is the clock; every tick waits (bounded) for both answers, so the run is
//! bit-identical to `uam sim`. realtime: an absolute-deadline loop at the control rate that
//! takes whatever command arrived (latest value) and lets the backend's failsafe handle silence.
//!
//!     uam-plant --plan RUN/run.plan.toml             (as `uam run` starts it)
//!     uam-plant --instance X --params P --out DIR [--scenario S] [loop flags]

mod replay;
mod sim;

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::{Context, Result};
use clap::Parser;

use crate::replay::ReplayBackend;
use crate::sim::SimBackend;
use uam_node::{Backend, End, FlightArgs, LoopArgs, PlantKind};

#[derive(Parser, Debug)]
#[command(name = "uam-plant", about = "Plant process (started by `uam run`)")]
struct Args {
    #[command(flatten)]
    lp: LoopArgs,
    /// What produces the states: sim | replay.
    #[arg(long, value_enum, default_value = "sim")]
    backend: PlantKind,
    /// replay: the trajectory.csv to play.
    #[arg(long, required_if_eq("backend", "replay"))]
    replay: Option<PathBuf>,
    /// What to fly (for the summary's metrics and duration).
    #[command(flatten)]
    flight: FlightArgs,
    /// Write one trajectory row in this many periods (long soaks).
    #[arg(long, default_value_t = 1)]
    log_every: u64,
    /// Trajectory rows the logger queue holds (preallocated).
    #[arg(long, default_value_t = 8192)]
    log_queue: usize,
    /// Lockstep: pace the run to this many sim seconds per wall second (1.0: real time).
    #[arg(long)]
    pace: Option<f64>,
}

impl Args {
    /// `--plan`: the plant side's part of the run's plan replaces the flags.
    fn apply_plan(&mut self) -> Result<()> {
        let Some(plan) = self.lp.apply_plan().map_err(anyhow::Error::msg)? else {
            return Ok(());
        };
        self.backend = plan.plant.kind;
        self.replay = plan.plant.replay;
        self.flight = plan.flight;
        self.log_every = plan.plant.log_every;
        self.pace = plan.plant.pace;
        Ok(())
    }
}

fn run(mut a: Args) -> Result<End> {
    a.apply_plan()?;
    let p = a.lp.p.read_params().map_err(anyhow::Error::msg)?;
    let mut backend: Box<dyn Backend> = match a.backend {
        PlantKind::Sim => {
            let spec = a.flight.spec(&p)?;
            Box::new(
                SimBackend::new(&p, spec, a.lp.p.mode, &a.lp.out, a.log_every, a.log_queue)?
                    .with_pace(a.pace),
            )
        }
        PlantKind::Replay => {
            let src = a.replay.as_deref().context("--replay FILE is required")?;
            Box::new(
                ReplayBackend::new(&p, src, a.flight.duration, a.lp.p.mode, &a.lp.out)
                    .context("replay")?,
            )
        }
        PlantKind::Mavlink => anyhow::bail!("--backend mavlink is uam-bridge-mavlink's"),
    };
    uam_node::serve("uam-plant", &a.lp, backend.as_mut())
}

fn main() -> ExitCode {
    uam_node::exit(run(Args::parse()))
}
