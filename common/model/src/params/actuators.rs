//! The rotors' dynamics: the `[actuators]` section. The default, `ideal`, gives each rotor
//! the commanded speed at once (the paper's studies); `realistic` is the first-order motor
//! lag of the RotorS/PX4 Gazebo motor plugin (`timeConstantUp` 12.5 ms, `timeConstantDown`
//! 25 ms). The speed limits, the ESC's update rate and its command quantisation are here
//! too; the upper limit stays `uav.max_rotor_speed` (the mixer's).

use serde::{Deserialize, Serialize};

use super::{invalid, ConfigError};

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ActuatorParams {
    /// Time constant of a rotor speeding up, s (0: at once).
    pub time_constant_up_s: f64,
    /// Time constant of a rotor slowing down, s (0: at once).
    pub time_constant_down_s: f64,
    /// Lowest speed a spinning rotor holds (an ESC's idle), rad/s; at most
    /// `uav.max_rotor_speed`.
    pub min_rotor_speed: f64,
    /// Rate at which the ESC takes a new speed command, Hz (0: every physics sub-step).
    pub esc_rate_hz: f64,
    /// Steps of the ESC's speed command between the min and max speed (0: continuous).
    pub quantisation_steps: u32,
}

impl Default for ActuatorParams {
    fn default() -> Self {
        ActuatorParams::ideal()
    }
}

impl ActuatorParams {
    /// Rotors at the commanded speed at once.
    pub fn ideal() -> ActuatorParams {
        ActuatorParams {
            time_constant_up_s: 0.0,
            time_constant_down_s: 0.0,
            min_rotor_speed: 0.0,
            esc_rate_hz: 0.0,
            quantisation_steps: 0,
        }
    }

    /// The RotorS/PX4 motor model: 12.5 ms up, 25 ms down, no idle, continuous commands
    /// taken every sub-step.
    pub fn realistic() -> ActuatorParams {
        ActuatorParams {
            time_constant_up_s: 0.0125,
            time_constant_down_s: 0.025,
            ..ActuatorParams::ideal()
        }
    }

    /// A named preset: `ideal` or `realistic`.
    pub fn preset(name: &str) -> Result<ActuatorParams, String> {
        match name {
            "ideal" => Ok(ActuatorParams::ideal()),
            "realistic" => Ok(ActuatorParams::realistic()),
            other => Err(format!(
                "unknown actuator preset `{other}` (expected `ideal` or `realistic`)"
            )),
        }
    }

    /// True when the rotors are exactly the mixer's speeds (the plant then keeps no rotor
    /// state and integrates as it always did).
    pub fn is_ideal(&self) -> bool {
        *self == ActuatorParams::ideal()
    }

    /// Every number finite and non-negative, the idle speed below the limit `max_speed`.
    pub fn validate(&self, max_speed: f64) -> Result<(), ConfigError> {
        for (field, v) in [
            ("actuators.time_constant_up_s", self.time_constant_up_s),
            ("actuators.time_constant_down_s", self.time_constant_down_s),
            ("actuators.min_rotor_speed", self.min_rotor_speed),
            ("actuators.esc_rate_hz", self.esc_rate_hz),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(invalid(field, format!("{v} must be finite and >= 0")));
            }
        }
        if self.min_rotor_speed >= max_speed {
            return Err(invalid(
                "actuators.min_rotor_speed",
                format!(
                    "{} rad/s must be below uav.max_rotor_speed {max_speed} rad/s",
                    self.min_rotor_speed
                ),
            ));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn presets_validate_and_ideal_is_ideal() {
        ActuatorParams::ideal().validate(838.0).unwrap();
        ActuatorParams::realistic().validate(838.0).unwrap();
        assert!(ActuatorParams::ideal().is_ideal());
        assert!(!ActuatorParams::realistic().is_ideal());
        assert!(ActuatorParams::preset("fast").is_err());
    }

    #[test]
    fn errors_name_the_field() {
        let mut a = ActuatorParams::realistic();
        a.time_constant_up_s = -0.01;
        let e = a.validate(838.0).unwrap_err().to_string();
        assert_eq!(
            e,
            "actuators.time_constant_up_s: -0.01 must be finite and >= 0"
        );
        a.time_constant_up_s = f64::NAN;
        let e = a.validate(838.0).unwrap_err().to_string();
        assert!(e.starts_with("actuators.time_constant_up_s: NaN"), "{e}");
        let mut a = ActuatorParams::realistic();
        a.min_rotor_speed = 900.0;
        let e = a.validate(838.0).unwrap_err().to_string();
        assert!(e.starts_with("actuators.min_rotor_speed: 900 rad/s"), "{e}");
    }
}
