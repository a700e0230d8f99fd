//! `uam study all` (every study variant in process: runs, figures, index.md, the docs' tables)
//! and `uam study docs` (those tables into README.md, docs/RESULTS.md and docs/MODEL.md, or `--check` them).

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::{Context, Result};
use clap::{Args, Subcommand};

use uam::mcap_stream::McapStream;
use uam::study::{StudyOptions, StudyVariant};
use uam::study_tables::{self, ClosedLoopCase};
use uam_control::LeaderLaw;
use uam_model::params::{ActuatorParams, Params, SensorParams};
use uam_node::ScenarioArgs;
use uam_plant::pipeline as sim;

#[derive(Subcommand)]
pub enum StudyWhich {
    /// Studies I-III, both controllers for II, the beta sweep for III, both object models,
    /// the actuation-delay runs and the closed-loop report; DIR/tables/ holds the docs' tables.
    All(AllArgs),
    /// Puts the tables of a finished `uam study all` into README.md, docs/RESULTS.md and docs/MODEL.md
    /// (between their `<!-- uam-table NAME -->` lines); `--check` only compares.
    Docs {
        /// The `uam study all` output folder.
        dir: PathBuf,
        /// The checkout holding README.md and docs/.
        #[arg(long, default_value = ".")]
        root: PathBuf,
        /// Change nothing; exit 1 naming each table that differs from the code's.
        #[arg(long)]
        check: bool,
    },
}

#[derive(Args)]
pub struct AllArgs {
    #[command(flatten)]
    out: uam::outdir::OutArgs,
    /// Variants run at once, one pipeline per thread (0: one per core); the outputs do not
    /// depend on it.
    #[arg(long, default_value_t = 0)]
    jobs: usize,
    /// Run the comparisons (object, leader law, beta) on a trajectory file's path instead
    /// of the paper's three studies.
    #[arg(long)]
    trajectory: Option<PathBuf>,
    /// Sensors of every variant: ideal | realistic (see `uam sim --help`).
    #[arg(long, value_parser = ["ideal", "realistic"])]
    sensors: Option<String>,
    /// Seed of the plant's sensor noise, the same for every variant.
    #[arg(long)]
    seed: Option<u64>,
    /// Rotors of every variant: ideal | realistic (see `uam sim --help`).
    #[arg(long, value_parser = ["ideal", "realistic"])]
    actuators: Option<String>,
    /// No figures (each run's data, index.md and the tables only).
    #[arg(long)]
    no_plot: bool,
}

pub fn run(which: StudyWhich) -> Result<ExitCode> {
    match which {
        StudyWhich::All(a) => {
            let out = a.out.prepare(Path::new("out/study"))?;
            all(&out, &a)
        }
        StudyWhich::Docs { dir, root, check } => docs(&dir, &root, check),
    }
}

/// One variant in process, as `uam sim` would fly it.
fn run_variant(v: &StudyVariant, dir: &Path, a: &AllArgs) -> Result<()> {
    let mut s = ScenarioArgs::study1();
    match &a.trajectory {
        Some(f) => s.flight.trajectory = Some(f.clone()),
        None => s.flight.scenario = v.scenario,
    }
    s.flight.controller = v.controller;
    s.object = Some(v.object);
    s.beta = Some(v.beta);
    s.preset = v.preset.name().into();
    s.sensors = a.sensors.clone();
    s.seed = a.seed;
    s.actuators = a.actuators.clone();
    let mut p = s.params()?;
    p.timing.actuation_delay_periods = v.delay_periods;
    p.validate()?;
    let start = std::time::SystemTime::now();
    let step = uam_plant::step::resolve(&p).context("physics step")?;
    let spec = s.spec(&p)?;
    std::fs::create_dir_all(dir).with_context(|| dir.display().to_string())?;
    // The MCAP log written as the run goes, as `uam sim` does.
    let (mcap, tap) = McapStream::start(dir, &p, uam::mcap_log::unix_ns(start));
    let opts = sim::RunOptions {
        tap: Some(tap),
        ..sim::RunOptions::default()
    };
    sim::run_with(&p, step, &spec, Some(dir), opts)?;
    mcap.finish()?;
    Ok(())
}

