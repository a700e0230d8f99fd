//! `uam study all`: every run the results need, each in its own subdirectory, then their
//! figures, comparison overlays per study, `DIR/index.md` and markdown tables for docs/RESULTS.md.
//! The catalogue says what to run, the runner runs it, the report writes it up.

mod catalogue;
mod outcome;
mod report;
mod runner;

pub use catalogue::{groups, trajectory_groups, trajectory_variants, variants};
pub use catalogue::{StudyGroup, StudyVariant};
pub use outcome::{StudyOutcome, StudyReport};
pub(crate) use report::{settling, table_row, TABLE_HEAD_DOCS};
pub use runner::{run_variants, run_variants_on, study_all, worker_count};
pub use runner::{Runner, StudyOptions};
