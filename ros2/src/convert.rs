//! One vehicle's state and command as ROS 2 messages: REP 103 axes (uam's world is already
//! ENU-like, z up; bodies are FLU), REP 105 frames (`world`, then one frame per body named as
//! the URDF's links: `leader`, `leader/link1`, ..., `leader/gripper`).

use nalgebra::{Isometry3, Translation3, Unit, UnitQuaternion, Vector3 as V3};
use uam_model::mixer::Mixer;
use uam_model::UamModel;
use uam_msg::{CommandV1, StateV2};

use crate::msgs::*;

/// The fixed frame every pose is given in.
pub const WORLD: &str = "world";

fn v3(v: &V3<f64>) -> Vector3 {
    Vector3 {
        x: v.x,
        y: v.y,
        z: v.z,
    }
}

fn quat(q: &UnitQuaternion<f64>) -> Quaternion {
    Quaternion {
        x: q.i,
        y: q.j,
        z: q.k,
        w: q.w,
    }
}

/// The body's attitude (uam's quaternions are w first).
pub fn attitude(s: &StateV2) -> UnitQuaternion<f64> {
    let [w, x, y, z] = s.quaternion;
    UnitQuaternion::new_normalize(nalgebra::Quaternion::new(w, x, y, z))
}

/// What the bridge needs of one vehicle's model: its frame names and its arm's geometry.
pub struct Vehicle {
    pub role: &'static str,
    /// Body, links, gripper: the URDF's link names.
    pub frames: Vec<String>,
    pub joints: Vec<String>,
    pub rotors: Vec<String>,
    model: UamModel,
    mixer: Mixer,
}

impl Vehicle {
    pub fn new(role: uam_msg::Role, p: &uam_model::params::Params) -> Vehicle {
        let model = UamModel::new(p);
        let r = role.name();
        let mut frames = vec![r.to_string()];
        frames.extend((1..=model.n).map(|k| format!("{r}/link{k}")));
        frames.push(format!("{r}/gripper"));
        Vehicle {
            role: r,
            frames,
            joints: (1..=model.n).map(|k| format!("{r}/joint{k}")).collect(),
            rotors: (1..=4).map(|k| format!("{r}/rotor{k}")).collect(),
            mixer: Mixer::new(model.thrust_coeff, model.drag_coeff, model.max_rotor_speed),
            model,
        }
    }

    /// Each body in its parent (world, then along the arm), as the URDF's joints compose them.
    pub fn body_poses(&self, s: &StateV2) -> Vec<Isometry3<f64>> {
        let mut poses = vec![Isometry3::from_parts(
            Translation3::from(V3::from(s.position)),
            attitude(s),
        )];
        for k in 0..self.model.n {
            let l = &self.model.links[k];
            let rot = UnitQuaternion::from_axis_angle(&Unit::new_normalize(l.axis), s.q[k]);
            poses.push(Isometry3::from_parts(Translation3::from(l.offset), rot));
        }
        poses.push(Isometry3::from_parts(
            Translation3::from(self.model.tool),
            UnitQuaternion::identity(),
        ));
        poses
    }

    /// `/tf`: world to the body, then each link to the next.
    pub fn tf(&self, s: &StateV2, stamp: Time) -> Vec<TransformStamped> {
        let parents = std::iter::once(WORLD.to_string()).chain(self.frames.iter().cloned());
        self.body_poses(s)
            .iter()
            .zip(parents)
            .zip(&self.frames)
            .map(|((pose, parent), child)| TransformStamped {
                header: Header {
                    stamp,
                    frame_id: parent,
                },
                child_frame_id: child.clone(),
                transform: Transform {
                    translation: v3(&pose.translation.vector),
                    rotation: quat(&pose.rotation),
                },
            })
            .collect()
    }

    /// Pose in `world`, twist in the body frame (REP 105: the child frame's axes).
    pub fn odometry(&self, s: &StateV2, stamp: Time) -> Odometry {
        let q = attitude(s);
        let v_body = q.inverse() * V3::from(s.velocity);
        Odometry {
            header: header(stamp, WORLD),
            child_frame_id: self.role.to_string(),
            pose: PoseWithCovariance {
                pose: Pose {
                    position: v3(&V3::from(s.position)),
                    orientation: quat(&q),
                },
                covariance: UNKNOWN_COVARIANCE,
            },
            twist: TwistWithCovariance {
                twist: Twist {
                    linear: v3(&v_body),
                    angular: v3(&V3::from(s.omega)),
                },
                covariance: UNKNOWN_COVARIANCE,
            },
        }
    }

