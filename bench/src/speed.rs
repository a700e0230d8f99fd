//! `uam-bench speed`: every speed figure of the project from one run, so the ratios compare
//! numbers taken in the same minute on the same (possibly loaded) machine.
//!
//! 1. The physics floor: one control period of physics (the RK4 sub-steps of the default
//!    parameters) timed alone, times the periods of Study I.
//! 2. In-process Study I (`uam sim --scenario study1 --no-plot`, rigid, defaults, through the
//!    library: the same pipeline) against that floor.
//!    Beside it, the same pair built natively in MuJoCo (`crate::mujoco`).
//! 3. The whole `uam sim --scenario study1 --no-plot` command (start-up, loop, files, exit)
//!    against its own loop time, and a 1 ms run of it.
//! 4. Three-process lockstep Study I (`uam run --no-plot`): its loop wall time (the plant's
//!    `summary.json`, start-up excluded) minus the in-process one, per period: the handoff.
//! 5. `uam study all` with one worker and with one per core.
//! 6. `uam sweep` of Study I over examples/uncertainty/realistic.toml with realistic sensors,
//!    `--jobs 1` and on every core.
//!
//! Beside each wall time it prints CPU times where they tell more on a shared machine: the
//! floor's and the in-process simulation thread's (thread CPU time does not count the periods
//! other processes held the core), and the p50 of the handoff's parts from the lockstep
//! run's `latency.json`.

use std::hint::black_box;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Instant;

use anyhow::{bail, ensure, Context, Result};
use uam_control::scenario::ScenarioKind;
use uam_control::{LeaderLaw, RunSpec};
use uam_model::integrate::rk4_step;
use uam_model::pair::{PairData, PairModel};
use uam_model::params::Params;
use uam_rt::now_ns;

#[derive(clap::Args)]
pub struct Args {
    /// Repetitions of each Study I run (the fastest counts: noise only adds time).
    #[arg(long, default_value_t = 3)]
    repeat: usize,
    /// Skip the two `uam study all` runs (the longest part).
    #[arg(long)]
    no_study: bool,
    /// Runs of the sweep timed with `--jobs 1` and on all cores (0: skip it).
    #[arg(long, default_value_t = 40)]
    sweep_runs: u64,
    /// Scratch directory for the runs' outputs.
    #[arg(long, default_value = "/tmp/uam-bench-speed")]
    out: PathBuf,
}

/// Fastest of `n` timings of `f`, s.
fn best_of(n: usize, mut f: impl FnMut() -> Result<f64>) -> Result<f64> {
    let mut best = f64::INFINITY;
    for _ in 0..n.max(1) {
        best = best.min(f()?);
    }
    Ok(best)
}

/// The plant's step and sub-steps per period (`physics_dt = "auto"` resolved), and the time
/// the resolution took (an accuracy search once per parameter set, or a cached choice), s.
fn step_of(p: &Params) -> Result<(uam_plant::step::StepChoice, f64)> {
    let t0 = now_ns();
    let s = uam_plant::step::resolve(p).context("physics step")?;
    Ok((s, (now_ns() - t0) as f64 * 1e-9))
}

/// CPU time of the calling thread, ns: unlike the wall clock it does not count the time other
/// processes hold the core, so on a loaded machine it still shows what a run costs.
fn thread_cpu_ns() -> u64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: clock_gettime writes one timespec.
    unsafe { libc::clock_gettime(libc::CLOCK_THREAD_CPUTIME_ID, &mut ts) };
    ts.tv_sec as u64 * 1_000_000_000 + ts.tv_nsec as u64
}

/// One control period of physics (the plant's sub-steps at its step), best of 40 batches of
/// 250 periods (short batches: on a loaded machine some escape preemption): (wall ns, CPU ns).
fn period_physics_ns(p: &Params, dt: f64, substeps: u32) -> (f64, f64) {
    let pair = PairModel::new(p);
    let mut pd = PairData::new(&pair);
    let x0 = pair.initial;
    let u = pair.hover_inputs(&mut pd, &x0);
    let (mut best, mut best_cpu) = (f64::INFINITY, f64::INFINITY);
    for _ in 0..40 {
        let (t0, c0, n) = (now_ns(), thread_cpu_ns(), 250u64);
        let mut x = x0;
        for _ in 0..n {
            for _ in 0..substeps {
                black_box(rk4_step(&pair, &mut pd, &mut x, black_box(&u), dt));
            }
        }
        black_box(&x);
        best = best.min((now_ns() - t0) as f64 / n as f64);
        best_cpu = best_cpu.min((thread_cpu_ns() - c0) as f64 / n as f64);
    }
    (best, best_cpu)
}

