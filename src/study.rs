//! `uam study all`: every run the results need, each in its own subdirectory, then their
//! figures, comparison overlays per study, `DIR/index.md` and markdown tables for docs/RESULTS.md.
//!
//! Running a variant is the caller's job (main.rs runs `uam sim` in-process), so this module
//! only knows the list, the layout and the reporting.

use crate::figures::{plot_runs, read_summary, study_name};
use crate::study_schedule::longest_first;
use anyhow::{anyhow, bail, Context, Result};
use indicatif::{ProgressBar, ProgressStyle};
use serde_json::Value;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::sync::OnceLock;
use std::time::Instant;

/// One run of a study.
#[derive(Debug, Clone, PartialEq)]
pub struct StudyVariant {
    /// Subdirectory name, unique within a study set.
    pub name: String,
    /// `study1`, `study2`, `study3`.
    pub scenario: String,
    /// `model` or `baseline`.
    pub controller: String,
    /// `rigid` or `spring`.
    pub object: String,
    pub beta: f64,
    /// `paper` or `rod`.
    pub preset: String,
    /// `[timing] actuation_delay_periods` of the run (0: none).
    pub delay_periods: u32,
}

impl StudyVariant {
    fn new(name: &str, scenario: &str, controller: &str, object: &str, beta: f64) -> Self {
        Self {
            name: name.into(),
            scenario: scenario.into(),
            controller: controller.into(),
            object: object.into(),
            beta,
            preset: "paper".into(),
            delay_periods: 0,
        }
    }

    fn rod(mut self) -> Self {
        self.preset = "rod".into();
        self
    }

    /// The same run with one period of actuation delay, named `<name>_delay1`.
    fn delayed(&self) -> Self {
        Self {
            name: format!("{}_delay1", self.name),
            delay_periods: 1,
            ..self.clone()
        }
    }
}

/// A set of variants compared in one overlay.
#[derive(Debug, Clone, PartialEq)]
pub struct StudyGroup {
    /// Subdirectory for the comparison figures.
    pub name: String,
    pub title: String,
    /// Names of the variants compared, in legend order.
    pub members: Vec<String>,
}

/// Every variant the results need, on both presets (`paper`, `rod`): Study I (rigid and
/// spring object), Study II (model on both objects vs baseline), Study III (both objects, and
/// on `paper` the beta sweep 0, 0.5, 1, 2), and each study's rigid-beam run again with one
/// period of actuation delay. Defaults: model controller, rigid object, beta 1.
pub fn variants() -> Vec<StudyVariant> {
    let mut v = vec![
        StudyVariant::new("study1_rigid", "study1", "model", "rigid", 1.0),
        StudyVariant::new("study1_spring", "study1", "model", "spring", 1.0),
        StudyVariant::new("study1_rod_rigid", "study1", "model", "rigid", 1.0).rod(),
        StudyVariant::new("study1_rod_spring", "study1", "model", "spring", 1.0).rod(),
        StudyVariant::new("study2_model", "study2", "model", "rigid", 1.0),
        StudyVariant::new("study2_spring", "study2", "model", "spring", 1.0),
        StudyVariant::new("study2_baseline", "study2", "baseline", "rigid", 1.0),
        StudyVariant::new("study2_rod_model", "study2", "model", "rigid", 1.0).rod(),
        StudyVariant::new("study2_rod_spring", "study2", "model", "spring", 1.0).rod(),
        StudyVariant::new("study2_rod_baseline", "study2", "baseline", "rigid", 1.0).rod(),
    ];
    for beta in [0.0, 0.5, 1.0, 2.0] {
        v.push(StudyVariant::new(
            &format!("study3_beta{beta}"),
            "study3",
            "model",
            "rigid",
            beta,
        ));
    }
    v.push(StudyVariant::new(
        "study3_spring",
        "study3",
        "model",
        "spring",
        1.0,
    ));
    v.push(StudyVariant::new("study3_rod_rigid", "study3", "model", "rigid", 1.0).rod());
    v.push(StudyVariant::new("study3_rod_spring", "study3", "model", "spring", 1.0).rod());
    let delayed: Vec<StudyVariant> = [
        "study1_rigid",
        "study2_model",
        "study3_beta1",
        "study1_rod_rigid",
        "study2_rod_model",
        "study3_rod_rigid",
    ]
    .iter()
    .filter_map(|n| v.iter().find(|x| x.name == *n).map(StudyVariant::delayed))
    .collect();
    v.extend(delayed);
    v
}

