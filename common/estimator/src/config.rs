//! The estimator's parameters: TOML-shaped, unknown keys refused, every field defaulted (PX4
//! SITL's IMU, a lab motion-capture system, a wrist F/T sensor at the control rate), and a
//! `validate()` whose error names the key and the rule.

use serde::Deserialize;

use crate::horizon::HORIZON_CAPACITY;

/// A config value outside its rule: the key and why, on one line.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{key}: {message}")]
pub struct ConfigError {
    pub key: &'static str,
    pub message: String,
}

fn invalid(key: &'static str, message: String) -> ConfigError {
    ConfigError { key, message }
}

#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct EstimatorConfig {
    /// Control period, s: one IMU sample (and one `predict`) per period.
    pub period_s: f64,
    /// Gyro white noise density, rad/s/√Hz.
    pub gyro_noise: f64,
    /// Accelerometer white noise density, m/s²/√Hz.
    pub accel_noise: f64,
    /// Gyro bias random walk, rad/s²/√Hz.
    pub gyro_bias_walk: f64,
    /// Accelerometer bias random walk, m/s³/√Hz.
    pub accel_bias_walk: f64,
    /// Motion-capture position noise, m (each axis).
    pub mocap_position_sigma: f64,
    /// Motion-capture attitude noise, deg (each axis of a small rotation).
    pub mocap_attitude_sigma_deg: f64,
    /// Oldest motion-capture sample fused, s behind the latest IMU sample: the fusion horizon.
    /// The IMU history kept must cover it.
    pub max_latency_s: f64,
    /// With no sample fused for this long the estimate is reported stale, s.
    pub mocap_timeout_s: f64,
    /// A pose whose normalised innovation squared (6 rows: chi-square, 6 degrees of freedom,
    /// for a good pose) exceeds this is refused, as a marker swap is (0: no gate). The
    /// default refuses a good pose about 5 times in 10^9.
    pub innovation_gate: f64,
    /// Standard deviations the first fused sample starts the filter with (position and
    /// attitude start at the sample's own noise).
    pub init_velocity_sigma: f64,
    pub init_gyro_bias_sigma: f64,
    pub init_accel_bias_sigma: f64,
    pub wrench: WrenchConfig,
}

/// The wrist force/torque sensor's filter.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct WrenchConfig {
    /// Samples averaged into the tare at start (0: no automatic tare).
    pub tare_samples: u32,
    /// Low-pass order: 1 (first-order lag) or 2 (Butterworth poles).
    pub order: u8,
    /// Low-pass cut-off, Hz.
    pub cutoff_hz: f64,
}

impl Default for EstimatorConfig {
    fn default() -> Self {
        EstimatorConfig {
            period_s: 0.001,
            gyro_noise: 1.8665e-4,
            accel_noise: 1.86e-3,
            gyro_bias_walk: 3.88e-5,
            accel_bias_walk: 6e-3,
            mocap_position_sigma: 5e-4,
            mocap_attitude_sigma_deg: 0.1,
            max_latency_s: 0.02,
            mocap_timeout_s: 0.1,
            innovation_gate: 50.0,
            init_velocity_sigma: 0.5,
            init_gyro_bias_sigma: 0.05,
            init_accel_bias_sigma: 0.5,
            wrench: WrenchConfig::default(),
        }
    }
}

impl Default for WrenchConfig {
    fn default() -> Self {
        WrenchConfig {
            tare_samples: 200,
            order: 2,
            cutoff_hz: 10.0,
        }
    }
}

fn positive(key: &'static str, v: f64) -> Result<(), ConfigError> {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        Err(invalid(key, format!("{v} must be finite and > 0")))
    }
}

fn non_negative(key: &'static str, v: f64) -> Result<(), ConfigError> {
    if v.is_finite() && v >= 0.0 {
        Ok(())
    } else {
        Err(invalid(key, format!("{v} must be finite and >= 0")))
    }
}

impl EstimatorConfig {
    pub fn validate(&self) -> Result<(), ConfigError> {
        positive("period_s", self.period_s)?;
        for (key, v) in [
            ("gyro_noise", self.gyro_noise),
            ("accel_noise", self.accel_noise),
            ("gyro_bias_walk", self.gyro_bias_walk),
            ("accel_bias_walk", self.accel_bias_walk),
        ] {
            non_negative(key, v)?;
        }
        // A zero measurement noise would make the innovation covariance singular.
        positive("mocap_position_sigma", self.mocap_position_sigma)?;
        positive("mocap_attitude_sigma_deg", self.mocap_attitude_sigma_deg)?;
        non_negative("max_latency_s", self.max_latency_s)?;
        let periods = (self.max_latency_s / self.period_s).ceil() + 1.0;
        if periods > (HORIZON_CAPACITY - 1) as f64 {
            return Err(invalid(
                "max_latency_s",
                format!(
                    "{} s is {periods} periods of {} s; the IMU history holds {}",
                    self.max_latency_s,
                    self.period_s,
                    HORIZON_CAPACITY - 1
                ),
            ));
        }
        positive("mocap_timeout_s", self.mocap_timeout_s)?;
        non_negative("innovation_gate", self.innovation_gate)?;
        positive("init_velocity_sigma", self.init_velocity_sigma)?;
        positive("init_gyro_bias_sigma", self.init_gyro_bias_sigma)?;
        positive("init_accel_bias_sigma", self.init_accel_bias_sigma)?;
        self.wrench.validate(self.period_s)
    }
}

impl WrenchConfig {
    pub fn validate(&self, period_s: f64) -> Result<(), ConfigError> {
        if !(self.order == 1 || self.order == 2) {
            return Err(invalid(
                "wrench.order",
                format!("{} must be 1 or 2", self.order),
            ));
        }
        positive("wrench.cutoff_hz", self.cutoff_hz)?;
        if self.cutoff_hz >= 0.5 / period_s {
            return Err(invalid(
                "wrench.cutoff_hz",
                format!(
                    "{} Hz must be below the Nyquist rate {} Hz",
                    self.cutoff_hz,
                    0.5 / period_s
                ),
            ));
        }
        Ok(())
    }
}
