//! Mass matrix by the composite-rigid-body algorithm.
//!
//! Spatial vectors are world-aligned and taken about the UAV's centre of mass p, ordered
//! (angular; linear). A revolute joint with world axis a through point o has motion subspace
//! `S = [a; a x (p - o)]`; the base maps `[v_E, omega_B]` to `[R omega_B; v_E]`. A spatial
//! inertia about p is kept as its ten numbers ([`Composite`]), not as a 6x6 matrix.

use nalgebra::{Matrix3, Vector3};

use super::{skew, UamData, UamModel};

/// A rigid body's, or a chain of them's, inertia about the base point p (world-aligned):
/// mass `m`, first moment `h = m (c - p)` and rotational inertia `I_p` about p, i.e. the
/// spatial inertia `[[I_p, [h]x], [[h]x^T, m 1]]`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Composite {
    pub mass: f64,
    pub moment: Vector3<f64>,
    pub inertia: Matrix3<f64>,
}

impl Composite {
    pub const ZERO: Composite = Composite {
        mass: 0.0,
        moment: Vector3::new(0.0, 0.0, 0.0),
        inertia: Matrix3::new(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0),
    };

    /// A body of mass `m` with its centre at `c` (relative to p) and inertia `ic` about it.
    fn of(m: f64, c: &Vector3<f64>, ic: &Matrix3<f64>) -> Composite {
        // Parallel axis: I_p = I_c + m (|c|^2 1 - c c^T).
        let mut inertia = ic - c * c.transpose() * m;
        let cc = c.norm_squared() * m;
        for k in 0..3 {
            inertia[(k, k)] += cc;
        }
        Composite {
            mass: m,
            moment: c * m,
            inertia,
        }
    }

    fn add(&mut self, o: &Composite) {
        self.mass += o.mass;
        self.moment += o.moment;
        self.inertia += o.inertia;
    }

    /// The spatial force `I s` of the motion `s = (a; v)`: `(I_p a + h x v; a x h + m v)`.
    fn force(&self, a: &Vector3<f64>, v: &Vector3<f64>) -> (Vector3<f64>, Vector3<f64>) {
        (
            self.inertia * a + self.moment.cross(v),
            a.cross(&self.moment) + v * self.mass,
        )
    }
}

/// Fills `data.mass_matrix`: every entry of its top-left (6+n) block that can be non-zero; the
/// others stay as `UamData::new` left them, zero (not cleared per call). Call after kinematics.
pub fn crba(model: &UamModel, data: &mut UamData) {
    let p = data.position;
    let n = model.n;
    // Composite inertias from the tip inwards.
    let mut acc = Composite::ZERO;
    for k in (0..n).rev() {
        let l = &model.links[k];
        acc.add(&Composite::of(
            l.mass,
            &(data.link_com[k] - p),
            &data.link_inertia[k],
        ));
        data.composite[k] = acc;
    }

    // Motion subspaces (angular a; linear a x (p - o)).
    let mut s = [(Vector3::zeros(), Vector3::zeros()); crate::MAX_JOINTS];
    for (k, sk) in s.iter_mut().enumerate().take(n) {
        let a = data.joint_axis[k];
        *sk = (a, a.cross(&(p - data.joint_origin[k])));
    }

    // Base columns map (v_E, omega_B) to spatial (R omega_B; v_E), so with the base's
    // composite [[A, [h]x], [[h]x^T, m 1]] the base block is [[m 1, -[h]x R], [R^T [h]x, R^T A R]].
    // The UAV's own body sits at p (no first moment) and R^T (R I_b R^T) R is I_b itself.
    let r = data.rotation;
    let mass = acc.mass + model.uav_mass;
    let btr = -(skew(&acc.moment) * r);
    let rar = r.transpose() * acc.inertia * r + model.uav_inertia;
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
        let (fa, fl) = data.composite[j].force(&s[j].0, &s[j].1);
        // Base rows: X_b^T f = [f_lin; R^T f_ang].
        let ang = r.transpose() * fa;
        let col = [fl.x, fl.y, fl.z, ang.x, ang.y, ang.z];
        for (r, c) in col.iter().enumerate() {
            m[(r, 6 + j)] = *c;
            m[(6 + j, r)] = *c;
        }
        // M_ij = S_i^T Ic_j S_j for ancestors i <= j.
        for i in 0..=j {
            let v = s[i].0.dot(&fa) + s[i].1.dot(&fl);
            m[(6 + i, 6 + j)] = v;
            m[(6 + j, 6 + i)] = v;
        }
    }
}
