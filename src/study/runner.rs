//! Running a study set: each variant into its own directory and each overlay as soon as its
//! members are done, on a pool of workers; then `index.md`.
//!
//! Running a variant is the caller's job (main.rs runs `uam sim` in-process), so this module
//! only knows the layout and the order.

use anyhow::{anyhow, bail, Context, Result};
use indicatif::{ProgressBar, ProgressStyle};
use std::path::{Path, PathBuf};
use std::sync::OnceLock;
use std::time::Instant;

use super::outcome::{StudyOutcome, StudyReport};
use super::report::{headline, index_markdown};
use super::{groups, variants, StudyGroup, StudyVariant};
use crate::figures::{plot_runs, read_summary};
use crate::study_schedule::longest_first;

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
    let groups = if opts.figures { groups } else { &[] };
    std::fs::create_dir_all(out).with_context(|| format!("cannot create {}", out.display()))?;
    let pb = progress_bar(variants.len(), worker_count(opts.jobs, variants.len()))?;
    let (outcomes, comparisons) = run_pool(out, variants, groups, opts, runner, &pb);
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
    fail_on_errors(&report)?;
    Ok(report)
}

fn progress_bar(variants: usize, workers: usize) -> Result<ProgressBar> {
    let pb = ProgressBar::new(variants as u64);
    pb.set_style(
        ProgressStyle::with_template("{spinner} [{elapsed_precise}] {bar:30} {pos}/{len} {msg}")
            .map_err(|e| anyhow!("progress bar template: {e}"))?,
    );
    pb.enable_steady_tick(std::time::Duration::from_millis(200));
    pb.set_message(format!("running {variants} variants on {workers} threads"));
    Ok(pb)
}

/// Outcomes in the list's order, and the overlays that were drawn.
type PoolResult = (Vec<StudyOutcome>, Vec<(StudyGroup, Vec<PathBuf>)>);

/// One pool for runs and overlays: the runs longest first, each overlay as soon as its
/// members are done (it reads their trajectories), so no worker waits at a phase's end.
fn run_pool(
    out: &Path,
    variants: &[StudyVariant],
    groups: &[StudyGroup],
    opts: &StudyOptions,
    runner: &Runner,
    pb: &ProgressBar,
) -> PoolResult {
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
    let done = crate::pool::parallel_map_after(&tasks, &order, &after, opts.jobs, |k, t| match t {
        Task::Run(v) => {
            let o = run_one(v, out, opts.figures, pb, runner);
            let _ = succeeded[k].set(o.error.is_none().then(|| o.dir.clone()));
            Done::Run(Box::new(o))
        }
        Task::Overlay(g) => {
            let dirs: Vec<PathBuf> = after[k]
                .iter()
                .filter_map(|&i| succeeded[i].get().cloned().flatten())
                .collect();
            Done::Drawn(overlay(g, &dirs, out, pb))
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
    let comparisons = groups
        .iter()
        .zip(drawn)
        .filter_map(|(g, f)| f.map(|f| (g.clone(), f)))
        .collect();
    (outcomes, comparisons)
}

/// The call fails after index.md is written, naming the variants that failed.
fn fail_on_errors(report: &StudyReport) -> Result<()> {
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
            report.index.display()
        );
    }
    Ok(())
}
