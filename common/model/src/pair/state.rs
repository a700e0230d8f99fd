//! The pair's state vector: its flat layout (for each UAM `[p (3), quat wxyz (4), q
//! (MAX_JOINTS), v_E (3), omega_B (3), qdot (MAX_JOINTS)]`, then the beam `[p (3), quat (4),
//! v (3), omega_body (3)]`), the views that read and write one body's part, and the
//! renormalisation of its quaternions.

use nalgebra::{Quaternion, SVector, UnitQuaternion, Vector3};

use crate::{VecV, MAX_JOINTS};

pub const UAM_NX: usize = 7 + MAX_JOINTS + 6 + MAX_JOINTS;
pub const BEAM_NX: usize = 13;
pub const NX: usize = 2 * UAM_NX + BEAM_NX;
pub type PairState = SVector<f64, NX>;

pub(super) const OFF_Q: usize = 7;
pub(super) const OFF_V: usize = 7 + MAX_JOINTS;
const OFF_W: usize = OFF_V + 3;
pub(super) const OFF_QD: usize = OFF_W + 3;
pub(super) const BEAM: usize = 2 * UAM_NX;

/// Read and write one UAM's part of the pair state.
pub struct UamView;

impl UamView {
    pub fn position(x: &PairState, i: usize) -> Vector3<f64> {
        x.fixed_rows::<3>(i * UAM_NX).into()
    }
    pub fn attitude(x: &PairState, i: usize) -> UnitQuaternion<f64> {
        let o = i * UAM_NX + 3;
        UnitQuaternion::from_quaternion(Quaternion::new(x[o], x[o + 1], x[o + 2], x[o + 3]))
    }
    pub fn joints(x: &PairState, i: usize) -> [f64; MAX_JOINTS] {
        let mut q = [0.0; MAX_JOINTS];
        q.copy_from_slice(x.fixed_rows::<MAX_JOINTS>(i * UAM_NX + OFF_Q).as_slice());
        q
    }
    pub fn joint_rates(x: &PairState, i: usize) -> [f64; MAX_JOINTS] {
        let mut q = [0.0; MAX_JOINTS];
        q.copy_from_slice(x.fixed_rows::<MAX_JOINTS>(i * UAM_NX + OFF_QD).as_slice());
        q
    }
    /// Generalised velocity `[v_E, omega_B, qdot]`.
    pub fn nu(x: &PairState, i: usize) -> VecV {
        let mut nu = VecV::zeros();
        nu.fixed_rows_mut::<6>(0)
            .copy_from(&x.fixed_rows::<6>(i * UAM_NX + OFF_V));
        nu.fixed_rows_mut::<MAX_JOINTS>(6)
            .copy_from(&x.fixed_rows::<MAX_JOINTS>(i * UAM_NX + OFF_QD));
        nu
    }
    pub fn set_pose(
        x: &mut PairState,
        i: usize,
        p: &Vector3<f64>,
        r: &UnitQuaternion<f64>,
        q: &[f64],
    ) {
        let o = i * UAM_NX;
        x.fixed_rows_mut::<3>(o).copy_from(p);
        let c = r.quaternion().coords; // (x, y, z, w)
        x[o + 3] = c.w;
        x[o + 4] = c.x;
        x[o + 5] = c.y;
        x[o + 6] = c.z;
        for (k, v) in q.iter().enumerate() {
            x[o + OFF_Q + k] = *v;
        }
    }
    pub fn set_nu(x: &mut PairState, i: usize, nu: &VecV) {
        let o = i * UAM_NX;
        x.fixed_rows_mut::<6>(o + OFF_V)
            .copy_from(&nu.fixed_rows::<6>(0));
        x.fixed_rows_mut::<MAX_JOINTS>(o + OFF_QD)
            .copy_from(&nu.fixed_rows::<MAX_JOINTS>(6));
    }
}

/// Read and write the beam's part of the pair state.
pub struct BeamView;

impl BeamView {
    pub fn position(x: &PairState) -> Vector3<f64> {
        x.fixed_rows::<3>(BEAM).into()
    }
    pub fn attitude(x: &PairState) -> UnitQuaternion<f64> {
        let o = BEAM + 3;
        UnitQuaternion::from_quaternion(Quaternion::new(x[o], x[o + 1], x[o + 2], x[o + 3]))
    }
    pub fn velocity(x: &PairState) -> Vector3<f64> {
        x.fixed_rows::<3>(BEAM + 7).into()
    }
    pub fn omega_body(x: &PairState) -> Vector3<f64> {
        x.fixed_rows::<3>(BEAM + 10).into()
    }
    pub fn set_pose(x: &mut PairState, p: &Vector3<f64>, r: &UnitQuaternion<f64>) {
        x.fixed_rows_mut::<3>(BEAM).copy_from(p);
        let c = r.quaternion().coords;
        x[BEAM + 3] = c.w;
        x[BEAM + 4] = c.x;
        x[BEAM + 5] = c.y;
        x[BEAM + 6] = c.z;
    }
}

/// Quaternion derivative for a body-frame angular velocity: q' = q (0, w) / 2.
pub(super) fn quat_rate(x: &PairState, o: usize, w: &Vector3<f64>) -> [f64; 4] {
    let q = Quaternion::new(x[o], x[o + 1], x[o + 2], x[o + 3]);
    let d = q * Quaternion::new(0.0, w.x, w.y, w.z) * 0.5;
    [d.w, d.i, d.j, d.k]
}

/// Renormalises every quaternion of the state (after an integration step).
pub fn normalize(x: &mut PairState) {
    for o in [3, UAM_NX + 3, BEAM + 3] {
        let n =
            (x[o] * x[o] + x[o + 1] * x[o + 1] + x[o + 2] * x[o + 2] + x[o + 3] * x[o + 3]).sqrt();
        for k in 0..4 {
            x[o + k] /= n;
        }
    }
}
