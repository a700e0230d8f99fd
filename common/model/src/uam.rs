//! One UAM: the immutable model and its preallocated workspace, and forward dynamics (eq. 14).

use nalgebra::{Matrix3, SMatrix, UnitQuaternion, Vector3};

use super::{crba, gripper_jacobian, kinematics, rnea, MatV, Vec6, VecU, VecV, G, NU, NV};
use crate::params::Params;
use crate::MAX_JOINTS;

/// One revolute link: joint placement in the parent frame and the link's rigid body.
#[derive(Debug, Clone, Copy)]
pub struct Link {
    pub offset: Vector3<f64>,
    pub axis: Vector3<f64>,
    pub mass: f64,
    pub com: Vector3<f64>,
    pub inertia: Matrix3<f64>,
}

impl Link {
    const NONE: Link = Link {
        offset: Vector3::new(0.0, 0.0, 0.0),
        axis: Vector3::new(1.0, 0.0, 0.0),
        mass: 0.0,
        com: Vector3::new(0.0, 0.0, 0.0),
        inertia: Matrix3::new(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0),
    };
}

/// What never changes during a run. Cheap to copy; no heap.
#[derive(Debug, Clone, Copy)]
pub struct UamModel {
    /// Number of arm joints in use (<= MAX_JOINTS).
    pub n: usize,
    pub uav_mass: f64,
    pub uav_inertia: Matrix3<f64>,
    pub arm_length: f64,
    pub thrust_coeff: f64,
    pub drag_coeff: f64,
    pub max_rotor_speed: f64,
    pub links: [Link; MAX_JOINTS],
    /// Gripper point in the last link's frame.
    pub tool: Vector3<f64>,
    /// UAV plus arm, kg (m_t of eq. 18).
    pub total_mass: f64,
}

impl UamModel {
    pub fn new(p: &Params) -> UamModel {
        let mut links = [Link::NONE; MAX_JOINTS];
        for (dst, l) in links.iter_mut().zip(&p.arm.links) {
            *dst = Link {
                offset: Vector3::from(l.joint_offset),
                axis: Vector3::from(l.joint_axis).normalize(),
                mass: l.mass,
                com: Vector3::from(l.com),
                inertia: Matrix3::from_diagonal(&Vector3::from(l.inertia)),
            };
        }
        let n = p.arm.links.len();
        UamModel {
            n,
            uav_mass: p.uav.mass,
            uav_inertia: Matrix3::from_diagonal(&Vector3::from(p.uav.inertia)),
            arm_length: p.uav.arm_length,
            thrust_coeff: p.uav.thrust_coeff,
            drag_coeff: p.uav.drag_coeff,
            max_rotor_speed: p.uav.max_rotor_speed,
            links,
            tool: Vector3::from(p.arm.tool),
            total_mass: p.uav.mass + p.arm.links.iter().map(|l| l.mass).sum::<f64>(),
        }
    }

    /// Size of the generalised velocity in use: 6 + n.
    pub fn nv(&self) -> usize {
        6 + self.n
    }
}

/// Preallocated workspace: every intermediate of the algorithms, filled in place.
#[derive(Debug, Clone)]
pub struct UamData {
    /// Base pose.
    pub position: Vector3<f64>,
    pub rotation: Matrix3<f64>,
    /// Per link, world frame: orientation, joint origin, joint axis, centre of mass, inertia.
    pub link_rotation: [Matrix3<f64>; MAX_JOINTS],
    pub joint_origin: [Vector3<f64>; MAX_JOINTS],
    pub joint_axis: [Vector3<f64>; MAX_JOINTS],
    pub link_com: [Vector3<f64>; MAX_JOINTS],
    pub link_inertia: [Matrix3<f64>; MAX_JOINTS],
    /// Gripper point and orientation (the last link's frame), world.
    pub tool_position: Vector3<f64>,
    pub tool_rotation: Matrix3<f64>,
    /// RNE recursion scratch: angular velocity/acceleration, joint-origin and CoM accelerations,
    /// and the force/moment each link receives from its parent (about its joint origin).
    pub omega: [Vector3<f64>; MAX_JOINTS],
    pub alpha: [Vector3<f64>; MAX_JOINTS],
    pub acc_origin: [Vector3<f64>; MAX_JOINTS],
    pub acc_com: [Vector3<f64>; MAX_JOINTS],
    pub force: [Vector3<f64>; MAX_JOINTS],
    pub moment: [Vector3<f64>; MAX_JOINTS],
    /// Wrench the arm demands of the base at the UAV centre of mass (force world, torque body):
    /// what eq. (18) compensates.
    pub base_reaction: Vec6,
    /// Composite inertias of the CRBA (spatial, world-aligned, about the base point).
    pub composite: [SMatrix<f64, 6, 6>; MAX_JOINTS],
    /// Results.
    pub mass_matrix: MatV,
    /// Workspace of the forward dynamics' solve.
    pub factor: Factor,
    pub bias: VecV,
    pub jacobian: SMatrix<f64, 6, NV>,
    pub input: SMatrix<f64, NV, NU>,
}

