//! `uam-bridge-mavlink`: the plant process with real vehicles behind it. The plant loop of
//! `uam_node::plant_loop` (iceoryx2 ports, stamps, validation, realtime pacing) driving the MAVLink
//! backend: two autopilots (PX4 / ArduPilot) over MAVLink/UDP, two arm adapters and two wrist
//! force/torque sensors over the UDP frames of docs/BRIDGE.md. Realtime only.
//!
//!     uam-bridge-mavlink --plan RUN/run.plan.toml    (as `uam run` starts it)
//!     uam-bridge-mavlink --instance X --params P --mode realtime --out DIR \
//!         --bridge-config bridge.toml [--vehicle leader|follower] [--duration S] [loop flags]

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::{Context, Result};
use clap::Parser;

use uam_bridge_mavlink::{BridgeConfig, MavlinkBackend};
use uam_node::End;
use uam_node::LoopArgs;

#[derive(Parser, Debug)]
#[command(
    name = "uam-bridge-mavlink",
    about = "Plant process over MAVLink hardware (started by `uam run --plant mavlink`)"
)]
struct Args {
    #[command(flatten)]
    lp: LoopArgs,
    /// The bridge's TOML: endpoints, ids, normalisation maxima, arm/wrench UDP addresses,
    /// timeouts, failsafe action (docs/BRIDGE.md).
    #[arg(long, required_unless_present = "plan", default_value = "", hide_default_value = true,
        value_parser = uam_node::args::any_path)]
    bridge_config: PathBuf,
    /// Stop after this many seconds (overrides the file's duration_s); default: until stopped.
    #[arg(long)]
    duration: Option<f64>,
    /// Bring up and drive only this vehicle of the config (leader | follower; overrides the
    /// file's `vehicle`): the plant side of one vehicle's own computer. Nothing of the other
    /// vehicle (its services, sockets, threads) is opened.
    #[arg(long)]
    vehicle: Option<String>,
}

/// `--plan`: the plant side's part of the run's plan replaces the flags.
fn apply_plan(a: &mut Args) -> Result<()> {
    if let Some(plan) = a.lp.apply_plan().map_err(anyhow::Error::msg)? {
        a.bridge_config = plan
            .plant
            .bridge_config
            .context("the plan names no bridge config")?;
        a.vehicle = plan.plant.vehicle;
        a.duration = plan.flight.duration;
    }
    Ok(())
}

fn run(a: &Args) -> Result<End> {
    let p = a.lp.p.read_params().map_err(anyhow::Error::msg)?;
    let mut cfg = BridgeConfig::load(&a.bridge_config)?;
    if let Some(v) = &a.vehicle {
        cfg.vehicle = Some(v.clone());
        cfg.validate()
            .map_err(|e| anyhow::anyhow!("{}: {e}", a.bridge_config.display()))
            .context("--vehicle")?;
    }
    if let Some(d) = a.duration {
        anyhow::ensure!(
            d.is_finite() && d > 0.0,
            "--duration must be a positive number of seconds"
        );
        cfg.duration_s = Some(d);
    }
    let mut backend = MavlinkBackend::new(cfg, &p).context("bridge")?;
    uam_node::serve("uam-bridge-mavlink", &a.lp, &mut backend)
}

fn main() -> ExitCode {
    let mut a = Args::parse();
    uam_node::exit(apply_plan(&mut a).and_then(|()| run(&a)))
}
