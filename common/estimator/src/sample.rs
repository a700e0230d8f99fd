//! What the estimator is given: IMU samples at the control rate and motion-capture poses that
//! carry the time they were measured, and why a sample is refused.

use nalgebra::{UnitQuaternion, Vector3};

/// One IMU sample, body frame: the mean rate and specific force over the period that ends at
/// `t_ns` (what a delta-angle/delta-velocity IMU gives).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ImuSample {
    /// End of the period the sample covers, ns (the controller's clock).
    pub t_ns: u64,
    /// rad/s.
    pub gyro: Vector3<f64>,
    /// Specific force, m/s² (at rest and level: +9.81 along body z).
    pub accel: Vector3<f64>,
}

/// One motion-capture pose, measured at `t_ns` and handed over later.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MocapSample {
    /// When the pose was measured, ns (the same clock as the IMU's).
    pub t_ns: u64,
    /// World frame, m.
    pub position: Vector3<f64>,
    /// Body to world.
    pub attitude: UnitQuaternion<f64>,
}

/// Why a sample was not used. The state is left as it was.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum Rejected {
    #[error("a value is NaN or infinite, or the quaternion is not unit")]
    NotFinite,
    #[error("not newer than the sample before it")]
    OutOfOrder,
    #[error("older than the fusion horizon")]
    TooOld,
    #[error("more than one period ahead of the latest IMU sample")]
    Future,
    #[error("no IMU sample yet")]
    NoImu,
    #[error("innovation covariance not positive definite")]
    Singular,
    #[error("innovation beyond the gate")]
    Gated,
}

impl ImuSample {
    pub(crate) fn is_finite(&self) -> bool {
        self.gyro
            .iter()
            .chain(self.accel.iter())
            .all(|v| v.is_finite())
    }
}

impl MocapSample {
    /// Finite, and unit to within what a float pose stream rounds to.
    pub(crate) fn is_valid(&self) -> bool {
        let q = self.attitude.quaternion();
        let finite = self
            .position
            .iter()
            .chain(q.coords.iter())
            .all(|v| v.is_finite());
        finite && (q.norm() - 1.0).abs() < 1e-6
    }
}
