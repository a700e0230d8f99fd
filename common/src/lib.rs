//! uam-common: the model, control laws, messages and configuration shared by every process.

pub mod config;
pub mod control;
pub mod ipc;
pub mod model;
pub mod msg;
pub mod plant;
pub mod record;
pub mod rt;
pub mod scenario;
pub mod sim;
