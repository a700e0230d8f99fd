//! `run.mcap` written while the run goes: the trajectory logger hands each row it wrote
//! ([`RowTap`]) to a tap that keeps only the rows the log uses (one in [`McapLog`]'s
//! smaller stride, and the last) and sends them in batches through a bounded queue to a
//! thread of its own that logs them, so the log is whole when the run ends instead of being
//! converted from trajectory.csv afterwards. The bytes are those of
//! [`crate::mcap_log::write_mcap`] for the same start time: the CSV holds each number's
//! shortest round-trip text, so reading it back gives the same rows.

use std::path::{Path, PathBuf};
use std::sync::mpsc::{sync_channel, Receiver, SyncSender};
use std::thread::JoinHandle;
use std::time::Duration;

use anyhow::{anyhow, Result};

use crate::figures::read_summary;
use crate::mcap_log::{strides, McapLog};
use uam_model::params::Params;
use uam_plant::row_tap::RowTap;
use uam_plant::trajectory::{columns_for, Layout, Row, RowBatch, BATCH_ROWS};

/// Batches the queue holds: the logger waits only if the log falls this many batches behind.
const QUEUE: usize = 16;

/// Rows the log uses, with their indices in the run (a fixed array: sending it copies, never
/// allocates).
#[derive(Clone, Copy)]
struct Picked {
    index: [usize; BATCH_ROWS],
    /// The batch ends with the run's last row.
    last: bool,
    rows: RowBatch,
}

/// What the writing thread receives.
#[allow(clippy::large_enum_variant)]
enum Msg {
    Rows(Picked),
    /// The rows stopped on an error: remove the file, then say so.
    Abort(SyncSender<()>),
}

/// The logger's side: keeps the rows the log uses, sends each full batch.
struct Tap {
    tx: SyncSender<Msg>,
    batch: Picked,
    /// Rows between two rows the log uses (the smaller of its strides divides the other).
    every: usize,
    /// Rows seen so far.
    seen: usize,
    /// The newest row: the log's last if no other follows.
    newest: Row,
}

impl Picked {
    /// Appends row `index` of the run; true when the batch is full.
    fn push(&mut self, index: usize, row: &Row) -> bool {
        self.index[self.rows.len] = index;
        self.rows.push(*row)
    }
}

impl Tap {
    fn pick(&mut self, index: usize, row: &Row) {
        if self.batch.push(index, row) {
            // A log that stopped on an error drops the rest; its result says why.
            let _ = self.tx.send(Msg::Rows(self.batch));
            self.batch.rows.len = 0;
        }
    }
}

impl RowTap for Tap {
    fn row(&mut self, row: &Row) {
        // The row before this one is not the last: keep it if the log uses it.
        if self.seen > 0 && (self.seen - 1).is_multiple_of(self.every) {
            let newest = self.newest;
            self.pick(self.seen - 1, &newest);
        }
        self.newest = *row;
        self.seen += 1;
    }

    fn end(mut self: Box<Self>, whole: bool) {
        if whole {
            if self.seen > 0 {
                let newest = self.newest;
                // The batch had room: a full one was sent when it filled.
                self.batch.push(self.seen - 1, &newest);
                self.batch.last = true;
            }
            if self.batch.rows.len > 0 {
                let _ = self.tx.send(Msg::Rows(self.batch));
            }
            return;
        }
        let (ack, acked) = sync_channel(1);
        if self.tx.send(Msg::Abort(ack)).is_ok() {
            // Bounded: a writer stuck on its disk must not hold the run's end forever.
            let _ = acked.recv_timeout(Duration::from_secs(10));
        }
    }
}

/// The writing thread, until [`McapStream::finish`]; dropped unfinished (a run that did not
/// start), it waits for the thread, which ends with its tap, and leaves no file.
pub struct McapStream {
    dir: PathBuf,
    thread: Option<JoinHandle<Result<McapLog>>>,
}

/// Where a log is written until it is whole.
/// Where a log being written lives until it is whole (`run.mcap` then).
pub(crate) fn partial(dir: &Path) -> PathBuf {
    dir.join(".run.mcap.partial")
}

/// A writer's finished log closed with the run's summary as metadata and renamed to
/// `run.mcap`; a failed one leaves no file.
pub(crate) fn seal(dir: &Path, log: Result<McapLog>) -> Result<PathBuf> {
    let path = dir.join("run.mcap");
    let written = log
        .and_then(|log| log.close(read_summary(dir)?))
        .and_then(|()| {
            std::fs::rename(partial(dir), &path).map_err(|e| anyhow!("{}: {e}", path.display()))
        });
    if written.is_err() {
        let _ = std::fs::remove_file(partial(dir));
    }
    written.map(|()| path)
}

impl McapStream {
    /// Starts the log of a run of `p` into `dir` (log times from `start_unix_ns`); the tap goes
    /// to the run's trajectory logger.
    pub fn start(dir: &Path, p: &Params, start_unix_ns: u64) -> (McapStream, Box<dyn RowTap>) {
        let names = columns_for(p.n_joints(), Layout::of(p));
        // One row per control period (`uam sim` logs every period).
        let dt = p.control_period_ns() as f64 * 1e-9;
        let [data, scene] = strides(dt);
        let (tx, rx) = sync_channel::<Msg>(QUEUE);
        let (path, p) = (partial(dir), p.clone());
        let thread = std::thread::Builder::new().name("uam-mcap".into());
        let thread = thread
            .spawn(move || {
                let log = McapLog::create(&path, &p, &names, "the run's rows", start_unix_ns)?;
                drain(log.with_row_interval(dt), rx, &path)
            })
            .expect("the OS starts a thread");
        let tap = Box::new(Tap {
            tx,
            batch: Picked {
                index: [0; BATCH_ROWS],
                last: false,
                rows: RowBatch::EMPTY,
            },
            every: gcd(data, scene),
            seen: 0,
            newest: RowBatch::EMPTY.rows[0],
        });
        let stream = McapStream {
            dir: dir.to_path_buf(),
            thread: Some(thread),
        };
        (stream, tap)
    }

    /// Once the run's rows have ended and summary.json is written: the summary as metadata,
    /// the file closed and renamed to `run.mcap` (a failed log leaves none).
    pub fn finish(mut self) -> Result<PathBuf> {
        let Some(thread) = self.thread.take() else {
            anyhow::bail!("{}: the MCAP writer is gone", self.dir.display());
        };
        let log = thread
            .join()
            .map_err(|_| anyhow!("the MCAP writer panicked"))
            .and_then(|log| log);
        seal(&self.dir, log)
    }
}

impl Drop for McapStream {
    fn drop(&mut self) {
        if let Some(t) = self.thread.take() {
            let _ = t.join();
            let _ = std::fs::remove_file(partial(&self.dir));
        }
    }
}

fn drain(mut log: McapLog, rx: Receiver<Msg>, path: &Path) -> Result<McapLog> {
    for msg in rx {
        match msg {
            Msg::Rows(batch) => {
                let n = batch.rows.len;
                for (k, row) in batch.rows.rows[..n].iter().enumerate() {
                    let last = batch.last && k + 1 == n;
                    log.log(batch.index[k], &row.values[..row.len], last);
                }
            }
            Msg::Abort(ack) => {
                drop(log);
                let _ = std::fs::remove_file(path);
                let _ = ack.send(());
                anyhow::bail!("{}: the trajectory logger stopped", path.display());
            }
        }
    }
    Ok(log)
}

fn gcd(a: usize, b: usize) -> usize {
    if b == 0 {
        a.max(1)
    } else {
        gcd(b, a % b)
    }
}