fn all(out: &Path, a: &AllArgs) -> Result<ExitCode> {
    if let Some(f) = &a.trajectory {
        // One line before anything runs if the file is bad.
        let p = ScenarioArgs::study1().params()?;
        uam_control::waypoints::WaypointPath::load_for_run(f, &p)?;
    }
    let runner = |v: &StudyVariant, dir: &Path| run_variant(v, dir, a);
    let opts = StudyOptions {
        jobs: a.jobs,
        figures: !a.no_plot,
    };
    if a.trajectory.is_some() {
        let report = uam::study::run_variants_on(
            out,
            &uam::study::trajectory_variants(),
            &uam::study::trajectory_groups(),
            &opts,
            &runner,
        )?;
        outln!("index: {}", report.index.display());
        return Ok(ExitCode::SUCCESS);
    }
    let report = uam::study::study_all(out, &opts, &runner)?;
    outln!("index: {}", report.index.display());
    let cases = closed_loop_cases()?;
    let path = out.join(study_tables::CLOSED_LOOP_FILE);
    std::fs::write(&path, serde_json::to_string_pretty(&cases)?)
        .with_context(|| path.display().to_string())?;
    let steps = uam::study_steps::step_cases()?;
    let path = out.join(uam::study_steps::STEPS_FILE);
    std::fs::write(&path, serde_json::to_string_pretty(&steps)?)
        .with_context(|| path.display().to_string())?;
    let tables = study_tables::tables(out)?;
    study_tables::write_tables(out, &tables)?;
    outln!(
        "tables for README.md and docs/: {} (`uam study docs {}` puts them in)",
        out.join("tables").display(),
        out.display()
    );
    Ok(ExitCode::SUCCESS)
}

/// The closed loop at hover on both presets and both object models (model-based leader): the
/// rotors ideal and lagging with the true state, then lagging with raw sensor samples (the
/// estimators and the filters for raw samples in the loop).
fn closed_loop_cases() -> Result<Vec<ClosedLoopCase>> {
    let mut cases = Vec::new();
    for (actuators, sensors) in [
        ("ideal", "ideal"),
        ("realistic", "ideal"),
        ("realistic", "realistic"),
    ] {
        for preset in ["paper", "rod"] {
            for object in ["rigid", "spring"] {
                let mut p = Params::load(preset, None)?;
                p.object.model = object.parse().map_err(anyhow::Error::msg)?;
                p.actuators = ActuatorParams::preset(actuators).map_err(anyhow::Error::msg)?;
                p.sensors = SensorParams::preset(sensors).map_err(anyhow::Error::msg)?;
                p.validate()?;
                let r = uam_plant::closed_loop::closed_loop_modes(&p, LeaderLaw::Model)
                    .with_context(|| {
                        format!("closed loop, {preset}, {object}, {actuators} rotors, {sensors} sensors")
                    })?;
                cases.push(ClosedLoopCase::of(preset, object, actuators, sensors, &r));
            }
        }
    }
    Ok(cases)
}

fn docs(dir: &Path, root: &Path, check: bool) -> Result<ExitCode> {
    let tables = study_tables::tables(dir)?;
    let stale = study_tables::update_docs(root, &tables, check)?;
    if stale.is_empty() {
        outln!("the docs' tables are what the code produces");
        return Ok(ExitCode::SUCCESS);
    }
    if check {
        errln!(
            "error: tables differ from `uam study all`'s ({}): run `uam study docs {}` and commit",
            stale.join(", "),
            dir.display()
        );
        return Ok(ExitCode::FAILURE);
    }
    outln!("updated: {}", stale.join(", "));
    Ok(ExitCode::SUCCESS)
}
