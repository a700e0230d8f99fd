//! One period of IMU propagation: the nominal state by strapdown integration, the error
//! covariance by the linearised error dynamics (error-state, attitude error in the body frame,
//! as in Solà's "Quaternion kinematics for the error-state Kalman filter").

use nalgebra::{Matrix3, UnitQuaternion, Vector3};

use crate::model::Model;
use crate::sample::ImuSample;
use crate::state::{Cov, Nominal, BA, BG, P, TH, V};

/// World gravity, z up.
pub const GRAVITY: Vector3<f64> = Vector3::new(0.0, 0.0, -9.81);

pub(crate) fn skew(v: &Vector3<f64>) -> Matrix3<f64> {
    Matrix3::new(0.0, -v.z, v.y, v.z, 0.0, -v.x, -v.y, v.x, 0.0)
}

/// The state and covariance one period after `(x, p)`, driven by `imu` (held over the period).
pub fn propagate(m: &Model, x: &Nominal, p: &Cov, imu: &ImuSample) -> (Nominal, Cov) {
    let dt = m.dt;
    let w = imu.gyro - x.gyro_bias;
    let f_b = imu.accel - x.accel_bias;
    let dq = UnitQuaternion::from_scaled_axis(w * dt);
    // The specific force rotated at mid-period: second order in the rotation over the step.
    let r_mid =
        (x.attitude * UnitQuaternion::from_scaled_axis(w * (0.5 * dt))).to_rotation_matrix();
    let a = r_mid * f_b + GRAVITY;
    let next = Nominal {
        position: x.position + x.velocity * dt + a * (0.5 * dt * dt),
        velocity: x.velocity + a * dt,
        attitude: x.attitude * dq,
        gyro_bias: x.gyro_bias,
        accel_bias: x.accel_bias,
    };
    let r = r_mid.matrix();
    let mut f = Cov::identity();
    f.fixed_view_mut::<3, 3>(P, V)
        .copy_from(&(Matrix3::identity() * dt));
    f.fixed_view_mut::<3, 3>(V, TH)
        .copy_from(&(-r * skew(&f_b) * dt));
    f.fixed_view_mut::<3, 3>(V, BA).copy_from(&(-r * dt));
    f.fixed_view_mut::<3, 3>(TH, TH)
        .copy_from(&dq.to_rotation_matrix().matrix().transpose());
    f.fixed_view_mut::<3, 3>(TH, BG)
        .copy_from(&(-Matrix3::identity() * dt));
    let mut pn = f * p * f.transpose();
    for i in 0..pn.nrows() {
        pn[(i, i)] += m.q[i];
    }
    // Rounding makes F P Fᵀ drift from symmetric; the update's Cholesky needs it symmetric.
    let pn = (pn + pn.transpose()) * 0.5;
    (next, pn)
}
