//! The leader UAM: the paper's model-based controller, eq. (18) for the UAV and computed
//! torque eq. (19) for the arm, with the errata and the changes of docs/MODEL.md; or the Study II
//! baseline.

use nalgebra::Vector3;

use super::baseline::Baseline;
use super::{
    arm_reference, computed_torque, tilt_reference, wrap, wrench_generalised, Actuation,
    CommandFilter, Controller, LeaderLaw, LowPass, Measured, WrenchFilter,
};
use crate::reference::Reference;
use crate::scenario::Scenario;
use crate::shaper::Shaper;
use crate::tare::{self, Tare, Zero};
use crate::yaw_shaper::YawShaper;
use uam_model::params::{ObjectModel, Params};
use uam_model::{UamData, UamModel, G};
use uam_msg::MAX_JOINTS;

/// A reference slower than this (m/s, m/s^2) rests: the position integral may act.
const REST: f64 = 1e-3;
/// ... and only while the vehicle is slower than this, m/s: it holds against a steady force,
/// it does not wind up on a step's approach.
const REST_SPEED: f64 = 0.05;

#[derive(Debug, Clone)]
pub struct Leader {
    p: Params,
    law: LeaderLaw,
    model: UamModel,
    data: UamData,
    scenario: Scenario,
    force_z: LowPass<1>,
    /// The whole measured wrench, low-passed (second order) when `whole_wrench`: what the
    /// reaction compensation and the thrust read.
    wrench: WrenchFilter<6>,
    /// `leader_wrench_filter`, or raw samples with `leader_raw_wrench_lpf_hz`.
    whole_wrench: bool,
    baseline: Baseline,
    /// The wrist sensor zeroed against the start's load, with raw samples only (the truth
    /// needs none): read as it comes, its bias (up to 0.2 N on the realistic preset) went
    /// into the thrust and sank the pair 2-3 cm until the slow position integral took it up.
    zero: Option<Zero>,
    /// Joint torques of the wrench measured at the start (the arm's load share).
    tare_joints: [f64; MAX_JOINTS],
    /// Its mean over the first samples (`wrench_tare_s`, raw samples) or the first state's.
    taring: Tare<MAX_JOINTS>,
    /// The position loop's integral term, m/s^2 (`pos_ki`).
    integral: Vector3<f64>,
    /// The yaw loop's integral term, rad/s^2 (`yaw_ki`).
    yaw_integral: f64,
    /// The yaw torque command's low-pass (`yaw_torque_lpf_hz`).
    yaw_torque: CommandFilter,
    /// The compensation's own low-passes, on the arm's inertial roll reaction
    /// (`leader_roll_reaction_lpf_hz`) and the measured wrench's yaw moment
    /// (`leader_yaw_compensation_lpf_hz`); on only where that axis is compensated.
    roll_reaction: CommandFilter,
    yaw_compensation: CommandFilter,
    /// The scenario's reference made flyable (`ref_max_speed`, `ref_max_acc`).
    shaper: Shaper,
    /// Its yaw within the turn the rotors' drag can give (`ref_max_yaw_torque`).
    yaw_shaper: YawShaper,
}

impl Leader {
    pub fn new(p: &Params, scenario: Scenario, law: LeaderLaw) -> Leader {
        let model = UamModel::new(p);
        let dt = p.control_period_s();
        // Raw sensor samples: the noise filters act (with the truth they would only add lag).
        let raw = p.raw_samples();
        let raw_wrench = raw && p.control.leader_raw_wrench_lpf_hz > 0.0;
        let wrench_cutoff = if raw_wrench {
            p.control.leader_raw_wrench_lpf_hz
        } else {
            p.control.leader_force_lpf_hz
        };
        Leader {
            p: p.clone(),
            law,
            data: UamData::new(&model),
            model,
            scenario,
            force_z: LowPass::new(p.control.leader_force_lpf_hz, dt),
            wrench: WrenchFilter::new(2, wrench_cutoff, dt),
            whole_wrench: p.control.leader_wrench_filter || raw_wrench,
            baseline: Baseline::new(p),
            zero: raw.then(|| {
                Zero::new(
                    tare::start_load(p)[0],
                    tare::samples(p.control.wrench_tare_s, dt),
                )
            }),
            tare_joints: [0.0; MAX_JOINTS],
            taring: Tare::new(if raw {
                tare::samples(p.control.wrench_tare_s, dt)
            } else {
                1
            }),
            integral: Vector3::zeros(),
            yaw_integral: 0.0,
            yaw_torque: raw_filter(raw, p.control.yaw_torque_lpf_hz, dt),
            shaper: Shaper::new(&p.control, dt),
            yaw_shaper: YawShaper::new(p),
            roll_reaction: raw_filter(
                raw && compensated(p)[0],
                p.control.leader_roll_reaction_lpf_hz,
                dt,
            ),
            yaw_compensation: raw_filter(
                raw && compensated(p)[2],
                p.control.leader_yaw_compensation_lpf_hz,
                dt,
            ),
        }
    }

