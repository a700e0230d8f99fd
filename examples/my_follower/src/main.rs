//! `my-follower`: an example of your own follower law as a process binary.
//!
//! Build it and fly it in place of the built-in follower:
//!
//! ```text
//! cargo build --release -p my-follower
//! uam run --follower-bin target/release/my-follower
//! ```
//!
//! The law is [`MyFollower::step`]; everything else, the harness gives for free: the command
//! line the launcher passes, the iceoryx2 ports of the follower's own services (never the
//! leader's), validation of every state, lockstep answering or realtime pacing, holds when
//! the state goes stale, stamps, and the stats file of the deadline report
//! (docs/CONTROLLERS.md).
//!
//! This law: an admittance on the tared, low-passed gripper wrench (v = beta F, the pitch
//! torque standing in for force along x; eq. 21), Lee's SE(3) controller on the resulting
//! reference with the load share fed forward, and a computed-torque arm holding the paper's
//! joint references with the first joint turned against the roll.

use std::process::ExitCode;

use clap::Parser;
use nalgebra::{Matrix3, UnitQuaternion, Vector3};

use uam_common::cli::{self, ControllerArgs};
use uam_common::config::Params;
use uam_common::control::lee::{lee, LeeGains};
use uam_common::control::{
    answer, arm_reference, computed_torque, hold_from, wrench_generalised, Controller, LowPass,
    Measured,
};
use uam_common::ipc::End;
use uam_common::model::{UamData, UamModel, G};
use uam_common::msg::{CommandV1, Role, StateV1, MAX_JOINTS};

#[derive(Parser, Debug)]
#[command(name = "my-follower", about = "Example follower controller process")]
struct Args {
    #[command(flatten)]
    c: ControllerArgs,
    /// Which role this process plays; the launcher passes `follower`.
    #[arg(long, default_value = "follower")]
    role: String,
}

/// The controller's own state: model, filters, the tare and the admittance reference.
struct MyFollower {
    p: Params,
    model: UamModel,
    data: UamData,
    gains: LeeGains,
    inertia: Matrix3<f64>,
    dt: f64,
    wrench: LowPass<6>,
    tare: Option<([f64; 6], Vector3<f64>, [f64; MAX_JOINTS])>,
    p_ref: Vector3<f64>,
    yaw_ref: f64,
    seq: u64,
    last: CommandV1,
    hover_thrust: f64,
}

impl MyFollower {
    fn new(p: &Params) -> MyFollower {
        let model = UamModel::new(p);
        let c = &p.control;
        let dt = 1.0 / p.timing.control_hz;
        MyFollower {
            gains: LeeGains {
                kx: Vector3::from(c.lee_kx),
                kv: Vector3::from(c.lee_kv),
                kr: Vector3::from(c.lee_kr),
                kw: Vector3::from(c.lee_kw),
                max_tilt: c.max_tilt,
            },
            inertia: Matrix3::from_diagonal(&Vector3::from(p.uav.inertia)),
            dt,
            wrench: LowPass::new(c.follower_lpf_hz, dt),
            tare: None,
            p_ref: Vector3::zeros(),
            yaw_ref: 0.0,
            seq: 0,
            last: CommandV1 {
                role: Role::Follower as u32,
                n_joints: p.n_joints() as u32,
                ..CommandV1::ZERO
            },
            hover_thrust: (model.total_mass + p.object.mass / 2.0) * G,
            data: UamData::new(&model),
            model,
            p: p.clone(),
        }
    }
}

impl Controller for MyFollower {
    fn step(&mut self, s: &StateV1) -> CommandV1 {
        self.seq += 1;
        let mut cmd = answer(Role::Follower, self.model.n, self.seq, s);
        let m = Measured::from(s);
        let c = &self.p.control;
        // Tare at the first state: the hovering pair's reading is the load share.
        let (tare, tare_body, tare_joints) = *self.tare.get_or_insert_with(|| {
            uam_common::model::kinematics(
                &self.model,
                &mut self.data,
                &m.position,
                &m.attitude,
                &m.q,
            );
            let w = s.wrench;
            let g = wrench_generalised(
                &self.model,
                &mut self.data,
                &Vector3::new(w[0], w[1], w[2]),
                &Vector3::new(w[3], w[4], w[5]),
            );
            self.p_ref = m.position;
            self.yaw_ref = m.yaw;
            let mut joints = [0.0; MAX_JOINTS];
            joints[..self.model.n].copy_from_slice(&g.as_slice()[6..6 + self.model.n]);
            (w, Vector3::new(g[3], g[4], g[5]), joints)
        });
        let w = self.wrench.update(&s.wrench);
        let heading = UnitQuaternion::from_euler_angles(0.0, 0.0, m.yaw);
        let df = heading.inverse() * Vector3::new(w[0] - tare[0], w[1] - tare[1], w[2] - tare[2]);
        let dm = heading.inverse() * Vector3::new(w[3] - tare[3], w[4] - tare[4], w[5] - tare[5]);
        // Admittance: the beam's push moves the reference.
        let v_d = heading
            * (Vector3::new(df.x + c.follower_pitch_torque_gain * dm.y, df.y, df.z) * c.beta);
        let yaw_rate = (c.beta * dm.z).clamp(-c.follower_max_yaw_rate, c.follower_max_yaw_rate);
        self.p_ref += v_d * self.dt;
        self.yaw_ref += yaw_rate * self.dt;
        let out = lee(
            &self.gains,
            self.model.total_mass,
            &self.inertia,
            &m,
            &self.p_ref,
            &v_d,
            &Vector3::zeros(),
            self.yaw_ref,
            yaw_rate,
            &Vector3::new(0.0, 0.0, -tare[2]),
        );
        let la = self.p.uav.arm_length;
        cmd.u = [
            out.thrust,
            (out.torque.x - tare_body.x) / la,
            out.torque.y / la,
            out.torque.z,
        ];
        let (q_d, qd_d, qdd_d) = arm_reference(&self.p, &m, out.omega_dot.x);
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
            &m,
            &base,
            &q_d,
            &qd_d,
            &qdd_d,
            &c.arm_kp,
            &c.arm_kd,
        );
        for k in 0..self.model.n {
            cmd.tau[k] = tau[k] - tare_joints[k];
        }
        cmd.ref_position = self.p_ref.into();
        cmd.ref_yaw = self.yaw_ref;
        self.last = cmd;
        cmd
    }

    fn hold(&mut self, last: &StateV1) -> CommandV1 {
        self.seq += 1;
        self.last = hold_from(&self.last, self.hover_thrust, self.seq, last);
        self.last
    }
}

fn run(a: &Args) -> Result<End, String> {
    if a.role != "follower" {
        return Err(format!("--role {}: this example is a follower", a.role));
    }
    let p = a.c.params()?;
    let mut ctrl = MyFollower::new(&p);
    a.c.serve(Role::Follower, &p, &mut ctrl)
        .map_err(|e| e.to_string())
}

fn main() -> ExitCode {
    cli::exit(run(&Args::parse()))
}
