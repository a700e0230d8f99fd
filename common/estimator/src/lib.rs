//! Vehicle-side state estimation, as an autopilot does it (PX4's EKF2 is the model): an
//! error-state EKF over position, velocity, attitude, gyro and accelerometer biases,
//! propagated with the IMU every control period and corrected by motion-capture poses at the
//! time they were measured (the fusion horizon: [`horizon`]); and the wrist force/torque
//! sensor's tare and low-pass ([`wrench`]).
//!
//! Nothing allocates after construction, bad samples are refused and counted, and the same
//! inputs give the same bytes.

pub mod config;
pub mod estimator;
pub mod fuse;
pub mod horizon;
pub mod model;
pub mod predict;
pub mod sample;
pub mod state;
pub mod wrench;

pub use config::{ConfigError, EstimatorConfig, WrenchConfig};
pub use estimator::Estimator;
pub use horizon::HORIZON_CAPACITY;
pub use predict::GRAVITY;
pub use sample::{ImuSample, MocapSample, Rejected};
pub use state::{Counters, Estimate, Health, Nominal, N_ERR};
pub use wrench::{Wrench, WrenchFilter};
