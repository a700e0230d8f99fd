//! The simulated pair as a backend: `uam_plant::plant::Plant` (the same one `uam sim` drives)
//! plus its trajectory logger thread and run metrics.

use std::path::Path;
use std::sync::mpsc::{sync_channel, SyncSender, TrySendError};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use anyhow::{anyhow, bail, Context, Result};

use uam_control::RunSpec;
use uam_model::params::Params;
use uam_msg::{CommandV1, StateV2};
use uam_node::PortStats;
use uam_node::{self as ipc, Mode};
use uam_plant::batch_pool::{BatchSender, SendError};
use uam_plant::plant::Plant;
use uam_plant::record::Metrics;
use uam_plant::trajectory::{spawn_logger, Layout, Row, BATCH_ROWS};

use uam_node::{Backend, TickOutcome};

/// How long a lockstep plant waits for its logger to give a batch back before it gives up.
const LOGGER_STALL: Duration = Duration::from_secs(10);

pub struct SimBackend {
    plant: Plant,
    metrics: Metrics,
    spec: RunSpec,
    beta: f64,
    mode: Mode,
    ticks: u64,
    /// Log one row in this many (a long soak would otherwise write gigabytes).
    log_every: u64,
    /// Realtime: row by row (a full queue drops the row, never blocks the loop).
    rows: Option<SyncSender<Row>>,
    /// Lockstep: rows in batches of [`BATCH_ROWS`], one wake-up of the logger per batch
    /// instead of one per period on the plant's critical path (the handoff).
    batches: Option<BatchSender>,
    logger: Option<JoinHandle<Result<u64, String>>>,
    rows_sent: u64,
    rows_dropped: u64,
    diverged: Option<f64>,
    started: Option<Instant>,
    wall_s: f64,
    /// Lockstep `--pace`: sim seconds per wall second.
    pace: Option<f64>,
}

impl SimBackend {
    /// Builds the pair for `spec`; its trajectory goes to `out/trajectory.csv`, one row in
    /// `log_every`, through a preallocated queue of `log_queue` rows.
    pub fn new(
        p: &Params,
        spec: RunSpec,
        mode: Mode,
        out: &Path,
        log_every: u64,
        log_queue: usize,
    ) -> Result<SimBackend> {
        let scenario = spec.scenario(p);
        // The launcher resolved the step (`physics_dt` in seconds): here it is only checked.
        let step = uam_plant::step::resolve(p).context("physics step")?;
        let plant = Plant::new(p, step);
        let metrics = Metrics::new(&plant.facts(), scenario);
        let ticks = plant.ticks_for(scenario.duration_s);
        std::fs::create_dir_all(out).with_context(|| format!("{}", out.display()))?;
        // The logger thread first, so it keeps normal scheduling when the loop goes FIFO.
        let path = out.join("trajectory.csv");
        let layout = Layout::of(p);
        let (rows, batches, logger) = if mode == Mode::Lockstep {
            // A full batch waits at most 10 s for the logger to give one back.
            let (tx, rx) = BatchSender::new(log_queue / BATCH_ROWS, Some(LOGGER_STALL));
            (
                None,
                Some(tx),
                spawn_logger(path, p.n_joints(), layout, rx, None),
            )
        } else {
            let (tx, rx) = sync_channel::<Row>(log_queue.max(1));
            (
                Some(tx),
                None,
                spawn_logger(path, p.n_joints(), layout, rx, None),
            )
        };
        Ok(SimBackend {
            plant,
            metrics,
            spec,
            beta: p.control.beta,
            mode,
            ticks,
            log_every: log_every.max(1),
            rows,
            batches,
            logger: Some(logger),
            rows_sent: 0,
            rows_dropped: 0,
            diverged: None,
            started: None,
            wall_s: 0.0,
            pace: None,
        })
    }

    /// Holds each tick back until `sim time / pace` of wall time has passed since the first
    /// (lockstep `--pace`; the plant is the clock, so the controllers follow).
    pub fn with_pace(mut self, pace: Option<f64>) -> SimBackend {
        self.pace = pace;
        self
    }

    /// Realtime: hands a row to the logger, never blocking: a full queue drops the row
    /// (counted). (Lockstep must not lose rows: `end_tick` writes them into the batch, and
    /// [`send_batch`](Self::send_batch) waits, bounded, for room.)
    fn log_row(&mut self, row: Row) -> Result<()> {
        let Some(tx) = &self.rows else {
            bail!("trajectory logger stopped")
        };
        match tx.try_send(row) {
            Ok(()) => {}
            Err(TrySendError::Disconnected(_)) => return Err(self.logger_error()),
            Err(TrySendError::Full(_)) => {
                self.rows_dropped += 1;
                return Ok(());
            }
        }
        self.rows_sent += 1;
        Ok(())
    }

    /// Lockstep: a batch error as the run's error.
    fn batch_error(&mut self, e: SendError) -> anyhow::Error {
        match e {
            SendError::Stopped => self.logger_error(),
            stalled => anyhow!(stalled),
        }
    }
}

