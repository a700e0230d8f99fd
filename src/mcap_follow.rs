//! `run.mcap` of a three-process run written while it goes: the rows are in another process
//! (the plant's logger writes trajectory.csv), so a thread here follows that file and logs
//! each complete line as it lands, instead of converting the file after the run. The bytes
//! are those of [`crate::mcap_log::write_mcap`] for the same start time (the same lines, read
//! the same way).

use std::io::Read;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::Duration;

use anyhow::{anyhow, bail, Result};

use crate::mcap_log::McapLog;
use crate::mcap_stream::{partial, seal};
use uam_model::params::Params;

/// How often the follower looks for new lines: the plant's logger writes in blocks, and a
/// rarer look costs the loops' cores fewer wake-ups.
const POLL: Duration = Duration::from_millis(20);

/// The following thread, until [`McapFollow::finish`]; dropped unfinished, it stops the
/// thread and leaves no file.
pub struct McapFollow {
    dir: PathBuf,
    stop: Arc<AtomicBool>,
    thread: Option<JoinHandle<Result<Option<McapLog>>>>,
}

impl McapFollow {
    /// Follows `dir/trajectory.csv`, which the run is about to create (an old one must be
    /// gone), logging it into `dir` with log times from `start_unix_ns`.
    pub fn start(dir: &Path, p: &Params, start_unix_ns: u64) -> McapFollow {
        let stop = Arc::new(AtomicBool::new(false));
        let (csv, out, p, flag) = (
            dir.join("trajectory.csv"),
            partial(dir),
            p.clone(),
            stop.clone(),
        );
        let thread = std::thread::Builder::new()
            .name("uam-mcap".into())
            .spawn(move || follow(&csv, &out, &p, start_unix_ns, &flag))
            .expect("the OS starts a thread");
        McapFollow {
            dir: dir.to_path_buf(),
            stop,
            thread: Some(thread),
        }
    }

    /// Once the run's processes have exited (the file is whole) and summary.json is written:
    /// the rest of the lines logged, the summary as metadata, the file renamed to `run.mcap`
    /// (a failed log leaves none).
    pub fn finish(mut self) -> Result<PathBuf> {
        self.stop.store(true, Ordering::Release);
        let Some(thread) = self.thread.take() else {
            bail!("{}: the MCAP writer is gone", self.dir.display());
        };
        let log = thread
            .join()
            .map_err(|_| anyhow!("the MCAP writer panicked"))
            .and_then(|log| log)
            .and_then(|log| log.ok_or_else(|| anyhow!("{}: no trajectory", self.dir.display())));
        seal(&self.dir, log)
    }
}

impl Drop for McapFollow {
    fn drop(&mut self) {
        if let Some(t) = self.thread.take() {
            self.stop.store(true, Ordering::Release);
            let _ = t.join();
            let _ = std::fs::remove_file(partial(&self.dir));
        }
    }
}

/// Logs `csv`'s complete lines into a log at `out` until `stop` is set and the file has no
/// more; `None` if the file never appeared.
fn follow(
    csv: &Path,
    out: &Path,
    p: &Params,
    start_unix_ns: u64,
    stop: &AtomicBool,
) -> Result<Option<McapLog>> {
    let mut file = loop {
        match std::fs::File::open(csv) {
            Ok(f) => break f,
            Err(_) if !stop.load(Ordering::Acquire) => std::thread::sleep(POLL),
            Err(_) => return Ok(None),
        }
    };
    let mut lines = Lines {
        csv,
        out,
        p,
        start_unix_ns,
        log: None,
        names: 0,
        line: 0,
        row: Vec::new(),
    };
    let (mut pending, mut chunk) = (Vec::with_capacity(1 << 17), vec![0u8; 1 << 16]);
    loop {
        // Read after the flag: what the file holds once the flag is seen is whole.
        let stopping = stop.load(Ordering::Acquire);
        let n = file
            .read(&mut chunk)
            .map_err(|e| anyhow!("{}: {e}", csv.display()))?;
        pending.extend_from_slice(&chunk[..n]);
        let mut start = 0;
        while let Some(nl) = pending[start..].iter().position(|&b| b == b'\n') {
            lines.take(&pending[start..start + nl])?;
            start += nl + 1;
        }
        pending.drain(..start);
        if n == 0 {
            if stopping {
                return Ok(lines.log);
            }
            std::thread::sleep(POLL);
        }
    }
}

/// The lines seen so far: the header opens the log, each later line is a row of it.
struct Lines<'a> {
    csv: &'a Path,
    out: &'a Path,
    p: &'a Params,
    start_unix_ns: u64,
    log: Option<McapLog>,
    names: usize,
    /// Lines taken, the header included.
    line: usize,
    row: Vec<f64>,
}

impl Lines<'_> {
    fn take(&mut self, line: &[u8]) -> Result<()> {
        self.line += 1;
        let text = std::str::from_utf8(line)
            .map_err(|_| anyhow!("{} line {}: not UTF-8", self.csv.display(), self.line))?;
        let Some(log) = self.log.as_mut() else {
            let names: Vec<String> = text.trim().split(',').map(|s| s.trim().into()).collect();
            self.names = names.len();
            let origin = self.csv.display().to_string();
            self.log = Some(McapLog::create(
                self.out,
                self.p,
                &names,
                &origin,
                self.start_unix_ns,
            )?);
            return Ok(());
        };
        self.row.clear();
        for field in text.split(',') {
            let v = field.trim().parse().map_err(|_| {
                anyhow!(
                    "{} line {}: `{field}` is not a number",
                    self.csv.display(),
                    self.line
                )
            })?;
            self.row.push(v);
        }
        if self.row.len() != self.names {
            bail!(
                "{} line {}: {} fields, the header has {}",
                self.csv.display(),
                self.line,
                self.row.len(),
                self.names
            );
        }
        log.push(&self.row);
        Ok(())
    }
}
