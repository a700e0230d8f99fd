//! DIR/trajectory.csv as DIR/run.mcap through the Foxglove SDK: the project's typed messages
//! (protobuf) on `/leader/state`, `/follower/state`, `/leader/command`, `/follower/command`,
//! `/object` at the trajectory's rate, and Foxglove's well-known `foxglove.FrameTransforms` on
//! `/tf` and `foxglove.SceneUpdate` on `/scene` at [`SCENE_HZ`] and on `/scene/fixed` once in
//! [`crate::viz::FIXED_EVERY`] of those (the 3D panel); zstd chunks.
//! Log time = the run's wall-clock start + simulation time, epoch ns.

use std::collections::BTreeMap;
use std::io::BufWriter;
use std::path::{Path, PathBuf};
use std::time::{SystemTime, UNIX_EPOCH};

use anyhow::{anyhow, Result};
use serde_json::Value;

use crate::figures::{read_summary, Trajectory};
use crate::viz::{log_time_ns, RowLayout, RunChannels};
use uam_model::params::Params;

pub use crate::viz::CHANNELS;

/// Rate of `/tf` and `/scene` in the file, Hz.
pub const SCENE_HZ: f64 = 100.0;
/// Rate of the typed messages in the file, Hz (trajectory.csv keeps every row).
pub const DATA_HZ: f64 = 200.0;

/// Errors of the SDK and of I/O as one line naming the file.
trait At<T> {
    fn at(self, path: &Path) -> Result<T>;
}

impl<T, E: std::fmt::Display> At<T> for std::result::Result<T, E> {
    fn at(self, path: &Path) -> Result<T> {
        self.map_err(|e| anyhow!("{}: {e}", path.display()))
    }
}

/// Epoch ns of a wall-clock instant (0 before 1970).
pub fn unix_ns(t: SystemTime) -> u64 {
    t.duration_since(UNIX_EPOCH)
        .map(|d| d.as_nanos() as u64)
        .unwrap_or(0)
}

/// The header line of a CSV file, split.
pub(crate) fn header(path: &Path) -> Result<Vec<String>> {
    use std::io::BufRead;
    let f =
        std::fs::File::open(path).map_err(|e| anyhow!("cannot read {}: {e}", path.display()))?;
    let mut line = String::new();
    std::io::BufReader::new(f).read_line(&mut line).at(path)?;
    Ok(line
        .trim()
        .split(',')
        .map(|s| s.trim().to_string())
        .collect())
}

/// Rows between two typed messages and between two scene messages, for rows `dt` apart: a
/// row is logged when its index is a multiple of the stride, and the last row always.
pub fn strides(dt: f64) -> [usize; 2] {
    [stride(dt, DATA_HZ), stride(dt, SCENE_HZ)]
}

/// Rows between two messages at `hz` for rows `dt` apart.
pub fn stride(dt: f64, hz: f64) -> usize {
    if dt.is_finite() && dt > 0.0 {
        ((1.0 / (hz * dt)).round() as usize).max(1)
    } else {
        1
    }
}

/// Converts DIR/trajectory.csv into DIR/run.mcap and returns its path; `p` gives the drawn
/// geometry, `start_unix_ns` the run's wall-clock start. summary.json, if present, goes in as
/// a metadata record named `summary`.
/// The log is written under a temporary name and renamed when whole, so DIR/run.mcap is
/// either a complete, valid MCAP or absent (a full disk or a kill mid-write leaves none).
pub fn write_mcap(dir: &Path, p: &Params, start_unix_ns: u64) -> Result<PathBuf> {
    let path = dir.join("run.mcap");
    let partial = dir.join(".run.mcap.partial");
    let written = write_mcap_to(&partial, dir, p, start_unix_ns)
        .and_then(|()| std::fs::rename(&partial, &path).at(&path));
    if written.is_err() {
        let _ = std::fs::remove_file(&partial);
    }
    written.map(|()| path)
}

fn write_mcap_to(path: &Path, dir: &Path, p: &Params, start_unix_ns: u64) -> Result<()> {
    let csv = dir.join("trajectory.csv");
    let tr = Trajectory::read(&csv)?;
    let names = header(&csv)?;
    let columns = names
        .iter()
        .map(|n| tr.col(n))
        .collect::<Result<Vec<_>>>()?;
    let mut log = McapLog::create(path, p, &names, &csv.display().to_string(), start_unix_ns)?;
    let mut row = vec![0.0; names.len()];
    for i in 0..tr.len() {
        for (v, c) in row.iter_mut().zip(&columns) {
            *v = c[i];
        }
        log.push(&row);
    }
    log.close(read_summary(dir)?)
}

