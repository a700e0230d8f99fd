//! The leader/follower pair coupled through the carried object (eq. 17; docs/MODEL.md).
//!
//! State layout (flat, fixed size): for each UAM `[p (3), quat wxyz (4), q (MAX_JOINTS),
//! v_E (3), omega_B (3), qdot (MAX_JOINTS)]`, then the beam `[p (3), quat (4), v (3),
//! omega_body (3)]` (unused by the `spring` model). Quaternions are integrated as 4-vectors
//! and renormalised after each step.

use nalgebra::{Matrix3, UnitQuaternion, Vector3};

use super::object::{beam_inertia, cantilever_stiffness, series, Section, Spring6};
use super::uam::forward_dynamics_kinematics_done;
use super::{Mat6, UamData, UamModel, Vec6, VecU, G, NV};
use crate::params::{ObjectModel, Params};
use crate::MAX_JOINTS;

mod state;

pub use state::{normalize, BeamView, PairState, UamView, BEAM_NX, NX, UAM_NX};
use state::{quat_rate, BEAM, OFF_Q, OFF_QD, OFF_V};

/// The immutable pair: two UAM models, the object, and the rest poses of its springs.
#[derive(Debug, Clone)]
pub struct PairModel {
    pub uam: [UamModel; 2],
    pub object: ObjectModel,
    pub object_mass: f64,
    pub beam_inertia: Matrix3<f64>,
    /// Its inverse, once (identity if singular), not per derivative.
    beam_inertia_inv: Matrix3<f64>,
    /// Beam-frame vectors from the beam centre to its leader (+y) and follower (-y) ends.
    pub beam_end: [Vector3<f64>; 2],
    /// Rigid model: grasp springs (beam-end to gripper), each in series with its half beam.
    pub grasp: [Spring6; 2],
    /// Rigid model: rest orientation of the beam relative to each gripper.
    pub grasp_rest: [UnitQuaternion<f64>; 2],
    /// Spring model: the paper's K_o, C_o between the grippers.
    pub spring: Spring6,
    /// Spring model: rest pose of the follower gripper in the leader gripper's frame, and the
    /// spring's axes relative to the leader gripper.
    pub spring_rest_rot: UnitQuaternion<f64>,
    pub spring_rest_offset: Vector3<f64>,
    pub spring_frame_in_leader: UnitQuaternion<f64>,
    /// Initial state, including the beam's static sag.
    pub initial: PairState,
}

/// Preallocated workspace of the pair.
#[derive(Debug, Clone)]
pub struct PairData {
    pub uam: [UamData; 2],
    /// Wrench exerted on each gripper by the object (world, at the gripper): what a wrist F/T
    /// sensor measures.
    pub wrench: [Vec6; 2],
    /// Beam centre-of-mass acceleration (rigid model; zero for spring).
    pub beam_acc: Vector3<f64>,
}

impl PairData {
    pub fn new(m: &PairModel) -> PairData {
        PairData {
            uam: [UamData::new(&m.uam[0]), UamData::new(&m.uam[1])],
            wrench: [Vec6::zeros(); 2],
            beam_acc: Vector3::zeros(),
        }
    }
}

impl PairModel {
    pub fn new(p: &Params) -> PairModel {
        let uam = UamModel::new(p);
        let o = &p.object;
        let section = Section::new(o);
        let half = o.length / 2.0;
        let lin = o.grasp_stiffness_linear;
        let rot = o.grasp_stiffness_rotational;
        let kg = Mat6::from_diagonal(&Vec6::new(lin, lin, lin, rot, rot, rot));
        let cg = Vec6::new(
            o.grasp_damping_linear,
            o.grasp_damping_linear,
            o.grasp_damping_linear,
            o.grasp_damping_rotational[0],
            o.grasp_damping_rotational[1],
            o.grasp_damping_rotational[2],
        );
        // Leader end at +y, follower end at -y of the beam frame.
        let grasp = [
            Spring6 {
                k: series(&kg, &cantilever_stiffness(&section, half, 1.0)),
                c: cg,
            },
            Spring6 {
                k: series(&kg, &cantilever_stiffness(&section, half, -1.0)),
                c: cg,
            },
        ];
        let (cl, cr) = (o.damping_linear, o.damping_rotational);
        // From the leader's gripper the beam runs along -y to the follower's.
        let spring = Spring6 {
            k: cantilever_stiffness(&section, o.length, -1.0),
            c: Vec6::new(cl, cl, cl, cr, cr, cr),
        };
        let mut m = PairModel {
            uam: [uam, uam],
            object: o.model,
            object_mass: o.mass,
            beam_inertia: beam_inertia(o),
            beam_inertia_inv: beam_inertia(o)
                .try_inverse()
                .unwrap_or_else(Matrix3::identity),
            beam_end: [Vector3::new(0.0, half, 0.0), Vector3::new(0.0, -half, 0.0)],
            grasp,
            grasp_rest: [UnitQuaternion::identity(); 2],
            spring,
            spring_rest_rot: UnitQuaternion::identity(),
            spring_rest_offset: Vector3::zeros(),
            spring_frame_in_leader: UnitQuaternion::identity(),
            initial: PairState::zeros(),
        };
        m.initial = m.build_initial(p);
        m
    }

