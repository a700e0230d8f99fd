//! The embedded presets: `paper` (the paper's Table 1 plus our choices for what it leaves
//! open) and `rod` (Table 1 with physically consistent link inertias).

use super::{
    ActuatorParams, ArmParams, BaselineParams, ControlParams, InitParams, LinkParams, ObjectModel,
    ObjectParams, Params, PhysicsDt, SensorParams, TimingParams, UavParams,
};

/// The embedded parameter sets, by name (`--preset`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Preset {
    /// The paper's Table 1 plus our choices for what it leaves open.
    Paper,
    /// Table 1 with physically consistent link inertias.
    Rod,
}

impl Preset {
    pub fn name(self) -> &'static str {
        match self {
            Preset::Paper => "paper",
            Preset::Rod => "rod",
        }
    }

    pub fn params(self) -> Params {
        match self {
            Preset::Paper => Params::paper(),
            Preset::Rod => Params::rod(),
        }
    }
}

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
                physics_dt: PhysicsDt::Auto,
                stale_periods: 3,
                actuation_delay_periods: 0,
            },
            control: ControlParams {
                // Tuned on the closed loop linearised at hover (`uam model modes
                // --closed-loop`, docs/MODEL.md): every mode damped on both presets and both
                // object models, and Study I's formation RMS <= 0.015 m. The attitude loop's
                // stiffness holds a hover on noisy sensors (with kp 50 the pair wanders ~15 mm
                // on them); a stiffer position loop (3) settles Study I's steps within 5 s but
                // saturates half the plausible builds of `uam sweep` (docs/MODEL.md).
                pos_kp: [2.0; 3],
                pos_kd: [4.0; 3],
                // Holds a hover against a force the law does not model (an F/T sensor's bias),
                // integrating only at rest (docs/MODEL.md, "Position integral").
                pos_ki: [0.5; 3],
                pos_i_zone: 0.5,
                pos_i_max: 1.0,
                ref_max_speed: [0.0; 3],
                ref_max_acc: [0.0; 3],
                // A turn within the yaw moment the rotors' drag can give beside holding the
                // pair: 0.1 rad/s on Table 1's beam, slower on a longer one (docs/MODEL.md,
                // "Yaw shaping").
                ref_max_yaw_torque: 0.1,
                ref_max_yaw_acc: 0.2,
                tilt_kp: 150.0,
                tilt_kd: 42.0,
                yaw_kp: 3.3,
                yaw_kd: 11.7,
                // Holds the heading against a steady yaw moment, integrating only at rest
                // (docs/MODEL.md, "Yaw integral").
                yaw_ki: 1.5,
                yaw_i_zone: 0.1,
                yaw_i_max: 0.5,
                max_tilt: 0.5,
                arm_kp: vec![150.0, 150.0],
                arm_kd: vec![20.0, 20.0],
                arm_joint_stiffness: vec![16.0, 16.0],
                arm_joint_damping: vec![0.047, 0.047],
                arm_roll_compensation: true,
                reaction_compensation: [true, true, true],
                reaction_compensation_spring: [true, false, false],
                leader_arm_wrench_cancel: false,
                leader_reaction_wrench: true,
                // The whole measured wrench, second order, before thrust and compensation:
                // lagging rotors cannot realise its fast part, and fed to them raw it grows a
                // mode on the spring object (docs/MODEL.md, "Leader wrench filter").
                leader_wrench_filter: true,
                leader_force_lpf_hz: 6.0,
                // What a flight controller puts between raw sensor samples and its rotors
                // (docs/MODEL.md, "Filters for raw samples"); with the truth they are off.
                gyro_lpf_hz: 50.0,
                yaw_torque_lpf_hz: 1.0,
                leader_roll_reaction_lpf_hz: 1.0,
                leader_yaw_compensation_lpf_hz: 0.6,
                leader_raw_wrench_lpf_hz: 8.0,
                joint_rate_lpf_hz: 60.0,
                wrench_tare_s: 0.1,
                beta: 1.0,
                follower_pitch_torque_gain: 1.75,
                follower_lpf_hz: 28.0,
                follower_lpf_order: 2,
                follower_max_yaw_rate: 0.5,
                follower_yaw_admittance_gain: 0.88,
                follower_virtual_mass: 0.63,
                follower_acc_feedforward: 1.0,
                leader_load_feedforward: 1.0,
                lee_kx: [2.0; 3],
                lee_kv: [2.7; 3],
                lee_kr: [130.0, 130.0, 6.1],
                lee_kw: [40.0, 40.0, 30.3],
            },
            baseline: BaselineParams {
                kx: [4.0; 3],
                kv: [2.7; 3],
                kr: [1.0, 1.0, 0.035],
                kw: [0.22, 0.22, 0.01],
                // A plain PD between a 0.01 kg m^2 body and 0.04 kg m^2 of links: kd = 20 puts a
                // real mode near -2500 1/s, beyond a 1 kHz loop (diverged in 0.7 s at hover).
                joint_kp: vec![16.0, 16.0],
                joint_kd: vec![0.2, 0.2],
            },
            sensors: SensorParams::ideal(),
            actuators: ActuatorParams::ideal(),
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
        // The baseline's plain joint PD: kd = 0.2 on a 3e-4 kg m^2 link puts a mode at the
        // 500 Hz Nyquist limit of the 1 kHz loop (|z| = 1.2; Study II diverged at 0.27 s).
        p.baseline.joint_kd = vec![0.05, 0.05];
        p
    }
}