impl UamData {
    pub fn new(_model: &UamModel) -> UamData {
        let z3 = Vector3::zeros();
        let m3 = Matrix3::zeros();
        UamData {
            position: z3,
            rotation: Matrix3::identity(),
            link_rotation: [m3; MAX_JOINTS],
            joint_origin: [z3; MAX_JOINTS],
            joint_axis: [z3; MAX_JOINTS],
            link_com: [z3; MAX_JOINTS],
            link_inertia: [m3; MAX_JOINTS],
            tool_position: z3,
            tool_rotation: Matrix3::identity(),
            omega: [z3; MAX_JOINTS],
            alpha: [z3; MAX_JOINTS],
            acc_origin: [z3; MAX_JOINTS],
            acc_com: [z3; MAX_JOINTS],
            force: [z3; MAX_JOINTS],
            moment: [z3; MAX_JOINTS],
            base_reaction: Vec6::zeros(),
            composite: [SMatrix::zeros(); MAX_JOINTS],
            mass_matrix: MatV::zeros(),
            factor: Factor::default(),
            bias: VecV::zeros(),
            jacobian: SMatrix::zeros(),
            input: SMatrix::zeros(),
        }
    }
}

/// Forward dynamics of eq. (14): solves `M nudot = B u + J^T F_e - h` by Cholesky.
///
/// `wrench` is exerted on the gripper, world frame, at the gripper point. Unused joints are
/// padded with identity inertia and zero force, so their accelerations come out zero and one
/// fixed-size factorisation serves every arm up to MAX_JOINTS. Returns `None` if `M` is not
/// positive-definite (a corrupted state).
#[allow(clippy::too_many_arguments)]
pub fn forward_dynamics(
    model: &UamModel,
    data: &mut UamData,
    position: &Vector3<f64>,
    attitude: &UnitQuaternion<f64>,
    q: &[f64; MAX_JOINTS],
    nu: &VecV,
    u: &VecU,
    wrench: &Vec6,
) -> Option<VecV> {
    kinematics(model, data, position, attitude, q);
    gripper_jacobian(model, data);
    forward_dynamics_kinematics_done(model, data, nu, u, wrench)
}

/// [`forward_dynamics`] when `kinematics` and `gripper_jacobian` are already current (the
/// pair computes them once per derivative for the object and the dynamics alike).
pub fn forward_dynamics_kinematics_done(
    model: &UamModel,
    data: &mut UamData,
    nu: &VecV,
    u: &VecU,
    wrench: &Vec6,
) -> Option<VecV> {
    crba(model, data);
    let zero = VecV::zeros();
    data.bias = rnea(model, data, nu, &zero);
    // B u written out (errata 5's B is sparse): thrust along R e3, torques, joint torques.
    let mut rhs = data.jacobian.transpose() * wrench - data.bias;
    let thrust = data.rotation.column(2) * u[0];
    for k in 0..3 {
        rhs[k] += thrust[k];
    }
    rhs[3] += model.arm_length * u[1];
    rhs[4] += model.arm_length * u[2];
    rhs[5] += u[3];
    for k in 0..model.n {
        rhs[6 + k] += u[4 + k];
    }
    let nv = model.nv();
    for r in rhs.iter_mut().skip(nv) {
        *r = 0.0;
    }
    solve_spd(&data.mass_matrix, &mut data.factor, nv, &mut rhs)?;
    Some(rhs)
}