    pub fn joint_state(&self, s: &StateV2, stamp: Time) -> JointState {
        let n = self.model.n;
        JointState {
            header: header(stamp, ""),
            name: self.joints.clone(),
            position: s.q[..n].to_vec(),
            velocity: s.qd[..n].to_vec(),
            effort: Vec::new(),
        }
    }

    /// The wrench on the gripper by the object, in the gripper's own frame (at its origin).
    pub fn gripper_wrench(&self, s: &StateV2, stamp: Time) -> WrenchStamped {
        let world_to_gripper = self
            .body_poses(s)
            .iter()
            .fold(UnitQuaternion::identity(), |r, p| r * p.rotation)
            .inverse();
        let w = &s.wrench;
        WrenchStamped {
            header: header(stamp, self.frames.last().expect("gripper frame")),
            wrench: Wrench {
                force: v3(&(world_to_gripper * V3::new(w[0], w[1], w[2]))),
                torque: v3(&(world_to_gripper * V3::new(w[3], w[4], w[5]))),
            },
        }
    }

    /// The command as a body wrench (eq. 24's inputs: thrust along z, U2 and U3 on the arm
    /// length about x and y, U4 about z).
    pub fn command_wrench(&self, c: &CommandV1, stamp: Time) -> WrenchStamped {
        let l = self.model.arm_length;
        WrenchStamped {
            header: header(stamp, self.role),
            wrench: Wrench {
                force: Vector3 {
                    x: 0.0,
                    y: 0.0,
                    z: c.u[0],
                },
                torque: Vector3 {
                    x: l * c.u[1],
                    y: l * c.u[2],
                    z: c.u[3],
                },
            },
        }
    }

    /// The commanded joint torques, as a JointState's efforts.
    pub fn command_joints(&self, c: &CommandV1, stamp: Time) -> JointState {
        JointState {
            header: header(stamp, ""),
            name: self.joints.clone(),
            effort: c.tau[..self.model.n].to_vec(),
            ..JointState::default()
        }
    }

    /// The rotor speeds the mixer gives the command (rad/s), as a JointState's velocities.
    pub fn rotor_speeds(&self, c: &CommandV1, stamp: Time) -> JointState {
        JointState {
            header: header(stamp, self.role),
            name: self.rotors.clone(),
            velocity: self.mixer.mix(c.u).rotor_speed.to_vec(),
            ..JointState::default()
        }
    }
}

pub fn header(stamp: Time, frame: &str) -> Header {
    Header {
        stamp,
        frame_id: frame.to_string(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn frames_twist_and_gripper_wrench() {
        let p = uam_model::params::Params::paper();
        let v = Vehicle::new(uam_msg::Role::Leader, &p);
        // Yawed 90 deg, flying +x in the world: +x world is -y in the body.
        let half = std::f64::consts::FRAC_PI_4;
        let mut s = StateV2 {
            position: [1.0, 2.0, 3.0],
            quaternion: [half.cos(), 0.0, 0.0, half.sin()],
            velocity: [1.0, 0.0, 0.0],
            wrench: [0.0, 0.0, -2.0, 0.0, 0.0, 0.0],
            ..StateV2::ZERO
        };
        s.q[0] = std::f64::consts::FRAC_PI_2;
        let o = v.odometry(&s, Time::default());
        assert!((o.twist.twist.linear.y + 1.0).abs() < 1e-12, "{o:?}");
        assert_eq!(o.pose.pose.orientation.w, half.cos());
        let tf = v.tf(&s, Time::default());
        assert_eq!(tf.len(), v.frames.len());
        assert_eq!(tf[0].header.frame_id, "world");
        assert_eq!(tf[1].header.frame_id, "leader");
        assert_eq!(tf.last().unwrap().child_frame_id, "leader/gripper");
        // The pull keeps its size whatever frame it is expressed in.
        let w = v.gripper_wrench(&s, Time::default()).wrench.force;
        assert!(((w.x * w.x + w.y * w.y + w.z * w.z).sqrt() - 2.0).abs() < 1e-12);
    }
}
