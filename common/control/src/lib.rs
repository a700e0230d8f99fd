//! Control laws of the paper's Sec. III with the errata fixed (docs/MODEL.md), one law per file:
//! [`leader`] (eqs. 18-19), [`follower`] (eqs. 21-23), [`lee`] (Lee's SE(3) controller, ref.
//! [41]), [`baseline`] (Study II). Controllers see only their own [`StateV2`]: the follower
//! is never given anything of the leader's.

// Numeric kernels index several fixed-size arrays with one joint or axis index; iterator
// chains there hide which index is which.
#![allow(clippy::needless_range_loop)]

pub mod baseline;
pub mod filter;
pub mod follower;
pub mod internal;
pub mod leader;
pub mod lee;
pub mod reference;
pub mod scenario;
pub mod setpoint;
pub mod shaper;
pub mod spline;
pub mod tare;
pub mod timed_path;
pub mod waypoints;
pub mod yaw_shaper;

use nalgebra::{Quaternion, UnitQuaternion, Vector3};

use crate::scenario::Scenario;
use uam_model::params::Params;
use uam_model::{kinematics, UamData, UamModel, VecV};
use uam_msg::{StateV2, MAX_JOINTS};

pub use scenario::RunSpec;

// The message types and the model's workspaces carry the same largest arm.
const _: () = assert!(MAX_JOINTS == uam_model::MAX_JOINTS);

pub use filter::{CommandFilter, LowPass, WrenchFilter};
pub use follower::Follower;
pub use internal::{Internal, InternalState};
pub use leader::Leader;

/// Which law flies the leader.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum LeaderLaw {
    /// The paper's model-based controller, eqs. (18)-(19).
    Model,
    /// RotorS' Lee SE(3) with Pelican gains and a plain joint PD (Study II).
    Baseline,
}

impl LeaderLaw {
    pub fn name(self) -> &'static str {
        match self {
            LeaderLaw::Model => "model",
            LeaderLaw::Baseline => "baseline",
        }
    }
}

/// A received state unpacked into the model's types.
#[derive(Debug, Clone, Copy)]
pub struct Measured {
    pub t: f64,
    pub position: Vector3<f64>,
    pub attitude: UnitQuaternion<f64>,
    pub roll: f64,
    pub pitch: f64,
    pub yaw: f64,
    pub velocity: Vector3<f64>,
    pub omega: Vector3<f64>,
    pub q: [f64; MAX_JOINTS],
    pub nu: VecV,
    pub force: Vector3<f64>,
    pub torque: Vector3<f64>,
    /// The wrench as received: [force (N); torque (N m)].
    pub wrench: [f64; 6],
}

impl Measured {
    pub fn from(s: &StateV2) -> Measured {
        let attitude = UnitQuaternion::from_quaternion(Quaternion::new(
            s.quaternion[0],
            s.quaternion[1],
            s.quaternion[2],
            s.quaternion[3],
        ));
        let (roll, pitch, yaw) = attitude.euler_angles();
        let mut nu = VecV::zeros();
        for k in 0..3 {
            nu[k] = s.velocity[k];
            nu[3 + k] = s.omega[k];
        }
        for k in 0..MAX_JOINTS {
            nu[6 + k] = s.qd[k];
        }
        Measured {
            t: s.sim_time_ns as f64 * 1e-9,
            position: Vector3::from(s.position),
            attitude,
            roll,
            pitch,
            yaw,
            velocity: Vector3::from(s.velocity),
            omega: Vector3::from(s.omega),
            q: s.q,
            nu,
            force: Vector3::new(s.wrench[0], s.wrench[1], s.wrench[2]),
            torque: Vector3::new(s.wrench[3], s.wrench[4], s.wrench[5]),
            wrench: s.wrench,
        }
    }
}

/// Arm reference of the recipe: the paper's q_ref with the first joint turned against the
/// UAV's roll so the arm stays vertical (q_d = q_ref - phi, qdot_d = -omega_x,
/// qddot_d = -commanded roll acceleration).
pub fn arm_reference(
    p: &Params,
    m: &Measured,
    roll_acc: f64,
) -> ([f64; MAX_JOINTS], [f64; MAX_JOINTS], [f64; MAX_JOINTS]) {
    let mut q = [0.0; MAX_JOINTS];
    let mut qd = [0.0; MAX_JOINTS];
    let mut qdd = [0.0; MAX_JOINTS];
    for (k, d) in p.arm.q_ref_deg.iter().enumerate() {
        q[k] = d.to_radians();
    }
    if p.control.arm_roll_compensation {
        q[0] -= m.roll;
        qd[0] = -m.omega.x;
        qdd[0] = -roll_acc;
    }
    (q, qd, qdd)
}