impl SimBackend {
    /// Why the logger thread stopped (its own error names the file).
    fn logger_error(&mut self) -> anyhow::Error {
        self.rows = None;
        self.batches = None;
        match self.logger.take().map(JoinHandle::join) {
            Some(Ok(Err(e))) => anyhow!(e),
            Some(Err(_)) => anyhow!("trajectory logger panicked"),
            _ => anyhow!("trajectory logger stopped"),
        }
    }
}

/// Moves the logger thread off the CPU the calling (loop) thread is pinned to, when it is
/// pinned to one of several: formatting a batch of rows takes ~100 us, which on the plant's
/// own core would stall the lockstep loop while the other core idles in the controllers'
/// waits. Best effort: nothing happens if the loop is not pinned or the call fails.
fn keep_off_loop_cpu(logger: &JoinHandle<Result<u64, String>>) {
    use std::os::unix::thread::JoinHandleExt;
    // SAFETY: cpu_set_t is plain data; the calls read/write only the sets given, and the
    // pthread_t is that of a live thread (the handle is held).
    unsafe {
        let size = std::mem::size_of::<libc::cpu_set_t>();
        let mut mine: libc::cpu_set_t = std::mem::zeroed();
        if libc::sched_getaffinity(0, size, &mut mine) != 0 || libc::CPU_COUNT(&mine) != 1 {
            return;
        }
        let ncpu = std::thread::available_parallelism().map_or(1, |n| n.get());
        let mut others: libc::cpu_set_t = std::mem::zeroed();
        for c in 0..ncpu.min(8 * size) {
            if !libc::CPU_ISSET(c, &mine) {
                libc::CPU_SET(c, &mut others);
            }
        }
        if libc::CPU_COUNT(&others) > 0 {
            libc::pthread_setaffinity_np(logger.as_pthread_t(), size, &others);
        }
    }
}

impl Backend for SimBackend {
    fn name(&self) -> &'static str {
        "sim"
    }
    fn start(&mut self, _timeout_ns: u64) -> Result<()> {
        if let Some(h) = &self.logger {
            keep_off_loop_cpu(h);
        }
        Ok(())
    }
    fn period_ns(&self) -> u64 {
        self.plant.period_ns()
    }
    fn n_joints(&self) -> usize {
        self.plant.n_joints()
    }
    fn ticks(&self) -> Option<u64> {
        Some(self.ticks)
    }

    fn begin_tick(&mut self) -> Result<[StateV2; 2]> {
        let started = *self.started.get_or_insert_with(Instant::now);
        if let Some(f) = self.pace {
            uam_plant::pace::hold_until(started, self.plant.time_s() / f);
        }
        Ok(self.plant.begin_tick())
    }

    fn end_tick(&mut self, cmds: [Option<&CommandV1>; 2]) -> Result<TickOutcome> {
        let k = self.plant.tick;
        let (rec, stepped) = self.plant.end_tick(cmds);
        self.metrics.update(&rec);
        match stepped {
            Ok(()) => {
                if k.is_multiple_of(self.log_every) {
                    if let Some(b) = self.batches.as_mut() {
                        self.rows_sent += 1;
                        if let Err(e) = b.push_record(&rec) {
                            return Err(self.batch_error(e));
                        }
                    } else {
                        self.log_row(Row::from_record(&rec))?;
                    }
                }
                if let Some(t) = self.started {
                    self.wall_s = t.elapsed().as_secs_f64();
                }
                Ok(TickOutcome::Continue)
            }
            Err(_) => {
                self.diverged = Some(self.plant.time_s());
                Ok(TickOutcome::Ended)
            }
        }
    }

    fn stats(&mut self) -> &mut [PortStats; 2] {
        &mut self.plant.stats
    }

    fn rows_dropped(&self) -> u64 {
        self.rows_dropped
    }

    fn finish(&mut self, out: &Path, _failed: Option<&str>) -> Result<()> {
        if let Some(Err(e)) = self.batches.as_mut().map(BatchSender::flush) {
            return Err(self.batch_error(e));
        }
        self.rows = None;
        self.batches = None;
        let logged = match self.logger.take() {
            Some(h) => h
                .join()
                .map_err(|_| anyhow!("trajectory logger panicked"))?
                .map_err(anyhow::Error::msg)?,
            None => 0,
        };
        // Rows the logger wrote vs. rows handed to it: a gap means rows were lost.
        self.rows_dropped += self.rows_sent.saturating_sub(logged);
        let mut summary = self.metrics.summary(
            &self.plant.facts(),
            self.spec.law.name(),
            self.beta,
            self.mode.name(),
            self.diverged,
            self.wall_s,
        );
        if summary.periods == 0 {
            summary.realtime_factor = 0.0;
        }
        ipc::write_json(&out.join("summary.json"), &summary).map_err(anyhow::Error::msg)?;
        let human = out.join("summary.txt");
        std::fs::write(&human, summary.human() + "\n")
            .with_context(|| format!("{}", human.display()))?;
        if let Some(t) = self.diverged {
            uam_node::errln!("uam-plant: the integration diverged at t = {t:.3} s");
        }
        Ok(())
    }
}
