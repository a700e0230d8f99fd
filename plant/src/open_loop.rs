//! `uam sim --open-loop`: the pair integrated under a table of inputs instead of the
//! controllers, through the same period ([`Stepper`]) and the same rotor limits as any command.

use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::Path;

use crate::plant::Plant;
use crate::step_choice::StepChoice;
use crate::stepper::{Commands, Stepper};
use crate::trajectory::{write_header, Layout, Row};
use uam_model::mixer::Mixer;
use uam_model::params::Params;
use uam_msg::{CommandV1, StateV2, MAX_JOINTS};

/// Open-loop inputs for both UAMs, held from one row's time to the next.
#[derive(Debug, Clone)]
pub struct InputTable {
    pub times: Vec<f64>,
    /// Per row, per UAM: `[U1..U4]` and joint torques.
    pub u: Vec<[[f64; 4]; 2]>,
    pub tau: Vec<[[f64; MAX_JOINTS]; 2]>,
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
    let mixer = Mixer::new(p.uav.thrust_coeff, p.uav.drag_coeff, f64::INFINITY);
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
        let mut tau = [[0.0; MAX_JOINTS]; 2];
        for (i, pre) in ["l_", "f_"].iter().enumerate() {
            (u[i], tau[i]) = uam_inputs(pre, n, &mixer, origin, &col, &num)?;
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

/// One UAM's inputs in one row: `U1..U4` (or the rotor speeds, through the mixer) and the
/// joint torques; `col` finds a column, `num` reads this row's cell of it.
fn uam_inputs(
    pre: &str,
    n: usize,
    mixer: &Mixer,
    origin: &str,
    col: &dyn Fn(&str) -> Option<usize>,
    num: &dyn Fn(usize) -> Result<f64, String>,
) -> Result<([f64; 4], [f64; MAX_JOINTS]), String> {
    let mut u = [0.0; 4];
    if col(&format!("{pre}U1")).is_some() {
        for (k, v) in u.iter_mut().enumerate() {
            let c = col(&format!("{pre}U{}", k + 1))
                .ok_or(format!("{origin}: {pre}U1 present but not {pre}U{}", k + 1))?;
            *v = num(c)?;
        }
    } else if col(&format!("{pre}rotor1")).is_some() {
        let mut w2 = [0.0; 4];
        for (k, w) in w2.iter_mut().enumerate() {
            let c = col(&format!("{pre}rotor{}", k + 1))
                .ok_or(format!("{origin}: missing {pre}rotor{}", k + 1))?;
            let s = num(c)?;
            *w = s * s;
        }
        u = mixer.inputs(w2);
    } else {
        return Err(format!(
            "{origin}: neither {pre}U1..U4 nor {pre}rotor1..4 columns"
        ));
    }
    let mut tau = [0.0; MAX_JOINTS];
    for (k, t) in tau.iter_mut().enumerate().take(n) {
        let c = col(&format!("{pre}tau{}", k + 1))
            .ok_or(format!("{origin}: missing {pre}tau{}", k + 1))?;
        *t = num(c)?;
    }
    Ok((u, tau))
}

/// The table's inputs as commands: each period the row in force at the plant's time, under a
/// counter of its own (the screening wants increasing `seq`) and with the last references.
struct TableInputs {
    table: InputTable,
    row: usize,
    seq: u64,
}

impl Commands for TableInputs {
    fn commands(&mut self, plant: &Plant, _: &[StateV2; 2]) -> [CommandV1; 2] {
        let (times, t) = (&self.table.times, plant.time_s());
        while self.row + 1 < times.len() && times[self.row + 1] <= t + 1e-12 {
            self.row += 1;
        }
        self.seq += 1;
        let mut cmds = [CommandV1::ZERO; 2];
        for (i, c) in cmds.iter_mut().enumerate() {
            c.seq = self.seq;
            c.role = i as u32;
            c.n_joints = plant.n_joints() as u32;
            c.u = self.table.u[self.row][i];
            c.tau = self.table.tau[self.row][i];
            c.ref_position = plant.last_command[i].ref_position;
        }
        cmds
    }
}

/// Integrates the pair at `step` under the inputs of the CSV file `inputs` for `duration_s`
/// and writes `out/trajectory.csv`.
pub fn run(
    p: &Params,
    step: StepChoice,
    inputs: &Path,
    duration_s: f64,
    out: &Path,
) -> Result<(), Box<dyn std::error::Error + Send + Sync>> {
    let text = std::fs::read_to_string(inputs).map_err(|e| format!("{}: {e}", inputs.display()))?;
    let table = read_inputs(p, &text, &inputs.display().to_string())?;
    let source = TableInputs {
        table,
        row: 0,
        seq: 0,
    };
    let mut stepper = Stepper::new(Plant::new(p, step), source);
    std::fs::create_dir_all(out)?;
    let path = out.join("trajectory.csv");
    let mut w = BufWriter::new(File::create(&path)?);
    write_header(&mut w, p.n_joints(), Layout::of(p))?;
    for _ in 0..stepper.plant.ticks_for(duration_s) {
        let (rec, stepped) = stepper.tick();
        stepped.map_err(|e| e.to_string())?;
        Row::from_record(&rec).write_csv(&mut w)?;
    }
    w.flush()?;
    Ok(())
}
