//! `uam`: the user's command line. `run` launches the three processes; `sim` runs the same
//! pipeline in one process; `model` prints the model; `plot` and `study` make the results.

use std::path::PathBuf;
use std::process::ExitCode;

use clap::{Parser, Subcommand};

mod cmd_live;
mod cmd_model;
mod cmd_sim;
mod cmd_sweep;
mod cmd_top;
mod disk;
mod ls;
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
    Sim(cmd_sim::SimArgs),
    /// Print the resolved parameters and the model at a state, or its open-loop modes.
    Model(cmd_model::ModelArgs),
    /// PNG figures of one run, or comparison overlays of several.
    Plot {
        /// Run directories (each with trajectory.csv and summary.json).
        #[arg(required = true)]
        dirs: Vec<PathBuf>,
        /// Where comparison figures go (default: the first directory).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Instead: draw the 3D scene the MCAP holds (what Foxglove's 3D panel is given) at
        /// this time, s, into DIR/scene_<t>.png (geometry from DIR/params.toml, else --preset).
        #[arg(long, value_name = "T")]
        scene_at: Option<f64>,
        /// With --scene-at and no params.toml: the parameter preset.
        #[arg(long, default_value = "paper")]
        preset: String,
    },
    /// Monte Carlo over an uncertainty file: N runs of a scenario on every core
    /// (`uam sweep merge` joins shards).
    Sweep(Box<cmd_sweep::SweepArgs>),
    /// Run every study variant the results need.
    Study {
        #[command(subcommand)]
        which: StudyWhich,
    },
}

#[derive(Subcommand)]
enum StudyWhich {
    /// Studies I-III, both controllers for II, the beta sweep for III, both object models.
    All {
        #[arg(long, default_value = "out/study")]
        out: PathBuf,
        /// Variants run at once, one pipeline per thread (0: one per core); the outputs do not
        /// depend on it.
        #[arg(long, default_value_t = 0)]
        jobs: usize,
        /// Run the comparisons (object, leader law, beta) on a trajectory file's path instead
        /// of the paper's three studies.
        #[arg(long)]
        trajectory: Option<PathBuf>,
        /// Sensors of every variant: ideal | realistic (see `uam sim --help`).
        #[arg(long, value_parser = ["ideal", "realistic"])]
        sensors: Option<String>,
        /// Seed of the plant's sensor noise, the same for every variant.
        #[arg(long)]
        seed: Option<u64>,
    },
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match cli.command {
        None => run::run(run::RunArgs::default_study1()),
        Some(Command::Run(a)) => run::run(*a),
        Some(Command::Sim(a)) => cmd_sim::run(a),
        Some(Command::Ls(a)) => ls::run(a),
        Some(Command::Top(a)) => cmd_top::run(a),
        Some(Command::Model(a)) => cmd_model::run(a),
        Some(Command::Sweep(a)) => cmd_sweep::run(*a),
        Some(Command::Plot {
            dirs,
            out,
            scene_at: Some(t),
            preset,
        }) => cmd_sim::plot_scene(&dirs, out.as_deref(), t, &preset),
        Some(Command::Plot { dirs, out, .. }) => cmd_sim::plot(&dirs, out.as_deref()),
        Some(Command::Study {
            which:
                StudyWhich::All {
                    out,
                    trajectory,
                    jobs,
                    sensors,
                    seed,
                },
        }) => cmd_sim::study_all(&out, trajectory.as_deref(), jobs, sensors.as_deref(), seed),
    };
    match result {
        Ok(code) => code,
        Err(e) => {
            // One line, the whole chain; no backtrace (RUST_BACKTRACE may be set).
            let chain: Vec<String> = e.chain().map(|c| c.to_string()).collect();
            eprintln!("error: {}", chain.join(": "));
            ExitCode::FAILURE
        }
    }
}
