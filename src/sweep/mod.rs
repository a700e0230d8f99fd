//! `uam sweep`: Monte Carlo over a declared uncertainty. N runs of one scenario, each with
//! parameters drawn for its index ([`uncertainty`]), run on every core through the study's
//! pool (each run's pipeline single-threaded), one row per run in `sweep.csv`, the verdict in
//! `sweep.json` and `sweep.png` ([`report`]), with where success turns to failure along the
//! two most influential parameters ([`boundary`]). `--shard K/N` runs the runs with
//! `index % N == K - 1`; `uam sweep merge` joins shards' rows into the unsharded table and
//! refuses when the shards lack runs of the sweep ([`coverage`]).
//!
//! A directory holds `sweep.csv`, `sweep.json`, `base_params.toml` (the resolved nominal
//! parameters every row is laid over) and `worst/run_K.toml` (the worst runs' parameters).
//! Any row replays alone: `uam sim --sweep-row DIR/sweep.csv:K`.

pub mod boundary;
pub mod coverage;
pub mod report;
pub mod uncertainty;

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{anyhow, bail, ensure, Context, Result};
use indicatif::{ProgressBar, ProgressStyle};
use serde::{Deserialize, Serialize};

use coverage::Coverage;
use uam_control::RunSpec;
use uam_model::params::{Params, PhysicsDt};
use uam_plant::step::StepChoice;
use uncertainty::{apply, Uncertainty};

/// What was run, shared by every row (written in sweep.json, read back by `--sweep-row`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SweepMeta {
    pub scenario: String,
    pub controller: String,
    pub duration_s: Option<f64>,
    /// Runs of the whole sweep (all shards).
    pub runs: u64,
    /// The value columns: `path` or `path:scale`.
    pub columns: Vec<String>,
}

/// The outcome columns of a row, after the run index, the sensor seed and the values.
pub const OUTCOME_COLUMNS: [&str; 11] = [
    "diverged",
    "diverged_at_s",
    "saturation_fraction",
    "leader_rms_m",
    "formation_rms_m",
    "formation_max_m",
    "internal_force_rms_n",
    "internal_force_max_n",
    "force_sum_error_max_n",
    "success",
    "error",
];

/// Success: no divergence, the mixer limited under 1 % of periods, formation RMS <= 2 cm.
pub const MAX_SATURATION: f64 = 0.01;
pub const MAX_FORMATION_RMS_M: f64 = 0.02;

/// `K/N` with 1 <= K <= N.
pub fn parse_shard(s: &str) -> Result<(u64, u64), String> {
    let bad = || format!("--shard: `{s}`: expected K/N with 1 <= K <= N");
    let (k, n) = s.split_once('/').ok_or_else(bad)?;
    let (k, n): (u64, u64) = (
        k.trim().parse().map_err(|_| bad())?,
        n.trim().parse().map_err(|_| bad())?,
    );
    if k == 0 || n == 0 || k > n {
        return Err(bad());
    }
    Ok((k, n))
}

/// The physics step of a sweep's run and its parameters with that step pinned: with
/// `physics_dt = "auto"`, every run integrates at the `nominal` step (the base's, resolved
/// once by the calibration stage), or at its own stability step where a perturbation (a
/// stiffer grasp) makes that finer. One accuracy search for the sweep, not one per run;
/// `--sweep-row` replays a run with the same step.
pub fn pin_step(
    base: &Params,
    nominal: &StepChoice,
    mut p: Params,
) -> Result<(Params, StepChoice), String> {
    if p.timing.physics_dt != PhysicsDt::Auto || p.timing.control_hz != base.timing.control_hz {
        let step = uam_plant::step::resolve(&p).map_err(|e| e.to_string())?;
        return Ok((p, step));
    }
    let step = uam_plant::step::pinned(nominal, &p).map_err(|e| e.to_string())?;
    p.timing.physics_dt = PhysicsDt::Seconds(step.dt_s);
    Ok((p, step))
}

/// Physics sub-steps per period of run `run` (its plant's step): its relative cost.
fn estimated_cost(base: &Params, nominal: &StepChoice, u: &Uncertainty, run: u64) -> f64 {
    let s = u.sample(run, base.sensors.seed);
    apply(base, &u.factors, &s.values, Some(s.sensors_seed))
        .and_then(|p| pin_step(base, nominal, p))
        .map_or(1.0, |(_, step)| f64::from(step.substeps))
}

