//! The integration tests of this crate, one test binary (one link of the whole stack).

// The allocation tests count per thread (uam_rt::alloc_count), so one counting allocator
// serves the whole binary.
#[global_allocator]
static A: uam_rt::alloc_count::CountingAlloc = uam_rt::alloc_count::CountingAlloc;

mod alloc_derivative;
mod control;
mod rotors;
mod sensors;
mod step_accuracy;
mod vehicle;

use std::path::Path;

use uam_control::RunSpec;
use uam_model::params::Params;
use uam_plant::pipeline::SimError;
use uam_plant::plant::Plant;
use uam_plant::record::RunSummary;
use uam_plant::step::resolve;

/// A plant of `p` at the step the calibration stage resolves for it.
pub fn plant_of(p: &Params) -> Plant {
    Plant::new(p, resolve(p).unwrap())
}

/// The in-process pipeline at the resolved step, as `uam sim` runs it.
pub fn run(p: &Params, spec: &RunSpec, out: Option<&Path>) -> Result<RunSummary, SimError> {
    uam_plant::pipeline::run(p, resolve(p).unwrap(), spec, out)
}