/// Solves `M x = b` in place for the leading `nv` x `nv` block of a symmetric positive-definite
/// `M`, by its `L D L^T` factorisation (`L` unit lower triangular), kept in the workspace `f`
/// (every entry read is written first, so it is never cleared). Written out rather than
/// nalgebra's fixed 12x12 Cholesky: a 2-joint arm uses an 8x8 block, and the padded
/// factorisation was a third of the pair derivative's time. `L D L^T` rather than `L L^T`:
/// each column's pivot is on the factorisation's critical path, and it then costs one division
/// instead of a square root and a division. Returns `None` if the block is not
/// positive-definite.
fn solve_spd(m: &MatV, f: &mut Factor, nv: usize, b: &mut VecV) -> Option<()> {
    // The size as a constant where the model allows one: the loops below then unroll and
    // lose their bounds checks (the same operations in the same order: the same bits).
    match nv {
        6 => solve_spd_of::<6>(m, f, b),
        7 => solve_spd_of::<7>(m, f, b),
        8 => solve_spd_of::<8>(m, f, b),
        9 => solve_spd_of::<9>(m, f, b),
        10 => solve_spd_of::<10>(m, f, b),
        11 => solve_spd_of::<11>(m, f, b),
        12 => solve_spd_of::<12>(m, f, b),
        _ => ldlt_solve(m, f, nv, b),
    }
}

fn solve_spd_of<const N: usize>(m: &MatV, f: &mut Factor, b: &mut VecV) -> Option<()> {
    ldlt_solve(m, f, N, b)
}

#[inline(always)]
fn ldlt_solve(m: &MatV, f: &mut Factor, nv: usize, b: &mut VecV) -> Option<()> {
    let Factor { l, d, inv_d } = f;
    // Row j of L times D, reused by every entry below the pivot.
    let mut ld = [0.0f64; NV];
    for j in 0..nv {
        let mut p = m[(j, j)];
        for k in 0..j {
            ld[k] = l[j][k] * d[k];
            p -= l[j][k] * ld[k];
        }
        // Also rejects NaN.
        if p.is_nan() || p <= 0.0 {
            return None;
        }
        d[j] = p;
        let inv = 1.0 / p;
        inv_d[j] = inv;
        for i in j + 1..nv {
            let mut s = m[(i, j)];
            for k in 0..j {
                s -= l[i][k] * ld[k];
            }
            l[i][j] = s * inv;
        }
    }
    for i in 0..nv {
        let mut s = b[i];
        for k in 0..i {
            s -= l[i][k] * b[k];
        }
        b[i] = s;
    }
    for i in 0..nv {
        b[i] *= inv_d[i];
    }
    for i in (0..nv).rev() {
        let mut s = b[i];
        for k in i + 1..nv {
            s -= l[k][i] * b[k];
        }
        b[i] = s;
    }
    Some(())
}

/// The factor of [`solve_spd`]: the strictly lower triangle of `L`, the pivots `D` and their
/// reciprocals.
#[derive(Debug, Clone)]
pub struct Factor {
    l: [[f64; NV]; NV],
    d: [f64; NV],
    inv_d: [f64; NV],
}

impl Default for Factor {
    fn default() -> Self {
        Factor {
            l: [[0.0; NV]; NV],
            d: [0.0; NV],
            inv_d: [0.0; NV],
        }
    }
}

/// Kinetic plus potential energy of one UAM (after [`crba`] at this configuration).
pub fn energy(model: &UamModel, data: &UamData, nu: &VecV) -> f64 {
    let kinetic = 0.5 * nu.dot(&(data.mass_matrix * nu));
    let mut potential = model.uav_mass * G * data.position.z;
    for i in 0..model.n {
        potential += model.links[i].mass * G * data.link_com[i].z;
    }
    kinetic + potential
}
