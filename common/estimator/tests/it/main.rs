//! The estimator's behaviour, in one test binary: accuracy against a simulated rigid body,
//! the fusion horizon's exactness, drift without poses, refused samples, the wrench filter,
//! the config, and no allocation on the per-period path.

mod accuracy;
mod alloc;
mod config;
mod consistency;
mod drift;
mod horizon;
mod reject;
mod run;
mod sim;
mod wrench;

#[global_allocator]
static GLOBAL: uam_rt::alloc_count::CountingAlloc = uam_rt::alloc_count::CountingAlloc;
