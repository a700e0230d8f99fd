//! The accuracy of the physics step (docs/MODEL.md, "Integration and the step guard"): a
//! closed-loop run at one step and the same run at a finer step, each recorded as a [`Trace`],
//! compared on every UAV and beam position every period.

use uam_control::{make_pair, RunSpec};
use uam_model::pair::{BeamView, UamView};
use uam_model::params::{ObjectModel, Params, PhysicsDt};
use uam_msg::Role;
use uam_tick::{screen, Responder};

use crate::plant::{Plant, PlantError};
use crate::record::is_lost;

/// Result of [`step_gap`].
#[derive(Debug, Clone, Copy, serde::Serialize)]
pub struct StepGap {
    /// The step the parameters resolve to (`physics_dt = "auto"` resolved), s.
    pub dt_s: f64,
    /// The reference's step, `dt_s / fine`, s.
    pub reference_dt_s: f64,
    /// Largest distance between the two runs' UAV positions (and, rigid, beam centres), m.
    pub max_gap_m: f64,
    pub periods: u64,
}

/// One closed loop: plant, responders, controllers, screening, as `uam sim` runs them.
struct Loop {
    plant: Plant,
    leader: uam_control::Leader,
    follower: uam_control::Follower,
    resp: [Responder; 2],
    accepted: [Option<u64>; 2],
}

impl Loop {
    fn new(p: &Params, spec: &RunSpec) -> Result<Loop, PlantError> {
        let plant = Plant::new(p)?;
        let (leader, follower) = make_pair(p, spec.scenario(p), spec.law);
        Ok(Loop {
            plant,
            leader,
            follower,
            resp: Role::ALL.map(|r| Responder::new(r, p)),
            accepted: [None; 2],
        })
    }

    /// One period; false once the integration diverged or a UAV is lost (as a run counts it).
    fn tick(&mut self) -> bool {
        let n = self.plant.n_joints();
        let [sl, sf] = self.plant.begin_tick();
        let cmds = [
            self.resp[0].answer(&mut self.leader, &sl, 0),
            self.resp[1].answer(&mut self.follower, &sf, 0),
        ];
        let ok = [0, 1].map(|i| {
            screen(
                &cmds[i],
                Role::ALL[i],
                n,
                &mut self.accepted[i],
                &mut self.plant.stats[i],
            )
            .copied()
        });
        let (rec, stepped) = self.plant.end_tick([ok[0].as_ref(), ok[1].as_ref()]);
        let lost = (0..2).any(|i| {
            let (tilt, e) = rec.tilt_and_error(i);
            is_lost(tilt, e)
        });
        stepped.is_ok() && !lost
    }
}

/// Every UAV position (and, rigid, the beam centre) of one closed-loop run, period by period.
#[derive(Debug, Clone, Default)]
pub struct Trace {
    /// The step the run took, s, and the periods it was to run.
    pub dt_s: f64,
    pub periods: u64,
    pub positions: Vec<[f64; 9]>,
    /// Whether the run diverged (the trace then stops there).
    pub diverged: bool,
}

/// Runs `spec` closed loop at the step `p` resolves to and records its [`Trace`].
pub fn trace(p: &Params, spec: &RunSpec) -> Result<Trace, PlantError> {
    let mut l = Loop::new(p, spec)?;
    let periods = l.plant.ticks_for(spec.scenario(p).duration_s);
    let rigid = p.object.model == ObjectModel::Rigid;
    let mut t = Trace {
        dt_s: l.plant.physics_dt(),
        periods,
        positions: Vec::with_capacity(periods as usize),
        diverged: false,
    };
    for _ in 0..periods {
        if !l.tick() {
            t.diverged = true;
            break;
        }
        let x = &l.plant.x;
        let (a, b) = (UamView::position(x, 0), UamView::position(x, 1));
        let c = if rigid {
            BeamView::position(x)
        } else {
            nalgebra::Vector3::zeros()
        };
        t.positions
            .push([a.x, a.y, a.z, b.x, b.y, b.z, c.x, c.y, c.z]);
    }
    Ok(t)
}

/// The largest distance between two traces' UAV (and beam) positions; infinite if either
/// diverged.
pub fn trace_gap(a: &Trace, b: &Trace) -> f64 {
    if a.diverged || b.diverged || a.positions.len() != b.positions.len() {
        return f64::INFINITY;
    }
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
        .fold(0.0, f64::max)
}

/// Runs `spec` at the step `p` resolves to and at `fine` times finer, and returns the largest
/// position gap over the run. A diverged run gives an infinite gap.
pub fn step_gap(p: &Params, spec: &RunSpec, fine: u32) -> Result<StepGap, PlantError> {
    let a = trace(p, spec)?;
    let mut pf = p.clone();
    pf.timing.physics_dt = PhysicsDt::Seconds(a.dt_s / fine.max(1) as f64);
    let b = trace(&pf, spec)?;
    Ok(StepGap {
        dt_s: a.dt_s,
        reference_dt_s: b.dt_s,
        max_gap_m: trace_gap(&a, &b),
        periods: a.periods,
    })
}

/// The position error of the step `p` resolves to over `spec`, estimated from a run at half
/// the step: RK4's global error scales as dt^4, so the error at dt is 16/15 of the gap between
/// dt and dt/2 (Richardson).
pub fn step_error(p: &Params, spec: &RunSpec) -> Result<StepGap, PlantError> {
    let g = step_gap(p, spec, 2)?;
    Ok(StepGap {
        max_gap_m: g.max_gap_m * 16.0 / 15.0,
        ..g
    })
}
