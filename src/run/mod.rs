//! `uam run`: launches uam-plant, uam-leader and uam-follower over iceoryx2, supervises them,
//! and collects their results into one run directory (docs/ARCHITECTURE.md).

use std::fs::OpenOptions;
use std::io::{BufRead, BufReader, Write};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitCode, ExitStatus, Stdio};
use std::sync::mpsc::{channel, Receiver, Sender};
use std::time::{Duration, Instant};

use anyhow::{bail, Context, Result};
use clap::Args;

use uam_node::{self as ipc, End, Mode};
use uam_rt::{KnobResult, LatencyStats, Report, WaitStrategy};

use crate::cmd_sim::ScenarioArgs;

/// What stands behind the plant side of the contract.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum PlantKind {
    /// The simulated pair (uam-plant).
    Sim,
    /// A recorded trajectory.csv played to the controllers (uam-plant --backend replay).
    Replay,
    /// The MAVLink hardware bridge (uam-bridge-mavlink), realtime only.
    Mavlink,
}

impl PlantKind {
    /// The three binaries of a run: plant side, leader, follower.
    fn binaries(self) -> [&'static str; 3] {
        match self {
            PlantKind::Sim | PlantKind::Replay => ["uam-plant", "uam-leader", "uam-follower"],
            PlantKind::Mavlink => ["uam-bridge-mavlink", "uam-leader", "uam-follower"],
        }
    }
}

#[derive(Args, Debug)]
pub struct RunArgs {
    #[command(flatten)]
    pub scenario: ScenarioArgs,
    /// lockstep (the plant is the clock; bit-identical to `uam sim`) | realtime (each process
    /// on its own absolute-deadline CLOCK_MONOTONIC loop).
    #[arg(long, default_value = "lockstep", value_parser = uam_node::args::choice::<Mode>("mode"))]
    pub mode: Mode,
    /// Control rate of plant and controllers, Hz (overrides timing.control_hz; the physics
    /// step must still divide the period).
    #[arg(long)]
    pub rate: Option<f64>,
    /// How loops wait: sleep | spin (sleep, then busy-wait the last 100 us) | spin:NS | event
    /// (iceoryx2 wake-up events: controllers wake on the plant's state).
    #[arg(long, default_value = "sleep")]
    pub strategy: WaitStrategy,
    /// Output directory: trajectory.csv, summary.json, latency.json, processes.json,
    /// services.json, params.toml, logs/.
    #[arg(long, default_value = "out/run")]
    pub out: PathBuf,
    /// iceoryx2 instance name (letters, digits, _ and -); default: fresh from pid and time.
    #[arg(long)]
    pub instance: Option<String>,
    /// Realtime without SCHED_FIFO, mlockall and CPU pinning.
    #[arg(long)]
    pub no_rt: bool,
    /// Controllers' phase after the plant's tick in realtime, us (default: half a period).
    #[arg(long)]
    pub offset_us: Option<u64>,
    /// Lockstep: how long each waiter yield-polls before it sleeps in 20 us steps, us
    /// (default 150: fastest on an idle machine; try 50 on a loaded one).
    #[arg(long)]
    pub spin_us: Option<u64>,
    /// Seconds to wait for the three processes to report ready.
    #[arg(long, default_value_t = 30.0)]
    pub ready_timeout: f64,
    /// Seconds without a progress line from the plant before the run is declared hung.
    #[arg(long, default_value_t = 10.0)]
    pub stall_timeout: f64,
    /// Directory holding uam-plant, uam-leader and uam-follower (default: next to this
    /// executable, built there with cargo if missing).
    #[arg(long)]
    pub bin_dir: Option<PathBuf>,
    /// The plant side: sim | replay (needs --replay) | mavlink (needs --bridge-config and
    /// --mode realtime). The leader and follower are the same binaries in every case.
    #[arg(long, value_enum, default_value = "sim")]
    pub plant: PlantKind,
    /// --plant replay: the trajectory.csv to play to the controllers.
    #[arg(long, required_if_eq("plant", "replay"))]
    pub replay: Option<PathBuf>,
    /// --plant mavlink: the bridge's TOML (endpoints, ids, limits; docs/BRIDGE.md).
    #[arg(long, required_if_eq("plant", "mavlink"))]
    pub bridge_config: Option<PathBuf>,
    /// Realtime: a witness thread per CPU at SCHED_FIFO 90 wakes every this many us and
    /// records its own lateness, so a miss during which the machine itself stalled (kernel,
    /// interrupts, hypervisor steal) is told from one of ours; 0 turns the witnesses off.
    #[arg(long, default_value_t = 1000)]
    pub witness_us: u64,
    /// Write one trajectory row in this many periods (a 30-minute soak at 1 kHz would write
    /// gigabytes).
    #[arg(long, default_value_t = 1)]
    pub log_every: u64,
    /// Skip the figures made from the trajectory after the run (the MCAP log is still written).
    #[arg(long)]
    pub no_plot: bool,
    /// Run this command as the follower instead of uam-follower, split at whitespace, e.g.
    /// "python3 examples/python/follower.py". It is given what uam-follower is given (the
    /// instance, `--role follower`, parameters, mode and loop flags; never anything of the
    /// leader's) and must keep its duties (docs/CONTROLLERS.md).
    #[arg(long, conflicts_with = "follower_bin")]
    pub follower_cmd: Option<String>,
    /// Run this binary as the follower instead of uam-follower (e.g. target/release/my-follower).
    #[arg(long)]
    pub follower_bin: Option<PathBuf>,
    /// Run this binary as the leader instead of uam-leader; it gets the leader's flags
    /// (scenario or trajectory, law, duration) as well.
    #[arg(long)]
    pub leader_bin: Option<PathBuf>,
}