/// One run's row: index, sensor seed, values, outcome (as CSV fields).
fn run_row(
    base: &Params,
    nominal: &StepChoice,
    spec: &RunSpec,
    u: &Uncertainty,
    run: u64,
) -> Vec<String> {
    let s = u.sample(run, base.sensors.seed);
    let mut row = vec![run.to_string(), s.sensors_seed.to_string()];
    row.extend(s.values.iter().map(|v| v.to_string()));
    let outcome = apply(base, &u.factors, &s.values, Some(s.sensors_seed))
        .and_then(|p| pin_step(base, nominal, p))
        .map_err(|e| format!("parameters: {e}"))
        .and_then(|(p, step)| {
            uam_plant::pipeline::run(&p, step, spec, None).map_err(|e| e.to_string())
        });
    match outcome {
        Ok(sum) => {
            let ok = !sum.diverged
                && sum.saturation_fraction < MAX_SATURATION
                && sum.formation_rms_m <= MAX_FORMATION_RMS_M;
            row.extend([
                (sum.diverged as u8).to_string(),
                sum.diverged_at_s.map_or(String::new(), |t| t.to_string()),
                sum.saturation_fraction.to_string(),
                sum.leader.rms_position_error_m.to_string(),
                sum.formation_rms_m.to_string(),
                sum.formation_max_m.to_string(),
                sum.internal_force_rms_n.to_string(),
                sum.internal_force_max_n.to_string(),
                sum.force_sum_error_max_n.to_string(),
                (ok as u8).to_string(),
                String::new(),
            ]);
        }
        Err(e) => {
            row.extend((0..OUTCOME_COLUMNS.len() - 2).map(|_| String::new()));
            row.push("0".into());
            row.push(e.replace(['\n', '\r'], " "));
        }
    }
    row
}

pub fn header(columns: &[String]) -> Vec<String> {
    let mut h = vec!["run".to_string(), "sensors_seed".to_string()];
    h.extend(columns.iter().cloned());
    h.extend(OUTCOME_COLUMNS.iter().map(|s| s.to_string()));
    h
}

/// Runs the sweep (or its shard) into `out`: sweep.csv, base_params.toml, sweep.json,
/// sweep.png. Returns the report's one-line verdict.
#[allow(clippy::too_many_arguments)]
pub fn run_sweep(
    base: &Params,
    spec: &RunSpec,
    u: &Uncertainty,
    runs: u64,
    shard: (u64, u64),
    jobs: usize,
    out: &Path,
    quiet: bool,
) -> Result<String> {
    ensure!(runs >= 1, "--runs: {runs}: must be at least 1");
    std::fs::create_dir_all(out).with_context(|| format!("cannot create {}", out.display()))?;
    let (k, n) = shard;
    let mine: Vec<u64> = (0..runs).filter(|r| r % n == k - 1).collect();
    let pb = if quiet {
        ProgressBar::hidden()
    } else {
        ProgressBar::new(mine.len() as u64)
    };
    pb.set_style(
        ProgressStyle::with_template(
            "{spinner} [{elapsed_precise}] {bar:30} {pos}/{len} runs, eta {eta} {msg}",
        )
        .map_err(|e| anyhow!("progress bar template: {e}"))?,
    );
    pb.set_message(format!(
        "on {} threads",
        crate::pool::worker_count(jobs, mine.len())
    ));
    let start = Instant::now();
    // Longest first: a stiffer grasp makes `physics_dt = "auto"` take several sub-steps per
    // period, so runs differ a few times in cost; the last one to start should be short.
    let nominal = uam_plant::step::resolve(base).context("physics step")?;
    let cost: Vec<f64> = mine
        .iter()
        .map(|&r| estimated_cost(base, &nominal, u, r))
        .collect();
    let mut order: Vec<usize> = (0..mine.len()).collect();
    order.sort_by(|&a, &b| cost[b].total_cmp(&cost[a]));
    let rows = crate::pool::parallel_map_ordered(&mine, &order, jobs, |_, &r| {
        let row = run_row(base, &nominal, spec, u, r);
        pb.inc(1);
        row
    });
    pb.finish_and_clear();
    let wall = start.elapsed().as_secs_f64();
    let meta = SweepMeta {
        scenario: spec.scenario.name().to_string(),
        controller: spec.law.name().to_string(),
        duration_s: spec.duration_s,
        runs,
        columns: u.factors.iter().map(|f| f.column()).collect(),
    };
    write_csv(&out.join("sweep.csv"), &header(&meta.columns), &rows)?;
    let bp = out.join("base_params.toml");
    std::fs::write(&bp, base.to_toml()).with_context(|| bp.display().to_string())?;
    // A shard records which one it is, so that a merge can name the shards it lacks.
    let cov = Coverage {
        shard: (n > 1).then_some((k, n)),
        missing: None,
    };
    report::write(out, &meta, base, &rows, Some(wall), &cov)
}