    /// The integral terms after this period's error. A position axis integrates while the
    /// reference rests and the axis is within `pos_i_zone` of it, held within `pos_i_max`, at
    /// a rate that falls to zero as the vehicle's speed reaches `REST_SPEED` (neither a
    /// moving reference nor a step's approach winds it up). For x and y that is the whole
    /// reference and speed (integrating one while the other steps winds it up on the
    /// pair's coupling: Study I's leader RMS 0.511 -> 0.520 m); z waits only for its own,
    /// so it keeps holding the thrust's bias (the F/T sensor's, up to 0.2 N) through a
    /// sideways step instead of sagging 3 cm until Study I ends. The yaw integral the same
    /// way on the whole reference and speed, while the yaw rests too and is within
    /// `yaw_i_zone` of its reference. The taper keeps the law continuous in the state: a
    /// switch would make the run depend on the integration step at the period it flips in.
    fn integrate(&mut self, e: &Vector3<f64>, e_yaw: f64, r: &Reference, velocity: &Vector3<f64>) {
        let c = &self.p.control;
        let dt = self.p.control_period_s();
        let all_moving = !rests(r);
        let z_moving = r.velocity.z.abs() > REST || r.acceleration.z.abs() > REST;
        for k in 0..3 {
            let (speed, moving) = if k == 2 {
                (velocity.z.abs(), z_moving)
            } else {
                (velocity.norm(), all_moving)
            };
            let rest = 1.0 - speed / REST_SPEED;
            if !moving && rest > 0.0 && e[k].abs() < c.pos_i_zone {
                self.integral[k] = (self.integral[k] + rest * c.pos_ki[k] * e[k] * dt)
                    .clamp(-c.pos_i_max, c.pos_i_max);
            }
        }
        let rest = 1.0 - velocity.norm() / REST_SPEED;
        if !all_moving && rest > 0.0 && r.yaw_rate.abs() <= REST && e_yaw.abs() < c.yaw_i_zone {
            self.yaw_integral =
                (self.yaw_integral + rest * c.yaw_ki * e_yaw * dt).clamp(-c.yaw_i_max, c.yaw_i_max);
        }
    }

    /// The acceleration that carries the team's nominal load along the reference `r`: the
    /// object's mass and the follower's admittance (`M v' + v / beta = F`, eq. 21 with its
    /// virtual mass) ask `(m_o + M) a + v / beta` of the leader's gripper when the follower
    /// tracks its admittance. Only along the object (the pair's y axis, turned by the
    /// reference's yaw): across it the follower's admittance is driven mostly by the moment
    /// its arm's lever makes of the sideways pull (the pitch-torque row), and vertically the
    /// thrust already reads the measured load. From the reference only: at rest it is zero
    /// and the loop is the same.
    fn load_feedforward(&self, r: &Reference) -> Vector3<f64> {
        let c = &self.p.control;
        if c.leader_load_feedforward == 0.0 || self.p.object.model == ObjectModel::None {
            return Vector3::zeros();
        }
        let mass = self.p.object.mass + c.follower_virtual_mass;
        let damping = if c.beta > 0.0 { 1.0 / c.beta } else { 0.0 };
        let force = r.acceleration * mass + r.velocity * damping;
        let along = Vector3::new(-r.yaw.sin(), r.yaw.cos(), 0.0);
        along * (along.dot(&force) * c.leader_load_feedforward / self.model.total_mass)
    }

