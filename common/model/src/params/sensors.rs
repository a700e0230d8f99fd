//! What the plant's state and wrench messages carry: the `[sensors]` section. The default,
//! `ideal`, hands the controllers the true state and the exact gripper wrench (the paper's
//! studies); `realistic` is a small 6-axis wrist F/T sensor, motion-capture pose, IMU-like
//! rates and joint encoders (docs/MODEL.md, "Sensors"). The noise is drawn in the plant from
//! a generator seeded with `seed`, so a run is reproducible in every mode.

use serde::{Deserialize, Serialize};

use super::{invalid, ConfigError};

/// Longest sensor latency, control periods (the delay lines are preallocated).
pub const MAX_SENSOR_DELAY: usize = 64;

/// Longest motion-capture latency, control periods: a controller's estimator fuses a late
/// pose against the IMU samples it keeps, and keeps this many with room to spare.
pub const MAX_POSE_LATENCY: usize = 59;

/// Wrist force/torque sensor at each gripper.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WrenchSensor {
    /// White noise per sample, N and N m (standard deviation, each axis).
    pub force_sigma: f64,
    pub torque_sigma: f64,
    /// Largest constant bias per run, N and N m: each axis draws uniformly in [-b, b].
    pub force_bias: f64,
    pub torque_bias: f64,
    /// First-order low-pass of the sensor's electronics, Hz (0: none).
    pub lpf_hz: f64,
    /// Sample delay, s (rounded to whole control periods).
    pub delay_s: f64,
}

/// Motion-capture pose of each UAV.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PoseSensor {
    /// Position noise, m, and attitude noise, deg (each axis of a small rotation).
    pub position_sigma: f64,
    pub attitude_sigma_deg: f64,
    /// Sample rate, Hz, held between samples (0: every control period).
    pub rate_hz: f64,
    /// Latency, s (rounded to whole control periods).
    pub latency_s: f64,
}

/// The vehicle's IMU, sampled every control period: gyro (body rate) and accelerometer
/// (specific force, body frame), each with a white noise density, a bias random walk and a
/// turn-on bias drawn per run. With any sensor not ideal the states carry these raw samples
/// and the controllers estimate their state from them.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ImuSensor {
    /// White noise densities: gyro rad/s/√Hz, accelerometer m/s²/√Hz.
    pub gyro_noise: f64,
    pub accel_noise: f64,
    /// Bias random walks: gyro rad/s²/√Hz, accelerometer m/s³/√Hz.
    pub gyro_bias_walk: f64,
    pub accel_bias_walk: f64,
    /// Largest turn-on bias per run, rad/s and m/s² (uniform in [-b, b] per axis).
    pub gyro_bias: f64,
    pub accel_bias: f64,
}

/// Joint encoders of the arm.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EncoderSensor {
    /// Angle quantum, rad (0: none), applied after the noise.
    pub resolution: f64,
    /// White noise on the angle (rad) and on the joint rate (rad/s).
    pub angle_sigma: f64,
    pub rate_sigma: f64,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SensorParams {
    /// Seed of the plant's noise generator (`--seed`).
    pub seed: u64,
    pub wrench: WrenchSensor,
    pub pose: PoseSensor,
    pub imu: ImuSensor,
    pub encoder: EncoderSensor,
}

impl Default for SensorParams {
    fn default() -> Self {
        SensorParams::ideal()
    }
}

impl SensorParams {
    /// The true state and wrench, unchanged.
    pub fn ideal() -> SensorParams {
        SensorParams {
            seed: 0,
            wrench: WrenchSensor {
                force_sigma: 0.0,
                torque_sigma: 0.0,
                force_bias: 0.0,
                torque_bias: 0.0,
                lpf_hz: 0.0,
                delay_s: 0.0,
            },
            pose: PoseSensor {
                position_sigma: 0.0,
                attitude_sigma_deg: 0.0,
                rate_hz: 0.0,
                latency_s: 0.0,
            },
            imu: ImuSensor {
                gyro_noise: 0.0,
                accel_noise: 0.0,
                gyro_bias_walk: 0.0,
                accel_bias_walk: 0.0,
                gyro_bias: 0.0,
                accel_bias: 0.0,
            },
            encoder: EncoderSensor {
                resolution: 0.0,
                angle_sigma: 0.0,
                rate_sigma: 0.0,
            },
        }
    }

    /// A small 6-axis F/T sensor sampled at the control rate, motion capture at 240 Hz with
    /// 4 ms latency, a MEMS IMU with PX4 SITL's noise figures, 14-bit joint encoders.
    pub fn realistic() -> SensorParams {
        SensorParams {
            seed: 0,
            wrench: WrenchSensor {
                force_sigma: 0.05,
                torque_sigma: 0.002,
                force_bias: 0.2,
                torque_bias: 0.005,
                lpf_hz: 0.0,
                delay_s: 0.001,
            },
            pose: PoseSensor {
                position_sigma: 0.0005,
                attitude_sigma_deg: 0.2,
                rate_hz: 240.0,
                latency_s: 0.004,
            },
            // PX4 SITL's IMU noise model.
            imu: ImuSensor {
                gyro_noise: 1.87e-4,
                accel_noise: 1.86e-3,
                gyro_bias_walk: 3.9e-5,
                accel_bias_walk: 6e-3,
                gyro_bias: 0.002,
                accel_bias: 0.02,
            },
            encoder: EncoderSensor {
                resolution: std::f64::consts::TAU / 16384.0,
                angle_sigma: 0.0002,
                rate_sigma: 0.01,
            },
        }
    }

