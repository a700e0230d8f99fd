//! What Foxglove's 3D panel draws, built from one [`Sample`] and the model's geometry:
//! `foxglove.FrameTransforms` (each UAV, every arm link, the gripper and the beam) and two
//! `foxglove.SceneUpdate`s: the fixed geometry (quadrotor body, arm links as cylinders,
//! gripper, the beam as a box) and what changes with the data (four rotors shaded by speed,
//! the gripper wrenches as arrows). The entities sit in their own frames, so the transforms
//! move them; the fixed ones need sending only now and then.

use foxglove::messages::{FrameTransform, FrameTransforms, SceneUpdate};
use nalgebra::{Unit, UnitQuaternion, Vector3};

use super::entities::{align, beam, body, gripper, link, quat, rotors, stamp, v3, wrench};
pub use super::entities::{rotor_position, FORCE_SCALE_M_PER_N, TORQUE_SCALE_M_PER_NM};
use super::row::Sample;
use uam_model::params::Params;
use uam_model::{kinematics, UamData, UamModel, MAX_JOINTS};

/// The two UAMs' frame prefixes (and their `/tf` parents' children).
pub const UAMS: [&str; 2] = ["leader", "follower"];

/// Frame names of one UAM with `n` joints: body, link1..linkn, gripper.
pub fn uam_frames(uam: &str, n: usize) -> Vec<String> {
    let mut f = vec![uam.to_string()];
    f.extend((1..=n).map(|k| format!("{uam}/link{k}")));
    f.push(format!("{uam}/gripper"));
    f
}

/// Every frame on `/tf`, in the order each message lists them.
pub fn all_frames(n: usize) -> Vec<String> {
    let mut f: Vec<String> = UAMS.iter().flat_map(|u| uam_frames(u, n)).collect();
    f.push("beam".into());
    f
}

/// The fixed geometry and a kinematics workspace (one per writer; nothing allocated per row
/// but the messages themselves).
pub struct SceneBuilder {
    model: UamModel,
    data: Box<UamData>,
    frames: Vec<String>,
    beam_length: f64,
    beam_section: f64,
    has_beam: bool,
    /// Cylinder of each link in its own frame: from the joint to the next joint (or the tool).
    link_ends: [Vector3<f64>; MAX_JOINTS],
}

const UAM_COLOR: [[f64; 3]; 2] = [[0.12, 0.47, 0.71], [1.0, 0.5, 0.05]];

impl SceneBuilder {
    pub fn new(p: &Params) -> SceneBuilder {
        let model = UamModel::new(p);
        let n = model.n;
        let mut link_ends = [Vector3::zeros(); MAX_JOINTS];
        for (k, end) in link_ends.iter_mut().enumerate().take(n) {
            *end = if k + 1 < n {
                model.links[k + 1].offset
            } else {
                model.tool
            };
        }
        SceneBuilder {
            data: Box::new(UamData::new(&model)),
            model,
            frames: all_frames(n),
            beam_length: p.object.length,
            beam_section: p.object.section,
            has_beam: p.object.model != uam_model::params::ObjectModel::None,
            link_ends,
        }
    }

    pub fn n_joints(&self) -> usize {
        self.model.n
    }

    /// The gripper's world position of UAM `i` in `s`.
    pub fn gripper(&mut self, s: &Sample, i: usize) -> Vector3<f64> {
        let u = &s.sides[i];
        let att = UnitQuaternion::from_euler_angles(u.rpy[0], u.rpy[1], u.rpy[2]);
        kinematics(
            &self.model,
            &mut self.data,
            &Vector3::from(u.position),
            &att,
            &u.q,
        );
        self.data.tool_position
    }

    /// The beam's orientation: its long (x) axis along the line from the follower's gripper to
    /// the leader's (the trajectory holds the beam's position only; its roll about that line is
    /// not drawn).
    pub fn beam_rotation(&mut self, s: &Sample) -> UnitQuaternion<f64> {
        let d = self.gripper(s, 0) - self.gripper(s, 1);
        align(Vector3::x(), d)
    }

