//! One period of IMU propagation: the nominal state by strapdown integration, the error
//! covariance by the linearised error dynamics (error-state, attitude error in the body frame,
//! as in Solà's "Quaternion kinematics for the error-state Kalman filter").

use nalgebra::{Matrix3, Rotation3, UnitQuaternion, Vector3};

use crate::model::Model;
use crate::sample::ImuSample;
use crate::state::{Cov, Nominal, BA, BG, P, TH, V};

/// World gravity, z up.
pub const GRAVITY: Vector3<f64> = Vector3::new(0.0, 0.0, -9.81);

pub(crate) fn skew(v: &Vector3<f64>) -> Matrix3<f64> {
    Matrix3::new(0.0, -v.z, v.y, v.z, 0.0, -v.x, -v.y, v.x, 0.0)
}

/// The error-state transition over one period: δx' = F δx (first order in the step).
fn transition(
    r_mid: &Rotation3<f64>,
    f_b: &Vector3<f64>,
    dq: &UnitQuaternion<f64>,
    dt: f64,
) -> Cov {
    let r = r_mid.matrix();
    let mut f = Cov::identity();
    f.fixed_view_mut::<3, 3>(P, V)
        .copy_from(&(Matrix3::identity() * dt));
    f.fixed_view_mut::<3, 3>(V, TH)
        .copy_from(&(-r * skew(f_b) * dt));
    f.fixed_view_mut::<3, 3>(V, BA).copy_from(&(-r * dt));
    f.fixed_view_mut::<3, 3>(TH, TH)
        .copy_from(&dq.to_rotation_matrix().matrix().transpose());
    f.fixed_view_mut::<3, 3>(TH, BG)
        .copy_from(&(-Matrix3::identity() * dt));
    f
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
    let f = transition(&r_mid, &f_b, &dq, dt);
    let mut pn = f * p * f.transpose();
    for i in 0..pn.nrows() {
        pn[(i, i)] += m.q[i];
    }
    // Rounding makes F P Fᵀ drift from symmetric; the update's Cholesky needs it symmetric.
    let pn = (pn + pn.transpose()) * 0.5;
    (next, pn)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::EstimatorConfig;
    use crate::state::{ErrVec, N_ERR};

    /// x ⊕ δx, as the update injects an error.
    fn plus(x: &Nominal, dx: &ErrVec) -> Nominal {
        Nominal {
            position: x.position + dx.fixed_rows::<3>(P),
            velocity: x.velocity + dx.fixed_rows::<3>(V),
            attitude: x.attitude
                * UnitQuaternion::from_scaled_axis(dx.fixed_rows::<3>(TH).into_owned()),
            gyro_bias: x.gyro_bias + dx.fixed_rows::<3>(BG),
            accel_bias: x.accel_bias + dx.fixed_rows::<3>(BA),
        }
    }

    /// b ⊖ a.
    fn minus(b: &Nominal, a: &Nominal) -> ErrVec {
        let mut d = ErrVec::zeros();
        d.fixed_rows_mut::<3>(P)
            .copy_from(&(b.position - a.position));
        d.fixed_rows_mut::<3>(V)
            .copy_from(&(b.velocity - a.velocity));
        d.fixed_rows_mut::<3>(TH)
            .copy_from(&(a.attitude.inverse() * b.attitude).scaled_axis());
        d.fixed_rows_mut::<3>(BG)
            .copy_from(&(b.gyro_bias - a.gyro_bias));
        d.fixed_rows_mut::<3>(BA)
            .copy_from(&(b.accel_bias - a.accel_bias));
        d
    }

    /// F agrees with a central difference of the nominal propagation, to the second-order
    /// terms it leaves out (a few 1e-6 at dt = 1 ms).
    #[test]
    fn the_transition_is_the_jacobian_of_the_propagation() {
        let m = Model::new(&EstimatorConfig::default());
        let x = Nominal {
            position: Vector3::new(0.1, -0.2, 1.0),
            velocity: Vector3::new(0.5, 0.3, -0.2),
            attitude: UnitQuaternion::from_euler_angles(0.2, -0.1, 0.7),
            gyro_bias: Vector3::new(0.01, -0.02, 0.015),
            accel_bias: Vector3::new(0.1, -0.1, 0.2),
        };
        let imu = ImuSample {
            t_ns: 1,
            gyro: Vector3::new(0.8, -0.5, 1.2),
            accel: Vector3::new(1.5, -0.7, 10.3),
        };
        let p = Cov::zeros();
        let (next, _) = propagate(&m, &x, &p, &imu);
        let w = imu.gyro - x.gyro_bias;
        let r_mid =
            (x.attitude * UnitQuaternion::from_scaled_axis(w * (0.5 * m.dt))).to_rotation_matrix();
        let dq = UnitQuaternion::from_scaled_axis(w * m.dt);
        let f = transition(&r_mid, &(imu.accel - x.accel_bias), &dq, m.dt);
        let eps = 1e-6;
        let mut worst = 0.0f64;
        for j in 0..N_ERR {
            let mut dx = ErrVec::zeros();
            dx[j] = eps;
            let up = propagate(&m, &plus(&x, &dx), &p, &imu).0;
            let down = propagate(&m, &plus(&x, &-dx), &p, &imu).0;
            let column = (minus(&up, &next) - minus(&down, &next)) / (2.0 * eps);
            worst = worst.max((column - f.column(j)).amax());
        }
        assert!(
            worst < 2e-5,
            "F differs from the propagation's Jacobian by {worst}"
        );
    }
}
