//! Parameters: the paper's Table 1 as the embedded preset `paper`, a physically consistent
//! preset `rod`, and TOML files that override any subset of a preset (docs/MODEL.md).
//!
//! A file is merged onto the preset as TOML tables (arrays replace whole), then deserialised
//! with `deny_unknown_fields` and validated; every error names the field and the rule.

use serde::{Deserialize, Serialize};
use std::path::Path;

mod actuators;
mod presets;
mod sensors;
mod validate;

pub use actuators::ActuatorParams;
pub use presets::Preset;
pub use sensors::{
    delay_periods, EncoderSensor, ImuSensor, PoseSensor, SensorParams, WrenchSensor,
    MAX_POSE_LATENCY, MAX_SENSOR_DELAY,
};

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

impl ObjectModel {
    pub fn name(self) -> &'static str {
        match self {
            ObjectModel::Spring => "spring",
            ObjectModel::Rigid => "rigid",
            ObjectModel::None => "none",
        }
    }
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

/// Longest actuation delay, periods (a delay line of this length is preallocated).
pub const MAX_ACTUATION_DELAY: u32 = 100;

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
    /// Periods between a command reaching the plant and the actuators producing it (ESC and
    /// motor latency as a pure delay, in simulated time: the same in every mode).
    pub actuation_delay_periods: u32,
}

