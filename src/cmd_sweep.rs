//! `uam sweep` and `uam sweep merge` (the work is in `uam::sweep`).

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::{ensure, Result};
use clap::{Args, Subcommand};

use uam::sweep::{self, uncertainty::Uncertainty};
use uam_node::ScenarioArgs;

#[derive(Args, Debug)]
#[command(args_conflicts_with_subcommands = true)]
pub struct SweepArgs {
    #[command(subcommand)]
    pub sub: Option<SweepSub>,
    #[command(flatten)]
    pub scenario: ScenarioArgs,
    /// TOML file of the varied parameters (examples/uncertainty/realistic.toml).
    #[arg(long)]
    pub uncertainty: Option<PathBuf>,
    /// Runs of the whole sweep (every shard counts the same N).
    #[arg(long)]
    pub runs: Option<u64>,
    /// Runs at once, one pipeline per thread (0: one per core); the rows do not depend on it.
    #[arg(long, default_value_t = 0)]
    pub jobs: usize,
    /// Run only the K-th of N disjoint slices (runs with index % N == K - 1), e.g. a job
    /// array's task; `uam sweep merge` joins the slices.
    #[arg(long, value_parser = sweep::parse_shard)]
    pub shard: Option<(u64, u64)>,
    /// Where sweep.csv, sweep.json, sweep.png, base_params.toml and worst/ go.
    #[command(flatten)]
    pub out: uam::outdir::OutArgs,
    /// No progress bar.
    #[arg(long)]
    pub quiet: bool,
}

#[derive(Subcommand, Debug)]
pub enum SweepSub {
    /// Join shards' rows into one sweep (the same sweep.csv as unsharded); refused when runs
    /// of the sweep are missing, naming them.
    Merge {
        #[arg(required = true)]
        dirs: Vec<PathBuf>,
        #[arg(long)]
        out: PathBuf,
        /// Merge even when runs of the sweep are missing (sweep.json then says `partial`).
        #[arg(long)]
        allow_partial: bool,
    },
}

pub fn run(a: SweepArgs) -> Result<ExitCode> {
    if let Some(SweepSub::Merge {
        dirs,
        out,
        allow_partial,
    }) = &a.sub
    {
        let verdict = sweep::merge(dirs, out, *allow_partial)?;
        outln!("{verdict}");
        outln!("merged into {}", out.join("sweep.csv").display());
        return Ok(ExitCode::SUCCESS);
    }
    ensure!(
        a.scenario.flight.trajectory.is_none(),
        "--trajectory: a sweep runs a named scenario (--scenario)"
    );
    let file = a
        .uncertainty
        .as_ref()
        .ok_or_else(|| anyhow::anyhow!("--uncertainty FILE is required"))?;
    let runs = a
        .runs
        .ok_or_else(|| anyhow::anyhow!("--runs N is required"))?;
    ensure!(runs >= 1, "--runs: {runs}: must be at least 1");
    let base = a.scenario.params()?;
    let spec = a.scenario.spec(&base)?;
    let u = Uncertainty::load(file, &base).map_err(anyhow::Error::msg)?;
    let out = a.out.prepare(std::path::Path::new("out/sweep"))?;
    let verdict = sweep::run_sweep(
        &base,
        &spec,
        &u,
        runs,
        a.shard.unwrap_or((1, 1)),
        a.jobs,
        &out,
        a.quiet,
    )?;
    outln!("{verdict}");
    outln!(
        "rows {}, report {}",
        out.join("sweep.csv").display(),
        out.join("sweep.json").display()
    );
    Ok(ExitCode::SUCCESS)
}