    /// Every frame's transform to its parent at `ns` (epoch ns).
    pub fn transforms(&mut self, s: &Sample, ns: u64) -> FrameTransforms {
        let n = self.model.n;
        let mut out = Vec::with_capacity(self.frames.len());
        let mut f = 0;
        let mut push = |out: &mut Vec<FrameTransform>, parent: &str, p, q| {
            out.push(FrameTransform {
                timestamp: stamp(ns),
                parent_frame_id: parent.to_string(),
                child_frame_id: self.frames[f].clone(),
                translation: Some(v3(&p)),
                rotation: Some(quat(&q)),
            });
            f += 1;
        };
        for u in &s.sides {
            let att = UnitQuaternion::from_euler_angles(u.rpy[0], u.rpy[1], u.rpy[2]);
            push(&mut out, "world", Vector3::from(u.position), att);
            for k in 0..n {
                let l = &self.model.links[k];
                let parent = out[out.len() - 1].child_frame_id.clone();
                let rot = UnitQuaternion::from_axis_angle(&Unit::new_normalize(l.axis), u.q[k]);
                push(&mut out, &parent, l.offset, rot);
            }
            let parent = out[out.len() - 1].child_frame_id.clone();
            push(
                &mut out,
                &parent,
                self.model.tool,
                UnitQuaternion::identity(),
            );
        }
        let beam = self.beam_rotation(s);
        out.push(FrameTransform {
            timestamp: stamp(ns),
            parent_frame_id: "world".into(),
            child_frame_id: "beam".into(),
            translation: Some(v3(&Vector3::from(s.beam_position))),
            rotation: Some(quat(&beam)),
        });
        FrameTransforms { transforms: out }
    }

    /// What changes with the data at `ns`: the rotors (shaded by speed) and the gripper
    /// wrench arrows; each entity replaces the one of the same id.
    pub fn scene(&mut self, s: &Sample, ns: u64) -> SceneUpdate {
        let arm = self.model.arm_length;
        let mut entities = Vec::new();
        for (i, name) in UAMS.iter().enumerate() {
            let u = &s.sides[i];
            let max = self.model.max_rotor_speed;
            entities.push(rotors(ns, name, UAM_COLOR[i], arm, &u.spin, max));
            let at = self.gripper(s, i);
            entities.push(wrench(ns, name, at, u.force, u.torque));
        }
        SceneUpdate {
            deletions: vec![],
            entities,
        }
    }

