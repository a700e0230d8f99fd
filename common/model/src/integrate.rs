//! Fixed-step RK4 of the pair, with the step guard of docs/MODEL.md.

use super::pair::{normalize, PairData, PairModel, PairState};
use super::VecU;

#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum IntegrateError {
    #[error("timing.physics_dt: {dt} s is above the RK4 stability limit {limit:.3e} s of this model (fastest mode {fastest_hz:.0} Hz); use a smaller step")]
    StepTooLarge {
        dt: f64,
        limit: f64,
        fastest_hz: f64,
    },
    #[error(
        "the state became non-finite or a mass matrix lost positive-definiteness at t = {t:.4} s"
    )]
    Diverged { t: f64 },
}

/// One classical RK4 step of length `dt` with inputs held (zero-order hold over the step).
pub fn rk4_step(
    model: &PairModel,
    data: &mut PairData,
    x: &mut PairState,
    u: &[VecU; 2],
    dt: f64,
) -> Option<()> {
    let k1 = model.derivative(data, x, u)?;
    rk4_finish(model, data, x, u, dt, k1)
}

/// The same step with its first stage already computed (`k1 = f(x, u)`, e.g. completed from
/// the tick's [`PairModel::sense`]): bit-identical to [`rk4_step`].
pub fn rk4_finish(
    model: &PairModel,
    data: &mut PairData,
    x: &mut PairState,
    u: &[VecU; 2],
    dt: f64,
    k1: PairState,
) -> Option<()> {
    let k2 = model.derivative(data, &(*x + k1 * (dt / 2.0)), u)?;
    let k3 = model.derivative(data, &(*x + k2 * (dt / 2.0)), u)?;
    let k4 = model.derivative(data, &(*x + k3 * dt), u)?;
    *x += (k1 + (k2 + k3) * 2.0 + k4) * (dt / 6.0);
    normalize(x);
    if x.iter().all(|v| v.is_finite()) {
        Some(())
    } else {
        None
    }
}

/// One RK4 step whose inputs vary over it, given at the step's start, middle and end (the
/// times RK4 evaluates): `u[0]` for the first stage, `u[1]` for the two middle ones, `u[2]`
/// for the last. With the inputs exact at those times the step keeps RK4's fourth order (the
/// rotors' lag, whose speeds are known in closed form over a step). `k1` is `f(x, u[0])`.
pub fn rk4_finish_varying(
    model: &PairModel,
    data: &mut PairData,
    x: &mut PairState,
    u: [&[VecU; 2]; 3],
    dt: f64,
    k1: PairState,
) -> Option<()> {
    let k2 = model.derivative(data, &(*x + k1 * (dt / 2.0)), u[1])?;
    let k3 = model.derivative(data, &(*x + k2 * (dt / 2.0)), u[1])?;
    let k4 = model.derivative(data, &(*x + k3 * dt), u[2])?;
    *x += (k1 + (k2 + k3) * 2.0 + k4) * (dt / 6.0);
    normalize(x);
    if x.iter().all(|v| v.is_finite()) {
        Some(())
    } else {
        None
    }
}

/// Refuses a physics step above the stability limit found by [`modes`](super::modes).
pub fn check_step(dt: f64, limit: f64, fastest_hz: f64) -> Result<(), IntegrateError> {
    if dt > limit {
        Err(IntegrateError::StepTooLarge {
            dt,
            limit,
            fastest_hz,
        })
    } else {
        Ok(())
    }
}

/// The stability rule of `physics_dt = "auto"`: the largest step `period / k` (k = 1, 2, ...)
/// inside half of the RK4 stability limit, so every open-loop mode keeps a factor 2 of margin.
/// The plant then refines it for accuracy (`uam_plant::step`).
pub fn auto_step(period: f64, limit: f64) -> f64 {
    let mut k = 1.0;
    while period / k > 0.5 * limit && k < 1e6 {
        k += 1.0;
    }
    period / k
}
