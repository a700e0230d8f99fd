//! `uam-impostor`: stands in for a binary built from a newer revision of the message contract
//! (version mismatch). It opens the same services as the real processes, with the same
//! iceoryx2 config and prefix (`uam_node`), but with `uam_state_v3` / `uam_command_v2`
//! payloads: today's layout plus one more field. Whichever side comes second must refuse to
//! connect with `message type mismatch`. With `--today` it opens the port with today's types
//! instead and sends nothing: half of a controller that connects and never answers. Test tool
//! only (`tests/it/bad_input.rs`, `tests/it/processes/faults.rs`).

use std::process::ExitCode;
use std::time::{Duration, Instant};

use anyhow::{Context, Result};
use clap::{Parser, ValueEnum};
use iceoryx2::prelude::ZeroCopySend;

use uam_msg::{CommandV1, Role, StateV2};
use uam_node::{self as ipc, Rx, Topic, Tx};

/// The state of a "newer revision": v2 plus the measured beam acceleration.
#[derive(Debug, Clone, Copy, ZeroCopySend)]
#[repr(C)]
#[type_name("uam_state_v3")]
struct StateV3 {
    v2: StateV2,
    beam_acceleration: [f64; 3],
}

/// The command of a "newer revision": v1 plus a gripper command.
#[derive(Debug, Clone, Copy, ZeroCopySend)]
#[repr(C)]
#[type_name("uam_command_v2")]
struct CommandV2 {
    v1: CommandV1,
    gripper: f64,
}

#[derive(Clone, Copy, Debug, ValueEnum)]
enum RoleArg {
    Leader,
    Follower,
}

#[derive(Clone, Copy, Debug, ValueEnum)]
enum TopicArg {
    State,
    Command,
}

#[derive(Clone, Copy, Debug, ValueEnum)]
enum Side {
    /// A publisher (the plant's side of `state`, a controller's of `command`).
    Publisher,
    /// A subscriber.
    Subscriber,
}

#[derive(Parser, Debug)]
#[command(
    name = "uam-impostor",
    about = "Opens a uam service with a newer message type (version-mismatch tests)"
)]
struct Args {
    /// Run instance: services under uam/<instance>/, iceoryx2 prefix uam_<instance>_.
    #[arg(long)]
    instance: String,
    #[arg(long, value_enum, default_value = "leader")]
    role: RoleArg,
    #[arg(long, value_enum, default_value = "state")]
    topic: TopicArg,
    #[arg(long, value_enum, default_value = "publisher")]
    side: Side,
    /// Keep the port open this long (or until SIGTERM/SIGINT), s.
    #[arg(long, default_value_t = 10.0)]
    hold: f64,
    /// Today's message types (`uam_state_v2`, `uam_command_v1`), not the newer ones.
    #[arg(long)]
    today: bool,
}

fn run(a: &Args) -> Result<()> {
    ipc::install_signal_handlers();
    let role = match a.role {
        RoleArg::Leader => Role::Leader,
        RoleArg::Follower => Role::Follower,
    };
    let topic = match a.topic {
        TopicArg::State => Topic::State,
        TopicArg::Command => Topic::Command,
    };
    let name = ipc::service_name(&a.instance, role, topic);
    let (node, _) = ipc::node(&a.instance, "uam-impostor")?;
    // Each variant keeps its port alive while we hold.
    let _port: Box<dyn std::any::Any> = match (a.topic, a.side) {
        (TopicArg::State, Side::Subscriber) if a.today => {
            Box::new(Rx::<StateV2>::new(&node, &name, false)?)
        }
        (TopicArg::Command, Side::Publisher) if a.today => {
            Box::new(Tx::<CommandV1>::new(&node, &name, false)?)
        }
        (TopicArg::State, Side::Publisher) => Box::new(Tx::<StateV3>::new(&node, &name, false)?),
        (TopicArg::State, Side::Subscriber) => Box::new(Rx::<StateV3>::new(&node, &name, false)?),
        (TopicArg::Command, Side::Publisher) => {
            Box::new(Tx::<CommandV2>::new(&node, &name, false)?)
        }
        (TopicArg::Command, Side::Subscriber) => {
            Box::new(Rx::<CommandV2>::new(&node, &name, false)?)
        }
    };
    println!("ready uam-impostor {} {name}", std::process::id());
    let until = Instant::now() + Duration::from_secs_f64(a.hold.clamp(0.0, 3600.0));
    while Instant::now() < until && !ipc::stop_requested() {
        std::thread::sleep(Duration::from_millis(10));
    }
    Ok(())
}

fn main() -> ExitCode {
    let a = Args::parse();
    match run(&a).context("uam-impostor") {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            // One line, the whole chain; never a backtrace.
            let chain: Vec<String> = e.chain().map(|c| c.to_string()).collect();
            eprintln!("error: {}", chain.join(": "));
            ExitCode::FAILURE
        }
    }
}
