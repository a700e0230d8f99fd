//! The forward dynamics' linear solve, `M x = b`, for one UAM's mass matrix.
//!
//! The base point is the UAV's centre of mass, so the base's linear block of `M` is the
//! whole UAM's mass times the identity (`crba.rs`): `M = [[m I, B], [B^T, C]]`. The solve
//! goes through the Schur complement `S = C - B^T B / m` (the base's rotation and the joints,
//! 3 + n rows) and one `L D L^T` of it: a quarter of the work of factorising the whole 6 + n
//! block, whose first three pivots are only `m`. `L D L^T` rather than `L L^T`: each column's
//! pivot is on the factorisation's critical path, and it then costs one division instead of a
//! square root and a division. Written out on stack arrays of the arm's size (no workspace,
//! no heap): a 2-joint arm's `S` is 5 x 5.

use super::{MatV, VecV, NV};

// The table below covers arms up to 6 joints.
const _: () = assert!(NV <= 12, "extend solve_mass's table to the new MAX_JOINTS");

/// Solves `M x = b` in place for the leading `nv` x `nv` block of a UAM's mass matrix
/// (`nv` = 6 + joints; the entries of `b` past `nv` are left as they are). Returns `None` if
/// the block is not positive-definite (a NaN included).
pub fn solve_mass(m: &MatV, nv: usize, b: &mut VecV) -> Option<()> {
    // The size as a constant: the loops below unroll and lose their bounds checks.
    match nv {
        6 => schur::<3>(m, b),
        7 => schur::<4>(m, b),
        8 => schur::<5>(m, b),
        9 => schur::<6>(m, b),
        10 => schur::<7>(m, b),
        11 => schur::<8>(m, b),
        12 => schur::<9>(m, b),
        _ => None,
    }
}

/// The solve with `K` = nv - 3 rows in the Schur complement.
fn schur<const K: usize>(m: &MatV, b: &mut VecV) -> Option<()> {
    let mass = m[(0, 0)];
    if mass.is_nan() || mass <= 0.0 {
        return None;
    }
    let inv_m = 1.0 / mass;
    let col = |i: usize| [m[(0, 3 + i)], m[(1, 3 + i)], m[(2, 3 + i)]];
    let dot = |a: &[f64; 3], c: &[f64; 3]| a[0] * c[0] + a[1] * c[1] + a[2] * c[2];
    let b1 = [b[0], b[1], b[2]];
    // S's lower triangle and the reduced right-hand side b2 - B^T b1 / m.
    let mut s = [[0.0f64; K]; K];
    let mut x = [0.0f64; K];
    for i in 0..K {
        let bi = col(i);
        x[i] = b[3 + i] - dot(&bi, &b1) * inv_m;
        for j in 0..=i {
            s[i][j] = m[(3 + i, 3 + j)] - dot(&bi, &col(j)) * inv_m;
        }
    }
    ldlt_solve(&mut s, &mut x)?;
    for (i, xi) in x.iter().enumerate() {
        b[3 + i] = *xi;
    }
    // The base's linear rows: x1 = (b1 - B x2) / m.
    for (r, b1r) in b1.iter().enumerate() {
        let mut v = *b1r;
        for (i, xi) in x.iter().enumerate() {
            v -= m[(r, 3 + i)] * xi;
        }
        b[r] = v * inv_m;
    }
    Some(())
}

/// Solves `S x = r` in place (`x` holds `r`) by `S = L D L^T`, `L` overwriting the strictly
/// lower triangle of `s` (only the lower triangle is read).
fn ldlt_solve<const K: usize>(s: &mut [[f64; K]; K], x: &mut [f64; K]) -> Option<()> {
    let mut d = [0.0f64; K];
    // Row j of L times D, reused by every entry below the pivot.
    let mut ld = [0.0f64; K];
    for j in 0..K {
        let mut p = s[j][j];
        for k in 0..j {
            ld[k] = s[j][k] * d[k];
            p -= s[j][k] * ld[k];
        }
        if p.is_nan() || p <= 0.0 {
            return None;
        }
        d[j] = p;
        let inv = 1.0 / p;
        for i in j + 1..K {
            let mut v = s[i][j];
            for k in 0..j {
                v -= s[i][k] * ld[k];
            }
            s[i][j] = v * inv;
        }
    }
    for i in 0..K {
        for k in 0..i {
            x[i] -= s[i][k] * x[k];
        }
    }
    for i in 0..K {
        x[i] /= d[i];
    }
    for i in (0..K).rev() {
        for k in i + 1..K {
            x[i] -= s[k][i] * x[k];
        }
    }
    Some(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::params::Params;
    use crate::{crba, kinematics, UamData, UamModel};
    use nalgebra::{UnitQuaternion, Vector3};

    /// Against nalgebra's Cholesky of the same block, at a tilted, bent configuration, for
    /// every arm length the table serves.
    #[test]
    fn the_schur_solve_matches_a_dense_cholesky() {
        for n in 0..=crate::MAX_JOINTS {
            let mut p = Params::paper();
            let link = p.arm.links[0].clone();
            p.arm.links = vec![link; n];
            p.arm.q_ref_deg = vec![30.0; n];
            let model = UamModel::new(&p);
            let mut data = UamData::new(&model);
            let q = core::array::from_fn(|k| 0.3 + 0.2 * k as f64);
            let att = UnitQuaternion::from_euler_angles(0.2, -0.3, 0.7);
            kinematics(&model, &mut data, &Vector3::new(0.1, 0.2, 1.0), &att, &q);
            crba(&model, &mut data);
            let nv = model.nv();
            let mut b = VecV::from_fn(|i, _| if i < nv { 1.0 + i as f64 } else { 0.0 });
            let dense = data
                .mass_matrix
                .view((0, 0), (nv, nv))
                .into_owned()
                .cholesky()
                .expect("positive-definite")
                .solve(&b.rows(0, nv).into_owned());
            solve_mass(&data.mass_matrix, nv, &mut b).expect("positive-definite");
            for i in 0..nv {
                assert!(
                    (b[i] - dense[i]).abs() < 1e-9 * dense.norm(),
                    "n {n}, row {i}"
                );
            }
        }
    }

    #[test]
    fn a_block_that_is_not_positive_definite_is_refused() {
        let mut m = MatV::identity();
        let mut b = VecV::repeat(1.0);
        m[(4, 4)] = -1.0;
        assert!(solve_mass(&m, 8, &mut b).is_none());
        m[(4, 4)] = f64::NAN;
        assert!(solve_mass(&m, 8, &mut b).is_none());
        m[(4, 4)] = 1.0;
        m[(0, 0)] = 0.0;
        assert!(solve_mass(&m, 8, &mut b).is_none());
    }
}
