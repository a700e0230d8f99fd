//! The in-process pipeline of `uam sim`: plant, leader and follower stepped in lockstep in one
//! process. The three-process run executes the same calls in the same order, so its
//! trajectory is bit-identical.

use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::Path;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::mpsc::sync_channel;
use std::time::Instant;

use nalgebra::Vector3;

use crate::plant::{Plant, PlantError};
use crate::record::{Metrics, RunSummary, TickRecord};
use crate::trajectory::{spawn_logger, write_header, Row, RowBatch, BATCH_ROWS};
use uam_control::scenario::{Scenario, ScenarioKind};
use uam_control::{make_pair, RunSpec};
use uam_model::integrate::IntegrateError;
use uam_model::params::Params;
use uam_msg::{CommandV1, Role};
use uam_tick::{screen, Responder};

#[derive(Debug, thiserror::Error)]
pub enum SimError {
    #[error(transparent)]
    Plant(#[from] PlantError),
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

/// Runs a scenario in one process; writes `trajectory.csv` and `summary.json` into `out` if
/// given. A diverged run still returns its summary (with `diverged` set).
pub fn run(p: &Params, spec: &RunSpec, out: Option<&Path>) -> Result<RunSummary, SimError> {
    run_with(p, spec, out, &RunOptions::default())
}

/// How [`run_with`] runs besides the defaults of [`run`].
#[derive(Debug, Default, Clone, Copy)]
pub struct RunOptions<'a> {
    /// Hold each tick back until `sim time / pace` of wall time has passed (1.0: real time,
    /// so a live view can be watched); `None` runs as fast as it can.
    pub pace: Option<f64>,
    /// Store the number of ticks done here after each tick (a progress display reads it
    /// from another thread).
    pub done: Option<&'a AtomicU64>,
}

/// [`run`] with [`RunOptions`].
pub fn run_with(
    p: &Params,
    spec: &RunSpec,
    out: Option<&Path>,
    opts: &RunOptions,
) -> Result<RunSummary, SimError> {
    let start = Instant::now();
    let scenario = spec.scenario(p);
    let mut plant = Plant::new(p)?;
    let (mut leader, mut follower) = make_pair(p, scenario, spec.law);
    let mut metrics = Metrics::new(&plant, scenario);
    // The rows go to a logger thread through a preallocated bounded queue: the loop copies a
    // row of numbers, the logger formats it (the bytes are those of an inline writer).
    let csv = match out {
        Some(dir) => {
            std::fs::create_dir_all(dir).map_err(io(dir))?;
            let path = dir.join("trajectory.csv");
            let (tx, rx) = sync_channel::<RowBatch>(LOG_QUEUE);
            let logger = spawn_logger(path.clone(), p.n_joints(), rx);
            Some((tx, logger, path))
        }
        None => None,
    };
    let mut diverged = None;
    let mut accepted = [None; 2];
    let mut resp = Role::ALL.map(|r| Responder::new(r, p));
    let mut batch = RowBatch::EMPTY;
    for k in 0..plant.ticks_for(scenario.duration_s) {
        if let Some(f) = opts.pace {
            crate::pace::hold_until(start, plant.time_s() / f);
        }
        if let Some(d) = opts.done {
            d.store(k, Ordering::Relaxed);
        }
        let [sl, sf] = plant.begin_tick();
        // The processes' harness answers the same way (no stamps in one process).
        let cmds = [
            resp[0].answer(&mut leader, &sl, 0),
            resp[1].answer(&mut follower, &sf, 0),
        ];
        let (rec, stepped) = screened_tick(&mut plant, &cmds, &mut accepted);
        metrics.update(&rec);
        if stepped.is_err() {
            diverged = Some(plant.time_s());
            break;
        }
        if let Some((tx, _, _)) = csv.as_ref() {
            if batch.push_record(&rec) {
                // Sent by copy (a batch is plain data); the slots are then reused.
                let full = tx.send(batch);
                batch.len = 0;
                if full.is_err() {
                    // The logger stopped on an I/O error: its result says which.
                    break;
                }
            }
        }
    }
    let wall = start.elapsed().as_secs_f64();
    let summary = metrics.summary(
        &plant,
        spec.law.name(),
        p.control.beta,
        "in-process",
        diverged,
        wall,
    );
    if let Some((tx, logger, _)) = csv {
        if batch.len > 0 {
            // An error here shows in the logger's result below.
            let _ = tx.send(batch);
        }
        drop(tx);
        let logged = match logger.join() {
            Ok(r) => r,
            Err(_) => panic!("trajectory logger panicked"),
        };
        // The summary of the rows that were run is written also when the logger failed (a
        // full disk: it gave back the space it held for this).
        let dir = out.expect("csv implies out");
        let sp = dir.join("summary.json");
        std::fs::write(
            &sp,
            serde_json::to_string_pretty(&summary).expect("summary serialises"),
        )
        .map_err(io(&sp))?;
        // The logger's message names the file.
        logged.map_err(SimError::Logger)?;
    }
    Ok(summary)
}

/// Open-loop inputs for both UAMs, held from one row's time to the next.
#[derive(Debug, Clone)]
pub struct InputTable {
    pub times: Vec<f64>,
    /// Per row, per UAM: `[U1..U4]` and joint torques.
    pub u: Vec<[[f64; 4]; 2]>,
    pub tau: Vec<[[f64; uam_msg::MAX_JOINTS]; 2]>,
}

/// Reads an open-loop input CSV. Header names the columns: `t`, then for P in `l_`, `f_`
/// either `P{U1..U4}` or `P{rotor1..rotor4}` (rad/s), and `P{tau1..taun}`.
pub fn read_inputs(p: &Params, text: &str, origin: &str) -> Result<InputTable, String> {
    let mut lines = text.lines().filter(|l| !l.trim().is_empty());
    let header: Vec<&str> = lines
        .next()
        .ok_or(format!("{origin}: empty file"))?
        .split(',')
        .map(str::trim)
        .collect();
    let col = |name: &str| header.iter().position(|h| *h == name);
    let t_col = col("t").ok_or(format!("{origin}: no `t` column"))?;
    let mixer = uam_model::mixer::Mixer::new(p.uav.thrust_coeff, p.uav.drag_coeff, f64::INFINITY);
    let n = p.n_joints();
    let mut table = InputTable {
        times: vec![],
        u: vec![],
        tau: vec![],
    };
    for (row_no, line) in lines.enumerate() {
        let cells: Vec<&str> = line.split(',').map(str::trim).collect();
        let num = |c: usize| -> Result<f64, String> {
            let s = cells.get(c).ok_or(format!(
                "{origin}: row {}: missing column {}",
                row_no + 2,
                header[c]
            ))?;
            let v: f64 = s
                .parse()
                .map_err(|_| format!("{origin}: row {}: `{s}` is not a number", row_no + 2))?;
            if v.is_finite() {
                Ok(v)
            } else {
                Err(format!("{origin}: row {}: non-finite value", row_no + 2))
            }
        };
        let mut u = [[0.0; 4]; 2];
        let mut tau = [[0.0; uam_msg::MAX_JOINTS]; 2];
        for (i, pre) in ["l_", "f_"].iter().enumerate() {
            if let Some(c0) = col(&format!("{pre}U1")) {
                for k in 0..4 {
                    let c = col(&format!("{pre}U{}", k + 1))
                        .ok_or(format!("{origin}: {pre}U1 present but not {pre}U{}", k + 1))?;
                    u[i][k] = num(c)?;
                }
                let _ = c0;
            } else if col(&format!("{pre}rotor1")).is_some() {
                let mut w2 = [0.0; 4];
                for (k, w) in w2.iter_mut().enumerate() {
                    let c = col(&format!("{pre}rotor{}", k + 1))
                        .ok_or(format!("{origin}: missing {pre}rotor{}", k + 1))?;
                    let s = num(c)?;
                    *w = s * s;
                }
                u[i] = mixer.inputs(w2);
            } else {
                return Err(format!(
                    "{origin}: neither {pre}U1..U4 nor {pre}rotor1..4 columns"
                ));
            }
            for k in 0..n {
                let c = col(&format!("{pre}tau{}", k + 1))
                    .ok_or(format!("{origin}: missing {pre}tau{}", k + 1))?;
                tau[i][k] = num(c)?;
            }
        }
        let t = num(t_col)?;
        if let Some(last) = table.times.last() {
            if t <= *last {
                return Err(format!(
                    "{origin}: row {}: time {t} not increasing",
                    row_no + 2
                ));
            }
        }
        table.times.push(t);
        table.u.push(u);
        table.tau.push(tau);
    }
    if table.times.is_empty() {
        return Err(format!("{origin}: no input rows"));
    }
    Ok(table)
}

/// `uam sim --open-loop`: integrates the pair under the table's inputs (through the rotor
/// limits, like any command) and writes the trajectory as CSV.
pub fn open_loop(
    p: &Params,
    inputs: &Path,
    duration_s: f64,
    out: &Path,
) -> Result<(), Box<dyn std::error::Error + Send + Sync>> {
    let text = std::fs::read_to_string(inputs).map_err(|e| format!("{}: {e}", inputs.display()))?;
    let table = read_inputs(p, &text, &inputs.display().to_string())?;
    let mut plant = Plant::new(p)?;
    let scenario = Scenario::new(
        ScenarioKind::Hover,
        Vector3::from(p.init.leader_position),
        0.0,
    );
    let mut metrics = Metrics::new(&plant, scenario);
    std::fs::create_dir_all(out)?;
    let path = out.join("trajectory.csv");
    let mut w = BufWriter::new(File::create(&path)?);
    write_header(&mut w, p.n_joints())?;
    let n = p.n_joints();
    let mut row_idx = 0;
    let mut accepted = [None; 2];
    for k in 0..plant.ticks_for(duration_s) {
        let t = plant.time_s();
        while row_idx + 1 < table.times.len() && table.times[row_idx + 1] <= t + 1e-12 {
            row_idx += 1;
        }
        plant.begin_tick();
        let mut cmds = [uam_msg::CommandV1::ZERO; 2];
        for (i, c) in cmds.iter_mut().enumerate() {
            c.seq = k + 1;
            c.role = i as u32;
            c.n_joints = n as u32;
            c.u = table.u[row_idx][i];
            c.tau = table.tau[row_idx][i];
            c.ref_position = plant.last_command[i].ref_position;
        }
        let (rec, stepped) = screened_tick(&mut plant, &cmds, &mut accepted);
        metrics.update(&rec);
        stepped.map_err(|e| e.to_string())?;
        Row::from_record(&rec).write_csv(&mut w)?;
    }
    w.flush()?;
    Ok(())
}

/// The second half of a tick as the plant-side loop does it: each command screened once
/// (against the newest accepted one of its role; a rejected one is counted and applied as
/// missing), then `end_tick`.
pub fn screened_tick(
    plant: &mut Plant,
    cmds: &[CommandV1; 2],
    accepted: &mut [Option<u64>; 2],
) -> (TickRecord, Result<(), IntegrateError>) {
    let n = plant.n_joints();
    let [ok_l, ok_f] = [0, 1].map(|i| {
        screen(
            &cmds[i],
            Role::ALL[i],
            n,
            &mut accepted[i],
            &mut plant.stats[i],
        )
        .copied()
    });
    plant.end_tick([ok_l.as_ref(), ok_f.as_ref()])
}
