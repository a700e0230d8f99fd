//! The trajectory schema, owned here: the columns of `trajectory.csv` (one row per control
//! period; docs/ARCHITECTURE.md lists them), the row written from a [`TickRecord`], and the
//! reader the figures, the MCAP log and the replay use.

use std::collections::HashMap;
use std::fs::File;
use std::io::BufWriter;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::mpsc::Receiver;
use std::thread::JoinHandle;

use anyhow::{anyhow, bail, Result};
use uam_msg::MAX_JOINTS;

use crate::float_text;
use crate::record::TickRecord;
use crate::reserve::{is_disk_full, truncate_to_last_line, Reserve};
use crate::row_tap::RowTap;

/// Most columns a row can have (n = MAX_JOINTS).
pub const MAX_COLUMNS: usize = 1 + 2 * (37 + 4 + 3 + 2 * MAX_JOINTS) + 6;

/// The trajectory's column groups: a reader finds its columns by these names, never by
/// position or by a copy of the strings.
pub mod col {
    /// Time, s.
    pub const T: &str = "t";
    /// The leader's and the follower's column prefixes, in that order.
    pub const SIDES: [&str; 2] = ["l_", "f_"];
    /// Per side: base position (m), attitude (roll, pitch, yaw; rad), velocity (m/s), body
    /// angular velocity (rad/s).
    pub const POSITION: [&str; 3] = ["x", "y", "z"];
    pub const RPY: [&str; 3] = ["roll", "pitch", "yaw"];
    pub const VELOCITY: [&str; 3] = ["vx", "vy", "vz"];
    pub const OMEGA: [&str; 3] = ["wx", "wy", "wz"];
    /// Per side: joint `k` (1-based) angle and rate are `q{k}` and `qd{k}`.
    pub const JOINT: &str = "q";
    pub const JOINT_RATE: &str = "qd";
    /// Per side: position reference and yaw reference.
    pub const POSITION_REF: [&str; 3] = ["xr", "yr", "zr"];
    pub const YAW_REF: &str = "yawr";
    /// Per side: the gripper's measured force (N) and torque (N m).
    pub const FORCE: [&str; 3] = ["fx", "fy", "fz"];
    pub const TORQUE: [&str; 3] = ["tx", "ty", "tz"];
    /// Per side: rotor thrusts (N), saturated flag, failsafe flag.
    pub const ROTORS: [&str; 4] = ["rotor1", "rotor2", "rotor3", "rotor4"];
    pub const SATURATED: &str = "sat";
    /// Per side, lagging actuators only: rotor speeds `w1..w4`, rad/s ([`rotor_speed`]).
    pub const ROTOR_SPEED: &str = "w";
    pub const FAILSAFE: &str = "failsafe";
    /// Per side, when the controllers fly on an estimate: its error against the truth,
    /// position (m), velocity (m/s) and attitude (rad), each a norm.
    pub const ESTIMATE_ERROR: [&str; 3] = ["est_pos", "est_vel", "est_att"];
    /// The object: beam centre (m), internal force (N), vertical force sum and its expected value.
    pub const BEAM: [&str; 3] = ["beam_x", "beam_y", "beam_z"];
    pub const INTERNAL_FORCE: &str = "internal_force";
    pub const FORCE_SUM_Z: &str = "force_sum_z";
    pub const FORCE_SUM_EXPECTED_Z: &str = "force_sum_expected_z";

    /// Column `name` of side prefix `p`.
    pub fn side(p: &str, name: &str) -> String {
        format!("{p}{name}")
    }

    /// Joint `k`'s angle (`q{k}`) or rate (`qd{k}`) column of side prefix `p`.
    pub fn joint(p: &str, group: &str, k: usize) -> String {
        format!("{p}{group}{k}")
    }

    /// Rotor `k`'s (1-based) speed column of side prefix `p`, rad/s (lagging actuators only).
    pub fn rotor_speed(p: &str, k: usize) -> String {
        format!("{p}{ROTOR_SPEED}{k}")
    }
}

