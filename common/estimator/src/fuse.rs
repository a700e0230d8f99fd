//! One motion-capture update: the pose measured `tau` seconds after a stored state, fused
//! against that state (position and body-frame attitude error together, 6 rows), the error
//! injected into the nominal state and the covariance reset to the new attitude.

use nalgebra::{Matrix3, SMatrix, SVector, UnitQuaternion, Vector3};

use crate::model::Model;
use crate::predict::skew;
use crate::sample::{MocapSample, Rejected};
use crate::state::{Cov, Nominal, BG, N_ERR, P, TH, V};

type H = SMatrix<f64, 6, N_ERR>;

/// Fuses `z` into `(x, p)`; `rate` is the body rate over the `tau` seconds from the state's
/// time to the pose's. On error `(x, p)` are unchanged.
pub fn fuse(
    m: &Model,
    x: &mut Nominal,
    p: &mut Cov,
    z: &MocapSample,
    tau: f64,
    rate: &Vector3<f64>,
) -> Result<(), Rejected> {
    // The state brought to the pose's time, to first order (tau is under one period).
    let turn = UnitQuaternion::from_scaled_axis(rate * tau);
    let q_hat = x.attitude * turn;
    let mut residual = SVector::<f64, 6>::zeros();
    residual
        .fixed_rows_mut::<3>(0)
        .copy_from(&(z.position - (x.position + x.velocity * tau)));
    residual
        .fixed_rows_mut::<3>(3)
        .copy_from(&(q_hat.inverse() * z.attitude).scaled_axis());
    let mut h = H::zeros();
    h.fixed_view_mut::<3, 3>(0, P)
        .copy_from(&Matrix3::identity());
    h.fixed_view_mut::<3, 3>(0, V)
        .copy_from(&(Matrix3::identity() * tau));
    h.fixed_view_mut::<3, 3>(3, TH)
        .copy_from(&turn.to_rotation_matrix().matrix().transpose());
    h.fixed_view_mut::<3, 3>(3, BG)
        .copy_from(&(-Matrix3::identity() * tau));
    let pht = *p * h.transpose();
    let s = h * pht + SMatrix::<f64, 6, 6>::from_diagonal(&m.r);
    let chol = s.cholesky().ok_or(Rejected::Singular)?;
    // Normalised innovation squared: chi-square with 6 degrees of freedom for a good pose.
    if m.gate > 0.0 && residual.dot(&chol.solve(&residual)) > m.gate {
        return Err(Rejected::Gated);
    }
    // K = P Hᵀ S⁻¹, solved as S Kᵀ = H P (S and P symmetric).
    let k = chol.solve(&pht.transpose()).transpose();
    let dx = k * residual;
    inject(x, &dx);
    let ikh = Cov::identity() - k * h;
    // Joseph form: stays symmetric positive semi-definite under rounding.
    let r = SMatrix::<f64, 6, 6>::from_diagonal(&m.r);
    let mut pn = ikh * *p * ikh.transpose() + k * r * k.transpose();
    reset(&mut pn, &dx.fixed_rows::<3>(TH).into_owned());
    *p = (pn + pn.transpose()) * 0.5;
    Ok(())
}

/// Adds the estimated error to the nominal state.
fn inject(x: &mut Nominal, dx: &SVector<f64, N_ERR>) {
    x.position += dx.fixed_rows::<3>(P);
    x.velocity += dx.fixed_rows::<3>(V);
    x.attitude *= UnitQuaternion::from_scaled_axis(dx.fixed_rows::<3>(TH).into_owned());
    x.gyro_bias += dx.fixed_rows::<3>(BG);
    x.accel_bias += dx.fixed_rows::<3>(crate::state::BA);
}

/// The error is now measured from the corrected attitude: P = G P Gᵀ, G = I - [δθ/2]× on
/// the attitude block (G is the identity elsewhere: only the attitude rows and columns change).
fn reset(p: &mut Cov, dtheta: &Vector3<f64>) {
    let g = Matrix3::identity() - skew(&(dtheta * 0.5));
    let rows = g * p.fixed_rows::<3>(TH);
    p.fixed_rows_mut::<3>(TH).copy_from(&rows);
    let cols = p.fixed_columns::<3>(TH) * g.transpose();
    p.fixed_columns_mut::<3>(TH).copy_from(&cols);
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_blockwise_reset_is_g_p_gt() {
        let a = Cov::from_fn(|i, j| ((i * 7 + j * 3) % 11) as f64 * 0.1 - 0.4);
        let p0 = a * a.transpose() + Cov::identity();
        let dtheta = Vector3::new(0.03, -0.02, 0.05);
        let mut g = Cov::identity();
        g.fixed_view_mut::<3, 3>(TH, TH)
            .copy_from(&(Matrix3::identity() - skew(&(dtheta * 0.5))));
        let want = g * p0 * g.transpose();
        let mut p = p0;
        reset(&mut p, &dtheta);
        assert!((p - want).amax() < 1e-14, "{}", (p - want).amax());
        assert!((p - p0).amax() > 1e-3, "the reset changed nothing");
    }
}
