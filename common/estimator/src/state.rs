//! The filter's nominal state, its error covariance and what it reports.

use nalgebra::{SMatrix, SVector, UnitQuaternion, Vector3};

/// Error states: δp, δv, δθ (body-frame attitude error), δb_g, δb_a.
pub const N_ERR: usize = 15;
pub type Cov = SMatrix<f64, N_ERR, N_ERR>;
pub type ErrVec = SVector<f64, N_ERR>;

/// Offsets of each block in the error state.
pub(crate) const P: usize = 0;
pub(crate) const V: usize = 3;
pub(crate) const TH: usize = 6;
pub(crate) const BG: usize = 9;
pub(crate) const BA: usize = 12;

/// The nominal (full) state the error state is measured from.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Nominal {
    pub position: Vector3<f64>,
    pub velocity: Vector3<f64>,
    /// Body to world.
    pub attitude: UnitQuaternion<f64>,
    pub gyro_bias: Vector3<f64>,
    pub accel_bias: Vector3<f64>,
}

impl Default for Nominal {
    fn default() -> Self {
        Nominal {
            position: Vector3::zeros(),
            velocity: Vector3::zeros(),
            attitude: UnitQuaternion::identity(),
            gyro_bias: Vector3::zeros(),
            accel_bias: Vector3::zeros(),
        }
    }
}

/// How far the estimate can be trusted.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Health {
    /// No pose fused yet: the state is IMU integration from an arbitrary start.
    Initialising,
    /// A pose was fused within the configured timeout.
    Tracking,
    /// No pose fused for longer than the timeout: dead reckoning, drifting.
    Stale,
}

/// The estimate at the latest IMU sample.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Estimate {
    pub t_ns: u64,
    pub position: Vector3<f64>,
    pub velocity: Vector3<f64>,
    pub attitude: UnitQuaternion<f64>,
    /// Latest gyro sample minus the estimated bias, rad/s.
    pub body_rate: Vector3<f64>,
    pub gyro_bias: Vector3<f64>,
    pub accel_bias: Vector3<f64>,
    /// Variances of the error states (order as [`N_ERR`] says), m², (m/s)², rad², ...
    pub variance: ErrVec,
    pub health: Health,
}

/// Samples refused since construction, by reason, and poses fused.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Counters {
    pub imu_used: u64,
    pub imu_not_finite: u64,
    pub imu_out_of_order: u64,
    pub mocap_fused: u64,
    pub mocap_not_finite: u64,
    pub mocap_out_of_order: u64,
    pub mocap_too_old: u64,
    pub mocap_future: u64,
    pub mocap_no_imu: u64,
    pub mocap_singular: u64,
    pub mocap_gated: u64,
}