impl RunArgs {
    pub fn default_study1() -> RunArgs {
        RunArgs {
            scenario: ScenarioArgs::study1(),
            mode: Mode::Lockstep,
            rate: None,
            strategy: WaitStrategy::Sleep,
            out: PathBuf::from("out/run"),
            instance: None,
            no_rt: false,
            offset_us: None,
            spin_us: None,
            ready_timeout: 30.0,
            stall_timeout: 10.0,
            bin_dir: None,
            plant: PlantKind::Sim,
            replay: None,
            bridge_config: None,
            log_every: 1,
            witness_us: 1000,
            no_plot: false,
            follower_cmd: None,
            follower_bin: None,
            leader_bin: None,
        }
    }
}

/// The program and leading arguments of each process: the built-in binary in `dir`, or the
/// replacement `--leader-bin`, `--follower-bin`, `--follower-cmd` names. Each controller,
/// built-in or not, is then told its role (`--role`) with the rest of its flags.
fn commands(a: &RunArgs, dir: &Path, bins: [&str; 3]) -> Result<Vec<(PathBuf, Vec<String>)>> {
    let mut out: Vec<(PathBuf, Vec<String>)> =
        bins.iter().map(|b| (dir.join(b), Vec::new())).collect();
    if let Some(b) = &a.leader_bin {
        anyhow::ensure!(b.is_file(), "--leader-bin {}: no such file", b.display());
        out[1] = (b.clone(), Vec::new());
    }
    if let Some(b) = &a.follower_bin {
        anyhow::ensure!(b.is_file(), "--follower-bin {}: no such file", b.display());
        out[2] = (b.clone(), Vec::new());
    }
    if let Some(c) = &a.follower_cmd {
        let mut words = c.split_whitespace().map(str::to_string);
        let program = words.next().context(
            "--follower-cmd: empty command (expected e.g. \"python3 examples/python/follower.py\")",
        )?;
        out[2] = (PathBuf::from(program), words.collect());
    }
    Ok(out)
}

