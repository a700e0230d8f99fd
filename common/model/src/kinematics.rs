//! Forward kinematics of the arm on its floating base: link frames, joint axes, centres of
//! mass and inertias in the world frame, and the gripper frame.

use nalgebra::{Rotation3, Unit, UnitQuaternion, Vector3};

use super::{UamData, UamModel};
use crate::MAX_JOINTS;

/// Link k's frame is its parent's, translated by the joint offset and rotated about the joint
/// axis by q_k (the base is the UAV body frame at its centre of mass).
pub fn kinematics(
    model: &UamModel,
    data: &mut UamData,
    position: &Vector3<f64>,
    attitude: &UnitQuaternion<f64>,
    q: &[f64; MAX_JOINTS],
) {
    data.position = *position;
    data.rotation = attitude.to_rotation_matrix().into_inner();
    let mut parent_rot = data.rotation;
    let mut parent_origin = *position;
    for k in 0..model.n {
        let link = &model.links[k];
        let origin = parent_origin + parent_rot * link.offset;
        let axis_world = parent_rot * link.axis;
        let joint = Rotation3::from_axis_angle(&Unit::new_unchecked(link.axis), q[k]).into_inner();
        let rot = parent_rot * joint;
        data.joint_origin[k] = origin;
        data.joint_axis[k] = axis_world;
        data.link_rotation[k] = rot;
        data.link_com[k] = origin + rot * link.com;
        data.link_inertia[k] = rot * link.inertia * rot.transpose();
        parent_rot = rot;
        parent_origin = origin;
    }
    data.tool_position = parent_origin + parent_rot * model.tool;
    data.tool_rotation = parent_rot;
}
