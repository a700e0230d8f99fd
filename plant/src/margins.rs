//! The delay margin of the closed loop: the smallest actuation delay added to the run's own at
//! which the loop linearised at hover ([`closed_loop_modes`], whose state holds the delay
//! line) is no longer asymptotically stable, found by doubling then bisection, and confirmed
//! by simulating Study I just below and just above it.

use serde::Serialize;

use crate::closed_loop::{closed_loop_modes, ClosedLoopError, ClosedLoopReport};
use crate::pipeline::{run, SimError};
use crate::step::resolve;
use uam_control::scenario::ScenarioKind;
use uam_control::{LeaderLaw, RunSpec};
use uam_model::params::Params;

/// Longest added delay searched, control periods.
pub const MAX_ADDED_DELAY: u32 = 64;

#[derive(Debug, thiserror::Error)]
pub enum MarginError {
    #[error(transparent)]
    ClosedLoop(#[from] ClosedLoopError),
    #[error("the confirming simulation: {0}")]
    Sim(#[from] SimError),
}

/// One simulated check of a delay.
#[derive(Debug, Clone, Serialize)]
pub struct SimCheck {
    pub added_periods: u32,
    pub diverged_at_s: Option<f64>,
}

#[derive(Debug, Clone, Serialize)]
pub struct DelayMargin {
    /// The largest added delay at which the linearised loop is stable, periods (`None`: the
    /// loop is unstable without any), and the smallest at which it is not (`None`: stable up
    /// to [`MAX_ADDED_DELAY`]).
    pub stable_periods: Option<u32>,
    pub unstable_periods: Option<u32>,
    pub period_s: f64,
    /// The growing mode just above the margin: growth rate (1/s), frequency (Hz), states.
    pub growth_per_s: Option<f64>,
    pub hz: Option<f64>,
    pub states: Vec<(String, f64)>,
    /// Study I simulated at the two delays, as long as the growing mode needs to grow a
    /// millionfold (10-60 s).
    pub simulated_s: f64,
    pub below: Option<SimCheck>,
    pub above: Option<SimCheck>,
}

fn with_added(p: &Params, added: u32) -> Params {
    let mut q = p.clone();
    q.timing.actuation_delay_periods += added;
    q
}

fn report(p: &Params, law: LeaderLaw, added: u32) -> Result<ClosedLoopReport, ClosedLoopError> {
    closed_loop_modes(&with_added(p, added), law)
}

fn simulate(
    p: &Params,
    law: LeaderLaw,
    added: u32,
    duration_s: f64,
) -> Result<SimCheck, MarginError> {
    let q = with_added(p, added);
    let spec = RunSpec {
        scenario: ScenarioKind::Study1,
        law,
        duration_s: Some(duration_s),
        trajectory: None,
    };
    let s = run(&q, resolve(&q).map_err(ClosedLoopError::from)?, &spec, None)?;
    Ok(SimCheck {
        added_periods: added,
        diverged_at_s: s.diverged_at_s,
    })
}

/// The delay margin of `p`'s loop under `law`, confirmed by simulation.
pub fn delay_margin(p: &Params, law: LeaderLaw) -> Result<DelayMargin, MarginError> {
    let mut margin = DelayMargin {
        stable_periods: None,
        unstable_periods: None,
        period_s: p.control_period_s(),
        growth_per_s: None,
        hz: None,
        states: Vec::new(),
        simulated_s: 0.0,
        below: None,
        above: None,
    };
    if !report(p, law, 0)?.stable {
        margin.unstable_periods = Some(0);
        return Ok(margin);
    }
    // Doubling brackets the first unstable delay, bisection finds it.
    let (mut lo, mut hi) = (0u32, 1u32);
    let mut above = loop {
        let r = report(p, law, hi)?;
        if !r.stable {
            break r;
        }
        lo = hi;
        if hi == MAX_ADDED_DELAY {
            margin.stable_periods = Some(hi);
            return Ok(margin);
        }
        hi = (2 * hi).min(MAX_ADDED_DELAY);
    };
    while hi - lo > 1 {
        let mid = (lo + hi) / 2;
        let r = report(p, law, mid)?;
        if r.stable {
            lo = mid;
        } else {
            (hi, above) = (mid, r);
        }
    }
    margin.stable_periods = Some(lo);
    margin.unstable_periods = Some(hi);
    if let Some(m) = above.modes.iter().max_by(|a, b| a.s_re.total_cmp(&b.s_re)) {
        margin.growth_per_s = Some(m.s_re);
        margin.hz = Some(m.hz);
        margin.states = m.states.clone();
        margin.simulated_s = (1e6f64.ln() / m.s_re.max(1e-9)).clamp(10.0, 60.0);
    }
    margin.below = Some(simulate(p, law, lo, margin.simulated_s)?);
    margin.above = Some(simulate(p, law, hi, margin.simulated_s)?);
    Ok(margin)
}