/// Computed torque of eqs. (19)/(23), sign corrected (errata 7), on the full floating-base
/// model: the RNE at the commanded base and joint accelerations gives the joint torques and,
/// in the same pass, the reaction the arm puts on the UAV (for eq. 18).
///
/// `base_acc` is `[a_E (3), omega_dot_B (3)]`; returns joint torques (without any wrench
/// term) and the base reaction (force world, torque body).
#[allow(clippy::too_many_arguments)]
pub fn computed_torque(
    model: &UamModel,
    data: &mut UamData,
    m: &Measured,
    base_acc: &[f64; 6],
    q_d: &[f64; MAX_JOINTS],
    qd_d: &[f64; MAX_JOINTS],
    qdd_d: &[f64; MAX_JOINTS],
    kp: &[f64],
    kd: &[f64],
) -> ([f64; MAX_JOINTS], [f64; 6]) {
    kinematics(model, data, &m.position, &m.attitude, &m.q);
    let mut acc = VecV::zeros();
    for k in 0..6 {
        acc[k] = base_acc[k];
    }
    for k in 0..model.n {
        let e = m.q[k] - q_d[k];
        let ed = m.nu[6 + k] - qd_d[k];
        // qdd = qdd_d - K_d e_dot - K_p e: the error decays (eq. 19 as printed grows it).
        acc[6 + k] = qdd_d[k] - kd[k] * ed - kp[k] * e;
    }
    let tau_full = uam_model::rnea(model, data, &m.nu, &acc);
    let mut tau = [0.0; MAX_JOINTS];
    for k in 0..model.n {
        tau[k] = tau_full[6 + k];
    }
    let r = data.base_reaction;
    (tau, [r[0], r[1], r[2], r[3], r[4], r[5]])
}

/// Joint impedance in torque units around the arm reference (added to computed torque):
/// `K (q_d - q) + D (qdot_d - qdot)`.
pub fn joint_impedance(
    p: &Params,
    m: &Measured,
    q_d: &[f64; MAX_JOINTS],
    qd_d: &[f64; MAX_JOINTS],
) -> [f64; MAX_JOINTS] {
    let c = &p.control;
    let mut tau = [0.0; MAX_JOINTS];
    for k in 0..p.n_joints() {
        tau[k] = c.arm_joint_stiffness[k] * (q_d[k] - m.q[k])
            + c.arm_joint_damping[k] * (qd_d[k] - m.nu[6 + k]);
    }
    tau
}

/// `J^T F`: the generalised force a gripper wrench produces: on the base (force world, torque
/// body) and on each joint (kinematics must be current).
pub fn wrench_generalised(
    model: &UamModel,
    data: &mut UamData,
    force: &Vector3<f64>,
    torque: &Vector3<f64>,
) -> VecV {
    uam_model::gripper_jacobian(model, data);
    let w = uam_model::Vec6::new(force.x, force.y, force.z, torque.x, torque.y, torque.z);
    data.jacobian.transpose() * w
}

/// Thrust direction and tilt references from a desired world acceleration (gravity added),
/// yaw psi: the attitude whose thrust axis is along `a + g e3` (R = Rz Ry Rx), tilt clipped.
pub fn tilt_reference(acc: &Vector3<f64>, yaw: f64, max_tilt: f64) -> (f64, f64) {
    let a = Vector3::new(acc.x, acc.y, acc.z + uam_model::G);
    let (s, c) = yaw.sin_cos();
    let norm = a.norm().max(1e-6);
    let roll = ((a.x * s - a.y * c) / norm).clamp(-1.0, 1.0).asin();
    let pitch = (a.x * c + a.y * s).atan2(a.z.max(1e-6));
    (
        roll.clamp(-max_tilt, max_tilt),
        pitch.clamp(-max_tilt, max_tilt),
    )
}

/// Wraps an angle to (-pi, pi].
pub fn wrap(a: f64) -> f64 {
    let t = std::f64::consts::TAU;
    let mut x = (a + std::f64::consts::PI) % t;
    if x < 0.0 {
        x += t;
    }
    x - std::f64::consts::PI
}

/// What a control law computes from one measured state: the rotor inputs, the joint torques,
/// and its current references (logged by the plant, not used for actuation). The process
/// harness (`uam_node`) wraps it into a `CommandV1` (sequence, stamps, header) and builds the
/// HOLD command itself when the input is stale.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Actuation {
    /// U1 (thrust, N), U2, U3 (N, acting on the arm length l_a), U4 (N m) of eq. (24).
    pub u: [f64; 4],
    /// Joint torques, N m.
    pub tau: [f64; MAX_JOINTS],
    /// Position reference (world, m) and yaw reference (rad).
    pub ref_position: [f64; 3],
    pub ref_yaw: f64,
}

impl Actuation {
    pub const ZERO: Actuation = Actuation {
        u: [0.0; 4],
        tau: [0.0; MAX_JOINTS],
        ref_position: [0.0; 3],
        ref_yaw: 0.0,
    };
}

/// A controller: one actuation per measured state, with whatever internal state the law
/// keeps (filters, tares, integrated references).
pub trait Controller {
    fn step(&mut self, m: &Measured) -> Actuation;
}

/// The thrust a HOLD command carries: the UAM's weight plus its half of the object.
pub fn hover_thrust(p: &Params) -> f64 {
    (UamModel::new(p).total_mass + p.load_share_mass()) * uam_model::G
}

/// Builds the leader and follower of a run.
pub fn make_pair(p: &Params, scenario: Scenario, law: LeaderLaw) -> (Leader, Follower) {
    (Leader::new(p, scenario, law), Follower::new(p))
}
