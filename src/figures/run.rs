//! A run directory as the figures see it: its trajectory, its summary.json (if any), and the
//! title made from the summary.

use std::path::{Path, PathBuf};

use anyhow::{anyhow, Result};
use uam_plant::trajectory::Trajectory;

/// A run directory: its trajectory and (if present) its summary.
#[derive(Debug, Clone)]
pub struct Run {
    pub dir: PathBuf,
    /// The directory's last path component.
    pub name: String,
    pub summary: Option<serde_json::Value>,
    pub traj: Trajectory,
}

impl Run {
    pub fn load(dir: &Path) -> Result<Self> {
        let traj = Trajectory::read(&dir.join("trajectory.csv"))?;
        let summary = read_summary(dir)?;
        let name = dir
            .canonicalize()
            .unwrap_or_else(|_| dir.to_path_buf())
            .file_name()
            .map_or_else(
                || dir.display().to_string(),
                |s| s.to_string_lossy().into_owned(),
            );
        Ok(Self {
            dir: dir.to_path_buf(),
            name,
            summary,
            traj,
        })
    }

    pub fn summary_str(&self, key: &str) -> Option<String> {
        let v = self.summary.as_ref()?.get(key)?;
        match v {
            serde_json::Value::String(s) => Some(s.clone()),
            serde_json::Value::Null => None,
            other => Some(other.to_string()),
        }
    }

    pub fn summary_f64(&self, key: &str) -> Option<f64> {
        self.summary.as_ref()?.get(key)?.as_f64()
    }

    /// "Study I · model controller · rigid object · β = 1", from summary.json (dir name if absent).
    pub fn title(&self) -> String {
        let Some(scn) = self.summary_str("scenario") else {
            return self.name.clone();
        };
        let mut parts = vec![study_name(&scn)];
        if let Some(c) = self.summary_str("controller") {
            parts.push(format!("{c} controller"));
        }
        if let Some(o) = self.summary_str("object") {
            parts.push(format!("{o} object"));
        }
        if let Some(b) = self.summary_f64("beta") {
            parts.push(format!("β = {b}"));
        }
        if self
            .summary
            .as_ref()
            .and_then(|s| s.get("diverged"))
            .and_then(|d| d.as_bool())
            == Some(true)
        {
            parts.push("DIVERGED".into());
        }
        parts.join(" · ")
    }
}

/// Reads DIR/summary.json; absent is fine (plots still work), unreadable or invalid is an error.
pub fn read_summary(dir: &Path) -> Result<Option<serde_json::Value>> {
    let p = dir.join("summary.json");
    if !p.exists() {
        return Ok(None);
    }
    let text =
        std::fs::read_to_string(&p).map_err(|e| anyhow!("cannot read {}: {e}", p.display()))?;
    let v =
        serde_json::from_str(&text).map_err(|e| anyhow!("{}: invalid JSON: {e}", p.display()))?;
    Ok(Some(v))
}

/// The paper's study names for our scenario names.
pub fn study_name(scenario: &str) -> String {
    match scenario {
        "study1" => "Study I".into(),
        "study2" => "Study II".into(),
        "study3" => "Study III".into(),
        "trajectory" => "Trajectory file".into(),
        other => format!("scenario {other}"),
    }
}
