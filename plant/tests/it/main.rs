//! The integration tests of this crate, one test binary (one link of the whole stack).

// The allocation tests count per thread (uam_rt::alloc_count), so one counting allocator
// serves the whole binary.
#[global_allocator]
static A: uam_rt::alloc_count::CountingAlloc = uam_rt::alloc_count::CountingAlloc;

mod alloc_derivative;
mod control;
mod sensors;
mod step_accuracy;