    /// Hovering, arms at their references, beam level between the grippers; the rest poses are
    /// taken here, then the rigid beam settles to its static sag.
    fn build_initial(&mut self, p: &Params) -> PairState {
        let yaw = UnitQuaternion::from_euler_angles(0.0, 0.0, p.init.yaw_deg.to_radians());
        let leader = Vector3::from(p.init.leader_position);
        let follower = leader - yaw * Vector3::new(0.0, p.object.length, 0.0);
        let q: Vec<f64> = p.arm.q_ref_deg.iter().map(|d| d.to_radians()).collect();
        let mut x = PairState::zeros();
        UamView::set_pose(&mut x, 0, &leader, &yaw, &q);
        UamView::set_pose(&mut x, 1, &follower, &yaw, &q);
        let mut data = PairData::new(self);
        let g = self.grippers(&mut data, &x);
        let beam_centre = (g[0].0 + g[1].0) / 2.0;
        BeamView::set_pose(&mut x, &beam_centre, &yaw);
        for i in 0..2 {
            self.grasp_rest[i] = g[i].1.inverse() * yaw;
        }
        self.spring_rest_rot = g[0].1.inverse() * g[1].1;
        self.spring_rest_offset = g[0].1.inverse() * (g[1].0 - g[0].0);
        self.spring_frame_in_leader = g[0].1.inverse() * yaw;
        // The beam lands on both ends exactly, then sags to its static equilibrium (Newton).
        if self.object == ObjectModel::Rigid {
            for _ in 0..30 {
                let r = self.beam_residual(&mut data, &x);
                if r.norm() < 1e-13 {
                    break;
                }
                let mut jac = Mat6::zeros();
                let eps = 1e-6;
                for k in 0..6 {
                    let (mut xp, mut xm) = (x, x);
                    perturb_beam(&mut xp, k, eps);
                    perturb_beam(&mut xm, k, -eps);
                    let d = self.beam_residual(&mut data, &xp) - self.beam_residual(&mut data, &xm);
                    jac.set_column(k, &(d / (2.0 * eps)));
                }
                let step = jac.lu().solve(&(-r)).unwrap_or_else(Vec6::zeros);
                for k in 0..6 {
                    perturb_beam(&mut x, k, step[k]);
                }
            }
        }
        x
    }

    /// Net wrench on the beam at rest (force; torque in beam frame), for the static solve.
    fn beam_residual(&self, data: &mut PairData, x: &PairState) -> Vec6 {
        let mut dx = PairState::zeros();
        self.object_wrenches(data, x, &mut dx);
        let o = BEAM;
        Vec6::new(
            dx[o + 7],
            dx[o + 8],
            dx[o + 9],
            dx[o + 10],
            dx[o + 11],
            dx[o + 12],
        )
    }

    /// Gripper point and orientation of each UAM (runs kinematics).
    pub fn grippers(
        &self,
        data: &mut PairData,
        x: &PairState,
    ) -> [(Vector3<f64>, UnitQuaternion<f64>); 2] {
        let mut out = [(Vector3::zeros(), UnitQuaternion::identity()); 2];
        for (i, o) in out.iter_mut().enumerate() {
            let d = &mut data.uam[i];
            super::kinematics(
                &self.uam[i],
                d,
                &UamView::position(x, i),
                &UamView::attitude(x, i),
                &UamView::joints(x, i),
            );
            *o = (
                d.tool_position,
                UnitQuaternion::from_rotation_matrix(&nalgebra::Rotation3::from_matrix_unchecked(
                    d.tool_rotation,
                )),
            );
        }
        out
    }

