//! What the filter derives once from its config: the step, the discrete noise covariances and
//! the time limits in nanoseconds. Immutable after construction.

use nalgebra::SVector;

use crate::config::EstimatorConfig;
use crate::state::{ErrVec, BA, BG, P, TH, V};

#[derive(Debug, Clone, PartialEq)]
pub struct Model {
    pub dt: f64,
    /// Discrete process noise per period (diagonal): a white density σ (per √Hz) integrates
    /// to a variance σ² dt over one period.
    pub q: ErrVec,
    /// Measurement noise: position (m²) then attitude (rad²).
    pub r: SVector<f64, 6>,
    /// Covariance the first fused pose starts the filter with.
    pub p0: ErrVec,
    pub max_latency_ns: u64,
    pub timeout_ns: u64,
    /// Largest normalised innovation squared fused (0: every pose).
    pub gate: f64,
    /// How far a pose may be stamped after the latest IMU sample (one period: the clocks'
    /// sampling grids differ).
    pub lead_ns: u64,
}

fn set3(v: &mut ErrVec, at: usize, x: f64) {
    v.fixed_rows_mut::<3>(at).fill(x);
}

fn ns(s: f64) -> u64 {
    (s * 1e9).round() as u64
}

impl Model {
    /// `cfg` must have passed `validate()`.
    pub fn new(cfg: &EstimatorConfig) -> Self {
        let dt = cfg.period_s;
        let mut q = ErrVec::zeros();
        set3(&mut q, V, cfg.accel_noise.powi(2) * dt);
        set3(&mut q, TH, cfg.gyro_noise.powi(2) * dt);
        set3(&mut q, BG, cfg.gyro_bias_walk.powi(2) * dt);
        set3(&mut q, BA, cfg.accel_bias_walk.powi(2) * dt);
        let pos_var = cfg.mocap_position_sigma.powi(2);
        let att_var = cfg.mocap_attitude_sigma_deg.to_radians().powi(2);
        let mut r = SVector::<f64, 6>::zeros();
        r.fixed_rows_mut::<3>(0).fill(pos_var);
        r.fixed_rows_mut::<3>(3).fill(att_var);
        let mut p0 = ErrVec::zeros();
        set3(&mut p0, P, pos_var);
        set3(&mut p0, V, cfg.init_velocity_sigma.powi(2));
        set3(&mut p0, TH, att_var);
        set3(&mut p0, BG, cfg.init_gyro_bias_sigma.powi(2));
        set3(&mut p0, BA, cfg.init_accel_bias_sigma.powi(2));
        Model {
            dt,
            q,
            r,
            p0,
            max_latency_ns: ns(cfg.max_latency_s),
            timeout_ns: ns(cfg.mocap_timeout_s),
            gate: cfg.innovation_gate,
            lead_ns: ns(dt),
        }
    }
}