    /// Eqs. (18)-(19): outer position PD to tilt references, feedback-linearising attitude
    /// loop, RNE reaction compensation on the joint axis, load share in thrust, computed-torque
    /// arm with the measured gripper wrench term.
    fn model_law(&mut self, m: &Measured, cmd: &mut Actuation) {
        let given = self.scenario.reference(m.t);
        let r = self.shaper.shape(&given, &m.position);
        let r = self.yaw_shaper.shape(&r);
        let e = m.position - r.position;
        let ed = m.velocity - r.velocity;
        let e_yaw = wrap(m.yaw - r.yaw);
        self.integrate(&e, e_yaw, &r, &m.velocity);
        let c = &self.p.control;
        let acc = r.acceleration + self.load_feedforward(&r)
            - Vector3::from(c.pos_kp).component_mul(&e)
            - Vector3::from(c.pos_kd).component_mul(&ed)
            - self.integral;
        let (roll_d, pitch_d) = tilt_reference(&acc, r.yaw, c.max_tilt);
        let ib = self.p.uav.inertia;
        let la = self.p.uav.arm_length;
        let w = m.omega;
        // Commanded body angular accelerations (body rates stand in for Euler rates: errata 2).
        let wdot = Vector3::new(
            -c.tilt_kd * w.x - c.tilt_kp * (m.roll - roll_d),
            -c.tilt_kd * w.y - c.tilt_kp * (m.pitch - pitch_d),
            -c.yaw_kd * (w.z - r.yaw_rate) - c.yaw_kp * e_yaw - self.yaw_integral,
        );
        let (q_d, qd_d, qdd_d) = arm_reference(&self.p, m, wdot.x);
        let (tau, reaction) = computed_torque(
            &self.model,
            &mut self.data,
            m,
            &[acc.x, acc.y, acc.z, wdot.x, wdot.y, wdot.z],
            &q_d,
            &qd_d,
            &qdd_d,
            &c.arm_kp,
            &c.arm_kd,
        );
        let imp = super::joint_impedance(&self.p, m, &q_d, &qd_d);
        // A wrist F/T sensor's noise would go straight into the yaw torque (whose authority is
        // tiny) through the reaction compensation: with `whole_wrench` the measured wrench
        // is low-passed before the thrust and the compensation read it.
        let measured = match self.zero.as_mut() {
            Some(z) => z.apply(&m.wrench, rests(&r)),
            None => m.wrench,
        };
        let (force, torque, fz) = if self.whole_wrench {
            let w = self.wrench.update(&measured);
            (
                Vector3::new(w[0], w[1], w[2]),
                Vector3::new(w[3], w[4], w[5]),
                w[2],
            )
        } else {
            let fz = self.force_z.update(&[measured[2]])[0];
            let [fx, fy, fz_raw, tx, ty, tz] = measured;
            (Vector3::new(fx, fy, fz_raw), Vector3::new(tx, ty, tz), fz)
        };
        let jf = wrench_generalised(&self.model, &mut self.data, &force, &torque);
        let tilt = (m.roll.cos() * m.pitch.cos()).max(0.3);
        let a = [
            (ib[1] - ib[2]) / ib[0],
            (ib[2] - ib[0]) / ib[1],
            (ib[0] - ib[1]) / ib[2],
        ];
        // eq. (18): feedback linearisation; reaction torques as torques (errata 4: / l_a only).
        let mut u = [
            (self.model.total_mass * (acc.z + G) - fz) / tilt,
            ib[0] / la * (wdot.x - a[0] * w.y * w.z),
            ib[1] / la * (wdot.y - a[1] * w.x * w.z),
            ib[2] * (wdot.z - a[2] * w.x * w.y),
        ];
        // The arm's reaction on the body includes the load it carries: the RNE's backward
        // recursion starts from the measured gripper wrench (paper Sec. II.A), i.e. the base
        // rows of -J^T F add to the inertial reaction.
        let compensate = compensated(&self.p);
        let wr = if c.leader_reaction_wrench { 1.0 } else { 0.0 };
        if compensate[0] {
            let r = self.roll_reaction.update(reaction[3]);
            u[1] += (r - wr * jf[3]) / la;
        }
        if compensate[1] {
            u[2] += (reaction[4] - wr * jf[4]) / la;
        }
        if compensate[2] {
            u[3] += reaction[5] - self.yaw_compensation.update(wr * jf[5]);
        }
        let mut cancel = [0.0; MAX_JOINTS];
        for k in 0..self.model.n {
            cancel[k] = jf[6 + k];
        }
        if let Some(mean) = self.taring.update(&cancel) {
            self.tare_joints = mean;
        }
        if !c.leader_arm_wrench_cancel {
            cancel = self.tare_joints;
        }
        u[3] = self.yaw_torque.update(u[3]);
        cmd.u = u;
        for k in 0..self.model.n {
            // eq. (19): cancel what the measured wrench does to the joints.
            cmd.tau[k] = tau[k] + imp[k] - cancel[k];
        }
        // The reference it was given (what its error is judged against), not the shaped path.
        cmd.ref_position = [given.position.x, given.position.y, given.position.z];
        cmd.ref_yaw = given.yaw;
    }
}

