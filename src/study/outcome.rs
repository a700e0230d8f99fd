//! What running a study set produced, for the report to write up.

use serde_json::Value;
use std::path::PathBuf;

use super::{StudyGroup, StudyVariant};

/// What a study set produced: per variant its directory, figures and outcome.
#[derive(Debug)]
pub struct StudyOutcome {
    pub variant: StudyVariant,
    pub dir: PathBuf,
    pub figures: Vec<PathBuf>,
    pub summary: Option<Value>,
    pub wall_s: f64,
    /// The runner's or plotter's error, one line.
    pub error: Option<String>,
}

#[derive(Debug)]
pub struct StudyReport {
    pub out: PathBuf,
    pub outcomes: Vec<StudyOutcome>,
    /// Comparison figures per group (group name, figures).
    pub comparisons: Vec<(StudyGroup, Vec<PathBuf>)>,
    pub index: PathBuf,
}
