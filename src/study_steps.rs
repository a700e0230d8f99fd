//! The physics step `physics_dt = "auto"` chooses on both presets and both object models, and
//! what the accuracy search measured there: the table of docs/MODEL.md ("Integration and the
//! step guard"), made by `uam study all` beside its runs.

use std::fmt::Write as _;
use std::path::Path;

use anyhow::{Context, Result};
use uam_model::params::{ObjectModel, Params};

/// One preset x object case, as `uam study all` saves it (steps.json).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct StepCase {
    pub preset: String,
    pub object: String,
    /// The open-loop pair's fastest mode, Hz.
    pub fastest_hz: f64,
    /// The stability rule's step and its sub-steps per period, and those chosen.
    pub stable_dt_s: f64,
    pub stable_substeps: u32,
    pub substeps: u32,
    pub dt_s: f64,
    /// The search's estimate of the chosen step's error over its window, times its margin, m.
    pub estimate_m: Option<f64>,
    pub meets_contract: bool,
}

pub const STEPS_FILE: &str = "steps.json";

/// Resolves the step of each case (read from the cache when the runs have resolved it).
pub fn step_cases() -> Result<Vec<StepCase>> {
    let mut out = Vec::new();
    for preset in ["paper", "rod"] {
        for object in [ObjectModel::Rigid, ObjectModel::Spring] {
            let mut p = Params::preset(preset).map_err(anyhow::Error::msg)?;
            p.object.model = object;
            let c = uam_plant::step::resolve(&p)
                .with_context(|| format!("physics step, {preset}, {object:?}"))?;
            out.push(StepCase {
                preset: preset.into(),
                object: format!("{object:?}").to_lowercase(),
                fastest_hz: c.fastest_hz,
                stable_dt_s: c.stable_dt_s,
                stable_substeps: p.substeps_for(c.stable_dt_s),
                substeps: c.substeps,
                dt_s: c.dt_s,
                estimate_m: c.window_error_m.map(|e| e * uam_plant::step::MARGIN),
                meets_contract: c.meets_contract,
            });
        }
    }
    Ok(out)
}

pub fn read_steps(out: &Path) -> Result<Vec<StepCase>> {
    let path = out.join(STEPS_FILE);
    let text = std::fs::read_to_string(&path).with_context(|| format!("{}", path.display()))?;
    serde_json::from_str(&text).with_context(|| format!("{}", path.display()))
}

/// A step as a person reads it: in ms from 0.1 ms up, else in us.
fn step(dt: f64) -> String {
    if dt >= 1e-4 {
        format!("{:.3} ms", dt * 1e3)
    } else {
        format!("{:.1} us", dt * 1e6)
    }
}

pub fn steps_table(cases: &[StepCase]) -> String {
    let mut md = String::from(
        "| case | fastest open-loop mode | stability alone | chosen | window estimate x 1.5 | contract |\n|---|---|---|---|---|---|\n",
    );
    for c in cases {
        let _ = writeln!(
            md,
            "| `{}`, `{}` | {:.0} Hz | {} ({} per period) | {} ({}) | {} | {} |",
            c.preset,
            c.object,
            c.fastest_hz,
            step(c.stable_dt_s),
            c.stable_substeps,
            step(c.dt_s),
            c.substeps,
            c.estimate_m.map_or("–".into(), |e| format!("{e:.1e} m")),
            if c.meets_contract {
                "met"
            } else {
                "**not met**"
            },
        );
    }
    md
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_row_gives_both_steps_and_the_verdict() {
        let c = StepCase {
            preset: "rod".into(),
            object: "spring".into(),
            fastest_hz: 2641.8,
            stable_dt_s: 1e-3 / 12.0,
            stable_substeps: 12,
            substeps: 17,
            dt_s: 1e-3 / 17.0,
            estimate_m: Some(4.6e-7),
            meets_contract: true,
        };
        let md = steps_table(&[c]);
        assert!(
            md.ends_with("| `rod`, `spring` | 2642 Hz | 83.3 us (12 per period) | 58.8 us (17) | 4.6e-7 m | met |\n"),
            "{md}"
        );
    }
}