/// An MCAP log being written row by row (from trajectory.csv after a run, or from the rows
/// themselves while it goes): each row is logged when the next one arrives, so the last row
/// is known as the last when the log is closed.
pub struct McapLog {
    path: PathBuf,
    mcap: foxglove::McapWriterHandle<BufWriter<std::fs::File>>,
    ch: RunChannels,
    layout: RowLayout,
    start_unix_ns: u64,
    /// The typed messages' and the scene's strides, from the first two rows' times unless
    /// given ([`McapLog::with_row_interval`]).
    strides: Option<[usize; 2]>,
    /// The row not logged yet, and its index.
    held: Option<(usize, Vec<f64>)>,
    /// Keeps the channels' context alive as long as the writer.
    _ctx: std::sync::Arc<foxglove::Context>,
}

impl McapLog {
    /// A log at `path` for rows with the columns `names` (`origin` names them in errors).
    pub fn create(
        path: &Path,
        p: &Params,
        names: &[String],
        origin: &str,
        start_unix_ns: u64,
    ) -> Result<McapLog> {
        let layout = RowLayout::new(names, origin)?;
        anyhow::ensure!(
            layout.n_joints == p.n_joints(),
            "{origin}: {} joints, the parameters have {}",
            layout.n_joints,
            p.n_joints()
        );
        let file = std::fs::File::create(path).at(path)?;
        let ctx = foxglove::Context::new();
        // zstd's fastest level: the default (3) was the log's largest cost, for 5 % less size.
        let opts = foxglove::McapWriteOptions::new().compression_level(1);
        let mcap = ctx
            .mcap_writer_with_options(opts)
            .create(BufWriter::new(file))
            .at(path)?;
        let ch = RunChannels::new(&ctx, p);
        Ok(McapLog {
            path: path.to_path_buf(),
            mcap,
            ch,
            layout,
            start_unix_ns,
            strides: None,
            held: None,
            _ctx: ctx,
        })
    }

    /// Takes the next row (`row.len() >= ` the header's width).
    pub fn push(&mut self, row: &[f64]) {
        let t = row[self.layout.t_index()];
        let next = match self.held.take() {
            Some((i, mut prev)) => {
                if self.strides.is_none() {
                    self.strides = Some(strides(t - prev[self.layout.t_index()]));
                }
                self.log(i, &prev, false);
                prev.clear();
                prev.extend_from_slice(row);
                (i + 1, prev)
            }
            None => (0, row.to_vec()),
        };
        self.held = Some(next);
    }

    /// Rows `dt` apart from here on: their strides are known before any row (a reader that
    /// hands over only the rows [`McapLog::log`] uses).
    pub fn with_row_interval(mut self, dt: f64) -> McapLog {
        self.strides = Some(strides(dt));
        self
    }

    /// Logs row `i` of the run (`last`: the run's last row, logged whatever its index); rows
    /// whose index is a multiple of neither stride may be left out.
    pub fn log(&mut self, i: usize, row: &[f64], last: bool) {
        let [data_stride, scene_stride] = self.strides.unwrap_or([1, 1]);
        let s = self.layout.sample(row);
        let ns = log_time_ns(self.start_unix_ns, s.t);
        if i.is_multiple_of(data_stride) || last {
            self.ch.log_data(&s, ns);
        }
        if i.is_multiple_of(scene_stride) || last {
            self.ch.log_scene(&s, ns);
        }
    }

    /// Logs the last row, writes `summary` (summary.json's object) as the metadata record
    /// named `summary` and closes the file.
    pub fn close(mut self, summary: Option<Value>) -> Result<()> {
        if let Some((i, row)) = self.held.take() {
            self.log(i, &row, true);
        }
        let path = self.path;
        if let Some(Value::Object(obj)) = summary {
            let metadata: BTreeMap<String, String> = obj
                .into_iter()
                .map(|(k, v)| {
                    (
                        k,
                        if let Value::String(s) = v {
                            s
                        } else {
                            v.to_string()
                        },
                    )
                })
                .collect();
            self.mcap.write_metadata("summary", metadata).at(&path)?;
        }
        // close() flushes through the BufWriter: a full disk is seen here, not lost in a drop.
        self.mcap.close().at(&path)?;
        Ok(())
    }
}

/// Messages per topic in an MCAP file, read back with the mcap crate (used by tests and checks).
pub fn count_messages(path: &Path) -> Result<BTreeMap<String, usize>> {
    let buf = std::fs::read(path).at(path)?;
    let mut counts = BTreeMap::new();
    for m in mcap::MessageStream::new(&buf).at(path)? {
        let m = m.at(path)?;
        *counts.entry(m.channel.topic.clone()).or_insert(0) += 1;
    }
    Ok(counts)
}
