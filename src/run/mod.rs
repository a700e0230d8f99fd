//! `uam run`: launches uam-plant, uam-leader and uam-follower over iceoryx2, supervises them,
//! and collects their results into one run directory (docs/ARCHITECTURE.md).

use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::sync::mpsc::{channel, Receiver, Sender};
use std::time::{Duration, Instant};

use anyhow::{bail, Context, Result};

use uam_model::params::Params;
use uam_node::{self as ipc, Mode, PlantKind, RunPlan};

mod args;
mod binaries;
mod children;
mod collect;
mod finish;
mod plan;
pub(crate) mod registry;
mod remote;
mod ros2;
mod supervise;

pub use args::RunArgs;
use children::{fresh_instance, spawn, tear_down, Event, Proc};
use collect::collect;
use supervise::{supervise, Witnesses};

/// `uam run`: the output folder is resolved once, after the parameters are known to be good
/// (a `--compare-local` run nests its local run inside it), then the run.
pub fn launch(mut a: RunArgs) -> Result<ExitCode> {
    a.scenario.params()?;
    a.out = a.out_args.prepare(std::path::Path::new("out/run"))?;
    run(a)
}

/// One run: its plan declared and written, its processes started from it, supervised and
/// collected.
pub fn run(a: RunArgs) -> Result<ExitCode> {
    let p = a.scenario.params()?;
    let instance = a.instance.clone().unwrap_or_else(fresh_instance);
    ipc::check_instance(&instance).context("--instance")?;
    let local_speed = remote::compare_local(&a, &instance, run)?;
    fresh_folder(&a.out)?;
    let p = resolve_step(p)?;
    let (pace, vehicle) = check_plant_side(&a)?;
    // A trajectory file is checked here, so a bad one is one line before anything starts.
    if let Some(f) = &a.scenario.flight.trajectory {
        uam_control::waypoints::WaypointPath::load_for_run(f, &p)?;
    }
    let run_ticks = run_ticks(&a, &p)?;
    check_disk(&a, &p, run_ticks)?;
    let mut plan = plan::plan(&a, &p, &instance, vehicle.as_deref(), pace)?;
    // --remote: the named controllers move to the remote side; two gateways join the sides.
    let remote = remote::Remote::setup(&a, &instance, &a.out)?;
    if let Some(r) = &remote {
        let gateway = binaries::binaries(a.bin_dir.as_deref(), &["uam-gateway"])?.remove(0);
        r.apply(&a, &mut plan, &gateway);
    }
    if a.ros2 {
        let program = binaries::binaries(a.bin_dir.as_deref(), &["uam-ros2"])?.remove(0);
        ros2::apply(&a, &p, &mut plan, &program)?;
    }
    let plan_file = write_plan(&plan)?;
    let started = std::time::SystemTime::now();
    let mcap = finish::follow_mcap(&a, &p, started);
    let (result, clean) = fly(&a, &plan, &plan_file, run_ticks, remote.as_ref(), started);
    if result.is_ok() {
        remote::print_comparison(&a.out, local_speed);
    }
    // The namespace and its link go now, after every process in it has exited.
    drop(remote);
    finish::after_run(&a, &p, started, clean, mcap);
    result
}

/// The run's folder, with its logs/ and without a previous run's results.
fn fresh_folder(out: &Path) -> Result<()> {
    let logs = out.join("logs");
    std::fs::create_dir_all(&logs).with_context(|| format!("output folder {}", out.display()))?;
    for f in [
        "trajectory.csv",
        "summary.json",
        "summary.txt",
        "latency.json",
        "processes.json",
        "services.json",
        uam_node::PLAN_FILE,
    ] {
        let _ = std::fs::remove_file(out.join(f));
    }
    Ok(())
}

/// The parameters with their physics step as a number.
fn resolve_step(mut p: Params) -> Result<Params> {
    // `physics_dt = "auto"` is resolved here, once, and the processes get the number: a cold
    // accuracy search costs seconds on the stiffest pair and must not delay the first period
    // (`uam sim` resolves the same parameters to the same step, so the runs stay identical).
    if p.timing.physics_dt == uam_model::params::PhysicsDt::Auto {
        let step = uam_plant::step::resolve(&p).context("physics step")?;
        p.timing.physics_dt = uam_model::params::PhysicsDt::Seconds(step.dt_s);
    }
    Ok(p)
}

/// The flags of the plant side that only go together; `--pace` and the one vehicle of this
/// computer (`--vehicle`, else the bridge config's `vehicle`), if any.
fn check_plant_side(a: &RunArgs) -> Result<(Option<f64>, Option<String>)> {
    if a.plant == PlantKind::Mavlink && a.mode != Mode::Realtime {
        bail!("--plant mavlink drives hardware and runs in realtime only: add --mode realtime");
    }
    let pace = a.live.pace()?;
    if pace.is_some() && (a.mode != Mode::Lockstep || a.plant != PlantKind::Sim) {
        bail!(
            "--pace paces a lockstep run of the simulated plant: add --mode lockstep, --plant sim"
        );
    }
    if a.log_every == 0 {
        bail!("--log-every: 0 must be at least 1");
    }
    if a.vehicle.is_some() && a.plant != PlantKind::Mavlink {
        bail!("--vehicle picks one vehicle of a hardware bridge: add --plant mavlink");
    }
    let mut vehicle = None;
    if let Some(f) = &a.bridge_config {
        let mut c = uam_bridge_mavlink::BridgeConfig::load(f).context("--bridge-config")?;
        if let Some(v) = &a.vehicle {
            c.vehicle = Some(v.clone());
            c.validate()
                .map_err(|e| anyhow::anyhow!("{}: {e}", f.display()))
                .context("--vehicle")?;
        }
        vehicle = c.vehicle;
    }
    Ok((pace, vehicle))
}

