//! The Markdown of a study set: its rows (index.md and the docs' tables) and `index.md`.

use std::fmt::Write as _;
use std::path::Path;

use serde_json::Value;

use super::outcome::{StudyOutcome, StudyReport};
use super::StudyVariant;
use crate::figures::study_name;

pub(super) fn headline(s: Option<&Value>) -> String {
    let Some(s) = s else { return String::new() };
    let f = |k: &[&str]| num(s, k).map_or("–".into(), |v| format!("{v:.3}"));
    format!(
        " (leader RMS error {} m, formation RMS {} m, internal force RMS {} N)",
        f(&["leader", "rms_position_error_m"]),
        f(&["formation_rms_m"]),
        f(&["internal_force_rms_n"])
    )
}

fn num(s: &Value, path: &[&str]) -> Option<f64> {
    path.iter().try_fold(s, |v, k| v.get(k))?.as_f64()
}

/// A summary number for a table cell; "–" when absent.
fn cell(s: Option<&Value>, path: &[&str], digits: usize) -> String {
    match s.and_then(|s| num(s, path)) {
        Some(v) if v.is_finite() => format!("{v:.digits$}"),
        Some(v) => format!("{v}"),
        None => "–".into(),
    }
}

/// Leader settling time per step, "2.6 / 4.5 / –" (– = did not settle), from `leader_settling`.
pub(crate) fn settling(s: Option<&Value>) -> String {
    let Some(steps) = s
        .and_then(|s| s.get("leader_settling"))
        .and_then(Value::as_array)
    else {
        return "–".into();
    };
    if steps.is_empty() {
        return "–".into();
    }
    steps
        .iter()
        .map(|st| {
            st.get("settling_time_s")
                .and_then(Value::as_f64)
                .map_or("–".into(), |t| format!("{t:.1}"))
        })
        .collect::<Vec<_>>()
        .join(" / ")
}

fn diverged(s: Option<&Value>) -> &'static str {
    match s.and_then(|s| s.get("diverged")).and_then(Value::as_bool) {
        Some(true) => "**yes**",
        Some(false) => "no",
        None => "–",
    }
}

const COLUMNS: &str = "| run | preset | scenario | controller | object | β | diverged | leader RMS / max error (m) | leader settling (s) | follower RMS / max error (m) | formation RMS (m) | internal force RMS (N) | force-sum error max (N) | mixer limited (%) |";

/// The study table's head with the machine-dependent realtime factor (index.md).
fn table_head() -> String {
    format!("{COLUMNS} realtime factor |\n|{}\n", "---|".repeat(15))
}

/// The same without it: the docs' tables, which must not change from machine to machine.
pub(crate) const TABLE_HEAD_DOCS: &str = concat!(
    "| run | preset | scenario | controller | object | β | diverged | leader RMS / max error (m) | leader settling (s) | follower RMS / max error (m) | formation RMS (m) | internal force RMS (N) | force-sum error max (N) | mixer limited (%) |",
    "\n|---|---|---|---|---|---|---|---|---|---|---|---|---|---|\n"
);

/// One run's row; `machine` adds the realtime factor.
pub(crate) fn table_row(
    v: &StudyVariant,
    s: Option<&Value>,
    error: Option<&str>,
    link: &str,
    machine: bool,
) -> String {
    let head = format!(
        "| {link} | {} | {} | {} | {} | {} |",
        v.preset.name(),
        study_name(v.scenario.name()),
        v.controller.name(),
        v.object.name(),
        v.beta
    );
    let rtf = if machine {
        format!(" {} |", cell(s, &["realtime_factor"], 1))
    } else {
        String::new()
    };
    if let Some(e) = error {
        let blanks = if machine { 8 } else { 7 };
        return format!(
            "{head} failed: {} |{}\n",
            e.replace('|', "\\|"),
            " |".repeat(blanks)
        );
    }
    let sat = s
        .and_then(|s| num(s, &["saturation_fraction"]))
        .map_or("–".into(), |f| format!("{:.1}", 100.0 * f));
    // A diverged run's errors are numbers from a state that has left the physics: say when
    // it diverged instead.
    if let Some(t) = s
        .filter(|s| s.get("diverged").and_then(Value::as_bool) == Some(true))
        .and_then(|s| num(s, &["diverged_at_s"]))
    {
        return format!("{head} **yes**, at {t:.2} s | – | – | – | – | – | – | {sat} |{rtf}\n");
    }
    format!(
        "{head} {} | {} / {} | {} | {} / {} | {} | {} | {} | {sat} |{rtf}\n",
        diverged(s),
        cell(s, &["leader", "rms_position_error_m"], 3),
        cell(s, &["leader", "max_position_error_m"], 3),
        settling(s),
        cell(s, &["follower", "rms_position_error_m"], 3),
        cell(s, &["follower", "max_position_error_m"], 3),
        cell(s, &["formation_rms_m"], 4),
        cell(s, &["internal_force_rms_n"], 3),
        cell(s, &["force_sum_error_max_n"], 3),
    )
}

fn outcome_row(o: &StudyOutcome, link: &str) -> String {
    table_row(
        &o.variant,
        o.summary.as_ref(),
        o.error.as_deref(),
        link,
        true,
    )
}

/// `path` relative to `base` when it lies under it (links in index.md stay relative).
fn rel(path: &Path, base: &Path) -> String {
    path.strip_prefix(base)
        .unwrap_or(path)
        .to_string_lossy()
        .replace('\\', "/")
}

pub(super) fn index_markdown(r: &StudyReport) -> String {
    let mut md = String::new();
    let _ = writeln!(md, "# uam study results\n");
    let _ = writeln!(md, "Generated by `uam study all --out {}`. One directory per run (trajectory.csv, summary.json, run.mcap, figures).\n", r.out.display());
    let _ = writeln!(md, "## Summary\n");
    md.push_str(&table_head());
    for o in &r.outcomes {
        md.push_str(&outcome_row(
            o,
            &format!("[{}]({}/)", o.variant.name, o.variant.name),
        ));
    }
    for (g, figs) in &r.comparisons {
        let _ = writeln!(md, "\n## {}\n", g.title);
        for f in figs {
            let f = rel(f, &r.out);
            let _ = writeln!(md, "![{f}]({f})\n");
        }
    }
    let _ = writeln!(md, "\n## Runs\n");
    for o in &r.outcomes {
        let _ = writeln!(md, "### {}\n", o.variant.name);
        if let Some(e) = &o.error {
            let _ = writeln!(md, "Failed: {e}\n");
            continue;
        }
        md.push_str(&table_head());
        md.push_str(&outcome_row(o, &o.variant.name));
        md.push('\n');
        for f in &o.figures {
            let f = rel(f, &r.out);
            let _ = writeln!(md, "[{f}]({f})  ");
        }
        // The data files next to the figures (CSV for PlotJuggler, MCAP for Foxglove).
        for f in ["trajectory.csv", "summary.json", "run.mcap"] {
            if o.dir.join(f).exists() {
                let _ = writeln!(md, "[{0}/{f}]({0}/{f})  ", o.variant.name);
            }
        }
        md.push('\n');
    }
    md
}