/// `latency.json` of a `uam run`: the p50 of the handoff's parts, us: the state's trip to a
/// controller, each controller's compute, the command's trip back, state to command applied.
fn handoff_parts(latency: &Path) -> Result<String> {
    let text =
        std::fs::read_to_string(latency).with_context(|| format!("{}", latency.display()))?;
    let v: serde_json::Value = serde_json::from_str(&text).context("latency.json")?;
    let p50 = |x: &serde_json::Value| x["p50"].as_f64().unwrap_or(f64::NAN) * 1e-3;
    let compute = |name: &str| {
        v["processes"]
            .as_array()
            .and_then(|a| a.iter().find(|p| p["process"] == name))
            .map_or(f64::NAN, |p| p50(&p["compute"]))
    };
    Ok(format!(
        "state to controller {:.1}, leader compute {:.1}, follower compute {:.1}, command to plant {:.1}, state to command applied {:.1}; plant tick incl. the wait {:.1}",
        p50(&v["ipc_state"]),
        compute("leader"),
        compute("follower"),
        p50(&v["ipc_command"]),
        p50(&v["sensor_to_actuation"]),
        compute("plant"),
    ))
}

fn wall_of(summary: &Path) -> Result<f64> {
    let text =
        std::fs::read_to_string(summary).with_context(|| format!("{}", summary.display()))?;
    let v: serde_json::Value = serde_json::from_str(&text).context("summary.json")?;
    v["wall_s"]
        .as_f64()
        .with_context(|| format!("{}: no wall_s", summary.display()))
}

fn uam(args: &[&str]) -> Result<()> {
    let bin = crate::exe_dir()?.join("uam");
    let out = Command::new(&bin)
        .args(args)
        .output()
        .with_context(|| format!("starting {}", bin.display()))?;
    if !out.status.success() {
        bail!(
            "uam {}: {}",
            args.join(" "),
            String::from_utf8_lossy(&out.stderr).trim()
        );
    }
    Ok(())
}

fn load() -> String {
    std::fs::read_to_string("/proc/loadavg")
        .map(|s| s.split_whitespace().take(3).collect::<Vec<_>>().join(" "))
        .unwrap_or_else(|_| "?".into())
}

