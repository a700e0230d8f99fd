//! The result tables of README.md, docs/RESULTS.md and docs/MODEL.md, made from a finished
//! `uam study all` (each run's summary.json, the closed-loop report and the physics steps it
//! saved): every number in those tables comes from here. The docs hold each table between a
//! `<!-- uam-table NAME -->` line and a `<!-- /uam-table -->` line; `uam study docs DIR` writes
//! the blocks in, `--check` names each block that differs (the test suite runs it).
//! Machine-dependent figures (a run's realtime factor) stay out of the docs' tables.

use std::fmt::Write as _;
use std::path::Path;

use anyhow::{bail, Context, Result};
use serde_json::Value;

use crate::figures::read_summary;
use crate::study::{table_row, variants, StudyVariant, TABLE_HEAD_DOCS};
use crate::summary_value::{diverged, num};
use uam_control::scenario::ScenarioKind;
use uam_plant::closed_loop::ClosedLoopReport;

/// One generated table: its block name and its markdown (ending in a newline).
#[derive(Debug, Clone, PartialEq)]
pub struct Table {
    pub name: &'static str,
    pub markdown: String,
}

/// The closed-loop report of one case, as `uam study all` saves it (closed_loop.json).
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
pub struct ClosedLoopCase {
    pub preset: String,
    pub object: String,
    /// `[actuators]` preset: ideal or realistic (lagging rotors).
    pub actuators: String,
    /// `[sensors]` preset: ideal (the true state) or realistic (raw samples, estimators).
    #[serde(default = "ideal")]
    pub sensors: String,
    pub stable: bool,
    pub max_abs_z: f64,
    pub min_damping: f64,
    /// The least damped mode below 100 Hz: damping, frequency and its three largest states.
    pub low_damping: f64,
    pub low_hz: f64,
    pub low_states: Vec<String>,
}

impl ClosedLoopCase {
    pub fn of(
        preset: &str,
        object: &str,
        actuators: &str,
        sensors: &str,
        r: &ClosedLoopReport,
    ) -> Self {
        let low = r
            .modes
            .iter()
            .filter(|m| m.hz < 100.0)
            .min_by(|a, b| a.damping.total_cmp(&b.damping));
        ClosedLoopCase {
            preset: preset.into(),
            object: object.into(),
            actuators: actuators.into(),
            sensors: sensors.into(),
            stable: r.stable,
            max_abs_z: r.max_abs_z,
            min_damping: r.min_damping,
            low_damping: low.map_or(f64::NAN, |m| m.damping),
            low_hz: low.map_or(f64::NAN, |m| m.hz),
            low_states: low.map_or(Vec::new(), |m| {
                m.states.iter().take(3).map(|(n, _)| n.clone()).collect()
            }),
        }
    }
}

/// The runs of a finished study directory, summaries read back (a missing one is an error:
/// the tables would be wrong).
struct Runs(Vec<(StudyVariant, Value)>);

impl Runs {
    fn read(out: &Path) -> Result<Runs> {
        let mut runs = Vec::new();
        for v in variants() {
            let dir = out.join(&v.name);
            let s = read_summary(&dir)?
                .with_context(|| format!("no summary.json in {}", dir.display()))?;
            runs.push((v, s));
        }
        Ok(Runs(runs))
    }

    fn get(&self, name: &str) -> &Value {
        &self
            .0
            .iter()
            .find(|(v, _)| v.name == name)
            .unwrap_or_else(|| panic!("study variant {name} is not in the list"))
            .1
    }
}

fn f3(x: f64) -> String {
    format!("{x:.3}")
}

fn f4(x: f64) -> String {
    format!("{x:.4}")
}

fn pct(s: &Value) -> String {
    format!("{:.1} %", 100.0 * num(s, &["saturation_fraction"]))
}

/// Every table, from the study directory `out`.
pub fn tables(out: &Path) -> Result<Vec<Table>> {
    let runs = Runs::read(out)?;
    let closed = read_closed_loop(out)?;
    let mut t = vec![Table {
        name: "readme",
        markdown: readme(&runs),
    }];
    for scn in [
        ScenarioKind::Study1,
        ScenarioKind::Study2,
        ScenarioKind::Study3,
    ] {
        t.push(Table {
            name: scn.name(),
            markdown: study(&runs, scn),
        });
    }
    t.push(Table {
        name: "delay",
        markdown: delay(&runs),
    });
    t.push(Table {
        name: "closed_loop",
        markdown: closed_loop(&closed),
    });
    t.push(Table {
        name: "steps",
        markdown: crate::study_steps::steps_table(&crate::study_steps::read_steps(out)?),
    });
    t.push(Table {
        name: "claims",
        markdown: crate::study_claims::claims(&|n| runs.get(n).clone()),
    });
    Ok(t)
}