/// Finds the three binaries next to `dir`, building them into the same target directory and
/// profile if any is missing (a fresh clone running `cargo run --release -- run`).
fn binaries(dir: &Path, bins: &[&str]) -> Result<PathBuf> {
    let missing = || bins.iter().any(|b| !dir.join(b).is_file());
    if !missing() {
        return Ok(dir.to_path_buf());
    }
    let profile = dir.file_name().and_then(|n| n.to_str()).unwrap_or("");
    let manifest = Path::new(env!("CARGO_MANIFEST_DIR")).join("Cargo.toml");
    let cargo = std::env::var_os("CARGO").unwrap_or_else(|| "cargo".into());
    let mut cmd = Command::new(&cargo);
    cmd.arg("build").arg("--manifest-path").arg(&manifest);
    match profile {
        "debug" => {}
        "release" => {
            cmd.arg("--release");
        }
        other => {
            cmd.args(["--profile", other]);
        }
    }
    // With the launcher's own package in the build, the binaries get the features of a
    // workspace build (and of `cargo run`), never a variant of their own.
    cmd.args(["-p", "uam"]);
    for b in bins {
        cmd.args(["-p", *b]);
    }
    if let Some(target) = dir.parent() {
        cmd.env("CARGO_TARGET_DIR", target);
    }
    eprintln!(
        "uam run: building {} into {} ...",
        bins.join(", "),
        dir.display()
    );
    let status = cmd
        .status()
        .with_context(|| format!("running {}", Path::new(&cargo).display()))?;
    if !status.success() {
        bail!("building the process binaries failed ({status})");
    }
    if missing() {
        bail!(
            "{} still lacks {} after building",
            dir.display(),
            bins.join("/")
        );
    }
    Ok(dir.to_path_buf())
}

/// A fresh instance name: pid and time, so parallel and successive runs never share one.
fn fresh_instance() -> String {
    let t = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_nanos())
        .unwrap_or(0);
    format!("r{}_{:x}", std::process::id(), (t % (1 << 40)) as u64)
}

enum Event {
    Ready(usize),
    Progress,
}

struct Proc {
    name: &'static str,
    /// What ran in this slot: the built-in binary or a replacement, with its own arguments.
    command: String,
    child: Child,
    log: PathBuf,
    stats: PathBuf,
    exit: Option<(ExitStatus, f64)>,
    ready: bool,
}

fn describe(status: &ExitStatus) -> String {
    use std::os::unix::process::ExitStatusExt;
    match (status.code(), status.signal()) {
        (Some(c), _) => format!("exit status {c}"),
        (None, Some(s)) => format!(
            "killed by signal {s}{}",
            if s == libc::SIGKILL {
                " (SIGKILL)"
            } else if s == libc::SIGTERM {
                " (SIGTERM)"
            } else if s == libc::SIGSEGV {
                " (SIGSEGV)"
            } else {
                ""
            }
        ),
        _ => status.to_string(),
    }
}

/// The last non-empty line of a process's log (its one-line error, usually).
fn last_line(path: &Path) -> String {
    std::fs::read_to_string(path)
        .ok()
        .and_then(|s| {
            s.lines()
                .rev()
                .find(|l| !l.trim().is_empty() && !l.starts_with("progress"))
                .map(str::to_string)
        })
        .unwrap_or_default()
}

fn spawn(
    i: usize,
    bin: &Path,
    args: &[String],
    log: &Path,
    events: Sender<Event>,
) -> Result<Child> {
    let err = OpenOptions::new()
        .create(true)
        .append(true)
        .open(log)
        .with_context(|| format!("{}", log.display()))?;
    let mut cmd = Command::new(bin);
    cmd.args(args)
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(err);
    // A launcher that dies (kill -9, a crash) must not leave its processes flying on their
    // own: each child gets SIGTERM when the launcher's thread that started it exits.
    // SAFETY: prctl(2) is async-signal-safe; this runs in the child between fork and exec.
    unsafe {
        use std::os::unix::process::CommandExt;
        cmd.pre_exec(|| {
            if libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGTERM) == -1 {
                return Err(std::io::Error::last_os_error());
            }
            Ok(())
        });
    }
    let mut child = cmd
        .spawn()
        .with_context(|| format!("starting {}", bin.display()))?;
    let out = child.stdout.take().context("child stdout")?;
    let mut logf = OpenOptions::new()
        .create(true)
        .append(true)
        .open(log)
        .with_context(|| format!("{}", log.display()))?;
    // Reads the child's stdout: `ready` and `progress` lines are events, everything goes to
    // its log.
    std::thread::spawn(move || {
        for line in BufReader::new(out).lines() {
            let Ok(line) = line else { break };
            let _ = writeln!(logf, "{line}");
            let ev = if line.starts_with("ready ") {
                Some(Event::Ready(i))
            } else if line.starts_with("progress ") {
                Some(Event::Progress)
            } else {
                None
            };
            if let Some(ev) = ev {
                if events.send(ev).is_err() {
                    break;
                }
            }
        }
    });
    Ok(child)
}

