//! Library side of the `uam` launcher: figures, MCAP logs and the study runner, used by
//! `src/main.rs` and by the integration tests.

// outln!/errln! (uam_node::say): whole lines, and a closed pipe is no panic.
#[macro_use]
extern crate uam_node;

pub mod figures;
pub mod mcap_follow;
pub mod mcap_log;
pub mod mcap_stream;
pub mod outdir;
pub mod pool;
pub mod study;
pub mod study_claims;
pub mod study_schedule;
pub mod study_steps;
pub mod study_tables;
pub mod summary_value;
pub mod sweep;
pub mod top;
pub mod urdf;
pub mod viz;
