//! `uam run`: launches uam-plant, uam-leader and uam-follower over iceoryx2, supervises them,
//! and collects their results into one run directory (docs/ARCHITECTURE.md).

use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::sync::mpsc::{channel, Receiver, Sender};
use std::time::{Duration, Instant};

use anyhow::{bail, Context, Result};

use uam_node::{self as ipc, Mode};

mod args;
mod binaries;
mod children;
mod collect;
pub(crate) mod registry;
mod remote;
mod supervise;

pub use args::{PlantKind, RunArgs};
use binaries::{binaries, builtin, programs};
use children::{fresh_instance, spawn, tear_down, Event, Proc};
use collect::collect;
use supervise::{supervise, Witnesses};

/// One process of a run, as the launcher starts it.
struct ProcessSpec {
    /// plant | leader | follower (the plant role is the sim, replay or bridge binary); named
    /// in processes.json beside the binary.
    role: &'static str,
    /// The slot's built-in binary: names its log and stats file.
    binary: &'static str,
    /// What runs: that binary, or a replacement (`--leader-bin`, `--follower-bin`,
    /// `--follower-cmd`), and the replacement's own leading arguments.
    program: PathBuf,
    lead: Vec<String>,
    /// The slot's flags (the same for a built-in binary and a replacement).
    args: Vec<String>,
}

/// `uam run`: the output folder is resolved once, after the parameters are known to be good
/// (a `--compare-local` run nests its local run inside it), then the run.
pub fn launch(mut a: RunArgs) -> Result<ExitCode> {
    a.scenario.params()?;
    a.out = a.out_args.prepare(std::path::Path::new("out/run"))?;
    run(a)
}