/// README's one-line-per-study table (the `paper` preset).
fn readme(r: &Runs) -> String {
    let mut md = String::from(
        "| run | leader RMS / max error (m) | leader settling (s) | formation RMS (m) | internal force RMS (N) | mixer limited |\n|---|---|---|---|---|---|\n",
    );
    let row = |md: &mut String, label: &str, s: &Value| {
        let _ = writeln!(
            md,
            "| {label} | {} / {} | {} | {} | {:.2} | {} |",
            f3(num(s, &["leader", "rms_position_error_m"])),
            f3(num(s, &["leader", "max_position_error_m"])),
            crate::study::settling(Some(s)),
            f4(num(s, &["formation_rms_m"])),
            num(s, &["internal_force_rms_n"]),
            pct(s)
        );
    };
    row(&mut md, "Study I, rigid beam", r.get("study1_rigid"));
    row(&mut md, "Study I, spring object", r.get("study1_spring"));
    row(
        &mut md,
        "Study II, model-based leader",
        r.get("study2_model"),
    );
    row(
        &mut md,
        "Study II, baseline (Lee SE(3) + PD)",
        r.get("study2_baseline"),
    );
    let betas = [
        "study3_beta0",
        "study3_beta0.5",
        "study3_beta1",
        "study3_beta2",
    ];
    let cells = |f: &dyn Fn(&Value) -> String| -> String {
        betas
            .iter()
            .map(|b| r.get(b))
            .map(|s| if diverged(s) { "–".into() } else { f(s) })
            .collect::<Vec<_>>()
            .join(" / ")
    };
    let leader = betas
        .iter()
        .map(|b| r.get(b))
        .map(|s| {
            if diverged(s) {
                "diverges".into()
            } else {
                f3(num(s, &["leader", "rms_position_error_m"]))
            }
        })
        .collect::<Vec<_>>()
        .join(" / ");
    let _ = writeln!(
        md,
        "| Study III, β 0 / 0.5 / 1 / 2 | {leader} | {} | {} | {} | {} |",
        cells(&|s| crate::study::settling(Some(s)).replace(" / ", ",")),
        cells(&|s| f4(num(s, &["formation_rms_m"]))),
        cells(&|s| format!("{:.2}", num(s, &["internal_force_rms_n"]))),
        betas
            .iter()
            .map(|b| pct(r.get(b)))
            .collect::<Vec<_>>()
            .join(" / ")
    );
    md
}

/// One study's runs, every column but the machine's.
fn study(r: &Runs, scenario: ScenarioKind) -> String {
    let mut md = String::from(TABLE_HEAD_DOCS);
    for (v, s) in r.0.iter().filter(|(v, _)| v.scenario == scenario) {
        if v.delay_periods == 0 {
            md.push_str(&table_row(v, Some(s), None, &v.name, false));
        }
    }
    md
}

/// The rigid-beam studies with and without one period of actuation delay.
fn delay(r: &Runs) -> String {
    let mut md = String::from(
        "| preset | study | delay (periods) | diverged | mixer limited | formation RMS (m) | internal force RMS (N) |\n|---|---|---|---|---|---|---|\n",
    );
    for (v, s1) in r.0.iter().filter(|(v, _)| v.delay_periods > 0) {
        let s0 = r.get(v.name.strip_suffix("_delay1").unwrap_or(&v.name));
        let pair = |f: &dyn Fn(&Value) -> String| format!("{} / {}", f(s0), f(s1));
        let _ = writeln!(
            md,
            "| {} | {} | 0 / {} | {} | {} | {} | {} |",
            v.preset.name(),
            crate::figures::study_name(v.scenario.name()),
            v.delay_periods,
            pair(&|s| if diverged(s) { "yes" } else { "no" }.into()),
            pair(&pct),
            pair(&|s| f4(num(s, &["formation_rms_m"]))),
            pair(&|s| format!("{:.2}", num(s, &["internal_force_rms_n"]))),
        );
    }
    md
}

