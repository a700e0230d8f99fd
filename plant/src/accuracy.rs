//! The accuracy of the physics step (docs/MODEL.md, "Integration and the step guard"): a
//! closed-loop run at one step and the same run at a finer step, each recorded as a [`Trace`],
//! compared on every UAV and beam position every period, and on the rotor speeds where they
//! are states (`[actuators]`): a rotor's gap counts as its share of `uav.max_rotor_speed`
//! in metres, so the 1e-6 m contract asks 1 ppm of the speed range (8.4e-4 rad/s) of them.

use uam_control::RunSpec;
use uam_model::pair::{BeamView, UamView};
use uam_model::params::{ObjectModel, Params};

use crate::plant::Plant;
use crate::record::is_lost;
use crate::step_choice::StepChoice;
use crate::stepper::{Controllers, Stepper};

/// Result of [`step_gap`].
#[derive(Debug, Clone, Copy, serde::Serialize)]
pub struct StepGap {
    /// The step of the run, s.
    pub dt_s: f64,
    /// The reference's step, `dt_s / fine`, s.
    pub reference_dt_s: f64,
    /// Largest distance between the two runs' UAV positions (and, rigid, beam centres), m.
    pub max_gap_m: f64,
    pub periods: u64,
}

/// Every UAV position (and, rigid, the beam centre) of one closed-loop run, period by period.
#[derive(Debug, Clone, Default)]
pub struct Trace {
    /// The step the run took, s, and the periods it was to run.
    pub dt_s: f64,
    pub periods: u64,
    pub positions: Vec<[f64; 9]>,
    /// Both UAMs' rotor speeds as a share of the speed limit, when the rotors are states.
    pub rotors: Vec<[f64; 8]>,
    /// Whether the run diverged (the trace then stops there).
    pub diverged: bool,
}

/// Runs `spec` closed loop at `step` and records its [`Trace`]: it stops where the
/// integration diverged or a UAV is lost (as a run counts it).
pub fn trace(p: &Params, step: StepChoice, spec: &RunSpec) -> Trace {
    let scenario = spec.scenario(p);
    let mut stepper = Stepper::new(Plant::new(p, step), Controllers::new(p, scenario, spec.law));
    let periods = stepper.plant.ticks_for(scenario.duration_s);
    let rigid = p.object.model == ObjectModel::Rigid;
    let mut t = Trace {
        dt_s: step.dt_s,
        periods,
        positions: Vec::with_capacity(periods as usize),
        rotors: Vec::new(),
        diverged: false,
    };
    let max_speed = p.uav.max_rotor_speed;
    for _ in 0..periods {
        let (rec, stepped) = stepper.tick();
        let lost = (0..2).any(|i| {
            let (tilt, e) = rec.tilt_and_error(i);
            is_lost(tilt, e)
        });
        if stepped.is_err() || lost {
            t.diverged = true;
            break;
        }
        let x = &stepper.plant.x;
        let (a, b) = (UamView::position(x, 0), UamView::position(x, 1));
        let c = if rigid {
            BeamView::position(x)
        } else {
            nalgebra::Vector3::zeros()
        };
        t.positions
            .push([a.x, a.y, a.z, b.x, b.y, b.z, c.x, c.y, c.z]);
        if let Some(r) = &stepper.plant.rotors {
            let mut w = [0.0; 8];
            for (k, v) in r.speed.concat().iter().enumerate() {
                w[k] = v / max_speed;
            }
            t.rotors.push(w);
        }
    }
    t
}

/// The largest distance between two traces' UAV (and beam) positions, or of a rotor's
/// speed as a share of the limit if larger; infinite if either diverged.
pub fn trace_gap(a: &Trace, b: &Trace) -> f64 {
    if a.diverged
        || b.diverged
        || a.positions.len() != b.positions.len()
        || a.rotors.len() != b.rotors.len()
    {
        return f64::INFINITY;
    }
    let rotors = a
        .rotors
        .iter()
        .zip(&b.rotors)
        .flat_map(|(u, v)| u.iter().zip(v).map(|(x, y)| (x - y).abs()))
        .fold(0.0, f64::max);
    let d = |u: &[f64], v: &[f64]| {
        u.iter()
            .zip(v)
            .map(|(x, y)| (x - y) * (x - y))
            .sum::<f64>()
            .sqrt()
    };
    a.positions
        .iter()
        .zip(&b.positions)
        .map(|(u, v)| {
            (0..3)
                .map(|i| d(&u[3 * i..3 * i + 3], &v[3 * i..3 * i + 3]))
                .fold(0.0, f64::max)
        })
        .fold(rotors, f64::max)
}

/// Runs `spec` at `step` and at `fine` times finer, and returns the largest position gap
/// over the run. A diverged run gives an infinite gap.
pub fn step_gap(p: &Params, step: StepChoice, spec: &RunSpec, fine: u32) -> StepGap {
    let a = trace(p, step, spec);
    let b = trace(p, step.finer(p, fine), spec);
    StepGap {
        dt_s: a.dt_s,
        reference_dt_s: b.dt_s,
        max_gap_m: trace_gap(&a, &b),
        periods: a.periods,
    }
}

/// The position error of `step` over `spec`, estimated from a run at half the step: RK4's
/// global error scales as dt^4, so the error at dt is 16/15 of the gap between dt and dt/2
/// (Richardson).
pub fn step_error(p: &Params, step: StepChoice, spec: &RunSpec) -> StepGap {
    let g = step_gap(p, step, spec, 2);
    StepGap {
        max_gap_m: g.max_gap_m * 16.0 / 15.0,
        ..g
    }
}