pub fn run(a: RunArgs) -> Result<ExitCode> {
    let mut p = a.scenario.params()?;
    if let Some(r) = a.rate {
        anyhow::ensure!(
            r.is_finite() && r > 0.0,
            "--rate: {r} must be a positive number of Hz"
        );
        p.timing.control_hz = r;
        p.validate().context("--rate")?;
    }
    let instance = a.instance.clone().unwrap_or_else(fresh_instance);
    ipc::check_instance(&instance).context("--instance")?;
    let local_speed = remote::compare_local(&a, &instance, run)?;
    let out = &a.out;
    let logs = out.join("logs");
    std::fs::create_dir_all(&logs).with_context(|| format!("output folder {}", out.display()))?;
    for f in [
        "trajectory.csv",
        "summary.json",
        "summary.txt",
        "latency.json",
        "processes.json",
        "services.json",
    ] {
        let _ = std::fs::remove_file(out.join(f));
    }
    // `physics_dt = "auto"` is resolved here, once, and the processes get the number: a cold
    // accuracy search costs seconds on the stiffest pair and must not delay the first period
    // (`uam sim` resolves the same parameters to the same step, so the runs stay identical).
    if p.timing.physics_dt == uam_model::params::PhysicsDt::Auto {
        let step = uam_plant::step::resolve(&p).context("physics step")?;
        p.timing.physics_dt = uam_model::params::PhysicsDt::Seconds(step.dt_s);
    }
    let params_path = out.join("params.toml");
    std::fs::write(&params_path, p.to_toml())
        .with_context(|| format!("{}", params_path.display()))?;
    // The processes must see exactly these numbers (bit-identical runs): check the round trip.
    let back = ipc::read_params(&params_path).map_err(anyhow::Error::msg)?;
    anyhow::ensure!(
        back == p,
        "{}: parameters do not survive the TOML round trip",
        params_path.display()
    );

    let bins = a.plant.binaries();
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
    // The one vehicle of this computer, if any: `--vehicle`, else the config's `vehicle`.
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
    // Only the built-in binaries that run are looked for (and built if missing).
    let found = binaries(a.bin_dir.as_deref(), &builtin(&a, bins))?;
    let [plant_prog, leader_prog, follower_prog] = programs(&a, &found, bins)?;
    // A trajectory file is checked here, so a bad one is one line before anything starts.
    let trajectory = match &a.scenario.trajectory {
        Some(f) => {
            uam_control::waypoints::Trajectory::load_for_run(f, &p)?;
            Some(std::fs::canonicalize(f).with_context(|| f.display().to_string())?)
        }
        None => None,
    };
    // The run's length in periods, when known (a bridge run without --duration has none).
    let run_ticks = match (&a.plant, &a.scenario.duration) {
        (PlantKind::Mavlink, None) => None,
        _ => Some(
            (a.scenario.spec(&p)?.scenario(&p).duration_s * 1e9 / p.control_period_ns() as f64)
                .round() as u64,
        ),
    };
    if let (Some(n), PlantKind::Sim | PlantKind::Replay) = (run_ticks, a.plant) {
        let rows = match a.plant {
            PlantKind::Sim => n / a.log_every,
            _ => n,
        };
        crate::disk::check(
            &a.disk,
            out,
            crate::disk::estimate(
                rows,
                p.n_joints(),
                !a.no_plot && a.plant == PlantKind::Sim,
                n as f64 * p.control_period_ns() as f64 * 1e-9,
            ),
            "write one row in N (--log-every N) or run shorter (--duration)",
        )?;
    }

    let s = |v: &dyn ToString| v.to_string();
    let path = |p: &Path| p.display().to_string();
    let mut common = vec![
        "--instance".into(),
        instance.clone(),
        "--params".into(),
        path(&params_path),
        "--mode".into(),
        s(&a.mode.name()),
        "--strategy".into(),
        s(&a.strategy),
    ];
    if a.no_rt {
        common.push("--no-rt".into());
    }
    if let Some(us) = a.spin_us {
        common.extend(["--spin-us".into(), s(&us)]);
    }
    let mut scen: Vec<String> = match &trajectory {
        Some(f) => vec!["--trajectory".into(), path(f)],
        None => vec!["--scenario".into(), s(&a.scenario.scenario.name())],
    };
    scen.extend(["--controller".into(), s(&a.scenario.controller.name())]);
    if let Some(d) = a.scenario.duration {
        scen.extend(["--duration".into(), s(&d)]);
    }
    // Two cores: the plant alone on CPU 0, both controllers (phase-shifted) on CPU 1.
    let ncpu = std::thread::available_parallelism()
        .map(|n| n.get())
        .unwrap_or(1);
    let cpu = |c: usize| -> Vec<String> {
        if a.mode == Mode::Realtime && !a.no_rt && ncpu >= 2 {
            vec!["--cpu".into(), s(&c)]
        } else {
            vec![]
        }
    };
    let offset: Vec<String> = a
        .offset_us
        .map(|o| vec!["--offset-us".into(), s(&o)])
        .unwrap_or_default();
    let stats_of = |n: &str| logs.join(format!("{n}.stats.json"));
    let with = |parts: &[&[String]]| -> Vec<String> { parts.concat() };
    let stats_arg = |bin: &str| vec!["--stats".to_string(), path(&stats_of(bin))];
    let mut backend = vec![
        "--out".into(),
        path(out),
        "--services".into(),
        path(&out.join("services.json")),
    ];
    match a.plant {
        PlantKind::Sim => {
            backend.extend(scen.clone());
            backend.extend(["--log-every".into(), s(&a.log_every)]);
            if let Some(f) = pace {
                backend.extend(["--pace".into(), s(&f)]);
            }
        }
        PlantKind::Replay => {
            backend.extend(scen.clone());
            backend.extend(["--backend".into(), "replay".into()]);
            if let Some(f) = &a.replay {
                backend.extend(["--replay".into(), path(f)]);
            }
        }
        PlantKind::Mavlink => {
            if let Some(f) = &a.bridge_config {
                backend.extend(["--bridge-config".into(), path(f)]);
            }
            if let Some(v) = &a.vehicle {
                backend.extend(["--vehicle".into(), v.clone()]);
            }
            if let Some(d) = a.scenario.duration {
                backend.extend(["--duration".into(), s(&d)]);
            }
        }
    }
    // The run's three processes: role, binary, arguments. The plant side alone on CPU 0 (two
    // cores), both controllers, phase-shifted, on CPU 1. Each controller is told its role; the
    // follower is told nothing of the leader's, whatever program fills its slot.
    let [plant_bin, leader_bin, follower_bin] = bins;
    let role = |r: &str| vec!["--role".to_string(), r.to_string()];
    let table: Vec<ProcessSpec> = vec![
        ProcessSpec {
            role: "plant",
            binary: plant_bin,
            program: plant_prog.0,
            lead: plant_prog.1,
            args: with(&[&common, &stats_arg(plant_bin), &backend, &cpu(0)]),
        },
        ProcessSpec {
            role: "leader",
            binary: leader_bin,
            program: leader_prog.0,
            lead: leader_prog.1,
            args: with(&[
                &common,
                &role("leader"),
                &stats_arg(leader_bin),
                &scen,
                &offset,
                &cpu(1),
            ]),
        },
        ProcessSpec {
            role: "follower",
            binary: follower_bin,
            program: follower_prog.0,
            lead: follower_prog.1,
            args: with(&[
                &common,
                &role("follower"),
                &stats_arg(follower_bin),
                &offset,
                &cpu(1),
            ]),
        },
    ];
    // One vehicle's computer (`--vehicle`): the plant side and that vehicle's controller only.
    let mut table: Vec<ProcessSpec> = table
        .into_iter()
        .filter(|c| c.role == "plant" || vehicle.as_deref().is_none_or(|v| v == c.role))
        .collect();
    // --remote: the named controllers move to the remote side; two gateways join the sides.
    let remote = remote::Remote::setup(&a, &instance, out)?;
    if let Some(r) = &remote {
        let gateway = binaries(a.bin_dir.as_deref(), &["uam-gateway"])?.remove(0);
        r.apply(&a, &mut table, &gateway, &instance, &params_path, &stats_of);
    }

    ipc::install_signal_handlers();
    let what = match &trajectory {
        Some(f) => format!("trajectory {}", f.display()),
        None => a.scenario.scenario.name().to_string(),
    };
    outln!(
        "uam run: {what} {} at {} Hz, instance {instance}, output {}",
        a.mode.name(),
        p.timing.control_hz,
        out.display()
    );
    let t0 = Instant::now();
    let started = std::time::SystemTime::now();
    // The live view follows trajectory.csv, which the plant's logger writes (never the loops).
    let live = a.live.start(out, &p, started)?;
    let (etx, erx): (Sender<Event>, Receiver<Event>) = channel();
    let mut procs: Vec<Proc> = Vec::new();
    for (i, c) in table.iter().enumerate() {
        let name = c.binary;
        let log = logs.join(format!("{name}.log"));
        let _ = std::fs::remove_file(&log);
        let _ = std::fs::remove_file(stats_of(name));
        let args: Vec<String> = c.lead.iter().chain(c.args.iter()).cloned().collect();
        match spawn(i, &c.program, &args, &log, etx.clone()) {
            Ok(child) => procs.push(Proc {
                role: c.role,
                name,
                command: std::iter::once(c.program.display().to_string())
                    .chain(c.lead.iter().cloned())
                    .collect::<Vec<_>>()
                    .join(" "),
                child,
                log,
                stats: stats_of(name),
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
    drop(etx);
    // Listed for `uam ls` while it runs; the entry goes when `_listed` drops (a launcher
    // killed meanwhile leaves it, and is then shown dead).
    let _listed = registry::Registration::write(&registry::Entry {
        instance: instance.clone(),
        launcher_pid: std::process::id(),
        mode: a.mode.name().to_string(),
        scenario: what.clone(),
        out: std::path::absolute(out)
            .unwrap_or_else(|_| out.clone())
            .display()
            .to_string(),
        started_unix_s: std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map(|d| d.as_secs_f64())
            .unwrap_or(0.0),
        processes: procs
            .iter()
            .map(|p| registry::EntryProcess {
                role: p.role.to_string(),
                binary: p.name.to_string(),
                pid: p.child.id(),
            })
            .collect(),
    });

    let witnesses = Witnesses::start(&a, ncpu, p.control_period_ns());
    let mut progress =
        run_ticks.map(|n| crate::progress::Progress::new("uam run", n, p.control_period_ns()));
    let failure = supervise(&mut procs, &erx, &a, t0, progress.as_mut());
    if let Some(pr) = progress {
        pr.finish();
    }
    let witnessed = witnesses.stop();
    crate::cmd_live::finish(live);
    // Every child is reaped: nothing of this instance may stay in shared memory.
    if let Some(r) = &remote {
        if let Err(e) = ipc::release_instance(&r.instance) {
            errln!("uam run: warning: releasing instance {}: {e}", r.instance);
        }
    }
    match ipc::release_instance(&instance) {
        Ok(r) => {
            if r.dead_cleaned > 0 {
                errln!(
                    "uam run: cleaned up {} dead iceoryx2 node(s)",
                    r.dead_cleaned
                );
            }
            if r.alive > 0 {
                errln!(
                    "uam run: warning: {} node(s) of instance {instance} that this run did not \
                     start are still alive; its node counter stays in /dev/shm until they have \
                     left and the instance is released again",
                    r.alive
                );
            }
        }
        Err(e) => errln!("uam run: warning: releasing instance {instance}: {e}"),
    }
    let wall = t0.elapsed().as_secs_f64();
    let stopped = failure
        .as_deref()
        .is_some_and(|f| f.starts_with("stopped by signal"));
    let result = collect(&a, &p, &instance, &procs, witnessed, failure.clone(), wall);
    if result.is_ok() {
        remote::print_comparison(out, local_speed);
    }
    // The namespace and its link go now, after every process in it has exited.
    drop(remote);
    // The MCAP log is made from the trajectory's complete lines, so it is finalised whatever
    // ended the run (also with --no-plot); figures only for a run that ran (not after Ctrl-C).
    if a.plant == PlantKind::Sim && out.join("trajectory.csv").is_file() {
        crate::cmd_sim::after_run(
            out,
            &p,
            started,
            !a.no_plot && !stopped && failure.is_none(),
        );
    }
    result
}