    /// What never changes, each entity in its own frame (the transforms move it): the
    /// bodies, the arm links, the grippers and the beam.
    pub fn fixed(&self, ns: u64) -> SceneUpdate {
        let arm = self.model.arm_length;
        let mut entities = Vec::new();
        for (i, name) in UAMS.iter().enumerate() {
            entities.push(body(ns, name, UAM_COLOR[i], arm));
            for (k, end) in self.link_ends[..self.model.n].iter().enumerate() {
                entities.push(link(ns, name, k, *end));
            }
            entities.push(gripper(ns, name, UAM_COLOR[i]));
        }
        if self.has_beam {
            entities.push(beam(ns, self.beam_length, self.beam_section));
        }
        SceneUpdate {
            deletions: vec![],
            entities,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Matrix3;

    fn sample(rpy: [f64; 3], q: [f64; 2]) -> Sample {
        let mut s = Sample {
            n_joints: 2,
            ..Sample::default()
        };
        for (i, u) in s.sides.iter_mut().enumerate() {
            u.position = [0.3, 0.5 - i as f64, 2.0];
            u.rpy = rpy;
            u.q[..2].copy_from_slice(&q);
            u.force = [1.0, -2.0, 3.0];
        }
        s
    }

    fn iso(t: &FrameTransform) -> nalgebra::Isometry3<f64> {
        let (p, q) = (t.translation.unwrap(), t.rotation.unwrap());
        nalgebra::Isometry3::from_parts(
            nalgebra::Translation3::new(p.x, p.y, p.z),
            UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(q.w, q.x, q.y, q.z)),
        )
    }

    #[test]
    fn body_rotation_is_the_zyx_euler_attitude() {
        let (r, p, y) = (0.3_f64, -0.2_f64, 1.1_f64);
        let mut b = SceneBuilder::new(&Params::paper());
        let tf = b.transforms(&sample([r, p, y], [1.2, 0.3]), 7);
        let from_q = iso(&tf.transforms[0])
            .rotation
            .to_rotation_matrix()
            .into_inner();
        let (sr, cr) = r.sin_cos();
        let (sp, cp) = p.sin_cos();
        let (sy, cy) = y.sin_cos();
        #[rustfmt::skip]
        let zyx = Matrix3::new(
            cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr,
            sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr,
            -sp, cp * sr, cp * cr,
        );
        assert!((from_q - zyx).abs().max() < 1e-12, "{from_q} vs {zyx}");
        assert_eq!(tf.transforms[0].timestamp.unwrap().total_nanos(), 7);
    }

    #[test]
    fn the_frame_tree_puts_each_gripper_where_the_kinematics_does() {
        let mut b = SceneBuilder::new(&Params::paper());
        let s = sample([0.1, -0.3, 0.7], [1.4, -0.6]);
        let tf = b.transforms(&s, 0);
        let names: Vec<&str> = tf
            .transforms
            .iter()
            .map(|t| t.child_frame_id.as_str())
            .collect();
        assert_eq!(names, all_frames(2));
        for (i, uam) in UAMS.iter().enumerate() {
            // Compose child-to-parent transforms up to the world.
            let mut frame = format!("{uam}/gripper");
            let mut pose = nalgebra::Isometry3::identity();
            while frame != "world" {
                let t = tf
                    .transforms
                    .iter()
                    .find(|t| t.child_frame_id == frame)
                    .unwrap();
                pose = iso(t) * pose;
                frame = t.parent_frame_id.clone();
            }
            let want = b.gripper(&s, i);
            assert!(
                (pose.translation.vector - want).norm() < 1e-12,
                "{uam}: {} vs {want}",
                pose.translation.vector
            );
        }
        // The beam's long axis runs from the follower's gripper to the leader's.
        let beam = iso(tf.transforms.last().unwrap());
        let d = (b.gripper(&s, 0) - b.gripper(&s, 1)).normalize();
        assert!((beam.rotation * Vector3::x() - d).norm() < 1e-12);
    }

    #[test]
    fn wrench_arrows_are_scaled_in_newtons() {
        let mut b = SceneBuilder::new(&Params::paper());
        let s = sample([0.0; 3], [1.5, 0.0]);
        let scene = b.scene(&s, 0);
        let w = scene
            .entities
            .iter()
            .find(|e| e.id == "leader/wrench")
            .unwrap();
        let f = w.arrows[0].shaft_length + w.arrows[0].head_length;
        let norm = 14f64.sqrt();
        assert!((f - norm * FORCE_SCALE_M_PER_N).abs() < 1e-12, "{f}");
        let rotors = scene
            .entities
            .iter()
            .find(|e| e.id == "follower/rotors")
            .unwrap();
        assert_eq!(rotors.cylinders.len(), 4);
        let fixed = b.fixed(0);
        let beam = fixed.entities.iter().find(|e| e.id == "beam").unwrap();
        assert_eq!(beam.cubes[0].size.unwrap().x, Params::paper().object.length);
        // Each entity is in one of the two, never both.
        for e in &scene.entities {
            assert!(fixed.entities.iter().all(|f| f.id != e.id), "{}", e.id);
        }
    }
}
