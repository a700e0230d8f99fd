//! The plant: the simulated pair as a system with typed ports ([`plant`]), what a tick
//! records ([`record`]), the trajectory schema ([`trajectory`]) and the in-process pipeline of
//! `uam sim` ([`pipeline`]). The `uam-plant` process (package `uam-plant-process`, beside this
//! one) serves the same plant over the transport.

// Numeric kernels index several fixed-size arrays with one joint or axis index.
#![allow(clippy::needless_range_loop)]

pub mod accuracy;
pub mod actuation;
pub mod closed_loop;
pub mod float_text;
pub mod pace;
pub mod pipeline;
pub mod plant;
pub mod record;
pub mod reserve;
pub mod residual;
pub mod sensors;
pub mod step;
pub mod trajectory;
