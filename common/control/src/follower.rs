//! The follower UAM: knows only its own state and the wrench at its gripper.
//!
//! Eq. (21) admittance on the tared, low-passed wrench, on the channels a quadrotor can follow
//! (x, y, z, yaw; errata 10), integrated into a reference for Lee's SE(3) controller; eq. (22)
//! thrust with the tared load share; eq. (23) computed-torque arm without the wrench term.

use nalgebra::{Matrix3, UnitQuaternion, Vector3};

use super::lee::{lee, LeeGains};
use super::tare::{self, Tare};
use super::{
    arm_reference, computed_torque, wrench_generalised, Actuation, CommandFilter, Controller,
    Measured, WrenchFilter,
};
use uam_model::params::Params;
use uam_model::{UamData, UamModel};

#[derive(Debug, Clone)]
pub struct Follower {
    p: Params,
    model: UamModel,
    data: UamData,
    gains: LeeGains,
    inertia: Matrix3<f64>,
    dt: f64,
    wrench: WrenchFilter<6>,
    /// What the sensor reads while the pair hovers: the mean of the first samples
    /// (`wrench_tare_s`, raw samples) or the first state's.
    tare: Option<[f64; 6]>,
    taring: Tare<6>,
    /// The load share fed forward: the model's start load with raw samples (the tare holds
    /// the sensor's bias too, which fed forward would push the pair aside), else the tare.
    start_load: Option<[f64; 6]>,
    /// Its vertical force, N (eq. 22's load share).
    share_z: f64,
    p_ref: Vector3<f64>,
    /// Body torque the tared wrench puts on the UAV through the arm (its load share's moment).
    tare_torque: Vector3<f64>,
    /// Joint torques of the tared wrench, fed forward so the arm holds its share at rest.
    tare_joints: [f64; uam_msg::MAX_JOINTS],
    yaw_ref: f64,
    /// The admittance's velocity and yaw-rate references (its virtual mass's state).
    v_ref: Vector3<f64>,
    yaw_rate_ref: f64,
    /// The yaw torque command's low-pass (`yaw_torque_lpf_hz`).
    yaw_torque: CommandFilter,
}

impl Follower {
    pub fn new(p: &Params) -> Follower {
        let model = UamModel::new(p);
        let c = &p.control;
        let dt = p.control_period_s();
        Follower {
            gains: LeeGains {
                kx: Vector3::from(c.lee_kx),
                kv: Vector3::from(c.lee_kv),
                kr: Vector3::from(c.lee_kr),
                kw: Vector3::from(c.lee_kw),
                max_tilt: c.max_tilt,
            },
            inertia: Matrix3::from_diagonal(&Vector3::from(p.uav.inertia)),
            dt,
            wrench: WrenchFilter::new(c.follower_lpf_order, c.follower_lpf_hz, dt),
            tare: None,
            taring: Tare::new(if p.raw_samples() {
                tare::samples(c.wrench_tare_s, dt)
            } else {
                1
            }),
            start_load: p.raw_samples().then(|| tare::start_load(p)[1]),
            share_z: 0.0,
            p_ref: Vector3::zeros(),
            tare_torque: Vector3::zeros(),
            tare_joints: [0.0; uam_msg::MAX_JOINTS],
            yaw_ref: 0.0,
            v_ref: Vector3::zeros(),
            yaw_rate_ref: 0.0,
            // A noise filter: it acts on raw sensor samples only.
            yaw_torque: CommandFilter::new(
                if p.raw_samples() {
                    c.yaw_torque_lpf_hz
                } else {
                    0.0
                },
                dt,
            ),
            data: UamData::new(&model),
            model,
            p: p.clone(),
        }
    }
}

impl Follower {
    /// The tare, and what the load share does to the UAV and the joints at the current
    /// configuration.
    fn set_tare(&mut self, m: &Measured, tare: [f64; 6]) {
        self.tare = Some(tare);
        let share = self.start_load.unwrap_or(tare);
        self.share_z = share[2];
        uam_model::kinematics(&self.model, &mut self.data, &m.position, &m.attitude, &m.q);
        let g = wrench_generalised(
            &self.model,
            &mut self.data,
            &Vector3::new(share[0], share[1], share[2]),
            &Vector3::new(share[3], share[4], share[5]),
        );
        self.tare_torque = Vector3::new(g[3], g[4], g[5]);
        for k in 0..self.model.n {
            self.tare_joints[k] = g[6 + k];
        }
    }
}

