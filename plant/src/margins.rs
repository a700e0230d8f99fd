//! The delay margin of the closed loop: the smallest actuation delay added to the run's own at
//! which the loop linearised at hover ([`closed_loop_modes`], whose state holds the delay
//! line) is no longer asymptotically stable, found by doubling then bisection, and confirmed
//! by simulating Study I just below and just above it; and the gain margin of each loop, the
//! factors its gains can be scaled by, up and down, before the linearised loop goes unstable.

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

/// A loop whose gains the gain margin scales together.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub enum GainLoop {
    /// The leader's position PD (`pos_kp`, `pos_kd`, `pos_ki`).
    LeaderPosition,
    /// The leader's attitude loop (`tilt_kp`, `tilt_kd`, `yaw_kp`, `yaw_kd`, `yaw_ki`).
    LeaderAttitude,
    /// The follower's admittance (`beta`).
    FollowerAdmittance,
    /// The follower's Lee controller (`lee_kx`, `lee_kv`, `lee_kr`, `lee_kw`).
    FollowerLee,
    /// Both arms' computed torque and joint impedance (`arm_kp`, `arm_kd`,
    /// `arm_joint_stiffness`, `arm_joint_damping`).
    ArmJoints,
}

impl GainLoop {
    pub const ALL: [GainLoop; 5] = [
        GainLoop::LeaderPosition,
        GainLoop::LeaderAttitude,
        GainLoop::FollowerAdmittance,
        GainLoop::FollowerLee,
        GainLoop::ArmJoints,
    ];

    pub fn name(self) -> &'static str {
        match self {
            GainLoop::LeaderPosition => "leader position",
            GainLoop::LeaderAttitude => "leader attitude",
            GainLoop::FollowerAdmittance => "follower admittance",
            GainLoop::FollowerLee => "follower Lee",
            GainLoop::ArmJoints => "arm joints",
        }
    }

    /// `p` with this loop's gains times `k` (what a gain margin's factor means).
    pub fn scaled(self, p: &Params, k: f64) -> Params {
        let mut q = p.clone();
        let c = &mut q.control;
        let all = |v: &mut [f64]| v.iter_mut().for_each(|x| *x *= k);
        match self {
            GainLoop::LeaderPosition => {
                all(&mut c.pos_kp);
                all(&mut c.pos_kd);
                all(&mut c.pos_ki);
            }
            GainLoop::LeaderAttitude => {
                for g in [
                    &mut c.tilt_kp,
                    &mut c.tilt_kd,
                    &mut c.yaw_kp,
                    &mut c.yaw_kd,
                    &mut c.yaw_ki,
                ] {
                    *g *= k;
                }
            }
            GainLoop::FollowerAdmittance => c.beta *= k,
            GainLoop::FollowerLee => {
                all(&mut c.lee_kx);
                all(&mut c.lee_kv);
                all(&mut c.lee_kr);
                all(&mut c.lee_kw);
            }
            GainLoop::ArmJoints => {
                all(&mut c.arm_kp);
                all(&mut c.arm_kd);
                all(&mut c.arm_joint_stiffness);
                all(&mut c.arm_joint_damping);
            }
        }
        q
    }
}

/// Largest factor searched either way.
pub const MAX_GAIN_FACTOR: f64 = 16.0;

/// How far one loop's gains can be scaled before the linearised loop goes unstable.
#[derive(Debug, Clone, Serialize)]
pub struct GainMargin {
    pub gains: GainLoop,
    /// The largest factor above 1 that is still stable (`None`: stable up to
    /// [`MAX_GAIN_FACTOR`]), and the smallest below 1 (`None`: stable down to its inverse).
    pub up: Option<f64>,
    pub down: Option<f64>,
}

/// The stable edge between `stable` and `unstable` factors (geometric bisection, 1 %).
fn edge(
    p: &Params,
    law: LeaderLaw,
    g: GainLoop,
    mut stable: f64,
    mut unstable: f64,
) -> Result<f64, ClosedLoopError> {
    while (unstable / stable).ln().abs() > 0.01 {
        let mid = (stable * unstable).sqrt();
        if closed_loop_modes(&g.scaled(p, mid), law)?.stable {
            stable = mid;
        } else {
            unstable = mid;
        }
    }
    Ok(stable)
}

/// One direction: doubling (or halving) from 1 until unstable, then the edge.
fn one_way(
    p: &Params,
    law: LeaderLaw,
    g: GainLoop,
    step: f64,
) -> Result<Option<f64>, ClosedLoopError> {
    let mut k = 1.0;
    loop {
        let next = k * step;
        if !(1.0 / MAX_GAIN_FACTOR..=MAX_GAIN_FACTOR).contains(&next) {
            return Ok(None);
        }
        if !closed_loop_modes(&g.scaled(p, next), law)?.stable {
            return Ok(Some(edge(p, law, g, k, next)?));
        }
        k = next;
    }
}

/// The gain margin of loop `g` of `p` under `law` (the loop must be stable as given).
pub fn gain_margin(p: &Params, law: LeaderLaw, g: GainLoop) -> Result<GainMargin, ClosedLoopError> {
    Ok(GainMargin {
        gains: g,
        up: one_way(p, law, g, 2.0)?,
        down: one_way(p, law, g, 0.5)?,
    })
}

/// The gain margins of every loop.
pub fn gain_margins(p: &Params, law: LeaderLaw) -> Result<Vec<GainMargin>, ClosedLoopError> {
    GainLoop::ALL
        .iter()
        .map(|&g| gain_margin(p, law, g))
        .collect()
}
