//! `my-follower`: an example of your own follower law as a process binary.
//!
//! Build it and fly it in place of the built-in follower:
//!
//! ```text
//! cargo build --release -p my-follower
//! uam run --follower-bin target/release/my-follower
//! ```
//!
//! The law is [`MyFollower::step`]: one [`Actuation`] (rotor inputs, joint torques, its
//! references) per [`Measured`] state. Everything else, the harness (`uam_node`) gives for
//! free: the command line the launcher passes, the iceoryx2 ports of the follower's own
//! services (never the leader's), validation of every state, lockstep answering or realtime
//! pacing, the command's header, sequence numbers and stamps, the HOLD when the state goes
//! stale, and the stats file of the deadline report (docs/CONTROLLERS.md).
//!
//! This law: an admittance on the tared, low-passed gripper wrench (v = beta F, the pitch
//! torque standing in for force along x; eq. 21), Lee's SE(3) controller on the resulting
//! reference with the load share fed forward, and a computed-torque arm holding the paper's
//! joint references with the first joint turned against the roll.

use std::process::ExitCode;

use clap::Parser;
use nalgebra::{Matrix3, UnitQuaternion, Vector3};

use uam_control::lee::{lee, LeeGains};
use uam_control::{
    arm_reference, computed_torque, wrench_generalised, Actuation, Controller, LowPass, Measured,
};
use uam_model::params::Params;
use uam_model::{UamData, UamModel};
use uam_msg::{Role, MAX_JOINTS};
use uam_node::ControllerArgs;

#[derive(Parser, Debug)]
#[command(name = "my-follower", about = "Example follower controller process")]
struct Args {
    #[command(flatten)]
    c: ControllerArgs,
}

/// What the hovering pair's wrench reading means: the raw wrench, the body torque and the
/// joint torques it produces (J^T F).
type Tare = ([f64; 6], Vector3<f64>, [f64; MAX_JOINTS]);

/// The controller's own state: model, filters, the tare and the admittance reference.
struct MyFollower {
    p: Params,
    model: UamModel,
    data: UamData,
    gains: LeeGains,
    inertia: Matrix3<f64>,
    dt: f64,
    wrench: LowPass<6>,
    tare: Option<Tare>,
    p_ref: Vector3<f64>,
    yaw_ref: f64,
}

impl MyFollower {
    fn new(p: &Params) -> MyFollower {
        let model = UamModel::new(p);
        let c = &p.control;
        let dt = p.control_period_s();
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
            data: UamData::new(&model),
            model,
            p: p.clone(),
        }
    }
}

impl Controller for MyFollower {
    fn step(&mut self, m: &Measured) -> Actuation {
        let c = &self.p.control;
        // Tare at the first state: the hovering pair's reading is the load share.
        let (tare, tare_body, tare_joints) = *self.tare.get_or_insert_with(|| {
            uam_model::kinematics(&self.model, &mut self.data, &m.position, &m.attitude, &m.q);
            let w = m.wrench;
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
        let w = self.wrench.update(&m.wrench);
        let heading = UnitQuaternion::from_euler_angles(0.0, 0.0, m.yaw);
        let df = heading.inverse() * Vector3::new(w[0] - tare[0], w[1] - tare[1], w[2] - tare[2]);
        let dm = heading.inverse() * Vector3::new(w[3] - tare[3], w[4] - tare[4], w[5] - tare[5]);
        // Admittance: the beam's push moves the reference (eq. 21; the pitch torque counts as
        // force along x, where the beam's drag shows as torque at the gripper).
        let v_d = heading
            * (Vector3::new(df.x + c.follower_pitch_torque_gain * dm.y, df.y, df.z) * c.beta);
        let yaw_rate = (c.beta * dm.z).clamp(-c.follower_max_yaw_rate, c.follower_max_yaw_rate);
        self.p_ref += v_d * self.dt;
        self.yaw_ref += yaw_rate * self.dt;
        let out = lee(
            &self.gains,
            self.model.total_mass,
            &self.inertia,
            m,
            &self.p_ref,
            &v_d,
            &Vector3::zeros(),
            self.yaw_ref,
            yaw_rate,
            &Vector3::new(0.0, 0.0, -tare[2]),
        );
        let la = self.p.uav.arm_length;
        let mut a = Actuation::ZERO;
        a.u = [
            out.thrust,
            (out.torque.x - tare_body.x) / la,
            out.torque.y / la,
            out.torque.z,
        ];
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
        for k in 0..self.model.n {
            a.tau[k] = tau[k] - tare_joints[k];
        }
        a.ref_position = self.p_ref.into();
        a.ref_yaw = self.yaw_ref;
        a
    }
}

fn main() -> ExitCode {
    let mut a = Args::parse();
    uam_node::exit((|| {
        // Started by hand with a run's plan (`--plan RUN/run.plan.toml`): its follower's part.
        a.c.apply_plan(Role::Follower).map_err(anyhow::Error::msg)?;
        let p = a.c.p.read_params().map_err(anyhow::Error::msg)?;
        let mut ctrl = MyFollower::new(&p);
        Ok(uam_node::serve_controller(
            &a.c,
            Role::Follower,
            &p,
            &mut ctrl,
        )?)
    })())
}