pub fn run(a: &Args) -> Result<()> {
    ensure!(a.repeat <= 50, "--repeat {}: at most 50", a.repeat);
    std::fs::create_dir_all(&a.out).with_context(|| format!("{}", a.out.display()))?;
    let p = Params::paper();
    let spec = RunSpec {
        scenario: ScenarioKind::Study1,
        law: LeaderLaw::Model,
        duration_s: None,
        trajectory: None,
    };
    let scenario = spec.scenario(&p);
    let periods = p.periods_in(scenario.duration_s) as f64;
    let (step, resolve_s) = step_of(&p)?;
    let (dt, substeps, source) = (step.dt_s, step.substeps, step.source);
    let period_us = p.control_period_ns() as f64 / 1e3;
    println!(
        "uam-bench speed: Study I, rigid, paper preset, {} periods of {period_us} us, {} RK4 sub-steps of {} us; cores {}; load average before: {}",
        periods,
        substeps,
        dt * 1e6,
        std::thread::available_parallelism().map_or(1, |c| c.get()),
        load()
    );

    println!(
        "physics_dt auto     {:>8.3} s  to resolve the step ({source:?}: an accuracy search runs once per parameter set and executable, then it is read back; UAM_CACHE_DIR= forces a search)",
        resolve_s
    );
    let (phys_ns, phys_cpu_ns) = period_physics_ns(&p, dt, substeps);
    let floor_s = phys_ns * 1e-9 * periods;
    let dir = a.out.join("inproc");
    let turns = in_turn(a.repeat, &a.out, scenario.duration_s, || {
        uam_plant::pipeline::run(&p, step, &spec, Some(&dir))
    })?;
    let (inproc, inproc_cpu) = (turns.inproc, turns.inproc_cpu);
    let us = |s: f64| s / periods * 1e6;
    println!(
        "physics floor        {:>8.3} s  {:>6.2} us/period  ({:.0} ns per period of physics)",
        floor_s,
        us(floor_s),
        phys_ns
    );
    println!(
        "in-process Study I   {:>8.3} s  {:>6.2} us/period  {:>6.1}x real time  {:.2}x the floor",
        inproc,
        us(inproc),
        scenario.duration_s / inproc,
        inproc / floor_s
    );
    // CPU time of the simulation thread (the logger thread runs on the other core): what the
    // wall time would be on an idle machine, to compare with the floor's own CPU time.
    let floor_cpu_s = phys_cpu_ns * 1e-9 * periods;
    println!(
        "  CPU time: floor {:.2} us/period, simulation thread {:.2} us/period: {:.2}x the floor",
        us(floor_cpu_s),
        us(inproc_cpu),
        inproc_cpu / floor_cpu_s
    );
    match turns.mujoco {
        Ok(m) => {
            let rate = scenario.duration_s / m.best;
            println!(
                "MuJoCo native pair   {:>8.3} s  {:>6.2} us/step    {rate:>6.1}x real time  (1 ms implicitfast, two soft welds, C rollout): in-process Study I is {:.2}x it (bests); run by run, in turn, {:.2}x median ({:.2}-{:.2}x over {} pairs)",
                m.best,
                us(m.best),
                m.best / inproc,
                m.median_ratio,
                m.ratio_range[0],
                m.ratio_range[1],
                m.pairs
            );
        }
        Err(e) => println!("MuJoCo native pair   not timed: {e}"),
    }

    whole_commands(a, us)?;

    let ls_dir = a.out.join("lockstep");
    let ls_dir_s = ls_dir.display().to_string();
    let lockstep = best_of(a.repeat, || {
        uam(&[
            "run",
            "--scenario",
            "study1",
            "--no-plot",
            "--force",
            "--out",
            &ls_dir_s,
        ])?;
        wall_of(&ls_dir.join("summary.json"))
    })?;
    println!(
        "lockstep Study I     {:>8.3} s  {:>6.2} us/period  {:>6.1}x real time  {:.2}x in-process speed; handoff {:.2} us/period",
        lockstep,
        us(lockstep),
        scenario.duration_s / lockstep,
        inproc / lockstep,
        us(lockstep - inproc)
    );
    println!(
        "  handoff parts (p50, us): {}",
        handoff_parts(&ls_dir.join("latency.json"))?
    );

    if !a.no_study {
        let walls = one_worker_then_all(a, "study_jobs", |jobs, out| {
            vec![
                "study".into(),
                "all".into(),
                "--jobs".into(),
                jobs.into(),
                "--force".into(),
                "--out".into(),
                out,
            ]
        })?;
        println!(
            "study all            {:>8.2} s on 1 worker, {:.2} s on all cores: {:.2}x",
            walls[0],
            walls[1],
            walls[0] / walls[1]
        );
    }
    if a.sweep_runs > 0 {
        sweep(a)?;
    }
    println!("load average after: {}", load());
    Ok(())
}

/// In-process Study I and MuJoCo's pair timed in turn.
struct InTurn {
    /// Fastest in-process wall time and simulation-thread CPU time, s.
    inproc: f64,
    inproc_cpu: f64,
    mujoco: Result<MujocoTurns, String>,
}

struct MujocoTurns {
    /// Fastest rollout, s.
    best: f64,
    /// MuJoCo's time over the in-process time of the run just before it.
    median_ratio: f64,
    ratio_range: [f64; 2],
    pairs: usize,
}

/// Runs in-process Study I and MuJoCo's rollout of the same duration one after the other,
/// `repeat` times: each pair shares the machine's minute, so their ratio run by run moves
/// less than two bests taken minutes apart on a shared machine.
fn in_turn(
    repeat: usize,
    scratch: &Path,
    seconds: f64,
    mut inproc_run: impl FnMut() -> Result<uam_plant::record::RunSummary, uam_plant::pipeline::SimError>,
) -> Result<InTurn> {
    let (mut inproc, mut inproc_cpu) = (f64::INFINITY, f64::INFINITY);
    let mut mujoco: Result<Vec<(f64, f64)>, String> = Ok(Vec::new());
    for _ in 0..repeat.max(1) {
        let c0 = thread_cpu_ns();
        let s = inproc_run()?;
        inproc_cpu = inproc_cpu.min((thread_cpu_ns() - c0) as f64 * 1e-9);
        ensure!(!s.diverged, "in-process Study I diverged");
        inproc = inproc.min(s.wall_s);
        if let Ok(pairs) = &mut mujoco {
            match crate::mujoco::sim_rate(scratch, seconds, 1) {
                Ok(rate) => pairs.push((seconds / rate, s.wall_s)),
                Err(e) => mujoco = Err(e),
            }
        }
    }
    let mujoco = mujoco.map(|pairs| {
        let mut ratios: Vec<f64> = pairs.iter().map(|(m, i)| m / i).collect();
        ratios.sort_by(f64::total_cmp);
        MujocoTurns {
            best: pairs.iter().map(|p| p.0).fold(f64::INFINITY, f64::min),
            median_ratio: ratios[ratios.len() / 2],
            ratio_range: [ratios[0], ratios[ratios.len() - 1]],
            pairs: ratios.len(),
        }
    });
    Ok(InTurn {
        inproc,
        inproc_cpu,
        mujoco,
    })
}