/// The run's length in periods, when known (a bridge run without --duration has none).
fn run_ticks(a: &RunArgs, p: &Params) -> Result<Option<u64>> {
    Ok(match (&a.plant, &a.scenario.flight.duration) {
        (PlantKind::Mavlink, None) => None,
        _ => Some(p.periods_in(a.scenario.spec(p)?.scenario(p).duration_s)),
    })
}

/// Whether the run's outputs fit on the output disk (a simulated or replayed run).
fn check_disk(a: &RunArgs, p: &Params, run_ticks: Option<u64>) -> Result<()> {
    let (Some(n), PlantKind::Sim | PlantKind::Replay) = (run_ticks, a.plant) else {
        return Ok(());
    };
    let rows = match a.plant {
        PlantKind::Sim => n / a.log_every,
        _ => n,
    };
    crate::disk::check(
        &a.disk,
        &a.out,
        crate::disk::estimate(
            rows,
            p.n_joints(),
            !a.no_plot && a.plant == PlantKind::Sim,
            n as f64 * p.control_period_s(),
        ),
        "write one row in N (--log-every N) or run shorter (--duration)",
    )
}

/// params.toml (for the programs that read a parameter file, and the run's record) and the
/// plan, each checked to read back exactly.
fn write_plan(plan: &RunPlan) -> Result<PathBuf> {
    let params_path = &plan.params_file;
    std::fs::write(params_path, plan.params.to_toml())
        .with_context(|| format!("{}", params_path.display()))?;
    let back = ipc::read_params(params_path).map_err(anyhow::Error::msg)?;
    anyhow::ensure!(
        back == plan.params,
        "{}: parameters do not survive the TOML round trip",
        params_path.display()
    );
    let path = plan.out.join(uam_node::PLAN_FILE);
    plan.write(&path).map_err(anyhow::Error::msg)?;
    Ok(path)
}

/// Starts the plan's processes, watches them to the end and collects the run; whether it ran
/// to its end (no failure, no signal).
fn fly(
    a: &RunArgs,
    plan: &RunPlan,
    plan_file: &Path,
    run_ticks: Option<u64>,
    remote: Option<&remote::Remote>,
    started: std::time::SystemTime,
) -> (Result<ExitCode>, bool) {
    ipc::install_signal_handlers();
    let p = &plan.params;
    let what = plan.flight.what();
    outln!(
        "uam run: {what} {} at {} Hz, instance {}, output {}",
        plan.mode.name(),
        p.timing.control_hz,
        plan.instance,
        plan.out.display()
    );
    let t0 = Instant::now();
    // The live view follows trajectory.csv, which the plant's logger writes (never the loops).
    let live = match a.live.start(&plan.out, p, started) {
        Ok(l) => l,
        Err(e) => return (Err(e), false),
    };
    let (mut procs, erx) = match start(plan, plan_file, t0) {
        Ok(x) => x,
        Err(e) => return (Err(e), false),
    };
    let _listed = finish::register(plan, &procs, &what);
    let ncpu = std::thread::available_parallelism().map_or(1, |n| n.get());
    let witnesses = Witnesses::start(a, ncpu, p.control_period_ns());
    let mut progress =
        run_ticks.map(|n| crate::progress::Progress::new("uam run", n, p.control_period_ns()));
    let failure = supervise(&mut procs, &erx, a, t0, progress.as_mut());
    if let Some(pr) = progress {
        pr.finish();
    }
    let witnessed = witnesses.stop();
    crate::live_view::finish(live);
    // Every child is reaped: nothing of this instance may stay in shared memory.
    finish::release(&plan.instance, remote.map(|r| r.instance.as_str()));
    let clean = failure.is_none();
    let wall = t0.elapsed().as_secs_f64();
    let result = collect(a, p, &plan.instance, &procs, witnessed, failure, wall);
    (result, clean)
}

/// Spawns every process of the plan, in order, each with its log; on a failure the ones
/// started are stopped.
fn start(plan: &RunPlan, plan_file: &Path, t0: Instant) -> Result<(Vec<Proc>, Receiver<Event>)> {
    let logs = plan.out.join("logs");
    let (etx, erx): (Sender<Event>, Receiver<Event>) = channel();
    let mut procs: Vec<Proc> = Vec::new();
    for (i, c) in plan.processes.iter().enumerate() {
        let log = logs.join(format!("{}.log", c.binary));
        let _ = std::fs::remove_file(&log);
        let _ = std::fs::remove_file(&c.stats);
        let args = plan.command_line(c, plan_file);
        match spawn(i, &c.program, &args, &log, etx.clone()) {
            Ok(child) => procs.push(Proc {
                role: c.role.clone(),
                name: c.binary.clone(),
                command: std::iter::once(c.program.display().to_string())
                    .chain(c.lead.iter().cloned())
                    .collect::<Vec<_>>()
                    .join(" "),
                child,
                log,
                stats: c.stats.clone(),
                exit: None,
                ready: false,
                ready_to_stop: false,
            }),
            Err(e) => {
                tear_down(&mut procs, t0, Duration::from_secs(1));
                return Err(e);
            }
        }
    }
    Ok((procs, erx))
}