/// Gains of the model-based leader (eqs. 18-19) and the follower (eqs. 21-23); docs/MODEL.md gives every change.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ControlParams {
    /// Outer position loop: kp, kd per axis (x, y, z).
    pub pos_kp: [f64; 3],
    pub pos_kd: [f64; 3],
    /// Its integral gain per axis (1/s^3; 0: the printed PD), integrating only while the
    /// axis is within `pos_i_zone` m of its reference, its acceleration held within
    /// `pos_i_max` m/s^2: what holds a hover against a constant force the law does not
    /// model (an F/T sensor's bias in the thrust it feeds).
    #[serde(default)]
    pub pos_ki: [f64; 3],
    #[serde(default = "default_pos_i_zone")]
    pub pos_i_zone: f64,
    #[serde(default = "default_pos_i_max")]
    pub pos_i_max: f64,
    /// The leader's reference shaper: largest speed (m/s) and acceleration (m/s^2) per axis
    /// (x, y, z) of the path it makes of a reference it cannot fly (a step); an axis with a
    /// 0 takes the reference as it comes (docs/MODEL.md, "Reference shaping").
    #[serde(default)]
    pub ref_max_speed: [f64; 3],
    #[serde(default)]
    pub ref_max_acc: [f64; 3],
    /// The leader's yaw shaper: the yaw moment (N m) a turn may ask of it for dragging the
    /// follower's admittance around the object's lever, which holds the shaped yaw rate
    /// within `ref_max_yaw_torque beta / length^2`, and the shaped yaw's largest angular
    /// acceleration (rad/s^2); 0 in either: the yaw reference as it comes
    /// (docs/MODEL.md, "Yaw shaping").
    #[serde(default)]
    pub ref_max_yaw_torque: f64,
    #[serde(default)]
    pub ref_max_yaw_acc: f64,
    /// Feedback-linearising attitude loop: roll/pitch kp, kd; yaw kp, kd.
    pub tilt_kp: f64,
    pub tilt_kd: f64,
    pub yaw_kp: f64,
    pub yaw_kd: f64,
    /// The yaw loop's integral gain (1/s^3; 0: the printed PD), integrating at rest (as the
    /// position integral does) while the yaw is within `yaw_i_zone` rad of its reference, its
    /// angular acceleration held within `yaw_i_max` rad/s^2: a steady yaw moment the law
    /// does not model (the follower's tare error on the lever of the object) would otherwise
    /// turn the pair about the leader until the soft yaw loop balances it.
    #[serde(default)]
    pub yaw_ki: f64,
    #[serde(default = "default_yaw_i_zone")]
    pub yaw_i_zone: f64,
    #[serde(default = "default_yaw_i_max")]
    pub yaw_i_max: f64,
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
    /// Leader: low-pass the whole measured wrench (second-order Butterworth at
    /// `leader_force_lpf_hz`) before its thrust and reaction compensation read it; false:
    /// only the z force (first order), the rest raw.
    pub leader_wrench_filter: bool,
    /// Low-pass cut-off for the leader's measured gripper z force in its thrust, Hz.
    pub leader_force_lpf_hz: f64,
    /// Second-order low-pass on the body rates a gyro gives the attitude loops, Hz (0: none),
    /// as a flight controller filters its gyro (PX4's IMU_GYRO_CUTOFF, 40 Hz by default).
    /// Used only when the rates come from an IMU (sensors not ideal).
    #[serde(default = "default_gyro_lpf_hz")]
    pub gyro_lpf_hz: f64,
    /// First-order low-pass on both UAVs' yaw torque command, Hz (0: none), as PX4 filters
    /// its yaw torque setpoint (MC_YAW_TQ_CUTOFF): yaw acts through the rotors' drag, so a
    /// small torque is a large speed difference and a gyro's noise in it makes the rotors
    /// jitter. Used only when the states are raw samples (sensors not ideal).
    #[serde(default)]
    pub yaw_torque_lpf_hz: f64,
    /// Leader: first-order low-pass on the arm's inertial roll reaction its compensation
    /// cancels, Hz (0: none). With raw samples that reaction carries the encoders' and the
    /// gyro's noise through the arm's computed joint accelerations, and the rotors would
    /// replicate it; the body's own inertia absorbs the fast part. Raw samples only.
    #[serde(default)]
    pub leader_roll_reaction_lpf_hz: f64,
    /// Leader: first-order low-pass on the measured wrench's yaw moment in its yaw
    /// compensation, Hz (0: none), before the yaw torque filter. The F/T sensor's noise below
    /// the yaw torque filter's cut-off would otherwise reach the rotors; the yaw moments the
    /// compensation is for (Study II's turn) are slower. Raw samples only.
    #[serde(default)]
    pub leader_yaw_compensation_lpf_hz: f64,
    /// Leader: with raw samples, the whole measured wrench through a second-order low-pass
    /// at this cut-off, Hz, before its thrust and reaction compensation read it (0: as with
    /// the truth, `leader_wrench_filter`). The compensation's yaw row has almost no authority,
    /// so the F/T sensor's noise would reach the rotors there.
    #[serde(default)]
    pub leader_raw_wrench_lpf_hz: f64,
    /// Second-order low-pass on the joint rates an encoder gives the arm loops, Hz (0: none),
    /// as a servo drive filters its velocity. The rates enter the computed torque and, through
    /// the leader's reaction compensation, the rotors. Used only when the joints come from
    /// encoders (sensors not ideal).
    #[serde(default)]
    pub joint_rate_lpf_hz: f64,
    /// Both laws tare the F/T sensor over this first stretch of the run, s: the running mean
    /// of its samples (0: the first sample). One noisy sample leaves an offset the follower's
    /// admittance integrates into a drift and the leader's arm pushes against for the whole
    /// run. Kept short: the laws act on the tare while it forms, and a run may start moving
    /// at once (holding the admittance meanwhile loses Study III's climb). Used only with raw
    /// samples.
    #[serde(default)]
    pub wrench_tare_s: f64,
    /// Follower admittance, eq. (21): beta (m/s per N), the pitch-torque gain (N per N m),
    /// wrench low-pass (Hz) and the yaw-rate clip (rad/s).
    pub beta: f64,
    pub follower_pitch_torque_gain: f64,
    pub follower_lpf_hz: f64,
    /// Order of that low-pass: 1 (first order) or 2 (Butterworth). The second order keeps
    /// the grasp's structural vibration out of the admittance (docs/MODEL.md).
    pub follower_lpf_order: u8,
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
    /// Leader: share (0..1) of the force the team's nominal follower and object take to follow
    /// its reference along the object and vertically, fed forward: `(m_o + M) a_ref + v_ref /
    /// beta` (the beam's mass and the follower's admittance `M v' + v / beta = F`). From the
    /// reference alone, so no loop closes through it (at rest it is zero).
    #[serde(default)]
    pub leader_load_feedforward: f64,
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
    /// What the state and wrench messages carry (default: the true values).
    #[serde(default)]
    pub sensors: SensorParams,
    /// How the rotors follow their commanded speeds (default: at once).
    #[serde(default)]
    pub actuators: ActuatorParams,
}