fn signal_all(procs: &[Proc], sig: libc::c_int) {
    for p in procs.iter().filter(|p| p.exit.is_none()) {
        // SAFETY: plain kill(2) on a child we started and have not reaped.
        unsafe { libc::kill(p.child.id() as libc::pid_t, sig) };
    }
}

/// Reaps exited children; returns the index of one that just exited.
fn poll_exits(procs: &mut [Proc], t0: Instant) -> Vec<usize> {
    let mut out = Vec::new();
    for (i, p) in procs.iter_mut().enumerate() {
        if p.exit.is_none() {
            if let Ok(Some(st)) = p.child.try_wait() {
                p.exit = Some((st, t0.elapsed().as_secs_f64()));
                out.push(i);
            }
        }
    }
    out
}

/// SIGTERM to every live child, then SIGKILL after `grace`.
fn tear_down(procs: &mut [Proc], t0: Instant, grace: Duration) {
    signal_all(procs, libc::SIGTERM);
    let until = Instant::now() + grace;
    while procs.iter().any(|p| p.exit.is_none()) && Instant::now() < until {
        poll_exits(procs, t0);
        std::thread::sleep(Duration::from_millis(10));
    }
    signal_all(procs, libc::SIGKILL);
    for p in procs.iter_mut().filter(|p| p.exit.is_none()) {
        if let Ok(st) = p.child.wait() {
            p.exit = Some((st, t0.elapsed().as_secs_f64()));
        }
    }
}

#[derive(serde::Serialize)]
struct ProcessEntry {
    name: &'static str,
    command: String,
    pid: u32,
    exit: String,
    exit_at_s: Option<f64>,
    end: Option<End>,
    counters: Option<ipc::IoCounters>,
    knobs: Vec<uam_rt::KnobResult>,
    log: String,
}

#[derive(serde::Serialize)]
struct ProcessesFile {
    instance: String,
    mode: Mode,
    strategy: String,
    control_hz: f64,
    wall_s: f64,
    failure: Option<String>,
    processes: Vec<ProcessEntry>,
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

    let exe = std::env::current_exe().context("locating the uam executable")?;
    let dir = match &a.bin_dir {
        Some(d) => d.clone(),
        None => exe
            .parent()
            .context("executable has no directory")?
            .to_path_buf(),
    };
    let bins = a.plant.binaries();
    if a.plant == PlantKind::Mavlink && a.mode != Mode::Realtime {
        bail!("--plant mavlink drives hardware and runs in realtime only: add --mode realtime");
    }
    if a.log_every == 0 {
        bail!("--log-every: 0 must be at least 1");
    }
    if let Some(f) = &a.bridge_config {
        uam_bridge_mavlink::BridgeConfig::load(f).context("--bridge-config")?;
    }
    // Only the built-in binaries that run are looked for (and built if missing).
    let builtin: Vec<&'static str> = bins
        .iter()
        .enumerate()
        .filter(|(k, _)| match k {
            1 => a.leader_bin.is_none(),
            2 => a.follower_bin.is_none() && a.follower_cmd.is_none(),
            _ => true,
        })
        .map(|(_, b)| *b)
        .collect();
    let dir = binaries(&dir, &builtin)?;
    let programs = commands(&a, &dir, bins)?;
    // A trajectory file is checked here, so a bad one is one line before anything starts.
    let trajectory = match &a.scenario.trajectory {
        Some(f) => {
            uam_control::waypoints::Trajectory::load_for_run(f, &p)?;
            Some(std::fs::canonicalize(f).with_context(|| f.display().to_string())?)
        }
        None => None,
    };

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
    let mut per: Vec<Vec<String>> = Vec::new();
    let stats_of = |n: &str| logs.join(format!("{n}.stats.json"));
    for (k, name) in bins.into_iter().enumerate() {
        let mut v = common.clone();
        v.extend(["--stats".into(), path(&stats_of(name))]);
        match k {
            0 => {
                v.extend([
                    "--out".into(),
                    path(out),
                    "--services".into(),
                    path(&out.join("services.json")),
                ]);
                v.extend(cpu(0));
                match a.plant {
                    PlantKind::Sim => {
                        v.extend(scen.clone());
                        v.extend(["--log-every".into(), s(&a.log_every)]);
                    }
                    PlantKind::Replay => {
                        v.extend(scen.clone());
                        v.extend(["--backend".into(), "replay".into()]);
                        if let Some(f) = &a.replay {
                            v.extend(["--replay".into(), path(f)]);
                        }
                    }
                    PlantKind::Mavlink => {
                        if let Some(f) = &a.bridge_config {
                            v.extend(["--bridge-config".into(), path(f)]);
                        }
                        if let Some(d) = a.scenario.duration {
                            v.extend(["--duration".into(), s(&d)]);
                        }
                    }
                }
            }
            1 => {
                v.extend(["--role".into(), "leader".into()]);
                v.extend(scen.clone());
                v.extend(offset.clone());
                v.extend(cpu(1));
            }
            _ => {
                v.extend(["--role".into(), "follower".into()]);
                v.extend(offset.clone());
                v.extend(cpu(1));
            }
        }
        per.push(v);
    }

