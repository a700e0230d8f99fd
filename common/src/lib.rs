//! uam-common: the model, control laws, messages and configuration shared by every process.

pub mod config;
pub mod model;
pub mod msg;
pub mod rt;
