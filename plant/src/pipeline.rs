//! The in-process pipeline of `uam sim`: plant, leader and follower stepped in lockstep in one
//! process. The three-process run executes the same calls in the same order, so its
//! trajectory is bit-identical.

use std::path::Path;
use std::sync::atomic::{AtomicU64, Ordering};
use std::thread::JoinHandle;
use std::time::Instant;

use crate::batch_pool::BatchSender;
use crate::plant::Plant;
use crate::record::{Metrics, RunSummary, TickRecord};
use crate::row_tap::RowTap;
use crate::step_choice::StepChoice;
use crate::stepper::{Controllers, Stepper};
use crate::trajectory::{spawn_logger, Layout, BATCH_ROWS};
use uam_control::RunSpec;
use uam_model::params::Params;

#[derive(Debug, thiserror::Error)]
pub enum SimError {
    // The error chain prints the source after the path.
    #[error("{path}")]
    Io {
        path: String,
        source: std::io::Error,
    },
    /// The trajectory logger's error (it names the file).
    #[error("{0}")]
    Logger(String),
}

fn io(path: &Path) -> impl Fn(std::io::Error) -> SimError + '_ {
    move |source| SimError::Io {
        path: path.display().to_string(),
        source,
    }
}

/// Batches the logger queue holds (allocated once, before the loop): 1024 rows.
const LOG_QUEUE: usize = 1024 / BATCH_ROWS;

/// Runs a scenario in one process at the physics step `step` (from `crate::step::resolve`);
/// writes `trajectory.csv` and `summary.json` into `out` if given. A diverged run still
/// returns its summary (with `diverged` set).
pub fn run(
    p: &Params,
    step: StepChoice,
    spec: &RunSpec,
    out: Option<&Path>,
) -> Result<RunSummary, SimError> {
    run_with(p, step, spec, out, RunOptions::default())
}

/// How [`run_with`] runs besides the defaults of [`run`].
#[derive(Default)]
pub struct RunOptions<'a> {
    /// Hold each tick back until `sim time / pace` of wall time has passed (1.0: real time,
    /// so a live view can be watched); `None` runs as fast as it can.
    pub pace: Option<f64>,
    /// Store the number of ticks done here after each tick (a progress display reads it
    /// from another thread).
    pub done: Option<&'a AtomicU64>,
    /// Hands every row the trajectory logger writes to this reader too (with `out` only).
    pub tap: Option<Box<dyn RowTap>>,
}

/// [`run`] with [`RunOptions`].
pub fn run_with(
    p: &Params,
    step: StepChoice,
    spec: &RunSpec,
    out: Option<&Path>,
    opts: RunOptions,
) -> Result<RunSummary, SimError> {
    let start = Instant::now();
    let scenario = spec.scenario(p);
    let plant = Plant::new(p, step);
    let mut metrics = Metrics::new(&plant.facts(), scenario);
    let mut stepper = Stepper::new(plant, Controllers::new(p, scenario, spec.law));
    let mut log = out
        .map(|dir| RunLog::start(dir, p.n_joints(), Layout::of(p), opts.tap))
        .transpose()?;
    let mut diverged = None;
    for k in 0..stepper.plant.ticks_for(scenario.duration_s) {
        if let Some(f) = opts.pace {
            crate::pace::hold_until(start, stepper.plant.time_s() / f);
        }
        if let Some(d) = opts.done {
            d.store(k, Ordering::Relaxed);
        }
        let (rec, stepped) = stepper.tick();
        metrics.update(&rec);
        if stepped.is_err() {
            diverged = Some(stepper.plant.time_s());
            break;
        }
        if log.as_mut().is_some_and(|l| !l.push(&rec)) {
            // The logger stopped on an I/O error: its result says which.
            break;
        }
    }
    let wall = start.elapsed().as_secs_f64();
    let summary = metrics.summary(
        &stepper.plant.facts(),
        spec.law.name(),
        p.control.beta,
        "in-process",
        diverged,
        wall,
    );
    if let Some(log) = log {
        log.finish(&summary)?;
    }
    Ok(summary)
}

/// Where a run with an output directory writes: its rows go to a logger thread in batches
/// from a preallocated pool (the loop writes a row of numbers into the batch, the logger
/// formats it; the bytes are those of an inline writer), its summary beside them.
struct RunLog<'a> {
    dir: &'a Path,
    rows: BatchSender,
    logger: JoinHandle<Result<u64, String>>,
}

impl<'a> RunLog<'a> {
    fn start(
        dir: &'a Path,
        n_joints: usize,
        layout: Layout,
        tap: Option<Box<dyn RowTap>>,
    ) -> Result<RunLog<'a>, SimError> {
        std::fs::create_dir_all(dir).map_err(io(dir))?;
        // A full batch waits as long as the logger takes (its own errors end the run).
        let (rows, rx) = BatchSender::new(LOG_QUEUE, None);
        let logger = spawn_logger(dir.join("trajectory.csv"), n_joints, layout, rx, tap);
        Ok(RunLog { dir, rows, logger })
    }

    /// Takes a tick's row; false once the logger has stopped.
    fn push(&mut self, rec: &TickRecord) -> bool {
        self.rows.push_record(rec).is_ok()
    }

    /// Sends the last rows, waits for the logger and writes `summary.json`: also when the
    /// logger failed (a full disk: it gave back the space it held for this), whose message
    /// then names the file.
    fn finish(self, summary: &RunSummary) -> Result<(), SimError> {
        let RunLog {
            dir,
            mut rows,
            logger,
        } = self;
        // An error here shows in the logger's result below.
        let _ = rows.flush();
        drop(rows);
        let logged = match logger.join() {
            Ok(r) => r,
            Err(_) => panic!("trajectory logger panicked"),
        };
        let sp = dir.join("summary.json");
        std::fs::write(
            &sp,
            serde_json::to_string_pretty(summary).expect("summary serialises"),
        )
        .map_err(io(&sp))?;
        logged.map(|_| ()).map_err(SimError::Logger)
    }
}