    ipc::install_signal_handlers();
    let what = match &trajectory {
        Some(f) => format!("trajectory {}", f.display()),
        None => a.scenario.scenario.name().to_string(),
    };
    println!(
        "uam run: {what} {} at {} Hz, instance {instance}, output {}",
        a.mode.name(),
        p.timing.control_hz,
        out.display()
    );
    let t0 = Instant::now();
    let (etx, erx): (Sender<Event>, Receiver<Event>) = channel();
    let mut procs: Vec<Proc> = Vec::new();
    for (i, name) in bins.iter().enumerate() {
        let log = logs.join(format!("{name}.log"));
        let _ = std::fs::remove_file(&log);
        let _ = std::fs::remove_file(stats_of(name));
        let (program, lead) = &programs[i];
        let args: Vec<String> = lead.iter().chain(per[i].iter()).cloned().collect();
        match spawn(i, program, &args, &log, etx.clone()) {
            Ok(child) => procs.push(Proc {
                name,
                command: std::iter::once(program.display().to_string())
                    .chain(lead.iter().cloned())
                    .collect::<Vec<_>>()
                    .join(" "),
                child,
                log,
                stats: stats_of(name),
                exit: None,
                ready: false,
            }),
            Err(e) => {
                tear_down(&mut procs, t0, Duration::from_secs(1));
                return Err(e);
            }
        }
    }
    drop(etx);

    let witnesses = Witnesses::start(&a, ncpu, p.control_period_ns());
    let failure = supervise(&mut procs, &erx, &a, t0);
    let witnessed = witnesses.stop();
    // Every child is reaped: nothing of this instance may stay in shared memory.
    match ipc::release_instance(&instance) {
        Ok(r) => {
            if r.dead_cleaned > 0 {
                eprintln!(
                    "uam run: cleaned up {} dead iceoryx2 node(s)",
                    r.dead_cleaned
                );
            }
            if r.alive > 0 {
                eprintln!(
                    "uam run: warning: {} node(s) of instance {instance} that this run did not \
                     start are still alive; its node counter stays in /dev/shm until they have \
                     left and the instance is released again",
                    r.alive
                );
            }
        }
        Err(e) => eprintln!("uam run: warning: releasing instance {instance}: {e}"),
    }
    let wall = t0.elapsed().as_secs_f64();
    let stopped = failure
        .as_deref()
        .is_some_and(|f| f.starts_with("stopped by signal"));
    let result = collect(&a, &p, &instance, &procs, witnessed, failure.clone(), wall);
    // The MCAP log is made from the trajectory's complete lines, so it is finalised whatever
    // ended the run (also with --no-plot); figures only for a run that ran (not after Ctrl-C).
    if a.plant == PlantKind::Sim && out.join("trajectory.csv").is_file() {
        crate::cmd_sim::after_run(out, !a.no_plot && !stopped && failure.is_none());
    }
    result
}

/// The realtime run's witnesses (`uam_rt::run_witness`), one thread per CPU.
struct Witnesses {
    stop: std::sync::Arc<std::sync::atomic::AtomicBool>,
    threads: Vec<std::thread::JoinHandle<(LatencyStats, Vec<KnobResult>)>>,
}

impl Witnesses {
    fn start(a: &RunArgs, ncpu: usize, control_period_ns: u64) -> Witnesses {
        let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
        let mut threads = Vec::new();
        if a.mode == Mode::Realtime && !a.no_rt && a.witness_us > 0 {
            for cpu in 0..ncpu {
                let stop = std::sync::Arc::clone(&stop);
                let period = a.witness_us * 1000;
                // Late means what it means for our loops (a quarter of the control period):
                // the CPU was taken away for as long as it takes to make one of ours late.
                let late = control_period_ns / 4;
                threads.push(std::thread::spawn(move || {
                    uam_rt::run_witness(cpu, period, 90, late, &stop)
                }));
            }
        }
        Witnesses { stop, threads }
    }

