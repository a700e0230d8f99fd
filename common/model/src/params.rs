//! Parameters: the paper's Table 1 as the embedded preset `paper`, a physically consistent
//! preset `rod`, and TOML files that override any subset of a preset (docs/MODEL.md).
//!
//! A file is merged onto the preset as TOML tables (arrays replace whole), then deserialised
//! with `deny_unknown_fields` and validated; every error names the field and the rule.

use serde::{Deserialize, Serialize};
use std::path::Path;

use crate::MAX_JOINTS;

#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    // The error chain prints the source after the path.
    #[error("{path}")]
    Io {
        path: String,
        source: std::io::Error,
    },
    #[error("{path}: {message}")]
    Parse { path: String, message: String },
    #[error("{field}: {message}")]
    Invalid { field: String, message: String },
    #[error("unknown preset `{0}` (expected `paper` or `rod`)")]
    UnknownPreset(String),
}

fn invalid(field: impl Into<String>, message: impl Into<String>) -> ConfigError {
    ConfigError::Invalid {
        field: field.into(),
        message: message.into(),
    }
}

/// The quadrotor body (Table 1 and eq. 24).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct UavParams {
    /// m_s, kg.
    pub mass: f64,
    /// Principal moments I_xx, I_yy, I_zz about the centre of mass, kg m^2.
    pub inertia: [f64; 3],
    /// l_a, m: rotor arm length (U2, U3 act on it).
    pub arm_length: f64,
    /// b, N s^2: thrust per squared rotor speed.
    pub thrust_coeff: f64,
    /// d, N m s^2: drag torque per squared rotor speed.
    pub drag_coeff: f64,
    /// Rotor speed limit, rad/s; saturation happens in rotor space.
    pub max_rotor_speed: f64,
}

/// One link of the arm: the joint that moves it and its rigid body.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LinkParams {
    /// Joint origin in the parent frame (the UAV body frame for the first link), m.
    pub joint_offset: [f64; 3],
    /// Joint axis in the parent frame (normalised on load).
    pub joint_axis: [f64; 3],
    /// kg.
    pub mass: f64,
    /// Centre of mass in the link frame, m.
    pub com: [f64; 3],
    /// Principal moments about the centre of mass, link-frame axes, kg m^2.
    pub inertia: [f64; 3],
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ArmParams {
    pub links: Vec<LinkParams>,
    /// Gripper point in the last link's frame, m.
    pub tool: [f64; 3],
    /// The paper's joint references, degrees: (90, 0) hangs the arm straight down.
    pub q_ref_deg: Vec<f64>,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ObjectModel {
    /// Massless 6x6 spring-damper between the grippers (the paper's 32 states).
    Spring,
    /// Rigid beam held at each end by a compliant grasp (44 states).
    Rigid,
    /// No object: the two UAMs fly free (the follower, feeling no wrench, holds its start).
    None,
}

impl std::str::FromStr for ObjectModel {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "spring" => Ok(ObjectModel::Spring),
            "rigid" => Ok(ObjectModel::Rigid),
            "none" => Ok(ObjectModel::None),
            _ => Err(format!(
                "unknown object model `{s}` (expected `rigid`, `spring` or `none`)"
            )),
        }
    }
}

/// The carried beam and how it is held.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ObjectParams {
    pub model: ObjectModel,
    /// m_l, kg.
    pub mass: f64,
    /// L, m: gripper to gripper, along the pair's y axis.
    pub length: f64,
    /// Side of the square cross-section, m.
    pub section: f64,
    /// E, Pa.
    pub youngs_modulus: f64,
    pub poisson_ratio: f64,
    /// Table 1's c_l (N s/m) and c_r (N m s/rad): the object damping C_o of the spring model.
    pub damping_linear: f64,
    pub damping_rotational: f64,
    /// Grasp (gripper to beam end) stiffness of the rigid model: translational N/m,
    /// rotational N m/rad.
    pub grasp_stiffness_linear: f64,
    pub grasp_stiffness_rotational: f64,
    /// Grasp damping: translational N s/m; rotational N m s/rad about the beam's x, y (long
    /// axis), z.
    pub grasp_damping_linear: f64,
    pub grasp_damping_rotational: [f64; 3],
}

