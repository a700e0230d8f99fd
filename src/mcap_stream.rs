//! `run.mcap` written while the run goes: the trajectory logger hands each row it wrote
//! ([`RowTap`]) through a bounded queue to a thread of its own that logs it, so the log is
//! whole when the run ends instead of being converted from trajectory.csv afterwards. The
//! bytes are those of [`crate::mcap_log::write_mcap`] for the same start time: the CSV holds
//! each number's shortest round-trip text, so reading it back gives the same rows.

use std::path::{Path, PathBuf};
use std::sync::mpsc::{sync_channel, Receiver, SyncSender};
use std::thread::JoinHandle;
use std::time::Duration;

use anyhow::{anyhow, Result};

use crate::figures::read_summary;
use crate::mcap_log::McapLog;
use uam_model::params::Params;
use uam_plant::row_tap::RowTap;
use uam_plant::trajectory::{columns_for, Layout, Row, RowBatch};

/// Batches the queue holds: the logger waits only if the log falls 512 rows behind.
const QUEUE: usize = 16;

/// What the writing thread receives (a batch by value, as the trajectory logger's queue
/// has it: no allocation per batch).
#[allow(clippy::large_enum_variant)]
enum Msg {
    Rows(RowBatch),
    /// The rows stopped on an error: remove the file, then say so.
    Abort(SyncSender<()>),
}

/// The logger's side: batches rows, sends each full batch.
struct Tap {
    tx: SyncSender<Msg>,
    batch: RowBatch,
}

impl RowTap for Tap {
    fn row(&mut self, row: &Row) {
        if self.batch.push(*row) {
            // A log that stopped on an error drops the rest; its result says why.
            let _ = self.tx.send(Msg::Rows(self.batch));
            self.batch.len = 0;
        }
    }

    fn end(self: Box<Self>, whole: bool) {
        if whole {
            if self.batch.len > 0 {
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
        let (tx, rx) = sync_channel::<Msg>(QUEUE);
        let (path, p) = (partial(dir), p.clone());
        let thread = std::thread::Builder::new().name("uam-mcap".into());
        let thread = thread
            .spawn(move || {
                let log = McapLog::create(&path, &p, &names, "the run's rows", start_unix_ns)?;
                drain(log, rx, &path)
            })
            .expect("the OS starts a thread");
        let tap = Box::new(Tap {
            tx,
            batch: RowBatch::EMPTY,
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
                for row in &batch.rows[..batch.len] {
                    log.push(&row.values[..row.len]);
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