    fn stop(self) -> Vec<(LatencyStats, Vec<KnobResult>)> {
        self.stop.store(true, std::sync::atomic::Ordering::Relaxed);
        self.threads
            .into_iter()
            .filter_map(|t| t.join().ok())
            .collect()
    }
}

/// Watches the children until all have exited; returns the reason of a failed run.
fn supervise(
    procs: &mut [Proc],
    events: &Receiver<Event>,
    a: &RunArgs,
    t0: Instant,
) -> Option<String> {
    let ready_by = t0 + Duration::from_secs_f64(a.ready_timeout.max(0.1));
    let stall = Duration::from_secs_f64(a.stall_timeout.max(0.5));
    let mut last_beat = Instant::now();
    let mut all_ready_at: Option<Instant> = None;
    let mut plant_done_at: Option<Instant> = None;
    loop {
        while let Ok(ev) = events.try_recv() {
            match ev {
                Event::Ready(i) => procs[i].ready = true,
                Event::Progress => last_beat = Instant::now(),
            }
        }
        if all_ready_at.is_none() && procs.iter().all(|p| p.ready) {
            all_ready_at = Some(Instant::now());
            last_beat = Instant::now();
        }
        for i in poll_exits(procs, t0) {
            let (st, at) = procs[i].exit.expect("just reaped");
            if !st.success() {
                // Failing before `ready` is usually a binary from another revision.
                let last = last_line(&procs[i].log);
                let hint = if procs[i].ready
                    || !(last.contains("mismatch") || last.contains("unexpected argument"))
                {
                    ""
                } else {
                    " (before it was ready: if the process binaries are older than uam, rebuild them with `cargo build --release --workspace`)"
                };
                let why = format!(
                    "{} failed at {at:.2} s ({}): {}{hint}",
                    procs[i].name,
                    describe(&st),
                    last
                );
                // The survivors' duty first: they detect the silence within `stale_periods`
                // and hold (plant failsafe, controller hold). Give them 100 ms (100 periods at
                // 1 kHz, enough on a loaded machine) to do and record it, then stop them.
                let grace = Instant::now() + Duration::from_millis(100);
                while Instant::now() < grace && procs.iter().any(|p| p.exit.is_none()) {
                    poll_exits(procs, t0);
                    std::thread::sleep(Duration::from_millis(5));
                }
                tear_down(procs, t0, Duration::from_secs(1));
                return Some(why);
            }
            if i == 0 {
                plant_done_at = Some(Instant::now());
            }
        }
        if procs.iter().all(|p| p.exit.is_some()) {
            return None;
        }
        if ipc::stop_requested() {
            tear_down(procs, t0, Duration::from_secs(1));
            return Some(format!(
                "stopped by signal {} at {:.2} s",
                ipc::stop_signal().unwrap_or(0),
                t0.elapsed().as_secs_f64()
            ));
        }
        if let Some(t) = plant_done_at {
            // The plant finished; controllers stop after its last state. Give them a moment.
            if t.elapsed() > Duration::from_secs(2) {
                let left: Vec<&str> = procs
                    .iter()
                    .filter(|p| p.exit.is_none())
                    .map(|p| p.name)
                    .collect();
                tear_down(procs, t0, Duration::from_secs(1));
                return Some(format!(
                    "{} did not stop within 2 s of the plant's end",
                    left.join(" and ")
                ));
            }
        } else if all_ready_at.is_none() && Instant::now() > ready_by {
            let late: Vec<&str> = procs.iter().filter(|p| !p.ready).map(|p| p.name).collect();
            tear_down(procs, t0, Duration::from_secs(1));
            return Some(format!(
                "{} not ready within {:.0} s",
                late.join(" and "),
                a.ready_timeout
            ));
        } else if all_ready_at.is_some() && last_beat.elapsed() > stall {
            tear_down(procs, t0, Duration::from_secs(1));
            return Some(format!(
                "{} stopped answering (no progress for {:.1} s) at {:.2} s",
                procs[0].name,
                stall.as_secs_f64(),
                t0.elapsed().as_secs_f64()
            ));
        }
        std::thread::sleep(Duration::from_millis(10));
    }
}

