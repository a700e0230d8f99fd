//! The plant: the simulated pair as a system with typed ports ([`plant`]), built at a physics
//! step the calibration stage chose ([`step`], [`step_choice`]); one period of the loop
//! ([`stepper`]); what a tick records ([`record`]) and the metrics read ([`facts`]); the
//! trajectory schema ([`trajectory`]); the estimator's error ([`witness`]); the in-process pipeline of `uam sim` ([`pipeline`],
//! [`open_loop`]). The `uam-plant` process (package `uam-plant-process`, beside this
//! one) serves the same plant over the transport.

// Numeric kernels index several fixed-size arrays with one joint or axis index.
#![allow(clippy::needless_range_loop)]

pub mod accuracy;
pub mod actuation;
pub mod batch_pool;
pub mod closed_loop;
pub mod facts;
pub mod float_text;
pub mod margins;
pub mod open_loop;
pub mod pace;
pub mod pipeline;
pub mod plant;
pub mod record;
pub mod reserve;
pub mod residual;
pub mod rotors;
pub mod row_tap;
pub mod sensors;
pub mod step;
mod step_cache;
pub mod step_choice;
pub mod stepper;
pub mod trajectory;
pub mod witness;
