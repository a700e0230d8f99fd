//! The plant: the simulated pair as a system with typed ports ([`plant`]), what a tick
//! records ([`record`]), the trajectory schema ([`trajectory`]), the in-process pipeline of
//! `uam sim` ([`pipeline`]), and the two backends the `uam-plant` process serves through `uam_node::serve`: the simulated pair
//! ([`sim::SimBackend`]) and a recorded run ([`replay::ReplayBackend`]).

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
pub mod replay;
pub mod reserve;
pub mod residual;
pub mod sensors;
pub mod sim;
pub mod step;
pub mod trajectory;