/// The study on a trajectory file (`uam study all --trajectory FILE`): the same comparisons
/// as the paper's studies, on the file's path: rigid vs spring object, model-based vs
/// baseline leader, follower admittance beta 0.5, 1, 2.
pub fn trajectory_variants() -> Vec<StudyVariant> {
    let mut v = vec![
        StudyVariant::new("trajectory_rigid", "trajectory", "model", "rigid", 1.0),
        StudyVariant::new("trajectory_spring", "trajectory", "model", "spring", 1.0),
        StudyVariant::new(
            "trajectory_baseline",
            "trajectory",
            "baseline",
            "rigid",
            1.0,
        ),
    ];
    for beta in [0.5, 2.0] {
        v.push(StudyVariant::new(
            &format!("trajectory_beta{beta}"),
            "trajectory",
            "model",
            "rigid",
            beta,
        ));
    }
    v
}

/// The overlays of [`trajectory_variants`].
pub fn trajectory_groups() -> Vec<StudyGroup> {
    let g = |name: &str, title: &str, members: &[&str]| StudyGroup {
        name: name.into(),
        title: title.into(),
        members: members.iter().map(|m| m.to_string()).collect(),
    };
    vec![
        g(
            "compare_trajectory_object",
            "Trajectory: rigid vs spring object",
            &["trajectory_rigid", "trajectory_spring"],
        ),
        g(
            "compare_trajectory_controller",
            "Trajectory: model-based vs baseline controller",
            &["trajectory_rigid", "trajectory_baseline"],
        ),
        g(
            "compare_trajectory_beta",
            "Trajectory: follower admittance gain β",
            &["trajectory_beta0.5", "trajectory_rigid", "trajectory_beta2"],
        ),
    ]
}

/// The comparison overlays drawn from [`variants`].
pub fn groups() -> Vec<StudyGroup> {
    let g = |name: &str, title: &str, members: &[&str]| StudyGroup {
        name: name.into(),
        title: title.into(),
        members: members.iter().map(|m| m.to_string()).collect(),
    };
    vec![
        g(
            "compare_study1_object",
            "Study I: rigid vs spring object",
            &["study1_rigid", "study1_spring"],
        ),
        g(
            "compare_study2_controller",
            "Study II: model-based vs baseline controller",
            &["study2_model", "study2_baseline"],
        ),
        g(
            "compare_study3_beta",
            "Study III: follower admittance gain β",
            &[
                "study3_beta0",
                "study3_beta0.5",
                "study3_beta1",
                "study3_beta2",
            ],
        ),
    ]
}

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

/// The runner of one variant: runs it into the directory given. Called from several threads
/// at once (each call owns its pipeline).
pub type Runner<'a> = dyn Fn(&StudyVariant, &Path) -> Result<()> + Sync + 'a;

/// Runs every variant into `out/<name>` with `runner`, plots each run and each comparison, and
/// writes `out/index.md`. A failing variant does not stop the others; the call fails at the
/// end, after index.md is written, naming the variants that failed. `jobs` variants run at
/// once (0: one per core); the outputs do not depend on it.
pub fn study_all(out: &Path, opts: &StudyOptions, runner: &Runner) -> Result<StudyReport> {
    run_variants_on(out, &variants(), &groups(), opts, runner)
}

/// How a study set runs; the outputs other than the figures do not depend on it.
#[derive(Debug, Clone, Copy)]
pub struct StudyOptions {
    /// Variants at once, one pipeline per thread (0: one per core).
    pub jobs: usize,
    /// Each run's figures and the comparison overlays (off: tables and data only).
    pub figures: bool,
}

