//! The calibration stage: the physics step of a run, resolved once before the run and passed
//! to the plant as a [`StepChoice`] (`uam sim`, `uam run`, `uam sweep` and `uam study` each
//! call [`resolve`] once). A configured step is checked against the stability limit; `"auto"`
//! is chosen for stability and for accuracy (docs/MODEL.md, "Integration and the step guard").
//!
//! Stability alone (the largest `T/k` inside half of RK4's limit, [`auto_step`]) is not enough:
//! on the `rod` links every period's torque step excites joint modes at -1240 1/s, and at the
//! stable 1 ms step Study I's positions are 2.4e-5 m off the converged run. So the step is
//! the largest `T/k` that is stable *and* whose position error, estimated closed loop over
//! Study I's first two steps, stays under [`CONTRACT_M`] with a margin.
//!
//! The estimate needs closed-loop runs (milliseconds on the default pair, seconds on
//! `rod` + `spring`), so a choice is kept per parameter set, in memory and on disk
//! (`step_cache.rs`). The search is deterministic, so a cached and a recomputed choice are the
//! same number.

use uam_control::scenario::ScenarioKind;
use uam_control::{LeaderLaw, RunSpec};
use uam_model::integrate::auto_step;
use uam_model::modes::{modes, ModeReport};
use uam_model::pair::PairModel;
use uam_model::params::{Params, PhysicsDt, SensorParams};

use crate::accuracy::{trace, trace_gap, Trace};
use crate::plant::PlantError;
use crate::step_cache as cache;
pub use crate::step_choice::{StepChoice, StepSource};

/// The stated accuracy: every UAV position and the beam centre within this of the converged
/// run (in practice: a run at a 4x finer step, whose RK4 error is 1/256 of the step's), every period of Study I, m.
pub const CONTRACT_M: f64 = 1e-6;

/// The calibration window: Study I's first two waypoint steps, where the error builds (on the
/// spring object the second step's can exceed the first's), s.
pub const WINDOW_S: f64 = 7.0;

/// What the later segments may add to the window's error.
pub const MARGIN: f64 = 1.5;

/// The finest step the search goes to, in sub-steps per period.
pub const MAX_SUBSTEPS: u32 = 64;

/// The physics step of `p`: a configured one checked against the stability limit, or
/// `"auto"` resolved by stability and the accuracy search. A choice already made (this process
/// or the disk cache) costs neither the search nor the open-loop modes.
pub fn resolve(p: &Params) -> Result<StepChoice, PlantError> {
    let period = p.control_period_s();
    let modes_of = || modes(&PairModel::new(p));
    match p.timing.physics_dt {
        PhysicsDt::Seconds(dt) => Ok(StepChoice::configured(p, dt, &modes_of())?),
        PhysicsDt::Auto => {
            let ideal = searched_as(p);
            let p = &ideal;
            let key = cache::key(p);
            // One search per key in a process: threads asking for the same parameters at once
            // (`uam study all`'s workers) wait for the first one's answer.
            cache::slot(key)
                .get_or_init(|| {
                    if let Some(c) = cache::recall(key) {
                        return Ok(c);
                    }
                    let c = search(p, period, &modes_of())?;
                    cache::remember(key, &c);
                    Ok(c)
                })
                .clone()
        }
    }
}

/// The parameters the search flies: `p` with ideal sensors. The contract is the model's and
/// the control law's: with sensor noise every period's command steps excite the fast modes and
/// the step error grows (Study I, realistic sensors, 1 ms against 62.5 us with the same noise:
/// 7.0e-5 m), but the noise itself moves the run far more (two noise seeds at 1 ms: 0.34 m
/// apart); searching that run would take the finest step for a difference nobody can see.
fn searched_as(p: &Params) -> Params {
    Params {
        sensors: SensorParams::ideal(),
        ..p.clone()
    }
}

/// The choice for `"auto"` if one is already made (this process, or the disk cache), without
/// searching: what a scheduler can know of a run's cost for free.
pub fn known(p: &Params) -> Option<StepChoice> {
    let key = cache::key(&searched_as(p));
    match cache::made(key) {
        Some(Ok(c)) => Some(c),
        Some(Err(_)) => None,
        None => cache::recall(key),
    }
}

/// The step of a variation of calibrated parameters (a sweep's run): the `nominal` step, or
/// `p`'s own stability step where that is finer (a stiffer grasp). One accuracy search serves
/// the whole sweep, not one per run.
pub fn pinned(nominal: &StepChoice, p: &Params) -> Result<StepChoice, PlantError> {
    let report = modes(&PairModel::new(p));
    let own = auto_step(p.control_period_s(), report.max_rk4_dt);
    Ok(StepChoice::configured(p, nominal.dt_s.min(own), &report)?)
}

/// Sub-steps per period a run of `p` will take as far as is known without searching: a
/// configured step's, a choice already made (this process or the disk cache), else the
/// stability rule's (the search takes 1-3x more on `rod` and on `paper` + `spring`). What a
/// scheduler can know of a run's cost for free.
pub fn substeps_hint(p: &Params) -> u32 {
    if let PhysicsDt::Seconds(dt) = p.timing.physics_dt {
        return p.substeps_for(dt);
    }
    known(p).map_or_else(
        || {
            let limit = modes(&PairModel::new(p)).max_rk4_dt;
            p.substeps_for(auto_step(p.control_period_s(), limit))
        },
        |c| c.substeps,
    )
}