fn closed_loop(cases: &[ClosedLoopCase]) -> String {
    let mut md = String::from(
        "| preset, object | rotors | sensors | verdict | max abs z | least damping below 100 Hz (mode) | least damping, all modes |\n|---|---|---|---|---|---|---|\n",
    );
    for c in cases {
        let _ = writeln!(
            md,
            "| {}, {} | {} | {} | {} | {:.5} | {:.4} ({:.2} Hz, {}) | {:.4} |",
            c.preset,
            c.object,
            c.actuators,
            c.sensors,
            if c.stable { "STABLE" } else { "**UNSTABLE**" },
            c.max_abs_z,
            c.low_damping,
            c.low_hz,
            c.low_states.join(" / "),
            c.min_damping
        );
    }
    md
}

fn ideal() -> String {
    "ideal".into()
}

pub const CLOSED_LOOP_FILE: &str = "closed_loop.json";

fn read_closed_loop(out: &Path) -> Result<Vec<ClosedLoopCase>> {
    let path = out.join(CLOSED_LOOP_FILE);
    let text = std::fs::read_to_string(&path).with_context(|| format!("{}", path.display()))?;
    serde_json::from_str(&text).with_context(|| format!("{}", path.display()))
}

/// Writes every table into `out/tables/NAME.md`.
pub fn write_tables(out: &Path, tables: &[Table]) -> Result<()> {
    let dir = out.join("tables");
    std::fs::create_dir_all(&dir).with_context(|| format!("{}", dir.display()))?;
    for t in tables {
        let f = dir.join(format!("{}.md", t.name));
        std::fs::write(&f, &t.markdown).with_context(|| format!("{}", f.display()))?;
    }
    Ok(())
}

const BEGIN: &str = "<!-- uam-table ";
const END: &str = "<!-- /uam-table -->";

/// `doc` with each `uam-table` block's body replaced by its table, and the names of the blocks
/// whose body changed. A block naming no table, or one left open, is an error.
pub fn splice(doc: &str, tables: &[Table]) -> Result<(String, Vec<&'static str>)> {
    let mut out = String::with_capacity(doc.len());
    let mut changed = Vec::new();
    let mut rest = doc;
    while let Some(b) = rest.find(BEGIN) {
        let head_end = b
            + rest[b..]
                .find("-->")
                .context("a uam-table line is not closed")?
            + 3;
        let name = rest[b + BEGIN.len()..head_end - 3].trim();
        let t = tables
            .iter()
            .find(|t| t.name == name)
            .with_context(|| format!("uam-table {name}: no such table"))?;
        let body_start = head_end + 1;
        let end = body_start
            + rest
                .get(body_start..)
                .and_then(|r| r.find(END))
                .with_context(|| format!("uam-table {name}: no {END} line"))?;
        if rest[body_start..end] != t.markdown {
            changed.push(t.name);
        }
        out.push_str(&rest[..body_start]);
        out.push_str(&t.markdown);
        rest = &rest[end..];
    }
    out.push_str(rest);
    Ok((out, changed))
}

/// The documents whose tables are generated, relative to the checkout.
pub const DOCS: [&str; 3] = ["README.md", "docs/RESULTS.md", "docs/MODEL.md"];

/// Puts the tables into the docs under `root`, or with `check` only reports: the `file: block`
/// names that differ (empty when the docs hold exactly what the code produces).
pub fn update_docs(root: &Path, tables: &[Table], check: bool) -> Result<Vec<String>> {
    let mut stale = Vec::new();
    for doc in DOCS {
        let path = root.join(doc);
        let text = std::fs::read_to_string(&path).with_context(|| format!("{}", path.display()))?;
        let (new, changed) =
            splice(&text, tables).with_context(|| format!("{}", path.display()))?;
        if !text.contains(BEGIN) {
            bail!("{}: holds no uam-table block", path.display());
        }
        stale.extend(changed.iter().map(|n| format!("{doc}: {n}")));
        if !check && new != text {
            std::fs::write(&path, new).with_context(|| format!("{}", path.display()))?;
        }
    }
    Ok(stale)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_block_is_replaced_and_reported_only_when_it_differs() {
        let t = [Table {
            name: "x",
            markdown: "| a |\n".into(),
        }];
        let doc = "intro\n<!-- uam-table x -->\n| old |\n<!-- /uam-table -->\nend\n";
        let (new, changed) = splice(doc, &t).unwrap();
        assert_eq!(
            new,
            "intro\n<!-- uam-table x -->\n| a |\n<!-- /uam-table -->\nend\n"
        );
        assert_eq!(changed, ["x"]);
        let (again, changed) = splice(&new, &t).unwrap();
        assert_eq!(again, new);
        assert!(changed.is_empty());
        assert!(splice("<!-- uam-table y -->\n<!-- /uam-table -->\n", &t).is_err());
        assert!(splice("<!-- uam-table x -->\n| open |\n", &t).is_err());
    }
}
