//! One UAM: the immutable model and its preallocated workspace, and forward dynamics (eq. 14).

use nalgebra::{Matrix3, SMatrix, UnitQuaternion, Vector3};

use super::{
    crba, gripper_jacobian, kinematics, mass_solve::solve_mass, rnea, MatV, Vec6, VecU, VecV, G,
    NU, NV,
};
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
    pub composite: [crate::crba::Composite; MAX_JOINTS],
    /// Results.
    pub mass_matrix: MatV,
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
            composite: [crate::crba::Composite::ZERO; MAX_JOINTS],
            mass_matrix: MatV::zeros(),
            bias: VecV::zeros(),
            jacobian: SMatrix::zeros(),
            input: SMatrix::zeros(),
        }
    }
}

/// Forward dynamics of eq. (14): solves `M nudot = B u + J^T F_e - h` (`mass_solve.rs`).
///
/// `wrench` is exerted on the gripper, world frame, at the gripper point. The rows of unused
/// joints stay zero. Returns `None` if `M` is not positive-definite (a corrupted state).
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
    solve_mass(&data.mass_matrix, nv, &mut rhs)?;
    Some(rhs)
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
