//! The integration tests of this crate, one test binary (one link of the whole stack).

mod autopilot_link;
mod loopback;
mod signing;
mod support;