/// The optional column groups of a run's rows: each is there only when the run has it, so an
/// ideal run's file keeps the paper's layout.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Layout {
    /// The rotors lag their commands: their speeds `Pw1..Pw4` follow `Protor1..Protor4`
    /// (with ideal actuators they are the command).
    pub rotor_states: bool,
    /// The controllers fly on an estimate: its error ([`col::ESTIMATE_ERROR`]).
    pub estimate: bool,
}

impl Layout {
    /// The layout of a run of `p` (what its plant records).
    pub fn of(p: &uam_model::params::Params) -> Layout {
        Layout {
            rotor_states: !p.actuators.is_ideal(),
            estimate: p.raw_samples(),
        }
    }
}

/// Column names for an arm of `n` joints with ideal actuators and sensors.
pub fn columns(n: usize) -> Vec<String> {
    columns_for(n, Layout::default())
}

/// Column names for an arm of `n` joints, in row order.
pub fn columns_for(n: usize, layout: Layout) -> Vec<String> {
    let mut c = vec![col::T.to_string()];
    for p in col::SIDES {
        let named = [col::POSITION, col::RPY, col::VELOCITY, col::OMEGA].concat();
        c.extend(named.iter().map(|s| col::side(p, s)));
        c.extend((1..=n).map(|k| col::joint(p, col::JOINT, k)));
        c.extend((1..=n).map(|k| col::joint(p, col::JOINT_RATE, k)));
        let named = [
            &col::POSITION_REF[..],
            &[col::YAW_REF],
            &col::FORCE,
            &col::TORQUE,
            &col::ROTORS,
        ]
        .concat();
        c.extend(named.iter().map(|s| col::side(p, s)));
        if layout.rotor_states {
            c.extend((1..=4).map(|k| col::rotor_speed(p, k)));
        }
        if layout.estimate {
            c.extend(col::ESTIMATE_ERROR.iter().map(|s| col::side(p, s)));
        }
        c.extend(
            [col::SATURATED, col::FAILSAFE]
                .iter()
                .map(|s| col::side(p, s)),
        );
    }
    c.extend(col::BEAM.iter().map(|s| s.to_string()));
    for s in [
        col::INTERNAL_FORCE,
        col::FORCE_SUM_Z,
        col::FORCE_SUM_EXPECTED_Z,
    ] {
        c.push(s.to_string());
    }
    c
}

/// One trajectory row, fixed size (no allocation per tick).
#[derive(Debug, Clone, Copy)]
pub struct Row {
    pub len: usize,
    pub values: [f64; MAX_COLUMNS],
}

impl Row {
    /// The row of one tick.
    pub fn from_record(rec: &TickRecord) -> Row {
        let mut r = Row {
            len: 0,
            values: [0.0; MAX_COLUMNS],
        };
        r.fill(rec);
        r
    }

    /// Overwrites this row with the row of `rec`, in place (a batch's next slot: no
    /// temporary row is built and copied).
    pub fn fill(&mut self, rec: &TickRecord) {
        let n = rec.n_joints;
        let r = self;
        r.len = 0;
        let mut push = |v: f64| {
            r.values[r.len] = v;
            r.len += 1;
        };
        push(rec.t);
        for i in 0..2 {
            let s = &rec.states[i];
            for v in s.position {
                push(v);
            }
            let (roll, pitch, yaw) = rec.attitude[i];
            for v in [roll, pitch, yaw] {
                push(v);
            }
            for v in s.velocity.iter().chain(&s.omega) {
                push(*v);
            }
            for k in 0..n {
                push(s.q[k]);
            }
            for k in 0..n {
                push(s.qd[k]);
            }
            let c = &rec.commands[i];
            for v in c.ref_position {
                push(v);
            }
            push(c.ref_yaw);
            for v in s.wrench {
                push(v);
            }
            for v in rec.rotor_speed[i] {
                push(v);
            }
            if let Some(w) = rec.rotor_state {
                for v in w[i] {
                    push(v);
                }
            }
            if let Some(e) = rec.estimate_error {
                for v in e[i] {
                    push(v);
                }
            }
            push(if rec.saturated[i] { 1.0 } else { 0.0 });
            push(if rec.failsafe[i] { 1.0 } else { 0.0 });
        }
        let b = rec.beam_position;
        for v in [
            b[0],
            b[1],
            b[2],
            rec.internal_force,
            rec.force_sum_z,
            rec.force_sum_expected_z,
        ] {
            push(v);
        }
    }