/// Where the pair starts: hovering, arms at their references, beam level.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct InitParams {
    /// Leader UAV position, m; the follower starts `object.length` further along -y.
    pub leader_position: [f64; 3],
    pub yaw_deg: f64,
}

/// The RK4 physics step: `"auto"` (the plant picks the largest sub-step that divides the
/// control period and keeps every open-loop mode inside half of RK4's stability limit) or
/// seconds (must divide the period; still refused above the stability limit).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum PhysicsDt {
    Auto,
    Seconds(f64),
}

impl Serialize for PhysicsDt {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        match self {
            PhysicsDt::Auto => s.serialize_str("auto"),
            PhysicsDt::Seconds(x) => s.serialize_f64(*x),
        }
    }
}

impl<'de> Deserialize<'de> for PhysicsDt {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        #[derive(Deserialize)]
        #[serde(untagged)]
        enum Raw {
            Num(f64),
            Int(i64),
            Str(String),
        }
        match Raw::deserialize(d)? {
            Raw::Num(x) => Ok(PhysicsDt::Seconds(x)),
            Raw::Int(x) => Ok(PhysicsDt::Seconds(x as f64)),
            Raw::Str(s) if s == "auto" => Ok(PhysicsDt::Auto),
            Raw::Str(s) => Err(serde::de::Error::custom(format!(
                "`{s}`: expected \"auto\" or a step in seconds"
            ))),
        }
    }
}

impl std::fmt::Display for PhysicsDt {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            PhysicsDt::Auto => write!(f, "auto"),
            PhysicsDt::Seconds(x) => write!(f, "{x:.3e} s"),
        }
    }
}

/// Loop rates and integration.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TimingParams {
    /// Control rate of both controllers and the plant's publish rate, Hz.
    pub control_hz: f64,
    /// RK4 physics step: `"auto"` or seconds dividing the control period.
    pub physics_dt: PhysicsDt,
    /// A state or command older than this many control periods is stale.
    pub stale_periods: u32,
}

/// Gains of the model-based leader (eqs. 18-19) and the follower (eqs. 21-23); docs/MODEL.md gives every change.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ControlParams {
    /// Outer position loop: kp, kd per axis (x, y, z).
    pub pos_kp: [f64; 3],
    pub pos_kd: [f64; 3],
    /// Feedback-linearising attitude loop: roll/pitch kp, kd; yaw kp, kd.
    pub tilt_kp: f64,
    pub tilt_kd: f64,
    pub yaw_kp: f64,
    pub yaw_kd: f64,
    /// Largest tilt reference, rad.
    pub max_tilt: f64,
    /// Arm computed torque, eqs. (19)/(23): diagonal K_p, K_d (one per joint).
    pub arm_kp: Vec<f64>,
    pub arm_kd: Vec<f64>,
    /// Joint impedance added to both arms' computed torque, in torque units: stiffness
    /// (N m/rad) and damping (N m s/rad) per joint. Computed-torque gains are accelerations,
    /// so on light links (preset `rod`) they give almost no stiffness against the beam.
    pub arm_joint_stiffness: Vec<f64>,
    pub arm_joint_damping: Vec<f64>,
    /// Keep the arm vertical under the UAV's roll (q_d = q_ref - phi on the first joint).
    pub arm_roll_compensation: bool,
    /// Eq. (18) reaction-torque compensation on body x, y, z, with the `rigid` object.
    pub reaction_compensation: [bool; 3],
    /// The same with the `spring` object: its massless torsion spring (GJ/L, no grasp in
    /// series) locks the two UAVs' pitch so stiffly that compensating pitch saturates rotors.
    pub reaction_compensation_spring: [bool; 3],
    /// Leader arm, eq. (19): cancel the live measured gripper wrench on the joints
    /// (`-J^T F`, the paper); false: cancel only the wrench measured at the first state (the
    /// load share, held constant like the follower's tare) and let the joint impedance carry
    /// the rest.
    pub leader_arm_wrench_cancel: bool,
    /// Leader UAV, eq. (18): include the measured wrench's moment (base rows of `-J^T F`) in
    /// the reaction-torque compensation, not only the arm's inertial reaction.
    pub leader_reaction_wrench: bool,
    /// Low-pass cut-off for the leader's measured gripper z force in its thrust, Hz.
    pub leader_force_lpf_hz: f64,
    /// Follower admittance, eq. (21): beta (m/s per N), the pitch-torque gain (N per N m),
    /// wrench low-pass (Hz) and the yaw-rate clip (rad/s).
    pub beta: f64,
    pub follower_pitch_torque_gain: f64,
    pub follower_lpf_hz: f64,
    pub follower_max_yaw_rate: f64,
    /// Yaw row of the admittance: `psidot_d = beta * gain * dM_z` (1: the paper's beta in
    /// rad/s per N m, the same number as in m/s per N).
    pub follower_yaw_admittance_gain: f64,
    /// Virtual mass of the follower's admittance, kg: the velocity reference obeys
    /// `M v' + v / beta = F` (a mass on the paper's damper 1/beta, time constant M beta)
    /// instead of jumping to `beta F` each period; 0 gives eq. (21) as printed. A mass keeps
    /// the loop's high-frequency gain 1/M whatever beta is.
    pub follower_virtual_mass: f64,
    /// Share of the admittance's acceleration `v'` fed forward to Lee's controller (0..1).
    pub follower_acc_feedforward: f64,
    /// Follower Lee SE(3) gains: position, velocity, attitude (x, y, z), angular rate.
    pub lee_kx: [f64; 3],
    pub lee_kv: [f64; 3],
    pub lee_kr: [f64; 3],
    pub lee_kw: [f64; 3],
}