fn collect(
    a: &RunArgs,
    p: &uam_model::params::Params,
    instance: &str,
    procs: &[Proc],
    witnessed: Vec<(LatencyStats, Vec<KnobResult>)>,
    mut failure: Option<String>,
    wall: f64,
) -> Result<ExitCode> {
    let out = &a.out;
    let mut parts = Vec::new();
    let mut entries = Vec::new();
    for pr in procs {
        let st = ipc::read_stats(&pr.stats);
        let (end, counters, knobs) = match &st {
            Ok(s) => (Some(s.end.clone()), Some(s.counters), s.knobs.clone()),
            Err(_) => (None, None, vec![]),
        };
        if let Ok(s) = st {
            parts.push(s.latency);
        }
        entries.push(ProcessEntry {
            name: pr.name,
            command: pr.command.clone(),
            pid: pr.child.id(),
            exit: pr
                .exit
                .map(|(s, _)| describe(&s))
                .unwrap_or_else(|| "running".into()),
            exit_at_s: pr.exit.map(|(_, t)| t),
            end,
            counters,
            knobs,
            log: pr.log.display().to_string(),
        });
    }
    if failure.is_none() {
        if let Some(e) = entries.iter().find(|e| e.end.is_none()) {
            failure = Some(format!("{} wrote no stats file", e.name));
        }
    }
    for (w, knobs) in witnessed {
        for k in knobs.iter().filter(|k| !k.applied) {
            eprintln!("uam run: witness {}: warning: {k}", w.process());
        }
        parts.push(w);
    }
    let report = Report::from_parts(&parts);
    ipc::write_json(&out.join("latency.json"), &report).map_err(anyhow::Error::msg)?;
    let pf = ProcessesFile {
        instance: instance.into(),
        mode: a.mode,
        strategy: a.strategy.to_string(),
        control_hz: p.timing.control_hz,
        wall_s: wall,
        failure: failure.clone(),
        processes: entries,
    };
    ipc::write_json(&out.join("processes.json"), &pf).map_err(anyhow::Error::msg)?;

    let summary: Option<serde_json::Value> = std::fs::read_to_string(out.join("summary.json"))
        .ok()
        .and_then(|t| serde_json::from_str(&t).ok());
    if let Ok(text) = std::fs::read_to_string(out.join("summary.txt")) {
        println!("{}", text.trim_end());
    }
    println!(
        "\ndeadline report ({} mode; {} process stats):",
        a.mode.name(),
        parts.len()
    );
    print!("{report}");
    for e in &pf.processes {
        let knobs: Vec<String> = e.knobs.iter().map(|k| k.to_string()).collect();
        let c = e.counters.unwrap_or_default();
        println!(
            "  {:<13} {:<16} sent {:>6} received {:>6} rejected {} late {} stale periods {} holds {} rows dropped {}{}",
            e.name,
            e.exit,
            c.sent,
            c.received,
            c.rejected.total(),
            c.late_answers,
            c.stale_periods,
            c.holds,
            c.rows_dropped,
            if knobs.is_empty() { String::new() } else { format!(" [{}]", knobs.join("; ")) }
        );
    }
    if let Some(s) = &summary {
        let sim = s["duration_s"].as_f64().unwrap_or(0.0);
        let loop_wall = s["wall_s"].as_f64().unwrap_or(0.0);
        let label = if a.mode == Mode::Lockstep {
            "lockstep speed"
        } else {
            "realtime pace"
        };
        println!(
            "{label}: {sim:.2} s simulated in {loop_wall:.2} s of loop ({:.1}x real time; {:.1}x including start-up, {wall:.2} s wall)",
            if loop_wall > 0.0 { sim / loop_wall } else { 0.0 },
            if wall > 0.0 { sim / wall } else { 0.0 }
        );
    }
    println!("results in {}", out.display());
    if let Some(f) = failure {
        bail!("run failed: {f}");
    }
    let diverged = summary
        .as_ref()
        .and_then(|s| s["diverged"].as_bool())
        .unwrap_or(false);
    Ok(if diverged {
        ExitCode::from(2)
    } else {
        ExitCode::SUCCESS
    })
}