/// The calibration window's run at `k` sub-steps per period.
fn window_trace(p: &Params, report: &ModeReport, k: u32) -> Result<Trace, PlantError> {
    let period = p.control_period_s();
    let mut q = p.clone();
    q.timing.physics_dt = PhysicsDt::Seconds(period / f64::from(k));
    let step = StepChoice::configured(&q, period / f64::from(k), report)?;
    let spec = RunSpec {
        scenario: ScenarioKind::Study1,
        law: LeaderLaw::Model,
        duration_s: Some(WINDOW_S),
        trajectory: None,
    };
    Ok(trace(&q, step, &spec))
}

/// The window's error at `k` sub-steps: Richardson from the run at `2k` (RK4's error goes as
/// dt^4, so the error at dt is 16/15 of the gap to dt/2; infinite when a run diverges), and
/// that finer run, a reference for coarser candidates.
fn richardson(p: &Params, report: &ModeReport, k: u32) -> Result<(f64, Trace), PlantError> {
    let (a, b) = (window_trace(p, report, k)?, window_trace(p, report, 2 * k)?);
    Ok((trace_gap(&a, &b) * 16.0 / 15.0, b))
}

fn passes(e: f64) -> bool {
    e * MARGIN <= CONTRACT_M
}

/// Sub-steps that should bring an error `e` at `k` under the contract if the error goes as
/// `k^-order` (RK4: 4), at least one more than `k`.
fn predicted(k: u32, e: f64, order: f64) -> u32 {
    let want = if e.is_finite() {
        (f64::from(k) * (e * MARGIN / CONTRACT_M).powf(1.0 / order)).ceil() as u32
    } else {
        2 * k
    };
    want.max(k + 1)
}

/// The fewest sub-steps (from the stability rule's `k0` up) whose window error passes: a jump
/// by RK4's order to a passing count, then down by the order the two counts measured, each
/// guess checked, until one sub-step fewer fails.
fn search(p: &Params, period: f64, report: &ModeReport) -> Result<StepChoice, PlantError> {
    let k0 = p.substeps_for(auto_step(period, report.max_rk4_dt)).max(1);
    let choice = |k: u32, e: f64| StepChoice {
        dt_s: period / f64::from(k),
        substeps: k,
        stable_dt_s: period / f64::from(k0),
        rk4_limit_s: report.max_rk4_dt,
        fastest_hz: report.fastest_hz,
        window_error_m: Some(e),
        meets_contract: passes(e),
        source: StepSource::Searched,
    };
    let (e0, _) = richardson(p, report, k0)?;
    if passes(e0) {
        return Ok(choice(k0, e0));
    }
    // Up: the first passing count.
    let (mut lo, mut e_lo) = (k0, e0);
    let mut hi = predicted(k0, e0, 4.0).min(MAX_SUBSTEPS);
    let (mut e_hi, reference) = loop {
        let (e, fine) = richardson(p, report, hi)?;
        if passes(e) {
            break (e, fine);
        }
        // Diverging at the stable step and at twice its sub-steps: the closed loop itself is
        // unstable, and a finer step will not save it (the run reports the divergence).
        if !e.is_finite() && !e0.is_finite() && hi >= 2 * k0 {
            return Ok(choice(k0, e0));
        }
        if hi >= MAX_SUBSTEPS {
            return Ok(choice(hi, e));
        }
        (lo, e_lo) = (hi, e);
        hi = predicted(hi, e, 4.0).min(MAX_SUBSTEPS);
    };
    // Down: between a failing `lo` and a passing `hi`, guess from the order the pair shows
    // (the rod's error falls faster than RK4's 4th order), check, and bisect what is left.
    // Each guess is one run, measured against the passing count's finer run (its own error
    // is about 1/16 of the passing count's, under the contract).
    while hi - lo > 1 {
        let guess = if e_lo.is_finite() && e_hi > 0.0 {
            let order = (e_lo / e_hi).ln() / (f64::from(hi) / f64::from(lo)).ln();
            predicted(lo, e_lo, order.clamp(2.0, 12.0))
        } else {
            lo + (hi - lo) / 2
        };
        // A guess at `hi` itself still needs `hi - 1` checked.
        let mid = guess.clamp(lo + 1, hi - 1);
        let e = trace_gap(&window_trace(p, report, mid)?, &reference);
        if passes(e) {
            (hi, e_hi) = (mid, e);
        } else {
            (lo, e_lo) = (mid, e);
        }
    }
    Ok(choice(hi, e_hi))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_prediction_follows_rk4_order_and_always_moves() {
        // 16x the contract over the margin needs twice the sub-steps (16 = 2^4).
        assert_eq!(predicted(3, 16.0 * CONTRACT_M / MARGIN, 4.0), 6);
        assert_eq!(predicted(3, 1.01 * CONTRACT_M / MARGIN, 4.0), 4);
        assert_eq!(predicted(5, f64::INFINITY, 4.0), 10);
        // A faster measured order asks for fewer sub-steps.
        assert_eq!(predicted(4, 64.0 * CONTRACT_M / MARGIN, 6.0), 8);
    }
}