impl Controller for Follower {
    fn step(&mut self, m: &Measured) -> Actuation {
        let mut cmd = Actuation::ZERO;
        let raw = m.wrench;
        if self.tare.is_none() {
            self.p_ref = m.position;
            self.yaw_ref = m.yaw;
        }
        if let Some(mean) = self.taring.update(&raw) {
            self.set_tare(m, mean);
        }
        let c = &self.p.control;
        let tare = self.tare.unwrap_or(raw);
        let w = self.wrench.update(&raw);
        // Tared wrench, turned into the follower's heading frame (x forward, y left, z up).
        let heading = UnitQuaternion::from_euler_angles(0.0, 0.0, m.yaw);
        let df = heading.inverse() * Vector3::new(w[0] - tare[0], w[1] - tare[1], w[2] - tare[2]);
        let dm = heading.inverse() * Vector3::new(w[3] - tare[3], w[4] - tare[4], w[5] - tare[5]);
        // eq. (21), the rows a quadrotor can follow; along x the beam's drag shows as pitch
        // torque at the gripper, not as force.
        let v_adm = heading
            * (Vector3::new(df.x + c.follower_pitch_torque_gain * dm.y, df.y, df.z) * c.beta);
        let yaw_adm = (c.beta * c.follower_yaw_admittance_gain * dm.z)
            .clamp(-c.follower_max_yaw_rate, c.follower_max_yaw_rate);
        // The admittance as a virtual mass-damper, M v' + v / beta = F, i.e. tau v' + v =
        // beta F with tau = M beta, discretised exactly over the period (M = 0 or beta = 0:
        // the printed law, v = beta F).
        let tau = c.follower_virtual_mass * c.beta;
        let k = if tau > 0.0 {
            1.0 - (-self.dt / tau).exp()
        } else {
            1.0
        };
        let a_d = (v_adm - self.v_ref) * (k / self.dt);
        self.v_ref += (v_adm - self.v_ref) * k;
        self.yaw_rate_ref += (yaw_adm - self.yaw_rate_ref) * k;
        let v_d = self.v_ref;
        let yaw_rate_d = self.yaw_rate_ref;
        self.p_ref += v_d * self.dt;
        self.yaw_ref += yaw_rate_d * self.dt;
        // eq. (22) via Lee SE(3): the load share is fed forward in thrust.
        let load = Vector3::new(0.0, 0.0, -self.share_z);
        let out = lee(
            &self.gains,
            self.model.total_mass,
            &self.inertia,
            m,
            &self.p_ref,
            &v_d,
            &(a_d * c.follower_acc_feedforward),
            self.yaw_ref,
            yaw_rate_d,
            &load,
        );
        let la = self.p.uav.arm_length;
        // The load share's moment is fed forward on the joint axis, like its force in thrust.
        let ff = -self.tare_torque;
        cmd.u = [
            out.thrust,
            (out.torque.x + ff.x) / la,
            out.torque.y / la,
            self.yaw_torque.update(out.torque.z),
        ];
        // eq. (23): computed torque, no wrench term.
        let (q_d, qd_d, qdd_d) = arm_reference(&self.p, m, out.omega_dot.x);
        let base = [
            out.acc.x,
            out.acc.y,
            out.acc.z,
            out.omega_dot.x,
            out.omega_dot.y,
            out.omega_dot.z,
        ];
        let (tau, _) = computed_torque(
            &self.model,
            &mut self.data,
            m,
            &base,
            &q_d,
            &qd_d,
            &qdd_d,
            &c.arm_kp,
            &c.arm_kd,
        );
        let imp = super::joint_impedance(&self.p, m, &q_d, &qd_d);
        for k in 0..self.model.n {
            cmd.tau[k] = tau[k] + imp[k] - self.tare_joints[k];
        }
        cmd.ref_position = [self.p_ref.x, self.p_ref.y, self.p_ref.z];
        cmd.ref_yaw = self.yaw_ref;
        cmd
    }
}

impl super::Internal for Follower {
    fn internal_states(&self) -> Vec<super::InternalState> {
        let mut v = Vec::new();
        for n in ["Fx", "Fy", "Fz", "Mx", "My", "Mz"] {
            for s in 0..self.wrench.states_per_channel() {
                v.push(super::InternalState {
                    name: format!("follower {n} filter {s}"),
                    scale: 1.0,
                    named: false,
                });
            }
        }
        for n in ["x", "y", "z"] {
            v.push(super::InternalState {
                name: format!("follower ref {n}"),
                scale: 1.0,
                named: true,
            });
        }
        v.push(super::InternalState {
            name: "follower ref yaw".into(),
            scale: 1.0,
            named: true,
        });
        for n in ["vx", "vy", "vz", "yaw rate"] {
            v.push(super::InternalState {
                name: format!("follower ref {n}"),
                scale: 1.0,
                named: false,
            });
        }
        if self.yaw_torque.is_on() {
            v.push(super::InternalState {
                name: "follower yaw torque filter".into(),
                scale: 1.0,
                named: false,
            });
        }
        v
    }
    fn internal(&self, out: &mut Vec<f64>) {
        self.wrench.states(out);
        out.extend_from_slice(self.p_ref.as_slice());
        out.push(self.yaw_ref);
        out.extend_from_slice(self.v_ref.as_slice());
        out.push(self.yaw_rate_ref);
        self.yaw_torque.states(out);
    }
    fn set_internal(&mut self, x: &[f64]) {
        let n = 6 * self.wrench.states_per_channel();
        self.wrench.set_states(&x[..n]);
        let x = &x[n..];
        self.p_ref = Vector3::new(x[0], x[1], x[2]);
        self.yaw_ref = x[3];
        self.v_ref = Vector3::new(x[4], x[5], x[6]);
        self.yaw_rate_ref = x[7];
        self.yaw_torque.set_states(&x[8..]);
    }
}