pub fn write_csv(path: &Path, header: &[String], rows: &[Vec<String>]) -> Result<()> {
    let mut w = csv::Writer::from_path(path).with_context(|| path.display().to_string())?;
    w.write_record(header)?;
    for r in rows {
        w.write_record(r)?;
    }
    w.flush().with_context(|| path.display().to_string())?;
    Ok(())
}

/// A sweep.csv: header and rows.
pub fn read_csv(path: &Path) -> Result<(Vec<String>, Vec<Vec<String>>)> {
    let mut r = csv::Reader::from_path(path).with_context(|| path.display().to_string())?;
    let header: Vec<String> = r
        .headers()
        .with_context(|| path.display().to_string())?
        .iter()
        .map(str::to_string)
        .collect();
    let mut rows = vec![];
    for rec in r.records() {
        let rec = rec.with_context(|| path.display().to_string())?;
        rows.push(rec.iter().map(str::to_string).collect());
    }
    Ok((header, rows))
}

fn read_report(dir: &Path) -> Result<serde_json::Value> {
    let p = dir.join("sweep.json");
    let text = std::fs::read_to_string(&p).with_context(|| p.display().to_string())?;
    serde_json::from_str(&text).with_context(|| p.display().to_string())
}

fn read_meta(dir: &Path) -> Result<SweepMeta> {
    serde_json::from_value(read_report(dir)?["meta"].clone())
        .with_context(|| format!("{}: meta", dir.join("sweep.json").display()))
}

/// The shard K/N a directory ran (sweep.json `shard`; absent: all runs, or a merge).
fn read_shard(dir: &Path) -> Result<Option<(u64, u64)>> {
    match &read_report(dir)?["shard"] {
        serde_json::Value::String(s) => parse_shard(s)
            .map(Some)
            .map_err(|e| anyhow!("{}: {e}", dir.join("sweep.json").display())),
        _ => Ok(None),
    }
}

/// One directory to merge: its header, its rows keyed by run index, and its shard.
struct Part {
    header: Vec<String>,
    rows: Vec<(u64, Vec<String>)>,
    shard: Option<(u64, u64)>,
}

/// A directory to merge, checked against the first directory's meta and base parameters.
fn read_part(d: &Path, meta: &SweepMeta, first: &Path, base_text: &str) -> Result<Part> {
    ensure!(
        &read_meta(d)? == meta,
        "{}: another sweep than {} (scenario, runs or columns differ)",
        d.display(),
        first.display()
    );
    let b = std::fs::read_to_string(d.join("base_params.toml"))
        .with_context(|| d.join("base_params.toml").display().to_string())?;
    ensure!(
        b == base_text,
        "{}: base parameters differ from {}",
        d.display(),
        first.display()
    );
    let shard = read_shard(d)?;
    let (header, rows) = read_csv(&d.join("sweep.csv"))?;
    let mut keyed = vec![];
    for r in rows {
        let k = r
            .first()
            .and_then(|s| s.parse::<u64>().ok())
            .ok_or_else(|| anyhow!("{}: a row without a run index", d.display()))?;
        ensure!(
            k < meta.runs,
            "{}: run {k} is beyond the sweep's {} runs",
            d.display(),
            meta.runs
        );
        if let Some((s, n)) = shard {
            ensure!(
                k % n == s - 1,
                "{}: run {k} is not in shard {s}/{n}",
                d.display()
            );
        }
        keyed.push((k, r));
    }
    Ok(Part {
        header,
        rows: keyed,
        shard,
    })
}