impl Default for StudyOptions {
    fn default() -> Self {
        Self {
            jobs: 0,
            figures: true,
        }
    }
}

/// [`study_all`] for an explicit list (tests, partial reruns), on every core.
pub fn run_variants(
    out: &Path,
    variants: &[StudyVariant],
    groups: &[StudyGroup],
    runner: &Runner,
) -> Result<StudyReport> {
    run_variants_on(out, variants, groups, &StudyOptions::default(), runner)
}

pub use crate::pool::worker_count;

/// One variant: run, plot, read its summary.
fn run_one(
    v: &StudyVariant,
    out: &Path,
    figures: bool,
    pb: &ProgressBar,
    runner: &Runner,
) -> StudyOutcome {
    let dir = out.join(&v.name);
    let start = Instant::now();
    let result = std::fs::create_dir_all(&dir)
        .with_context(|| format!("cannot create {}", dir.display()))
        .and_then(|_| runner(v, &dir))
        .and_then(|_| match figures {
            true => plot_runs(std::slice::from_ref(&dir), &dir),
            false => Ok(Vec::new()),
        });
    let wall_s = start.elapsed().as_secs_f64();
    let (figures, error) = match result {
        Ok(f) => (f, None),
        Err(e) => {
            pb.println(format!("{}: failed: {e:#}", v.name));
            (Vec::new(), Some(format!("{e:#}").replace('\n', " ")))
        }
    };
    let summary = read_summary(&dir).ok().flatten();
    if error.is_none() {
        pb.println(format!(
            "{}: done in {wall_s:.1} s{}",
            v.name,
            headline(summary.as_ref())
        ));
    }
    pb.inc(1);
    StudyOutcome {
        variant: v.clone(),
        dir,
        figures,
        summary,
        wall_s,
        error,
    }
}

/// One comparison overlay of a group's successful runs (`dirs`); `None` (and a line on the
/// progress bar) when fewer than two succeeded or the plot failed.
fn overlay(g: &StudyGroup, dirs: &[PathBuf], out: &Path, pb: &ProgressBar) -> Option<Vec<PathBuf>> {
    if dirs.len() < 2 {
        pb.println(format!(
            "{}: fewer than two successful runs, no overlay",
            g.name
        ));
        return None;
    }
    match plot_runs(dirs, &out.join(&g.name)) {
        Ok(f) => Some(f),
        Err(e) => {
            pb.println(format!("{}: overlay failed: {e:#}", g.name));
            None
        }
    }
}

