//! `uam sim`: a scenario flown in one process, the same pipeline as `uam run` in lockstep.

use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::Duration;

use anyhow::{Context, Result};
use clap::Args;

use uam_control::scenario::ScenarioKind;
use uam_control::RunSpec;
use uam_model::params::Params;
use uam_node::args::choice;
use uam_node::ScenarioArgs;
use uam_plant::pipeline as sim;

#[derive(Args, Debug)]
pub struct SimArgs {
    #[command(flatten)]
    pub scenario: ScenarioArgs,
    /// Where trajectory.csv, summary.json, run.mcap and the figures go.
    #[command(flatten)]
    pub out_args: uam::outdir::OutArgs,
    /// The folder resolved from `out_args` (set before the run starts).
    #[arg(skip)]
    pub out: PathBuf,
    /// Open-loop: integrate the pair under inputs from a CSV (see docs/MODEL.md).
    #[arg(long)]
    pub open_loop: Option<PathBuf>,
    /// Skip the figures (the MCAP log is still written).
    #[arg(long)]
    pub no_plot: bool,
    #[command(flatten)]
    pub live: crate::live_view::LiveArgs,
    /// Replay run K of a sweep alone (its parameters, sensor seed and scenario):
    /// DIR/sweep.csv:K.
    #[arg(long, conflicts_with_all = ["config", "open_loop", "trajectory", "rate"])]
    pub sweep_row: Option<String>,
    #[command(flatten)]
    pub disk: crate::disk::DiskArgs,
}

pub fn run(mut a: SimArgs) -> Result<ExitCode> {
    let p = match &a.sweep_row {
        Some(row) => {
            let (p, meta, k) = uam::sweep::row_params(row)?;
            let f = &mut a.scenario.flight;
            f.scenario =
                choice::<ScenarioKind>("scenario")(&meta.scenario).map_err(anyhow::Error::msg)?;
            f.controller =
                clap::ValueEnum::from_str(&meta.controller, false).map_err(anyhow::Error::msg)?;
            f.duration = meta.duration_s;
            outln!(
                "run {k} of the sweep: {} ({} controller), sensors seed {}",
                meta.scenario,
                meta.controller,
                p.sensors.seed
            );
            a.out = a.out_args.prepare(Path::new("out/sim"))?;
            std::fs::write(a.out.join("params.toml"), p.to_toml())?;
            p
        }
        None => {
            let p = a.scenario.params()?;
            a.out = a.out_args.prepare(Path::new("out/sim"))?;
            p
        }
    };
    if let Some(inputs) = &a.open_loop {
        let d = a
            .scenario
            .flight
            .duration
            .context("--open-loop needs --duration")?;
        let step = uam_plant::step::resolve(&p).context("physics step")?;
        uam_plant::open_loop::run(&p, step, inputs, d, &a.out)
            .map_err(|e| anyhow::anyhow!("{e}"))?;
        outln!(
            "open-loop trajectory written to {}",
            a.out.join("trajectory.csv").display()
        );
        return Ok(ExitCode::SUCCESS);
    }
    let spec = a.scenario.spec(&p)?;
    let ticks = p.periods_in(spec.scenario(&p).duration_s);
    crate::disk::check(
        &a.disk,
        &a.out,
        crate::disk::estimate(ticks, p.n_joints(), !a.no_plot, 0.0),
        "run shorter (--duration), or through the processes writing one row in N \
         (uam run --log-every N)",
    )?;
    let pace = a.live.pace()?;
    let start = std::time::SystemTime::now();
    let live = a.live.start(&a.out, &p, start)?;
    let (mcap, tap) =
        uam::mcap_stream::McapStream::start(&a.out, &p, uam::mcap_log::unix_ns(start));
    let summary = with_progress(&p, &spec, &a.out, pace, tap);
    crate::live_view::finish(live);
    let summary = summary?;
    outln!("{}", summary.human());
    crate::outputs::after_run(
        &a.out,
        &p,
        start,
        !a.no_plot,
        Some(Box::new(move || mcap.finish())),
    );
    Ok(if summary.diverged {
        ExitCode::from(2)
    } else {
        ExitCode::SUCCESS
    })
}

/// The pipeline on a thread of its own while this one shows its progress.
fn with_progress(
    p: &Params,
    spec: &RunSpec,
    out: &Path,
    pace: Option<f64>,
    tap: Box<dyn uam_plant::row_tap::RowTap>,
) -> Result<uam_plant::record::RunSummary> {
    use std::sync::atomic::{AtomicU64, Ordering};
    use std::sync::mpsc::{sync_channel, RecvTimeoutError};
    let period_ns = p.control_period_ns();
    let total = p.periods_in(spec.scenario(p).duration_s);
    let done = &AtomicU64::new(0);
    // The worker says when it ends (or drops the sender when it panics), so the display
    // wakes then, not at its next look.
    let (ended, end) = sync_channel::<()>(1);
    let step = uam_plant::step::resolve(p).context("physics step")?;
    let summary = std::thread::scope(|s| {
        let worker = std::thread::Builder::new().name("uam-sim".into());
        let worker = worker
            .spawn_scoped(s, move || {
                let opts = sim::RunOptions {
                    pace,
                    done: Some(done),
                    tap: Some(tap),
                };
                let r = sim::run_with(p, step, spec, Some(out), opts);
                let _ = ended.send(());
                r
            })
            .expect("the OS starts a thread");
        let mut progress = crate::progress::Progress::new("uam sim", total, period_ns);
        while let Err(RecvTimeoutError::Timeout) = end.recv_timeout(Duration::from_millis(200)) {
            progress.update(done.load(Ordering::Relaxed));
        }
        progress.finish();
        worker.join()
    });
    match summary {
        Ok(r) => Ok(r?),
        Err(e) => std::panic::resume_unwind(e),
    }
}