/// `uam sweep merge`: the shards' rows joined (by run index) into `out`, which then holds
/// what the unsharded sweep writes. The shards must come from the same sweep and hold all
/// its runs; with `allow_partial` whatever they hold is merged and marked partial.
pub fn merge(dirs: &[PathBuf], out: &Path, allow_partial: bool) -> Result<String> {
    ensure!(!dirs.is_empty(), "sweep merge: no directories given");
    let meta = read_meta(&dirs[0])?;
    let base_text = std::fs::read_to_string(dirs[0].join("base_params.toml"))
        .with_context(|| dirs[0].join("base_params.toml").display().to_string())?;
    let mut header: Option<Vec<String>> = None;
    let mut keyed: Vec<(u64, Vec<String>)> = vec![];
    let mut shards = vec![];
    for d in dirs {
        let part = read_part(d, &meta, &dirs[0], &base_text)?;
        if let Some(h0) = &header {
            ensure!(
                &part.header == h0,
                "{}: sweep.csv columns differ",
                d.display()
            );
        }
        header = Some(part.header);
        keyed.extend(part.rows);
        shards.push(part.shard);
    }
    keyed.sort_by_key(|(k, _)| *k);
    for w in keyed.windows(2) {
        if w[0].0 == w[1].0 {
            bail!("run {} appears in two shards", w[0].0);
        }
    }
    let present: Vec<u64> = keyed.iter().map(|(k, _)| *k).collect();
    let missing = coverage::missing(meta.runs, &present, &shards);
    if let (Some(m), false) = (&missing, allow_partial) {
        bail!(
            "sweep merge: {}; give every shard, or --allow-partial to merge only these",
            m.describe()
        );
    }
    let rows: Vec<Vec<String>> = keyed.into_iter().map(|(_, r)| r).collect();
    std::fs::create_dir_all(out).with_context(|| format!("cannot create {}", out.display()))?;
    write_csv(
        &out.join("sweep.csv"),
        &header.expect("at least one directory"),
        &rows,
    )?;
    std::fs::write(out.join("base_params.toml"), &base_text)
        .with_context(|| out.join("base_params.toml").display().to_string())?;
    let base = Params::overlay(Params::paper(), &base_text, "base_params.toml")?;
    let cov = Coverage {
        shard: None,
        missing,
    };
    report::write(out, &meta, &base, &rows, None, &cov)
}

/// `--sweep-row DIR/sweep.csv:K`: the parameters and scenario of run K of a sweep.
pub fn row_params(arg: &str) -> Result<(Params, SweepMeta, u64)> {
    let (file, k) = arg
        .rsplit_once(':')
        .ok_or_else(|| anyhow!("--sweep-row: `{arg}`: expected DIR/sweep.csv:K"))?;
    let k: u64 = k
        .parse()
        .map_err(|_| anyhow!("--sweep-row: `{k}`: K must be a run index"))?;
    let file = Path::new(file);
    let dir = file.parent().unwrap_or(Path::new("."));
    let meta = read_meta(dir)?;
    let bp = dir.join("base_params.toml");
    let base_text = std::fs::read_to_string(&bp).with_context(|| bp.display().to_string())?;
    let base = Params::overlay(Params::paper(), &base_text, &bp.display().to_string())?;
    let (header, rows) = read_csv(file)?;
    let row = rows
        .iter()
        .find(|r| r.first().map(String::as_str) == Some(k.to_string().as_str()))
        .ok_or_else(|| anyhow!("--sweep-row: {}: no run {k}", file.display()))?;
    let p = params_of_row(&base, &header, row)?;
    Ok((p, meta, k))
}

/// A row's parameters: its value columns laid over the base, its sensor seed.
pub fn params_of_row(base: &Params, header: &[String], row: &[String]) -> Result<Params> {
    let mut factors = vec![];
    let mut values = vec![];
    for (h, v) in header.iter().zip(row).skip(2) {
        if OUTCOME_COLUMNS.contains(&h.as_str()) {
            break;
        }
        let (path, dist) = match h.strip_suffix(":scale") {
            Some(p) => (p, uncertainty::Dist::Scale(0.0, 1.0)),
            None => (h.as_str(), uncertainty::Dist::Uniform(0.0, 1.0)),
        };
        factors.push(uncertainty::Factor {
            path: path.to_string(),
            dist,
        });
        values.push(
            v.parse::<f64>()
                .map_err(|_| anyhow!("sweep.csv: column {h}: `{v}` is not a number"))?,
        );
    }
    let seed: u64 = row
        .get(1)
        .and_then(|s| s.parse().ok())
        .ok_or_else(|| anyhow!("sweep.csv: sensors_seed missing"))?;
    let nominal = uam_plant::step::resolve(base).context("physics step")?;
    apply(base, &factors, &values, Some(seed))
        .and_then(|p| pin_step(base, &nominal, p))
        .map(|(p, _)| p)
        .map_err(anyhow::Error::msg)
}
