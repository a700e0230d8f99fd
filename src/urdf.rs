//! One UAM as a URDF, from the same parameters as the model (`UamModel::new`): the UAV body at
//! its centre of mass, one continuous joint per arm link (offset and axis in the parent frame,
//! as the kinematics composes them), each link's mass, centre of mass and principal inertia,
//! and the gripper as a fixed frame at the tool point. Link names are the `/tf` frame names of
//! the MCAP and the live view (`leader`, `leader/link1`, ..., `leader/gripper`), so Foxglove's
//! 3D panel, RViz or Pinocchio load the exact vehicle and it sits on the logged frames. The body
//! is the one root, a floating base that /tf places in `world` (docs/BRIDGE.md, "ROS 2").

use std::fmt::Write as _;

use uam_model::params::Params;
use uam_model::UamModel;
use uam_msg::limits;

use crate::viz::scene::{rotor_position, uam_frames};

fn v(a: [f64; 3]) -> String {
    format!("{} {} {}", a[0], a[1], a[2])
}

fn inertial(out: &mut String, mass: f64, com: [f64; 3], i: [f64; 3]) {
    let _ = writeln!(
        out,
        "    <inertial>\n      <origin xyz=\"{}\" rpy=\"0 0 0\"/>\n      <mass value=\"{mass}\"/>\n      \
         <inertia ixx=\"{}\" ixy=\"0\" ixz=\"0\" iyy=\"{}\" iyz=\"0\" izz=\"{}\"/>\n    </inertial>",
        v(com),
        i[0],
        i[1],
        i[2]
    );
}

/// Roll, pitch, yaw (URDF's fixed-axis XYZ) of the rotation taking z onto `d`.
fn rpy_z_to(d: nalgebra::Vector3<f64>) -> [f64; 3] {
    let q = nalgebra::UnitQuaternion::rotation_between(&nalgebra::Vector3::z(), &d)
        .unwrap_or_else(nalgebra::UnitQuaternion::identity);
    let (r, p, y) = q.euler_angles();
    [r, p, y]
}

/// The URDF of the UAM named `role` (`leader` or `follower`; the two share the parameters).
pub fn urdf(p: &Params, role: &str) -> String {
    let m = UamModel::new(p);
    let frames = uam_frames(role, m.n);
    let mut o = String::new();
    let _ = writeln!(
        o,
        "<?xml version=\"1.0\"?>\n<!-- The {role} UAM of the model's \
         parameters (body at its centre of mass; the arm's joints have no angle limit in the \
         model, so they are continuous; effort and velocity limits are the message \
         contract's screening bounds). The body is the root link, a floating base: its pose in \
         the world frame comes from /tf (uam-ros2, the MCAP), not from a joint. -->\n\
         <robot name=\"uam_{role}\">"
    );
    for (name, rgba) in [
        ("body", "0.12 0.47 0.71 1"),
        ("arm", "0.35 0.35 0.35 1"),
        ("rotor", "0.6 0.6 0.6 0.6"),
        ("gripper", "0.85 0.1 0.1 1"),
    ] {
        let _ = writeln!(
            o,
            "  <material name=\"{name}\"><color rgba=\"{rgba}\"/></material>"
        );
    }
    // The body: mass and inertia of eq. (14)'s UAV, a box and four rotor discs to see it by.
    let arm = m.arm_length;
    let _ = writeln!(o, "  <link name=\"{}\">", frames[0]);
    inertial(&mut o, p.uav.mass, [0.0; 3], p.uav.inertia);
    let _ = writeln!(
        o,
        "    <visual>\n      <geometry><box size=\"{} {} 0.06\"/></geometry>\n      \
         <material name=\"body\"/>\n    </visual>",
        0.3 * arm,
        0.3 * arm
    );
    for k in 0..4 {
        let c = rotor_position(k, arm);
        let _ = writeln!(
            o,
            "    <visual name=\"rotor{}\">\n      <origin xyz=\"{} {} 0.03\" rpy=\"0 0 0\"/>\n      \
             <geometry><cylinder radius=\"{}\" length=\"0.01\"/></geometry>\n      \
             <material name=\"rotor\"/>\n    </visual>",
            k + 1,
            c.x,
            c.y,
            0.4 * arm
        );
    }
    let _ = writeln!(o, "  </link>");
    for (k, l) in p.arm.links.iter().enumerate() {
        let end = if k + 1 < m.n {
            m.links[k + 1].offset
        } else {
            m.tool
        };
        let a = m.links[k].axis;
        let _ = writeln!(
            o,
            "  <joint name=\"{role}/joint{}\" type=\"continuous\">\n    <parent link=\"{}\"/>\n    \
             <child link=\"{}\"/>\n    <origin xyz=\"{}\" rpy=\"0 0 0\"/>\n    <axis xyz=\"{}\"/>\n    \
             <limit effort=\"{}\" velocity=\"{}\"/>\n  </joint>",
            k + 1,
            frames[k],
            frames[k + 1],
            v(l.joint_offset),
            v([a.x, a.y, a.z]),
            limits::TORQUE_NM,
            limits::OMEGA_RAD_S
        );
        let _ = writeln!(o, "  <link name=\"{}\">", frames[k + 1]);
        inertial(&mut o, l.mass, l.com, l.inertia);
        let mid = end / 2.0;
        let _ = writeln!(
            o,
            "    <visual>\n      <origin xyz=\"{}\" rpy=\"{}\"/>\n      \
             <geometry><cylinder radius=\"0.01\" length=\"{}\"/></geometry>\n      \
             <material name=\"arm\"/>\n    </visual>\n  </link>",
            v([mid.x, mid.y, mid.z]),
            v(rpy_z_to(end)),
            end.norm()
        );
    }
    let _ = writeln!(
        o,
        "  <joint name=\"{role}/gripper_joint\" type=\"fixed\">\n    <parent link=\"{}\"/>\n    \
         <child link=\"{}\"/>\n    <origin xyz=\"{}\" rpy=\"0 0 0\"/>\n  </joint>\n  \
         <link name=\"{}\">\n    <visual>\n      <geometry><sphere radius=\"0.025\"/></geometry>\n      \
         <material name=\"gripper\"/>\n    </visual>\n  </link>\n</robot>",
        frames[m.n],
        frames[m.n + 1],
        v(p.arm.tool),
        frames[m.n + 1]
    );
    o
}