fn default_pos_i_zone() -> f64 {
    0.05
}

fn default_pos_i_max() -> f64 {
    0.5
}

fn default_yaw_i_zone() -> f64 {
    0.1
}

fn default_yaw_i_max() -> f64 {
    0.5
}

fn default_gyro_lpf_hz() -> f64 {
    0.0
}

impl Params {
    pub fn preset(name: &str) -> Result<Params, ConfigError> {
        match name {
            "paper" => Ok(Preset::Paper.params()),
            "rod" => Ok(Preset::Rod.params()),
            other => Err(ConfigError::UnknownPreset(other.to_string())),
        }
    }

    /// A preset with a TOML file's values laid over it, validated.
    pub fn load(preset: &str, file: Option<&Path>) -> Result<Params, ConfigError> {
        Params::load_over(Params::preset(preset)?, file)
    }

    /// `base` with a TOML file's values laid over it, validated: a file's keys override the
    /// presets a run starts from (`--sensors realistic` and a file's `[sensors.imu]` noise).
    pub fn load_over(base: Params, file: Option<&Path>) -> Result<Params, ConfigError> {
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

    /// Control period in integer nanoseconds: the one period every loop and pacer keeps.
    pub fn control_period_ns(&self) -> u64 {
        (1e9 / self.timing.control_hz).round() as u64
    }

    /// Control period in seconds (a controller's dt): the reciprocal of the rate itself, not
    /// the rounded nanoseconds.
    pub fn control_period_s(&self) -> f64 {
        1.0 / self.timing.control_hz
    }

    /// Whether the states carry raw sensor samples (`[sensors]` not ideal): the controllers
    /// then fly on their estimator, and the filters for raw samples act.
    pub fn raw_samples(&self) -> bool {
        !self.sensors.is_ideal()
    }

    /// Whole control periods in `duration_s` seconds.
    pub fn periods_in(&self, duration_s: f64) -> u64 {
        (duration_s * 1e9 / self.control_period_ns() as f64).round() as u64
    }

    /// Physics sub-steps per control period for a step of `dt` seconds.
    pub fn substeps_for(&self, dt: f64) -> u32 {
        (1.0 / (self.timing.control_hz * dt)).round() as u32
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
        let mut raw = Params::paper();
        raw.sensors = SensorParams::realistic();
        for key in [
            "gyro_lpf_hz",
            "joint_rate_lpf_hz",
            "yaw_torque_lpf_hz",
            "leader_roll_reaction_lpf_hz",
            "leader_yaw_compensation_lpf_hz",
            "leader_raw_wrench_lpf_hz",
        ] {
            for (bad, on) in [("-1.0", &Params::paper()), ("500.0", &raw)] {
                let text = format!("[control]\n{key} = {bad}\n");
                let e = Params::overlay(on.clone(), &text, "t").unwrap_err();
                assert!(
                    e.to_string().starts_with(&format!("control.{key}: ")),
                    "{e}"
                );
                assert_eq!(e.to_string().lines().count(), 1, "{e}");
            }
            // With the truth in the messages the filter is unused: any rate takes it.
            let text = format!("[control]\n{key} = 500.0\n");
            assert!(Params::overlay(Params::paper(), &text, "t").is_ok());
        }
    }

    #[test]
    fn round_trips_through_toml() {
        let p = Params::rod();
        let q = Params::overlay(Params::paper(), &p.to_toml(), "t").unwrap();
        assert_eq!(p, q);
    }
}
