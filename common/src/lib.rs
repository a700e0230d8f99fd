//! uam-common: the model, control laws, messages and configuration shared by every process.

// Numeric kernels index several fixed-size arrays with one joint or axis index; iterator
// chains there hide which index is which.
#![allow(clippy::needless_range_loop)]

pub mod cli;
pub mod closed_loop;
pub mod config;
pub mod control;
pub mod ipc;
pub mod model;
pub mod msg;
pub mod plant;
pub mod record;
pub mod residual;
pub mod rt;
pub mod scenario;
pub mod sim;