    pub fn as_slice(&self) -> &[f64] {
        &self.values[..self.len]
    }

    /// Writes the row as one CSV line (shortest round-trip formatting: deterministic; the
    /// bytes of `{}`, written by [`float_text`](crate::float_text)).
    pub fn write_csv(&self, w: &mut impl Write) -> std::io::Result<()> {
        let mut buf = [0u8; float_text::MAX_LEN];
        for (k, v) in self.as_slice().iter().enumerate() {
            if k > 0 {
                w.write_all(b",")?;
            }
            w.write_all(float_text::format_f64(*v, &mut buf))?;
        }
        w.write_all(b"\n")
    }
}

/// Rows handed to the logger at once: one wake-up of the logger per this many periods.
pub const BATCH_ROWS: usize = 32;

/// A batch of consecutive rows (a fixed array: sending it copies, never allocates).
#[derive(Clone, Copy)]
pub struct RowBatch {
    pub len: usize,
    pub rows: [Row; BATCH_ROWS],
}

impl RowBatch {
    pub const EMPTY: RowBatch = RowBatch {
        len: 0,
        rows: [Row {
            len: 0,
            values: [0.0; MAX_COLUMNS],
        }; BATCH_ROWS],
    };
    /// Appends a row; true when the batch is full.
    pub fn push(&mut self, row: Row) -> bool {
        self.rows[self.len] = row;
        self.len += 1;
        self.len == BATCH_ROWS
    }

    /// Appends the row of `rec`, written in place; true when the batch is full.
    pub fn push_record(&mut self, rec: &TickRecord) -> bool {
        self.rows[self.len].fill(rec);
        self.len += 1;
        self.len == BATCH_ROWS
    }
}

/// What the logger thread receives: one row (a realtime `uam-plant`, which never waits for
/// the logger) or a pooled batch of rows ([`crate::batch_pool`]: the in-process pipeline and a
/// lockstep plant, which save a wake-up per row).
pub trait LoggedRows: Send + 'static {
    fn rows(&self) -> &[Row];
}

impl LoggedRows for Row {
    fn rows(&self) -> &[Row] {
        std::slice::from_ref(self)
    }
}

/// The logger thread: formats and writes the rows it receives, so the simulation thread
/// never formats a number or touches the file, and hands each written row to `tap` if given.
/// Returns the rows written. When the disk fills, the file keeps its complete rows and the
/// space held back ([`Reserve`]) is given to the files written after the loop; the error says
/// so.
pub fn spawn_logger<T: LoggedRows>(
    path: PathBuf,
    n_joints: usize,
    layout: Layout,
    rx: Receiver<T>,
    mut tap: Option<Box<dyn RowTap>>,
) -> JoinHandle<Result<u64, String>> {
    // Named: a profile or `top -H` tells the logger from the loop.
    let thread = std::thread::Builder::new().name("uam-csv".into());
    let spawned = thread.spawn(move || {
        let mut reserve = Reserve::claim(path.parent().unwrap_or(Path::new(".")));
        let mut rows = 0u64;
        let written = (|| -> std::io::Result<()> {
            let mut w = BufWriter::new(File::create(&path)?);
            let end = (|| {
                write_header(&mut w, n_joints, layout)?;
                for msg in &rx {
                    for row in msg.rows() {
                        row.write_csv(&mut w)?;
                        if let Some(t) = tap.as_mut() {
                            t.row(row);
                        }
                        rows += 1;
                    }
                }
                w.flush()
            })();
            // On an error the unwritten rest is dropped here, while the reserve still holds.
            drop(w);
            end
        })();
        // A log fed from these rows ends first: on an error it gives back its space before
        // the reserve is released for the files written after the loop.
        if let Some(t) = tap.take() {
            t.end(written.is_ok());
        }
        let result = match written {
            Ok(()) => Ok(rows),
            Err(e) if is_disk_full(&e) => {
                let kept = truncate_to_last_line(&path)
                    .map(|b| format!("it keeps its complete rows ({b} bytes)"))
                    .unwrap_or_else(|t| format!("cutting its last partial row failed: {t}"));
                Err(format!(
                    "{}: the output disk is full ({e}); {kept}; shorten the run or write fewer \
                     rows (--log-every N)",
                    path.display()
                ))
            }
            Err(e) => Err(format!("{}: {e}", path.display())),
        };
        reserve.release();
        result
    });
    spawned.expect("the OS starts a thread")
}

