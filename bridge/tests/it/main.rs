//! The integration tests of this crate, one test binary (one link of the whole stack).

mod autopilot_link;
mod bringup;
mod loopback;
mod px4_offboard;
mod signing;
mod support;