/// The Study II baseline: RotorS lee_position_controller with Pelican gains, plain joint PD.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BaselineParams {
    pub kx: [f64; 3],
    pub kv: [f64; 3],
    pub kr: [f64; 3],
    pub kw: [f64; 3],
    pub joint_kp: Vec<f64>,
    pub joint_kd: Vec<f64>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Params {
    pub uav: UavParams,
    pub arm: ArmParams,
    pub object: ObjectParams,
    pub init: InitParams,
    pub timing: TimingParams,
    pub control: ControlParams,
    pub baseline: BaselineParams,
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
            },
            control: ControlParams {
                // Tuned on the closed loop linearised at hover (`uam model modes
                // --closed-loop`, docs/MODEL.md): every mode damped on both presets and both
                // object models, and Study I's formation RMS <= 0.015 m.
                pos_kp: [2.0; 3],
                pos_kd: [4.0; 3],
                tilt_kp: 50.0,
                tilt_kd: 40.0,
                yaw_kp: 4.0,
                yaw_kd: 9.0,
                max_tilt: 0.5,
                arm_kp: vec![150.0, 150.0],
                arm_kd: vec![30.0, 30.0],
                arm_joint_stiffness: vec![16.0, 16.0],
                arm_joint_damping: vec![0.03, 0.03],
                arm_roll_compensation: true,
                reaction_compensation: [true, true, true],
                reaction_compensation_spring: [true, false, false],
                leader_arm_wrench_cancel: false,
                leader_reaction_wrench: true,
                leader_force_lpf_hz: 20.0,
                beta: 1.0,
                follower_pitch_torque_gain: 2.0,
                follower_lpf_hz: 20.0,
                follower_max_yaw_rate: 0.5,
                follower_yaw_admittance_gain: 0.9,
                follower_virtual_mass: 0.5,
                follower_acc_feedforward: 1.0,
                lee_kx: [2.0; 3],
                lee_kv: [5.0; 3],
                lee_kr: [115.0, 115.0, 5.0],
                lee_kw: [40.0, 40.0, 30.0],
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
        // The baseline's plain joint PD: kd = 0.2 on a 3e-4 kg m^2 link puts a mode at the
        // 500 Hz Nyquist limit of the 1 kHz loop (|z| = 1.2; Study II diverged at 0.27 s).
        p.baseline.joint_kd = vec![0.05, 0.05];
        p
    }

    pub fn preset(name: &str) -> Result<Params, ConfigError> {
        match name {
            "paper" => Ok(Params::paper()),
            "rod" => Ok(Params::rod()),
            other => Err(ConfigError::UnknownPreset(other.to_string())),
        }
    }

    /// A preset with a TOML file's values laid over it, validated.
    pub fn load(preset: &str, file: Option<&Path>) -> Result<Params, ConfigError> {
        let base = Params::preset(preset)?;
        let Some(path) = file else {
            base.validate()?;
            return Ok(base);
        };
        let shown = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|source| ConfigError::Io {
            path: shown.clone(),
            source,
        })?;
        Params::overlay(base, &text, &shown)
    }

    /// Lays `text` (TOML) over `base`; `origin` names the source in errors.
    pub fn overlay(base: Params, text: &str, origin: &str) -> Result<Params, ConfigError> {
        let parse = |message: String| ConfigError::Parse {
            path: origin.to_string(),
            message,
        };
        let user: toml::Table =
            toml::from_str(text).map_err(|e| parse(one_line(&e.to_string())))?;
        let mut merged = toml::Table::try_from(&base).map_err(|e| parse(e.to_string()))?;
        merge(&mut merged, user);
        let de = toml::Value::Table(merged);
        let p: Params = serde_path_to_error::deserialize(de).map_err(|e| {
            let path = e.path().to_string();
            parse(format!("{path}: {}", one_line(&e.into_inner().to_string())))
        })?;
        p.validate()?;
        Ok(p)
    }

    /// The resolved parameters as TOML (what a run hands its processes).
    pub fn to_toml(&self) -> String {
        toml::to_string(self).expect("parameters always serialise")
    }

    /// The object mass each UAM carries at hover (half the beam; 0 with no object).
    pub fn load_share_mass(&self) -> f64 {
        if self.object.model == ObjectModel::None {
            0.0
        } else {
            self.object.mass / 2.0
        }
    }

    pub fn n_joints(&self) -> usize {
        self.arm.links.len()
    }

    /// Control period in integer nanoseconds.
    pub fn control_period_ns(&self) -> u64 {
        (1e9 / self.timing.control_hz).round() as u64
    }

    /// Physics sub-steps per control period for a step of `dt` seconds.
    pub fn substeps_for(&self, dt: f64) -> u32 {
        (1.0 / (self.timing.control_hz * dt)).round() as u32
    }

    pub fn validate(&self) -> Result<(), ConfigError> {
        positive("uav.mass", self.uav.mass)?;
        inertia("uav.inertia", self.uav.inertia)?;
        positive("uav.arm_length", self.uav.arm_length)?;
        positive("uav.thrust_coeff", self.uav.thrust_coeff)?;
        positive("uav.drag_coeff", self.uav.drag_coeff)?;
        positive("uav.max_rotor_speed", self.uav.max_rotor_speed)?;
        let n = self.arm.links.len();
        if n == 0 || n > MAX_JOINTS {
            return Err(invalid(
                "arm.links",
                format!("{n} links; between 1 and {MAX_JOINTS} supported"),
            ));
        }
        for (i, l) in self.arm.links.iter().enumerate() {
            positive(&format!("arm.links[{i}].mass"), l.mass)?;
            inertia(&format!("arm.links[{i}].inertia"), l.inertia)?;
            finite(&format!("arm.links[{i}].joint_offset"), &l.joint_offset)?;
            finite(&format!("arm.links[{i}].com"), &l.com)?;
            let a = l.joint_axis;
            let norm = (a[0] * a[0] + a[1] * a[1] + a[2] * a[2]).sqrt();
            if !(norm.is_finite() && norm > 1e-9) {
                return Err(invalid(
                    format!("arm.links[{i}].joint_axis"),
                    "must be a non-zero finite vector",
                ));
            }
        }
        finite("arm.tool", &self.arm.tool)?;
        for (field, v) in [
            ("arm.q_ref_deg", &self.arm.q_ref_deg),
            ("control.arm_kp", &self.control.arm_kp),
            ("control.arm_kd", &self.control.arm_kd),
            (
                "control.arm_joint_stiffness",
                &self.control.arm_joint_stiffness,
            ),
            ("control.arm_joint_damping", &self.control.arm_joint_damping),
            ("baseline.joint_kp", &self.baseline.joint_kp),
            ("baseline.joint_kd", &self.baseline.joint_kd),
        ] {
            if v.len() != n {
                return Err(invalid(field, format!("{} values for {n} joints", v.len())));
            }
            finite(field, v)?;
        }
        let o = &self.object;
        positive("object.mass", o.mass)?;
        positive("object.length", o.length)?;
        positive("object.section", o.section)?;
        positive("object.youngs_modulus", o.youngs_modulus)?;
        if !(o.poisson_ratio > -1.0 && o.poisson_ratio < 0.5) {
            return Err(invalid(
                "object.poisson_ratio",
                format!("{} outside (-1, 0.5)", o.poisson_ratio),
            ));
        }
        non_negative("object.damping_linear", o.damping_linear)?;
        non_negative("object.damping_rotational", o.damping_rotational)?;
        positive("object.grasp_stiffness_linear", o.grasp_stiffness_linear)?;
        positive(
            "object.grasp_stiffness_rotational",
            o.grasp_stiffness_rotational,
        )?;
        non_negative("object.grasp_damping_linear", o.grasp_damping_linear)?;
        for (i, c) in o.grasp_damping_rotational.iter().enumerate() {
            non_negative(&format!("object.grasp_damping_rotational[{i}]"), *c)?;
        }
        finite("init.leader_position", &self.init.leader_position)?;
        finite("init.yaw_deg", &[self.init.yaw_deg])?;
        let t = &self.timing;
        positive("timing.control_hz", t.control_hz)?;
        if t.control_hz > 20_000.0 {
            return Err(invalid(
                "timing.control_hz",
                format!("{} Hz above 20 kHz", t.control_hz),
            ));
        }
        if let PhysicsDt::Seconds(dt) = t.physics_dt {
            positive("timing.physics_dt", dt)?;
            let ratio = 1.0 / (t.control_hz * dt);
            if ratio < 0.999 || (ratio - ratio.round()).abs() > 1e-6 {
                return Err(invalid(
                    "timing.physics_dt",
                    format!(
                        "{} s does not divide the control period {} s",
                        dt,
                        1.0 / t.control_hz
                    ),
                ));
            }
        }
        if t.stale_periods == 0 {
            return Err(invalid("timing.stale_periods", "must be at least 1"));
        }
        let c = &self.control;
        for (f, v) in [
            ("control.pos_kp", &c.pos_kp[..]),
            ("control.pos_kd", &c.pos_kd[..]),
            ("control.lee_kx", &c.lee_kx[..]),
            ("control.lee_kv", &c.lee_kv[..]),
            ("control.lee_kr", &c.lee_kr[..]),
            ("control.lee_kw", &c.lee_kw[..]),
            ("control.arm_kp", &c.arm_kp[..]),
            ("control.arm_kd", &c.arm_kd[..]),
            ("control.arm_joint_stiffness", &c.arm_joint_stiffness[..]),
            ("control.arm_joint_damping", &c.arm_joint_damping[..]),
            ("baseline.kx", &self.baseline.kx[..]),
            ("baseline.kv", &self.baseline.kv[..]),
            ("baseline.kr", &self.baseline.kr[..]),
            ("baseline.kw", &self.baseline.kw[..]),
        ] {
            for x in v {
                non_negative(f, *x)?;
            }
        }
        for (f, x) in [
            ("control.tilt_kp", c.tilt_kp),
            ("control.tilt_kd", c.tilt_kd),
            ("control.yaw_kp", c.yaw_kp),
            ("control.yaw_kd", c.yaw_kd),
            ("control.beta", c.beta),
        ] {
            non_negative(f, x)?;
        }
        positive("control.max_tilt", c.max_tilt)?;
        positive("control.leader_force_lpf_hz", c.leader_force_lpf_hz)?;
        positive("control.follower_lpf_hz", c.follower_lpf_hz)?;
        positive("control.follower_max_yaw_rate", c.follower_max_yaw_rate)?;
        non_negative("control.follower_virtual_mass", c.follower_virtual_mass)?;
        non_negative(
            "control.follower_yaw_admittance_gain",
            c.follower_yaw_admittance_gain,
        )?;
        non_negative(
            "control.follower_acc_feedforward",
            c.follower_acc_feedforward,
        )?;
        Ok(())
    }
}