pub fn write_header(w: &mut impl Write, n: usize, layout: Layout) -> std::io::Result<()> {
    writeln!(w, "{}", columns_for(n, layout).join(","))
}

/// One run's `trajectory.csv`, held column by column.
#[derive(Debug, Clone)]
pub struct Trajectory {
    source: PathBuf,
    index: HashMap<String, usize>,
    columns: Vec<Vec<f64>>,
}

impl Trajectory {
    /// Reads a trajectory CSV: a header line, then one row of numbers per control period.
    pub fn read(path: &Path) -> Result<Self> {
        let mut rdr = csv::ReaderBuilder::new()
            .has_headers(true)
            .trim(csv::Trim::All)
            .from_path(path)
            .map_err(|e| anyhow!("cannot read {}: {e}", path.display()))?;
        let names: Vec<String> = rdr
            .headers()
            .map_err(|e| anyhow!("cannot read the header of {}: {e}", path.display()))?
            .iter()
            .map(str::to_string)
            .collect();
        let mut index = HashMap::new();
        for (i, n) in names.iter().enumerate() {
            if index.insert(n.clone(), i).is_some() {
                bail!("{}: column `{n}` appears twice", path.display());
            }
        }
        let mut columns = vec![Vec::new(); names.len()];
        for (row, rec) in rdr.records().enumerate() {
            // Line numbers count the header as line 1.
            let line = row + 2;
            let rec = rec.map_err(|e| anyhow!("{} line {line}: {e}", path.display()))?;
            for (i, field) in rec.iter().enumerate() {
                let v: f64 = field.parse().map_err(|_| {
                    anyhow!(
                        "{} line {line}, column `{}`: `{field}` is not a number",
                        path.display(),
                        names[i]
                    )
                })?;
                columns[i].push(v);
            }
        }
        let t = Self {
            source: path.to_path_buf(),
            index,
            columns,
        };
        t.col("t")?;
        Ok(t)
    }

    /// Number of rows (control periods).
    pub fn len(&self) -> usize {
        self.columns.first().map_or(0, Vec::len)
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    pub fn has(&self, name: &str) -> bool {
        self.index.contains_key(name)
    }

    /// A column by header name; a missing column is a one-line error naming the file.
    pub fn col(&self, name: &str) -> Result<&[f64]> {
        self.index
            .get(name)
            .map(|&i| self.columns[i].as_slice())
            .ok_or_else(|| anyhow!("{}: no column `{name}`", self.source.display()))
    }

    /// Number of arm joints for a prefix (`l_`, `f_`): counts `Pq1`, `Pq2`, ... in the header.
    pub fn joints(&self, prefix: &str) -> usize {
        (1..)
            .take_while(|i| self.has(&format!("{prefix}q{i}")))
            .count()
    }

    pub fn source(&self) -> &Path {
        &self.source
    }
}
