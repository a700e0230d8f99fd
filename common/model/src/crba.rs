//! Mass matrix by the composite-rigid-body algorithm.
//!
//! Spatial vectors are world-aligned and taken about the UAV's centre of mass p, ordered
//! (angular; linear). A revolute joint with world axis a through point o has motion subspace
//! `S = [a; a x (p - o)]`; the base maps `[v_E, omega_B]` to `[R omega_B; v_E]`.

use nalgebra::{Matrix3, SMatrix, SVector, Vector3};

use super::{skew, UamData, UamModel};

type M6 = SMatrix<f64, 6, 6>;
type V6 = SVector<f64, 6>;

/// Spatial inertia about p of a body with mass m, centre c (relative to p), inertia `ic` about c.
fn spatial_inertia(m: f64, c: &Vector3<f64>, ic: &Matrix3<f64>) -> M6 {
    let s = skew(c);
    let mut out = M6::zeros();
    out.fixed_view_mut::<3, 3>(0, 0)
        .copy_from(&(ic + s * s.transpose() * m));
    out.fixed_view_mut::<3, 3>(0, 3).copy_from(&(s * m));
    out.fixed_view_mut::<3, 3>(3, 0)
        .copy_from(&(s.transpose() * m));
    out.fixed_view_mut::<3, 3>(3, 3)
        .copy_from(&(Matrix3::identity() * m));
    out
}

/// Fills `data.mass_matrix`: every entry of its top-left (6+n) block that can be non-zero; the
/// others stay as `UamData::new` left them, zero (not cleared per call). Call after kinematics.
pub fn crba(model: &UamModel, data: &mut UamData) {
    let p = data.position;
    let n = model.n;
    // Composite inertias from the tip inwards.
    let mut acc = M6::zeros();
    for k in (0..n).rev() {
        let l = &model.links[k];
        acc += spatial_inertia(l.mass, &(data.link_com[k] - p), &data.link_inertia[k]);
        data.composite[k] = acc;
    }
    let ib_world = data.rotation * model.uav_inertia * data.rotation.transpose();
    let base_composite = acc + spatial_inertia(model.uav_mass, &Vector3::zeros(), &ib_world);

    let mut s = [V6::zeros(); crate::MAX_JOINTS];
    for (k, sk) in s.iter_mut().enumerate().take(n) {
        let a = data.joint_axis[k];
        let lin = a.cross(&(p - data.joint_origin[k]));
        *sk = V6::new(a.x, a.y, a.z, lin.x, lin.y, lin.z);
    }

    // Base columns map (v_E, omega_B) to spatial (R omega_B; v_E), so with the composite
    // inertia [[A, B], [B^T, m I]] the base block is [[m I, B^T R], [R^T B, R^T A R]].
    let r = data.rotation;
    let a = base_composite.fixed_view::<3, 3>(0, 0).into_owned();
    let b = base_composite.fixed_view::<3, 3>(0, 3).into_owned();
    let mass = base_composite[(3, 3)];
    let btr = b.transpose() * r;
    let rar = r.transpose() * a * r;
    let m = &mut data.mass_matrix;
    for i in 0..3 {
        m[(i, i)] = mass;
        for j in 0..3 {
            m[(i, 3 + j)] = btr[(i, j)];
            m[(3 + j, i)] = btr[(i, j)];
            m[(3 + i, 3 + j)] = rar[(i, j)];
        }
    }
    for j in 0..n {
        let fj = data.composite[j] * s[j];
        // Base rows: X_b^T f = [f_lin; R^T f_ang].
        let ang = r.transpose() * Vector3::new(fj[0], fj[1], fj[2]);
        let col = V6::new(fj[3], fj[4], fj[5], ang.x, ang.y, ang.z);
        for r in 0..6 {
            m[(r, 6 + j)] = col[r];
            m[(6 + j, r)] = col[r];
        }
        // M_ij = S_i^T Ic_j S_j for ancestors i <= j.
        for i in 0..=j {
            let v = s[i].dot(&fj);
            m[(6 + i, 6 + j)] = v;
            m[(6 + j, 6 + i)] = v;
        }
    }
}