    /// Object wrenches on both grippers into `data.wrench`; for the rigid model also the beam's
    /// derivative into `dx`. Needs `kinematics` and velocities of both UAMs.
    fn object_wrenches(&self, data: &mut PairData, x: &PairState, dx: &mut PairState) {
        let mut pg = [Vector3::zeros(); 2];
        let mut rg = [UnitQuaternion::identity(); 2];
        let mut vg = [Vector3::zeros(); 2];
        let mut wg = [Vector3::zeros(); 2];
        for i in 0..2 {
            let d = &mut data.uam[i];
            super::kinematics(
                &self.uam[i],
                d,
                &UamView::position(x, i),
                &UamView::attitude(x, i),
                &UamView::joints(x, i),
            );
            super::gripper_jacobian(&self.uam[i], d);
            let tw = d.jacobian * UamView::nu(x, i);
            pg[i] = d.tool_position;
            rg[i] = UnitQuaternion::from_rotation_matrix(
                &nalgebra::Rotation3::from_matrix_unchecked(d.tool_rotation),
            );
            vg[i] = Vector3::new(tw[0], tw[1], tw[2]);
            wg[i] = Vector3::new(tw[3], tw[4], tw[5]);
        }
        let weight = Vector3::new(0.0, 0.0, -self.object_mass * G);
        match self.object {
            ObjectModel::Spring => {
                let frame = (rg[0] * self.spring_frame_in_leader)
                    .to_rotation_matrix()
                    .into_inner();
                let w = self.spring.wrench(
                    &pg[0],
                    &rg[0],
                    &vg[0],
                    &wg[0],
                    &pg[1],
                    &rg[1],
                    &vg[1],
                    &wg[1],
                    &self.spring_rest_rot,
                    &self.spring_rest_offset,
                    &frame,
                );
                data.wrench = [w.on_a, w.on_b];
                // Each gripper also carries half the (massless model's) weight.
                for wr in &mut data.wrench {
                    wr[2] += weight.z / 2.0;
                }
                data.beam_acc = Vector3::zeros();
            }
            ObjectModel::None => {
                data.wrench = [Vec6::zeros(); 2];
                data.beam_acc = Vector3::zeros();
            }
            ObjectModel::Rigid => {
                let pb = BeamView::position(x);
                let rb = BeamView::attitude(x);
                let vb = BeamView::velocity(x);
                let wb_body = BeamView::omega_body(x);
                let rbm = rb.to_rotation_matrix().into_inner();
                let wb = rbm * wb_body;
                let mut force = weight;
                let mut torque = Vector3::zeros();
                for i in 0..2 {
                    let arm = rbm * self.beam_end[i];
                    let pe = pb + arm;
                    let ve = vb + wb.cross(&arm);
                    let w = self.grasp[i].wrench(
                        &pg[i],
                        &rg[i],
                        &vg[i],
                        &wg[i],
                        &pe,
                        &rb,
                        &ve,
                        &wb,
                        &self.grasp_rest[i],
                        &Vector3::zeros(),
                        &rbm,
                    );
                    data.wrench[i] = w.on_a;
                    let fe = Vector3::new(w.on_b[0], w.on_b[1], w.on_b[2]);
                    force += fe;
                    torque += Vector3::new(w.on_b[3], w.on_b[4], w.on_b[5]) + arm.cross(&fe);
                }
                let acc = force / self.object_mass;
                data.beam_acc = acc;
                let ib = self.beam_inertia;
                let wdot = self.beam_inertia_inv
                    * (rbm.transpose() * torque - wb_body.cross(&(ib * wb_body)));
                let o = BEAM;
                dx.fixed_rows_mut::<3>(o).copy_from(&vb);
                let qr = quat_rate(x, o + 3, &wb_body);
                for k in 0..4 {
                    dx[o + 3 + k] = qr[k];
                }
                dx.fixed_rows_mut::<3>(o + 7).copy_from(&acc);
                dx.fixed_rows_mut::<3>(o + 10).copy_from(&wdot);
            }
        }
    }

    /// The pair's state derivative under inputs `u` (per UAM `[U1..U4, tau]`, as produced by
    /// the rotors). Fills `data.wrench`. Returns `None` if a mass matrix is not positive-definite.
    pub fn derivative(
        &self,
        data: &mut PairData,
        x: &PairState,
        u: &[VecU; 2],
    ) -> Option<PairState> {
        let dx = self.sense(data, x);
        self.derivative_sensed(data, x, u, dx)
    }

    /// The input-independent half of [`derivative`](Self::derivative): kinematics and gripper
    /// Jacobians of both UAMs (left in `data.uam`), the object wrenches (`data.wrench`), and
    /// the beam's part of the state derivative (returned; the UAM rows are zero). What a tick
    /// senses; [`derivative_sensed`](Self::derivative_sensed) completes it without redoing it.
    pub fn sense(&self, data: &mut PairData, x: &PairState) -> PairState {
        let mut dx = PairState::zeros();
        self.object_wrenches(data, x, &mut dx);
        dx
    }

