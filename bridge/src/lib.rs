//! `uam-bridge-mavlink`: the plant replaced by real vehicles. A backend of the plant loop
//! (`uam_node::Backend`) that turns each UAM's `CommandV1` into MAVLink offboard setpoints
//! (SET_ACTUATOR_CONTROL_TARGET, NED/FRD, normalised) and joint torque frames for the arm
//! adapter, and builds each `StateV2` from the autopilot's ATTITUDE_QUATERNION and
//! LOCAL_POSITION_NED (world z up, FLU rates), the arm adapter's joint state frames and the
//! wrist sensor's wrench frames. docs/BRIDGE.md is the contract.
//!
//! Modules: [`frames`] (ENU/NED, FLU/FRD), [`wire`] (the UDP frames), [`config`] (the TOML
//! file), [`link`] (MAVLink over UDP), [`mavframe`] (MAVLink frames, every drop counted),
//! [`signing`] (MAVLink 2 message signing), [`error`], [`slots`] (what the threads and the loop
//! share, the failsafe latch), [`modes`] (flight modes and commands), [`rx`] and [`tx`] (the
//! I/O threads), [`backend`] (the plant backend: sockets, threads, the per-tick work),
//! [`bringup`] (the bring-up steps), [`command`] (one bring-up command: its attempts, answers
//! and retries), [`summary`] (summary.json and summary.txt), [`fake`] (a fake autopilot and
//! adapter for tests and demos).

pub mod backend;
pub mod bringup;
pub mod command;
pub mod config;
pub mod error;
pub mod fake;
pub mod frames;
pub mod link;
pub mod mavframe;
pub mod modes;
pub mod rx;
mod setup;
pub mod signing;
pub mod slots;
pub mod summary;
pub mod tx;
pub mod wire;

pub use backend::MavlinkBackend;
pub use config::BridgeConfig;
pub use error::BridgeError;
pub use slots::Reason;
