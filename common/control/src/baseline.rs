//! The Study II baseline: RotorS' lee_position_controller with the Pelican gains (position 4,
//! velocity 2.7, attitude (1, 1, 0.035), angular rate (0.22, 0.22, 0.01)) and a plain joint
//! PD, no model terms. RotorS divides its position gains by the vehicle mass and its attitude
//! gains by the inertia; its mass parameter here is the UAM plus its half of the beam, the
//! one number any tuned controller carrying a payload is given.

use nalgebra::{Matrix3, Vector3};

use super::lee::{lee, LeeGains};
use super::{Actuation, Measured};
use crate::reference::Reference;
use uam_model::params::Params;
use uam_model::UamModel;

#[derive(Debug, Clone)]
pub struct Baseline {
    gains: LeeGains,
    mass: f64,
    inertia: Matrix3<f64>,
    arm_length: f64,
    q_ref: Vec<f64>,
    kp: Vec<f64>,
    kd: Vec<f64>,
}

impl Baseline {
    pub fn new(p: &Params) -> Baseline {
        let b = &p.baseline;
        let mass =
            p.uav.mass + p.arm.links.iter().map(|l| l.mass).sum::<f64>() + p.load_share_mass();
        let inertia = Vector3::from(p.uav.inertia);
        Baseline {
            gains: LeeGains {
                kx: Vector3::from(b.kx) / mass,
                kv: Vector3::from(b.kv) / mass,
                kr: Vector3::from(b.kr).component_div(&inertia),
                kw: Vector3::from(b.kw).component_div(&inertia),
                max_tilt: p.control.max_tilt,
            },
            mass,
            inertia: Matrix3::from_diagonal(&inertia),
            arm_length: p.uav.arm_length,
            q_ref: p.arm.q_ref_deg.iter().map(|d| d.to_radians()).collect(),
            kp: b.joint_kp.clone(),
            kd: b.joint_kd.clone(),
        }
    }

    pub fn step(&mut self, model: &UamModel, m: &Measured, r: &Reference, cmd: &mut Actuation) {
        let out = lee(
            &self.gains,
            self.mass,
            &self.inertia,
            m,
            &r.position,
            &r.velocity,
            &r.acceleration,
            r.yaw,
            r.yaw_rate,
            &Vector3::zeros(),
        );
        cmd.u = [
            out.thrust,
            out.torque.x / self.arm_length,
            out.torque.y / self.arm_length,
            out.torque.z,
        ];
        for k in 0..model.n {
            cmd.tau[k] = self.kp[k] * (self.q_ref[k] - m.q[k]) - self.kd[k] * m.nu[6 + k];
        }
        cmd.ref_position = [r.position.x, r.position.y, r.position.z];
        cmd.ref_yaw = r.yaw;
    }
}