/// `uam sim --scenario study1 --no-plot` as a user runs it, start-up and the writing of its
/// files included, beside its own loop time (`summary.json`), fastest of `a.repeat` each; and
/// a 1 ms run, which is nearly all start-up and exit.
fn whole_commands(a: &Args, us: impl Fn(f64) -> f64) -> Result<()> {
    let dir = a.out.join("whole");
    let dir_s = dir.display().to_string();
    let base = [
        "sim",
        "--scenario",
        "study1",
        "--no-plot",
        "--force",
        "--out",
    ];
    let (mut whole, mut lp) = (f64::INFINITY, f64::INFINITY);
    for _ in 0..a.repeat.max(1) {
        let t0 = Instant::now();
        uam(&[&base[..], &[dir_s.as_str()]].concat())?;
        let w = t0.elapsed().as_secs_f64();
        if w < whole {
            (whole, lp) = (w, wall_of(&dir.join("summary.json"))?);
        }
    }
    println!(
        "uam sim (whole)      {whole:>8.3} s  {:>6.2} us/period  its loop {lp:.3} s: the command is {:.2}x its loop",
        us(whole),
        whole / lp
    );
    let short = best_of(a.repeat, || {
        let t0 = Instant::now();
        uam(&[&base[..], &[dir_s.as_str(), "--duration", "0.001"]].concat())?;
        Ok(t0.elapsed().as_secs_f64())
    })?;
    println!(
        "uam sim --duration 0.001 {:>5.1} ms whole (start-up, one period, the files, exit)",
        short * 1e3
    );
    Ok(())
}

/// The sweep on one worker, then on every core, in the same minute.
fn sweep(a: &Args) -> Result<()> {
    let file = a.out.join("uncertainty.toml");
    std::fs::write(
        &file,
        include_str!("../../examples/uncertainty/realistic.toml"),
    )
    .with_context(|| file.display().to_string())?;
    let runs = a.sweep_runs.to_string();
    let file = file.display().to_string();
    let walls = one_worker_then_all(a, "sweep_jobs", |jobs, out| {
        [
            "sweep",
            "--quiet",
            "--uncertainty",
            &file,
            "--runs",
            &runs,
            "--sensors",
            "realistic",
            "--jobs",
            jobs,
            "--force",
            "--out",
            &out,
        ]
        .iter()
        .map(|s| s.to_string())
        .collect()
    })?;
    let cores = std::thread::available_parallelism().map_or(1, |c| c.get());
    println!(
        "sweep {runs} x study1   {:>8.2} s with --jobs 1, {:.2} s on all {cores} cores: {:.2}x (load average now {})",
        walls[0],
        walls[1],
        walls[0] / walls[1],
        load()
    );
    Ok(())
}

/// Wall time of the `uam` command `args(jobs, out)` with `--jobs 1`, then `--jobs 0` (every
/// core), each into `a.out/<prefix><jobs>`, one right after the other. An untimed run on every
/// core goes first: it leaves each parameter set's physics step in the disk cache, so neither
/// timed run pays an accuracy search (`physics_dt = "auto"`, docs/MODEL.md) the other does not.
fn one_worker_then_all(
    a: &Args,
    prefix: &str,
    args: impl Fn(&str, String) -> Vec<String>,
) -> Result<[f64; 2]> {
    let warm = args(
        "0",
        a.out.join(format!("{prefix}warm")).display().to_string(),
    );
    uam(&warm.iter().map(String::as_str).collect::<Vec<_>>())?;
    let mut walls = [0.0; 2];
    for (k, jobs) in ["1", "0"].iter().enumerate() {
        let d = a.out.join(format!("{prefix}{jobs}"));
        let v = args(jobs, d.display().to_string());
        let refs: Vec<&str> = v.iter().map(String::as_str).collect();
        let t0 = Instant::now();
        uam(&refs)?;
        walls[k] = t0.elapsed().as_secs_f64();
    }
    Ok(walls)
}