    /// Completes the derivative from what [`sense`](Self::sense) left at the same `x`
    /// (`data` untouched since): the forward dynamics of both UAMs under `u` (eq. 17).
    /// Bit-identical to [`derivative`](Self::derivative).
    pub fn derivative_sensed(
        &self,
        data: &mut PairData,
        x: &PairState,
        u: &[VecU; 2],
        mut dx: PairState,
    ) -> Option<PairState> {
        for i in 0..2 {
            let nu = UamView::nu(x, i);
            // object_wrenches left kinematics and the Jacobian current for this state.
            let nudot = forward_dynamics_kinematics_done(
                &self.uam[i],
                &mut data.uam[i],
                &nu,
                &u[i],
                &data.wrench[i],
            )?;
            let o = i * UAM_NX;
            dx.fixed_rows_mut::<3>(o).copy_from(&nu.fixed_rows::<3>(0));
            let qr = quat_rate(x, o + 3, &Vector3::new(nu[3], nu[4], nu[5]));
            for k in 0..4 {
                dx[o + 3 + k] = qr[k];
            }
            dx.fixed_rows_mut::<MAX_JOINTS>(o + OFF_Q)
                .copy_from(&nu.fixed_rows::<MAX_JOINTS>(6));
            dx.fixed_rows_mut::<6>(o + OFF_V)
                .copy_from(&nudot.fixed_rows::<6>(0));
            dx.fixed_rows_mut::<MAX_JOINTS>(o + OFF_QD)
                .copy_from(&nudot.fixed_rows::<MAX_JOINTS>(6));
        }
        Some(dx)
    }

    /// Inputs that hold the pair still at `x` (zero velocity): `B u = h - J^T F` row by row.
    /// Exact when the UAVs are level; used for trims, the hover test and open-loop modes.
    pub fn hover_inputs(&self, data: &mut PairData, x: &PairState) -> [VecU; 2] {
        let mut dx = PairState::zeros();
        self.object_wrenches(data, x, &mut dx);
        let mut out = [VecU::zeros(); 2];
        for (i, u) in out.iter_mut().enumerate() {
            let m = &self.uam[i];
            let d = &mut data.uam[i];
            let need = super::rnea::gravity(m, d) - {
                super::gripper_jacobian(m, d);
                d.jacobian.transpose() * data.wrench[i]
            };
            let thrust_dir = d.rotation.column(2).into_owned();
            u[0] = Vector3::new(need[0], need[1], need[2]).dot(&thrust_dir);
            u[1] = need[3] / m.arm_length;
            u[2] = need[4] / m.arm_length;
            u[3] = need[5];
            for k in 0..m.n {
                u[4 + k] = need[6 + k];
            }
        }
        out
    }

    /// Total linear and angular momentum (about the world origin) of the pair and beam.
    pub fn momentum(&self, data: &mut PairData, x: &PairState) -> (Vector3<f64>, Vector3<f64>) {
        let (mut lin, mut ang) = (Vector3::zeros(), Vector3::zeros());
        for i in 0..2 {
            let d = &mut data.uam[i];
            let p = UamView::position(x, i);
            super::kinematics(
                &self.uam[i],
                d,
                &p,
                &UamView::attitude(x, i),
                &UamView::joints(x, i),
            );
            super::crba(&self.uam[i], d);
            let h = d.mass_matrix * UamView::nu(x, i);
            let pl = Vector3::new(h[0], h[1], h[2]);
            let lp = d.rotation * Vector3::new(h[3], h[4], h[5]);
            lin += pl;
            ang += lp + p.cross(&pl);
        }
        if self.object == ObjectModel::Rigid {
            let pb = BeamView::position(x);
            let r = BeamView::attitude(x).to_rotation_matrix().into_inner();
            let pl = BeamView::velocity(x) * self.object_mass;
            lin += pl;
            ang += r * (self.beam_inertia * BeamView::omega_body(x)) + pb.cross(&pl);
        }
        (lin, ang)
    }
}

/// Moves the beam by a small pose increment: k < 3 translation, else rotation (world axes).
fn perturb_beam(x: &mut PairState, k: usize, eps: f64) {
    if k < 3 {
        x[BEAM + k] += eps;
    } else {
        let mut axis = Vector3::zeros();
        axis[k - 3] = eps;
        let r = UnitQuaternion::from_scaled_axis(axis) * BeamView::attitude(x);
        let p = BeamView::position(x);
        BeamView::set_pose(x, &p, &r);
    }
}

pub const _ASSERT_NV: () = assert!(NV == 6 + MAX_JOINTS);
