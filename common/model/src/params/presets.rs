//! The built-in presets: `paper` (Table 1 plus our choices for what it leaves open,
//! docs/MODEL.md) and `rod` (Table 1 with thin-rod link inertias).

use super::{
    ArmParams, BaselineParams, ConfigError, ControlParams, InitParams, LinkParams, ObjectModel,
    ObjectParams, Params, TimingParams, UavParams,
};

fn link(mass: f64, length: f64, inertia: [f64; 3], first: bool) -> LinkParams {
    // Links hang along their local -y; joint axes along body x, so the arm swings in the body
    // y-z plane. With q1 = 90 deg, R_x(q1) turns -y into -z: straight down.
    LinkParams {
        joint_offset: if first { [0.0; 3] } else { [0.0, -length, 0.0] },
        joint_axis: [1.0, 0.0, 0.0],
        mass,
        com: [0.0, -length / 2.0, 0.0],
        inertia,
    }
}

impl Params {
    /// The paper's Table 1 plus our choices for what it leaves open (docs/MODEL.md).
    pub fn paper() -> Params {
        Params {
            uav: UavParams {
                mass: 1.0,
                inertia: [0.01, 0.01, 0.02],
                arm_length: 0.21,
                thrust_coeff: 8e-5,
                drag_coeff: 1e-6,
                max_rotor_speed: 838.0,
            },
            arm: ArmParams {
                links: vec![
                    link(0.1, 0.1, [0.02; 3], true),
                    link(0.1, 0.1, [0.02; 3], false),
                ],
                tool: [0.0, -0.1, 0.0],
                q_ref_deg: vec![90.0, 0.0],
            },
            object: ObjectParams {
                model: ObjectModel::Rigid,
                mass: 0.8,
                length: 1.0,
                section: 0.02,
                youngs_modulus: 1e10,
                poisson_ratio: 0.3,
                damping_linear: 0.2,
                damping_rotational: 0.2,
                grasp_stiffness_linear: 2e4,
                grasp_stiffness_rotational: 50.0,
                grasp_damping_linear: 20.0,
                grasp_damping_rotational: [0.2, 0.02, 0.2],
            },
            init: InitParams {
                leader_position: [0.0, 0.5, 2.0],
                yaw_deg: 0.0,
            },
            timing: TimingParams {
                control_hz: 1000.0,
                physics_dt: 0.25e-3,
                stale_periods: 3,
            },
            control: ControlParams {
                pos_kp: [4.0; 3],
                pos_kd: [4.0; 3],
                tilt_kp: 100.0,
                tilt_kd: 18.0,
                yaw_kp: 6.0,
                yaw_kd: 5.0,
                max_tilt: 0.5,
                arm_kp: vec![100.0, 100.0],
                arm_kd: vec![20.0, 20.0],
                arm_roll_compensation: true,
                reaction_compensation: [true, true, false],
                reaction_compensation_spring: [true, false, false],
                leader_force_lpf_hz: 20.0,
                beta: 1.0,
                follower_pitch_torque_gain: 6.0,
                follower_lpf_hz: 10.0,
                follower_max_yaw_rate: 0.5,
                lee_kx: [4.0; 3],
                lee_kv: [4.0; 3],
                lee_kr: [100.0, 100.0, 16.0],
                lee_kw: [18.0, 18.0, 8.0],
            },
            baseline: BaselineParams {
                kx: [4.0; 3],
                kv: [2.7; 3],
                kr: [1.0, 1.0, 0.035],
                kw: [0.22, 0.22, 0.01],
                // A plain PD between a 0.01 kg m^2 body and 0.04 kg m^2 of links: kd = 20 puts a
                // real mode near -2500 1/s, beyond a 1 kHz loop (diverged in 0.7 s at hover).
                joint_kp: vec![2.0, 2.0],
                joint_kd: vec![0.2, 0.2],
            },
        }
    }

    /// Table 1 with link inertias of a thin rod (m l^2 / 12 across, m r^2 / 2 along, r = 5 mm).
    pub fn rod() -> Params {
        let mut p = Params::paper();
        for l in &mut p.arm.links {
            let len = 0.1;
            let across = l.mass * len * len / 12.0;
            let along = l.mass * 0.005 * 0.005 / 2.0;
            l.inertia = [across, along, across];
        }
        p
    }

    pub fn preset(name: &str) -> Result<Params, ConfigError> {
        match name {
            "paper" => Ok(Params::paper()),
            "rod" => Ok(Params::rod()),
            other => Err(ConfigError::UnknownPreset(other.to_string())),
        }
    }
}
