//! `uam-bench`: transport, model and deadline benchmarks.

mod child;
mod deadlines;
mod live;
mod model;
mod mujoco;
mod plot;
mod ros2;
mod soak;
mod speed;
mod transport;

use std::path::PathBuf;
use std::process::ExitCode;

use clap::{Parser, Subcommand};

#[derive(Parser)]
#[command(
    name = "uam-bench",
    about = "Benchmarks of the uam transport, model and control deadlines"
)]
struct Cli {
    #[command(subcommand)]
    cmd: Cmd,
}

#[derive(Subcommand)]
enum Cmd {
    /// Round trip of a StateV2-sized ping and CommandV1-sized pong between two processes, over
    /// iceoryx2 and a Unix datagram socket, busy-polling and blocking.
    Transport(transport::Args),
    /// ns per call of the model: M + h of one UAM, one pair derivative, one RK4 control period.
    Model(model::Args),
    /// Runs the three processes in realtime mode across rates and wait strategies.
    Deadlines(deadlines::Args),
    /// The same realtime run without and with `--live` and a connected Foxglove client: misses
    /// of ours and loop lateness p99, with ratios.
    Live(live::Args),
    /// The same realtime run without and with `--ros2` and an rclpy subscriber on every
    /// topic (in a loopback-only network namespace): misses of ours and loop lateness p99.
    Ros2(ros2::Args),
    /// A long realtime run beside CPU hogs: deadline misses, failsafe entries, memory growth.
    Soak(soak::Args),
    /// Every speed figure from one run: in-process Study I against its physics floor, the
    /// three-process lockstep handoff, `uam study all` on one core and on all.
    Speed(speed::Args),
    /// The echo peer `transport` spawns (internal).
    #[command(hide = true)]
    EchoPeer(transport::PeerArgs),
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match cli.cmd {
        Cmd::Transport(a) => transport::run(&a),
        Cmd::Model(a) => model::run(&a),
        Cmd::Deadlines(a) => deadlines::run(&a),
        Cmd::Live(a) => live::run(&a),
        Cmd::Ros2(a) => ros2::run(&a),
        Cmd::Soak(a) => soak::run(&a),
        Cmd::Speed(a) => speed::run(&a),
        Cmd::EchoPeer(a) => transport::peer(&a),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            // One line, the whole chain; never a backtrace (RUST_BACKTRACE is set here).
            eprintln!("error: {e:#}");
            ExitCode::FAILURE
        }
    }
}

/// The directory of this executable: sibling binaries (`uam`) live there.
pub fn exe_dir() -> anyhow::Result<PathBuf> {
    use anyhow::Context;
    let exe = std::env::current_exe().context("locating the uam-bench executable")?;
    Ok(exe.parent().map(PathBuf::from).unwrap_or_default())
}

/// The launcher a paired realtime benchmark runs (`--uam`, else the one beside this
/// executable), after checking its run's `--duration` and `--rate`.
pub fn paired_launcher(duration: f64, rate: f64, uam: &Option<PathBuf>) -> anyhow::Result<PathBuf> {
    anyhow::ensure!(
        duration.is_finite() && duration > 0.0,
        "--duration {duration}: must be positive"
    );
    anyhow::ensure!(
        rate.is_finite() && rate > 0.0,
        "--rate {rate}: must be positive"
    );
    let uam = match uam {
        Some(p) => p.clone(),
        None => exe_dir()?.join("uam"),
    };
    anyhow::ensure!(uam.is_file(), "launcher {} not found", uam.display());
    Ok(uam)
}