    /// A named preset: `ideal` or `realistic`.
    pub fn preset(name: &str) -> Result<SensorParams, String> {
        match name {
            "ideal" => Ok(SensorParams::ideal()),
            "realistic" => Ok(SensorParams::realistic()),
            other => Err(format!(
                "unknown sensor preset `{other}` (expected `ideal` or `realistic`)"
            )),
        }
    }

    /// True when every message carries the exact state (the plant then skips the model).
    pub fn is_ideal(&self) -> bool {
        let mut s = self.clone();
        s.seed = 0;
        s == SensorParams::ideal()
    }

    /// Every number finite and non-negative; rates and latencies within what the plant's
    /// preallocated delay lines hold at `control_hz`.
    pub fn validate(&self, control_hz: f64) -> Result<(), ConfigError> {
        let w = &self.wrench;
        let p = &self.pose;
        let i = &self.imu;
        let e = &self.encoder;
        for (field, v) in [
            ("sensors.wrench.force_sigma", w.force_sigma),
            ("sensors.wrench.torque_sigma", w.torque_sigma),
            ("sensors.wrench.force_bias", w.force_bias),
            ("sensors.wrench.torque_bias", w.torque_bias),
            ("sensors.wrench.lpf_hz", w.lpf_hz),
            ("sensors.wrench.delay_s", w.delay_s),
            ("sensors.pose.position_sigma", p.position_sigma),
            ("sensors.pose.attitude_sigma_deg", p.attitude_sigma_deg),
            ("sensors.pose.rate_hz", p.rate_hz),
            ("sensors.pose.latency_s", p.latency_s),
            ("sensors.imu.gyro_noise", i.gyro_noise),
            ("sensors.imu.accel_noise", i.accel_noise),
            ("sensors.imu.gyro_bias_walk", i.gyro_bias_walk),
            ("sensors.imu.accel_bias_walk", i.accel_bias_walk),
            ("sensors.imu.gyro_bias", i.gyro_bias),
            ("sensors.imu.accel_bias", i.accel_bias),
            ("sensors.encoder.resolution", e.resolution),
            ("sensors.encoder.angle_sigma", e.angle_sigma),
            ("sensors.encoder.rate_sigma", e.rate_sigma),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(invalid(field, format!("{v} must be finite and >= 0")));
            }
        }
        if p.rate_hz > control_hz {
            return Err(invalid(
                "sensors.pose.rate_hz",
                format!(
                    "{} Hz is above the control rate {control_hz} Hz (0: every period)",
                    p.rate_hz
                ),
            ));
        }
        if w.lpf_hz > 0.0 && w.lpf_hz >= control_hz / 2.0 {
            return Err(invalid(
                "sensors.wrench.lpf_hz",
                format!(
                    "{} Hz must be below half the control rate ({} Hz); 0 for none",
                    w.lpf_hz,
                    control_hz / 2.0
                ),
            ));
        }
        for (field, s, most) in [
            ("sensors.wrench.delay_s", w.delay_s, MAX_SENSOR_DELAY),
            ("sensors.pose.latency_s", p.latency_s, MAX_POSE_LATENCY),
        ] {
            let periods = delay_periods(s, control_hz);
            if periods > most {
                return Err(invalid(
                    field,
                    format!("{s} s is {periods} control periods; at most {most} supported"),
                ));
            }
        }
        Ok(())
    }
}

/// A delay in seconds as whole control periods.
pub fn delay_periods(seconds: f64, control_hz: f64) -> usize {
    (seconds * control_hz).round() as usize
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn presets_validate_and_ideal_is_ideal() {
        SensorParams::ideal().validate(1000.0).unwrap();
        SensorParams::realistic().validate(1000.0).unwrap();
        assert!(SensorParams::ideal().is_ideal());
        assert!(!SensorParams::realistic().is_ideal());
        let mut s = SensorParams::ideal();
        s.seed = 7;
        assert!(s.is_ideal(), "the seed alone changes nothing");
    }

    #[test]
    fn errors_name_the_field() {
        let mut s = SensorParams::realistic();
        s.wrench.force_sigma = -1.0;
        let e = s.validate(1000.0).unwrap_err().to_string();
        assert_eq!(e, "sensors.wrench.force_sigma: -1 must be finite and >= 0");
        let mut s = SensorParams::realistic();
        s.pose.rate_hz = 2000.0;
        let e = s.validate(1000.0).unwrap_err().to_string();
        assert!(e.starts_with("sensors.pose.rate_hz: "), "{e}");
        let mut s = SensorParams::realistic();
        s.pose.latency_s = 1.0;
        let e = s.validate(1000.0).unwrap_err().to_string();
        assert!(e.starts_with("sensors.pose.latency_s: "), "{e}");
        assert!(SensorParams::preset("noisy").is_err());
    }
}