/// A task of `uam study all`'s pool: a variant (run and plot), or a comparison overlay, which
/// waits for its members.
enum Task<'a> {
    Run(&'a StudyVariant),
    Overlay(&'a StudyGroup),
}

enum Done {
    Run(Box<StudyOutcome>),
    Drawn(Option<Vec<PathBuf>>),
}

/// [`run_variants`] with `jobs` worker threads (0: one per core). The workers take variants
/// longest first ([`longest_first`]: the runs differ by 10x in cost), and each comparison
/// overlay as soon as its members are done; the outcomes are kept in the list's order, so
/// index.md does not depend on `jobs`.
pub fn run_variants_on(
    out: &Path,
    variants: &[StudyVariant],
    groups: &[StudyGroup],
    opts: &StudyOptions,
    runner: &Runner,
) -> Result<StudyReport> {
    let jobs = opts.jobs;
    let groups = if opts.figures { groups } else { &[] };
    std::fs::create_dir_all(out).with_context(|| format!("cannot create {}", out.display()))?;
    let pb = ProgressBar::new(variants.len() as u64);
    pb.set_style(
        ProgressStyle::with_template("{spinner} [{elapsed_precise}] {bar:30} {pos}/{len} {msg}")
            .map_err(|e| anyhow!("progress bar template: {e}"))?,
    );
    pb.enable_steady_tick(std::time::Duration::from_millis(200));
    let workers = worker_count(jobs, variants.len());
    pb.set_message(format!(
        "running {} variants on {workers} threads",
        variants.len()
    ));

    // One pool for runs and overlays: the runs longest first, each overlay as soon as its
    // members are done (it reads their trajectories), so no worker waits at a phase's end.
    let mut tasks: Vec<Task> = variants.iter().map(Task::Run).collect();
    tasks.extend(groups.iter().map(Task::Overlay));
    let member = |m: &String| variants.iter().position(|v| &v.name == m);
    let after: Vec<Vec<usize>> = tasks
        .iter()
        .map(|t| match t {
            Task::Run(_) => vec![],
            Task::Overlay(g) => g.members.iter().filter_map(member).collect(),
        })
        .collect();
    let mut order = longest_first(variants);
    order.extend(variants.len()..tasks.len());
    // A run's directory once it succeeded, for the overlays that wait on it.
    let succeeded: Vec<OnceLock<Option<PathBuf>>> =
        variants.iter().map(|_| OnceLock::new()).collect();
    let done = crate::pool::parallel_map_after(&tasks, &order, &after, jobs, |k, t| match t {
        Task::Run(v) => {
            let o = run_one(v, out, opts.figures, &pb, runner);
            let _ = succeeded[k].set(o.error.is_none().then(|| o.dir.clone()));
            Done::Run(Box::new(o))
        }
        Task::Overlay(g) => {
            let dirs: Vec<PathBuf> = after[k]
                .iter()
                .filter_map(|&i| succeeded[i].get().cloned().flatten())
                .collect();
            Done::Drawn(overlay(g, &dirs, out, &pb))
        }
    });
    let mut outcomes = Vec::with_capacity(variants.len());
    let mut drawn = Vec::with_capacity(groups.len());
    for d in done {
        match d {
            Done::Run(o) => outcomes.push(*o),
            Done::Drawn(f) => drawn.push(f),
        }
    }
    let comparisons: Vec<(StudyGroup, Vec<PathBuf>)> = groups
        .iter()
        .zip(drawn)
        .filter_map(|(g, f)| f.map(|f| (g.clone(), f)))
        .collect();
    pb.finish_with_message("done");

    let index = out.join("index.md");
    let report = StudyReport {
        out: out.to_path_buf(),
        outcomes,
        comparisons,
        index: index.clone(),
    };
    std::fs::write(&index, index_markdown(&report))
        .with_context(|| format!("cannot write {}", index.display()))?;

    let failed: Vec<String> = report
        .outcomes
        .iter()
        .filter_map(|o| o.error.as_ref().map(|e| format!("{}: {e}", o.variant.name)))
        .collect();
    if !failed.is_empty() {
        bail!(
            "{} of {} study variants failed ({}); see {}",
            failed.len(),
            report.outcomes.len(),
            failed.join("; "),
            index.display()
        );
    }
    Ok(report)
}

fn headline(s: Option<&Value>) -> String {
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
        v.preset,
        study_name(&v.scenario),
        v.controller,
        v.object,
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

fn index_markdown(r: &StudyReport) -> String {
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn variants_cover_the_studies_and_groups_resolve() {
        let v = variants();
        assert_eq!(v.len(), 23);
        assert_eq!(v.iter().filter(|x| x.preset == "rod").count(), 10);
        assert_eq!(v.iter().filter(|x| x.delay_periods == 1).count(), 6);
        let names: Vec<&str> = v.iter().map(|x| x.name.as_str()).collect();
        for g in groups() {
            for m in &g.members {
                assert!(names.contains(&m.as_str()), "{m}");
            }
        }
        let mut sorted = names.clone();
        sorted.sort();
        sorted.dedup();
        assert_eq!(sorted.len(), names.len(), "names are unique");
        assert!(v.iter().any(|x| x.controller == "baseline"));
        assert!(v.iter().any(|x| x.object == "spring"));
    }
}
