//! Validation of a parameter set: every error names the field and the rule.

use super::{invalid, ConfigError, Params, PhysicsDt, MAX_ACTUATION_DELAY};
use crate::MAX_JOINTS;

impl Params {
    /// Checks every section in turn; the first broken rule is the error.
    pub fn validate(&self) -> Result<(), ConfigError> {
        self.validate_uav()?;
        self.validate_arm()?;
        self.validate_object()?;
        self.validate_timing()?;
        self.validate_control()?;
        self.sensors.validate(self.timing.control_hz)?;
        self.actuators.validate(self.uav.max_rotor_speed)?;
        Ok(())
    }

    fn validate_uav(&self) -> Result<(), ConfigError> {
        positive("uav.mass", self.uav.mass)?;
        inertia("uav.inertia", self.uav.inertia)?;
        positive("uav.arm_length", self.uav.arm_length)?;
        positive("uav.thrust_coeff", self.uav.thrust_coeff)?;
        positive("uav.drag_coeff", self.uav.drag_coeff)?;
        positive("uav.max_rotor_speed", self.uav.max_rotor_speed)?;
        Ok(())
    }

    /// The links, and every per-joint list (references and gains) against their number.
    fn validate_arm(&self) -> Result<(), ConfigError> {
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
        Ok(())
    }

    /// The object and the start pose.
    fn validate_object(&self) -> Result<(), ConfigError> {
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
        Ok(())
    }

    fn validate_timing(&self) -> Result<(), ConfigError> {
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
        if t.actuation_delay_periods > MAX_ACTUATION_DELAY {
            return Err(invalid(
                "timing.actuation_delay_periods",
                format!("must be at most {MAX_ACTUATION_DELAY}"),
            ));
        }
        if t.stale_periods == 0 {
            return Err(invalid("timing.stale_periods", "must be at least 1"));
        }
        Ok(())
    }

    fn validate_control(&self) -> Result<(), ConfigError> {
        let c = &self.control;
        for (f, v) in [
            ("control.pos_kp", &c.pos_kp[..]),
            ("control.pos_kd", &c.pos_kd[..]),
            ("control.pos_ki", &c.pos_ki[..]),
            ("control.ref_max_speed", &c.ref_max_speed[..]),
            ("control.ref_max_acc", &c.ref_max_acc[..]),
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
            ("control.yaw_ki", c.yaw_ki),
            ("control.ref_max_yaw_torque", c.ref_max_yaw_torque),
            ("control.ref_max_yaw_acc", c.ref_max_yaw_acc),
            ("control.yaw_i_zone", c.yaw_i_zone),
            ("control.yaw_i_max", c.yaw_i_max),
            ("control.beta", c.beta),
        ] {
            non_negative(f, x)?;
        }
        positive("control.max_tilt", c.max_tilt)?;
        positive("control.leader_force_lpf_hz", c.leader_force_lpf_hz)?;
        positive("control.follower_lpf_hz", c.follower_lpf_hz)?;
        if !matches!(c.follower_lpf_order, 1 | 2) {
            return Err(invalid(
                "control.follower_lpf_order",
                format!("{} must be 1 or 2", c.follower_lpf_order),
            ));
        }
        non_negative("control.pos_i_zone", c.pos_i_zone)?;
        non_negative("control.wrench_tare_s", c.wrench_tare_s)?;
        non_negative("control.pos_i_max", c.pos_i_max)?;
        // The filters for raw samples act only on them, so only then must they fit the rate.
        for (field, hz) in [
            ("control.gyro_lpf_hz", c.gyro_lpf_hz),
            ("control.yaw_torque_lpf_hz", c.yaw_torque_lpf_hz),
            (
                "control.leader_roll_reaction_lpf_hz",
                c.leader_roll_reaction_lpf_hz,
            ),
            (
                "control.leader_yaw_compensation_lpf_hz",
                c.leader_yaw_compensation_lpf_hz,
            ),
            (
                "control.leader_raw_wrench_lpf_hz",
                c.leader_raw_wrench_lpf_hz,
            ),
            ("control.joint_rate_lpf_hz", c.joint_rate_lpf_hz),
        ] {
            non_negative(field, hz)?;
            if self.raw_samples() {
                below_nyquist(field, hz, self.timing.control_hz)?;
            }
        }
        below_nyquist(
            "control.follower_lpf_hz",
            c.follower_lpf_hz,
            self.timing.control_hz,
        )?;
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
        if !(0.0..=1.0).contains(&c.leader_load_feedforward) {
            return Err(invalid(
                "control.leader_load_feedforward",
                format!("{} must be in [0, 1]", c.leader_load_feedforward),
            ));
        }
        Ok(())
    }
}

fn finite(field: &str, v: &[f64]) -> Result<(), ConfigError> {
    if v.iter().all(|x| x.is_finite()) {
        Ok(())
    } else {
        Err(invalid(field, "must be finite"))
    }
}

/// A filter's cut-off `hz` below the Nyquist rate of a loop at `control_hz`.
fn below_nyquist(field: &str, hz: f64, control_hz: f64) -> Result<(), ConfigError> {
    if hz < 0.5 * control_hz {
        return Ok(());
    }
    Err(invalid(
        field,
        format!(
            "{hz} Hz must be below the Nyquist rate {} Hz of the control loop",
            0.5 * control_hz
        ),
    ))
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
