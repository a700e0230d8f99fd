//! Vehicle-side state estimation, as an autopilot does it (PX4's EKF2 is the model): an
//! error-state EKF over position, velocity, attitude, gyro and accelerometer biases,
//! propagated with the IMU every control period and corrected by motion-capture poses at the
//! time they were measured (the fusion horizon: [`horizon`]); and the wrist force/torque
//! sensor's tare and low-pass ([`wrench`]).
//!
//! Choices:
//! - One `predict` per control period, integrating over the configured period: the IMU
//!   stamps order the samples and place the poses, they do not set the step (a stamp's
//!   jitter does not enter the state; a missing period must be handed in, e.g. repeated).
//! - A late pose is fused against the state stored at the latest IMU sample at or before
//!   it (brought forward the remaining fraction of a period), then every later period is
//!   propagated again from its stored IMU sample. EKF2 instead runs the filter a fixed delay
//!   behind and predicts the output forward; replaying costs one propagation per period of
//!   latency but is exact: a late pose leaves the bytes an on-time one would.
//! - The attitude error is a small rotation in the body frame (q = q̂ ⊗ Exp(δθ)); after
//!   each update the covariance is reset to the corrected attitude.
//! - The first pose accepted starts the filter (at rest, zero biases); before it the state
//!   is IMU integration from the origin and the health says so.
//! - A pose whose innovation is far outside its covariance is refused (a chi-square gate,
//!   as EKF2's innovation gates); a pose source that really jumps calls for
//!   [`Estimator::restart`] once the estimate has gone stale.
//!
//! Nothing allocates after construction (an [`Estimator`] is about 130 kB, inline), bad
//! samples are refused and counted, and the same inputs give the same bytes.

pub mod config;
pub mod estimator;
mod fuse;
pub mod horizon;
pub mod model;
mod predict;
pub mod sample;
pub mod state;
pub mod wrench;

pub use config::{ConfigError, EstimatorConfig, WrenchConfig};
pub use estimator::{Estimator, ENTRY_COORDS};
pub use horizon::HORIZON_CAPACITY;
pub use predict::GRAVITY;
pub use sample::{ImuSample, MocapSample, Rejected};
pub use state::{Counters, Estimate, Health, Nominal, N_ERR};
pub use wrench::{Wrench, WrenchFilter};