impl Leader {
    /// Flies `r` from the next step on instead of the scenario's reference.
    pub fn steer(&mut self, r: Reference) {
        self.scenario.live = Some(r);
    }

    /// The scenario's reference at `t` (what [`Leader::steer`] overrides).
    pub fn reference(&self, t: f64) -> Reference {
        self.scenario.reference(t)
    }
}

impl Controller for Leader {
    fn step(&mut self, m: &Measured) -> Actuation {
        let mut cmd = Actuation::ZERO;
        match self.law {
            LeaderLaw::Model => self.model_law(m, &mut cmd),
            LeaderLaw::Baseline => {
                let r = self.scenario.reference(m.t);
                self.baseline.step(&self.model, m, &r, &mut cmd);
            }
        }
        cmd
    }
}

/// Whether reference `r` rests: slower than [`REST`] in speed and acceleration.
fn rests(r: &Reference) -> bool {
    r.velocity.norm() <= REST && r.acceleration.norm() <= REST
}

/// A filter for raw samples: at `hz` when `on`, else a pass-through (with the truth it would
/// only add lag).
fn raw_filter(on: bool, hz: f64, dt: f64) -> CommandFilter {
    CommandFilter::new(if on { hz } else { 0.0 }, dt)
}

/// Which body axes (roll, pitch, yaw) the leader's reaction compensation acts on.
fn compensated(p: &Params) -> [bool; 3] {
    match p.object.model {
        ObjectModel::Spring => p.control.reaction_compensation_spring,
        _ => p.control.reaction_compensation,
    }
}

impl super::Internal for Leader {
    // Only the filter in use carries state (an idle one would show as a neutral mode).
    fn internal_states(&self) -> Vec<super::InternalState> {
        let names: Vec<String> = if self.whole_wrench {
            (0..12)
                .map(|k| format!("leader wrench filter {k}"))
                .collect()
        } else {
            vec!["leader force-z filter".into()]
        };
        let mut v: Vec<_> = names
            .into_iter()
            .map(|name| super::InternalState {
                name,
                scale: 1.0,
                named: false,
            })
            .collect();
        for (k, a) in ["x", "y", "z"].iter().enumerate() {
            if self.p.control.pos_ki[k] > 0.0 {
                v.push(super::InternalState {
                    name: format!("leader position integral {a}"),
                    scale: 1.0,
                    named: true,
                });
            }
        }
        if self.p.control.yaw_ki > 0.0 {
            v.push(super::InternalState {
                name: "leader yaw integral".into(),
                scale: 1.0,
                named: true,
            });
        }
        for (f, name) in [
            (&self.yaw_torque, "leader yaw torque filter"),
            (&self.roll_reaction, "leader roll reaction filter"),
            (&self.yaw_compensation, "leader yaw compensation filter"),
        ] {
            if f.is_on() {
                v.push(super::InternalState {
                    name: name.into(),
                    scale: 1.0,
                    named: false,
                });
            }
        }
        v
    }
    fn internal(&self, out: &mut Vec<f64>) {
        if self.whole_wrench {
            self.wrench.states(out);
        } else {
            out.push(self.force_z.y[0]);
        }
        for k in 0..3 {
            if self.p.control.pos_ki[k] > 0.0 {
                out.push(self.integral[k]);
            }
        }
        if self.p.control.yaw_ki > 0.0 {
            out.push(self.yaw_integral);
        }
        self.yaw_torque.states(out);
        self.roll_reaction.states(out);
        self.yaw_compensation.states(out);
    }
    fn set_internal(&mut self, x: &[f64]) {
        let n = if self.whole_wrench {
            self.wrench.set_states(&x[..12]);
            12
        } else {
            self.force_z.y[0] = x[0];
            1
        };
        let mut i = n;
        for k in 0..3 {
            if self.p.control.pos_ki[k] > 0.0 {
                self.integral[k] = x[i];
                i += 1;
            }
        }
        if self.p.control.yaw_ki > 0.0 {
            self.yaw_integral = x[i];
            i += 1;
        }
        i += self.yaw_torque.set_states(&x[i..]);
        i += self.roll_reaction.set_states(&x[i..]);
        self.yaw_compensation.set_states(&x[i..]);
    }
}