fn one_line(s: &str) -> String {
    s.split_whitespace().collect::<Vec<_>>().join(" ")
}

fn merge(base: &mut toml::Table, over: toml::Table) {
    for (k, v) in over {
        match (base.get_mut(&k), v) {
            (Some(toml::Value::Table(b)), toml::Value::Table(o)) => merge(b, o),
            (_, v) => {
                base.insert(k, v);
            }
        }
    }
}

fn finite(field: &str, v: &[f64]) -> Result<(), ConfigError> {
    if v.iter().all(|x| x.is_finite()) {
        Ok(())
    } else {
        Err(invalid(field, "must be finite"))
    }
}

fn positive(field: &str, x: f64) -> Result<(), ConfigError> {
    if x.is_finite() && x > 0.0 {
        Ok(())
    } else {
        Err(invalid(field, format!("{x} must be positive")))
    }
}

fn non_negative(field: &str, x: f64) -> Result<(), ConfigError> {
    if x.is_finite() && x >= 0.0 {
        Ok(())
    } else {
        Err(invalid(field, format!("{x} must be non-negative")))
    }
}

/// Principal moments of a real body: positive and each at most the sum of the other two.
fn inertia(field: &str, m: [f64; 3]) -> Result<(), ConfigError> {
    for x in m {
        positive(field, x)?;
    }
    let [a, b, c] = m;
    let names = [
        (a, b, c, "A + B >= C"),
        (b, c, a, "B + C >= A"),
        (c, a, b, "C + A >= B"),
    ];
    for (p, q, r, rule) in names {
        if p + q < r * (1.0 - 1e-12) {
            return Err(invalid(
                field,
                format!("principal moments {a}, {b}, {c} violate {rule}"),
            ));
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn presets_validate() {
        Params::paper().validate().unwrap();
        Params::rod().validate().unwrap();
    }

    #[test]
    fn overlay_changes_one_field_and_keeps_the_rest() {
        let p = Params::overlay(Params::paper(), "[uav]\nmass = 1.5\n", "t.toml").unwrap();
        assert_eq!(p.uav.mass, 1.5);
        assert_eq!(p.uav.inertia, Params::paper().uav.inertia);
    }

    #[test]
    fn errors_name_the_field_and_rule() {
        let e = Params::overlay(
            Params::paper(),
            "[uav]\ninertia = [0.01, 0.01, 0.03]\n",
            "t",
        )
        .unwrap_err();
        assert_eq!(
            e.to_string(),
            "uav.inertia: principal moments 0.01, 0.01, 0.03 violate A + B >= C"
        );
        let e = Params::overlay(Params::paper(), "[uav]\nmas = 1.0\n", "t").unwrap_err();
        assert!(e.to_string().contains("mas"), "{e}");
        let e = Params::overlay(Params::paper(), "[uav]\nmass = \"heavy\"\n", "t").unwrap_err();
        assert!(e.to_string().contains("uav.mass"), "{e}");
        let e = Params::overlay(Params::paper(), "[object]\nmass = -1.0\n", "t").unwrap_err();
        assert_eq!(e.to_string(), "object.mass: -1 must be positive");
    }

    #[test]
    fn round_trips_through_toml() {
        let p = Params::rod();
        let q = Params::overlay(Params::paper(), &p.to_toml(), "t").unwrap();
        assert_eq!(p, q);
    }
}
