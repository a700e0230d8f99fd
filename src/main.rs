//! `uam`: the user's command line. `run` launches the three processes; `sim` runs the same
//! pipeline in one process; `model` prints the model; `plot` and `study` make the results.

use std::process::ExitCode;

use clap::{CommandFactory, FromArgMatches, Parser, Subcommand};

// outln!/errln!: whole lines, and a closed pipe is no panic (uam_node::say).
#[macro_use]
extern crate uam_node;

mod cmd_model;
mod cmd_plot;
mod cmd_sim;
mod cmd_study;
mod cmd_sweep;
mod cmd_top;
mod disk;
mod live_view;
mod ls;
mod outputs;
mod progress;
mod run;

#[derive(Parser)]
#[command(
    name = "uam",
    version,
    about = "Leader/follower aerial manipulators carrying a beam"
)]
struct Cli {
    #[command(subcommand)]
    command: Option<Command>,
}

#[derive(Subcommand)]
enum Command {
    /// Launch plant, leader and follower as three processes over iceoryx2 (default: Study I).
    Run(Box<run::RunArgs>),
    /// The runs of this user alive on this machine (and dead leftovers: --clean).
    Ls(ls::LsArgs),
    /// A live view of one run: loop lateness and compute, misses, failsafe, the UAMs (q quits).
    Top(cmd_top::TopArgs),
    /// Run a scenario in one process (the same pipeline, lockstep).
    Sim(Box<cmd_sim::SimArgs>),
    /// Print the resolved parameters and the model at a state, or its open-loop modes.
    Model(cmd_model::ModelArgs),
    /// PNG figures of one run, or comparison overlays of several.
    Plot(cmd_plot::PlotArgs),
    /// Monte Carlo over an uncertainty file: N runs of a scenario on every core
    /// (`uam sweep merge` joins shards).
    Sweep(Box<cmd_sweep::SweepArgs>),
    /// Run every study variant the results need.
    Study {
        #[command(subcommand)]
        which: cmd_study::StudyWhich,
    },
}

/// Every option that takes a value takes a negative one too: `--duration -1` is a value (and
/// gets the option's own range error), not an unknown flag.
fn negative_values(cmd: clap::Command) -> clap::Command {
    cmd.mut_args(|a| {
        if a.get_action().takes_values() && !a.is_positional() {
            a.allow_negative_numbers(true)
        } else {
            a
        }
    })
    .mut_subcommands(negative_values)
}

fn parse_cli() -> Cli {
    let matches = negative_values(Cli::command()).get_matches();
    Cli::from_arg_matches(&matches).unwrap_or_else(|e| e.exit())
}

fn main() -> ExitCode {
    let cli = parse_cli();
    let result = match cli.command {
        None => run::launch(run::RunArgs::default_study1()),
        Some(Command::Run(a)) => run::launch(*a),
        Some(Command::Sim(a)) => cmd_sim::run(*a),
        Some(Command::Ls(a)) => ls::run(a),
        Some(Command::Top(a)) => cmd_top::run(a),
        Some(Command::Model(a)) => cmd_model::run(a),
        Some(Command::Sweep(a)) => cmd_sweep::run(*a),
        Some(Command::Plot(a)) => cmd_plot::run(a),
        Some(Command::Study { which }) => cmd_study::run(which),
    };
    match result {
        Ok(code) => code,
        Err(e) => {
            // One line, the whole chain; no backtrace (RUST_BACKTRACE may be set).
            let chain: Vec<String> = e.chain().map(|c| c.to_string()).collect();
            errln!("error: {}", chain.join(": "));
            ExitCode::FAILURE
        }
    }
}
