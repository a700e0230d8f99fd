//! The project's own typed messages (protobuf through the SDK's derive): the Plot panel reads
//! every field by name, e.g. `/leader/command.tracking_error.x` or `/follower/state.force.z`.
//! Units are SI; vectors are in the world frame unless the field says otherwise.

use foxglove::Encode;

#[derive(Debug, Clone, Copy, Default, PartialEq, Encode)]
pub struct Vec3 {
    pub x: f64,
    pub y: f64,
    pub z: f64,
}

impl From<[f64; 3]> for Vec3 {
    fn from(v: [f64; 3]) -> Vec3 {
        Vec3 {
            x: v[0],
            y: v[1],
            z: v[2],
        }
    }
}

/// ZYX Euler angles, rad (`R = Rz(yaw) Ry(pitch) Rx(roll)`).
#[derive(Debug, Clone, Copy, Default, PartialEq, Encode)]
pub struct Rpy {
    pub roll: f64,
    pub pitch: f64,
    pub yaw: f64,
}

/// One UAM's state in one control period.
#[derive(Debug, Clone, Default, PartialEq, Encode)]
pub struct UamState {
    /// Simulation time, s.
    pub t: f64,
    /// UAV position, m.
    pub position: Vec3,
    pub rpy: Rpy,
    /// UAV velocity, m/s.
    pub velocity: Vec3,
    /// UAV angular velocity, body frame, rad/s.
    pub angular_velocity: Vec3,
    /// Joint angles, rad.
    pub q: Vec<f64>,
    /// Joint rates, rad/s.
    pub qdot: Vec<f64>,
    /// Force on the gripper by the object, N.
    pub force: Vec3,
    /// Torque on the gripper by the object, N m.
    pub torque: Vec3,
    pub failsafe: bool,
}

/// One UAM's reference and actuation in one control period.
#[derive(Debug, Clone, Default, PartialEq, Encode)]
pub struct UamCommand {
    pub t: f64,
    /// Reference position, m.
    pub reference_position: Vec3,
    /// Reference yaw, rad.
    pub reference_yaw: f64,
    /// Reference minus position, m (the tracking plot reads it directly).
    pub tracking_error: Vec3,
    /// |reference - position|, m.
    pub tracking_error_norm: f64,
    /// Rotor speeds 1-4, rad/s.
    pub rotor_speeds: Vec<f64>,
    /// The mixer limited this command.
    pub saturated: bool,
}

/// The carried beam in one control period.
#[derive(Debug, Clone, Copy, Default, PartialEq, Encode)]
pub struct Object {
    pub t: f64,
    /// Beam centre (rigid) or the grippers' midpoint (spring), m.
    pub beam_position: Vec3,
    /// Axial force in the beam, tension positive, N.
    pub internal_force: f64,
    /// F_z^l + F_z^f and its expected value, N.
    pub force_sum_z: f64,
    pub force_sum_expected_z: f64,
}
