//! `uam-bench soak`: a long realtime run beside CPU hogs. Starts `--hogs` busy
//! loops at normal priority, then one `uam run --mode realtime --scenario hover --rate R
//! --duration S --log-every N`, samples VmRSS and VmHWM of the plant and both controllers every
//! `--sample` seconds into `rss.csv`, and at the end writes `soak.json` and prints: deadline
//! misses by class and per million (the run's `latency.json`), failsafe entries (its
//! `summary.json`) and memory growth per process.
//!
//! Memory growth of a process = its VmRSS at the last sample minus its VmRSS at the first
//! sample taken at or after the warm-up (`--warmup`, 60 s: start-up, first-touch of the
//! preallocated buffers and page-ins are over by then), in kB; also reported: the largest
//! VmRSS after the warm-up minus that baseline, and VmHWM (the kernel's peak RSS) at the
//! baseline and at the end. The soak passes on memory when, for every process, the growth and
//! the post-warm-up peak above the baseline are both 0 kB and VmHWM did not rise after the
//! warm-up: the loops allocate nothing after set-up, so any growth is a leak. Memory growth
//! makes the exit status non-zero (after soak.json is written); misses and failsafe entries
//! are reported, not judged.

use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::time::{Duration, Instant};

use anyhow::{bail, ensure, Context, Result};
use uam_rt::Report;

mod proc;
mod report;

use proc::{load_average, memory_kb, steal_seconds, Hogs};
use report::{memory_of, Soak};

const PROCESSES: [&str; 3] = ["uam-plant", "uam-leader", "uam-follower"];

#[derive(clap::Args)]
pub struct Args {
    /// Seconds of realtime run.
    #[arg(long, default_value_t = 1800.0)]
    duration: f64,
    /// Control rate, Hz.
    #[arg(long, default_value_t = 1000.0)]
    rate: f64,
    /// CPU-hog processes (busy loops at normal priority) beside the run.
    #[arg(long, default_value_t = 1)]
    hogs: usize,
    /// Directory for the run (`run/`), rss.csv and soak.json.
    #[arg(long, default_value = "out/soak")]
    out: PathBuf,
    /// Seconds between memory samples.
    #[arg(long, default_value_t = 10.0)]
    sample: f64,
    /// Seconds of warm-up: the memory baseline is the first sample at or after it.
    #[arg(long, default_value_t = 60.0)]
    warmup: f64,
    /// Trajectory decimation passed to `uam run --log-every` (a hover row is about 1.5 kB, so
    /// 30 min at 1 kHz would otherwise write about 2.6 GB).
    #[arg(long, default_value_t = 100)]
    log_every: u64,
    /// The launcher (default: `uam` next to this executable).
    #[arg(long)]
    uam: Option<PathBuf>,
    /// Further arguments passed to `uam run` (after `--`).
    #[arg(last = true)]
    extra: Vec<String>,
}

/// The pid a process printed on its `ready` line in the run's log, once it has.
fn ready_pid(run_dir: &Path, name: &str) -> Option<i32> {
    let text = std::fs::read_to_string(run_dir.join("logs").join(format!("{name}.log"))).ok()?;
    let l = text
        .lines()
        .find(|l| l.starts_with(&format!("ready {name} ")))?;
    l.rsplit(' ').next()?.parse().ok()
}

fn last_line(path: &Path) -> String {
    std::fs::read_to_string(path)
        .unwrap_or_default()
        .lines()
        .rev()
        .find(|l| !l.trim().is_empty())
        .unwrap_or("")
        .trim()
        .to_string()
}

fn json(path: &Path) -> Result<serde_json::Value> {
    let bytes = std::fs::read(path).with_context(|| format!("reading {}", path.display()))?;
    serde_json::from_slice(&bytes).with_context(|| format!("parsing {}", path.display()))
}

/// Memory samples `(t_s, VmRSS kB, VmHWM kB)` of each process of [`PROCESSES`].
type Samples = [Vec<(f64, u64, u64)>; 3];

pub fn run(a: &Args) -> Result<()> {
    check(a)?;
    let (uam, log_every) = launcher(a)?;
    std::fs::create_dir_all(&a.out).with_context(|| format!("creating {}", a.out.display()))?;
    let run_dir = a.out.join("run");
    // Outputs of an earlier soak must never pass for this one's.
    for f in ["latency.json", "summary.json", "processes.json"] {
        let _ = std::fs::remove_file(run_dir.join(f));
    }
    let _ = std::fs::remove_dir_all(run_dir.join("logs"));
    let rss_path = a.out.join("rss.csv");
    let mut rss = rss_file(&rss_path)?;

    let load_start = load_average();
    let steal0 = steal_seconds();
    let hogs = Hogs::start(a.hogs)?;
    let mut child = start_run(a, &uam, &run_dir, log_every)?;
    let t0 = Instant::now();
    let (status, pids, samples) = watch(a, &mut child, &run_dir, &mut rss)?;
    let wall_s = t0.elapsed().as_secs_f64();
    let hog_cpu_s = hogs.cpu_s();
    drop(hogs);
    let steal_s: Vec<f64> = steal_seconds()
        .iter()
        .zip(&steal0)
        .map(|(b, a)| ((b - a) * 100.0).round() / 100.0)
        .collect();
    let load_end = load_average();
    rss.flush()?;
    ensure!(
        status.success(),
        "uam run failed ({status}): {}",
        last_line(&a.out.join("run.stderr"))
    );
    let mut soak = results(a, &run_dir, &pids, &samples)?;
    soak.hog_cpu_s = hog_cpu_s;
    soak.log_every = log_every;
    soak.steal_s = steal_s;
    soak.load_start = load_start;
    soak.load_end = load_end;
    soak.run_exit = status.to_string();
    soak.wall_s = wall_s;
    let path = a.out.join("soak.json");
    std::fs::write(&path, serde_json::to_vec_pretty(&soak)?)
        .with_context(|| format!("writing {}", path.display()))?;
    soak.print();
    println!("wrote {} and {}", rss_path.display(), path.display());
    soak.check_memory()
}

/// Bad flags are one line each, before anything starts.
fn check(a: &Args) -> Result<()> {
    ensure!(
        a.duration.is_finite() && a.duration > 0.0,
        "--duration {}: must be positive",
        a.duration
    );
    ensure!(
        a.rate.is_finite() && a.rate > 0.0 && a.rate <= 20_000.0,
        "--rate {}: must be in (0, 20000] Hz",
        a.rate
    );
    ensure!(
        a.sample.is_finite() && a.sample >= 0.1,
        "--sample {}: must be at least 0.1 s",
        a.sample
    );
    ensure!(
        a.warmup.is_finite() && a.warmup >= 0.0 && a.warmup + a.sample <= a.duration,
        "--warmup {}: must leave at least one --sample interval ({} s) of the {} s run",
        a.warmup,
        a.sample,
        a.duration
    );
    ensure!(a.log_every >= 1, "--log-every: 0 must be at least 1");
    Ok(())
}

/// The launcher, and the `--log-every` to give it (`None` when it has no such flag).
fn launcher(a: &Args) -> Result<(PathBuf, Option<u64>)> {
    let uam = match &a.uam {
        Some(p) => p.clone(),
        None => crate::exe_dir()?.join("uam"),
    };
    ensure!(
        uam.is_file(),
        "launcher {} not found (build it: cargo build --release -p uam)",
        uam.display()
    );
    // `--log-every` is newer than some launchers: without it the trajectory keeps every row.
    let help = Command::new(&uam)
        .args(["run", "--help"])
        .stdin(Stdio::null())
        .output()
        .with_context(|| format!("running {} run --help", uam.display()))?;
    let log_every = String::from_utf8_lossy(&help.stdout)
        .contains("--log-every")
        .then_some(a.log_every);
    if log_every.is_none() {
        eprintln!(
            "warning: {} run has no --log-every: the trajectory keeps every row",
            uam.display()
        );
    }
    Ok((uam, log_every))
}

/// `rss.csv` with its header.
fn rss_file(path: &Path) -> Result<BufWriter<File>> {
    let mut rss =
        BufWriter::new(File::create(path).with_context(|| format!("creating {}", path.display()))?);
    write!(rss, "t_s")?;
    for p in PROCESSES {
        write!(rss, ",{p}_pid,{p}_vmrss_kb,{p}_vmhwm_kb")?;
    }
    writeln!(rss)?;
    Ok(rss)
}

/// `uam run --mode realtime --scenario hover` into `run_dir`, its output in the soak's folder.
fn start_run(a: &Args, uam: &Path, run_dir: &Path, log_every: Option<u64>) -> Result<Child> {
    let log = File::create(a.out.join("run.log"))
        .with_context(|| format!("creating {}/run.log", a.out.display()))?;
    let err = File::create(a.out.join("run.stderr"))
        .with_context(|| format!("creating {}/run.stderr", a.out.display()))?;
    let mut cmd = Command::new(uam);
    cmd.args([
        "run",
        "--no-plot",
        "--mode",
        "realtime",
        "--scenario",
        "hover",
    ])
    .args(["--rate", &a.rate.to_string()])
    .args(["--duration", &a.duration.to_string(), "--out"])
    .arg(run_dir);
    if let Some(n) = log_every {
        cmd.args(["--log-every", &n.to_string()]);
    }
    let child = cmd
        .args(&a.extra)
        .stdin(Stdio::null())
        .stdout(log)
        .stderr(err)
        .spawn()
        .with_context(|| format!("starting {} run", uam.display()))?;
    eprintln!(
        "soak: {} s at {} Hz beside {} CPU hog(s); run in {}",
        a.duration,
        a.rate,
        a.hogs,
        run_dir.display()
    );
    Ok(child)
}

/// Waits for the run, sampling the memory of its processes every `--sample` seconds once all
/// three are up. Returns the run's exit, the processes' pids and their samples.
fn watch(
    a: &Args,
    child: &mut Child,
    run_dir: &Path,
    rss: &mut impl Write,
) -> Result<(ExitStatus, [Option<i32>; 3], Samples)> {
    let t0 = Instant::now();
    // A realtime run is duration x rate periods; cycles skipped under load stretch its wall
    // time (a first 30-minute soak beside builds skipped 13 %), so the bound is generous. On
    // the bound the launcher gets SIGTERM (it stops its processes and writes its report).
    let limit = Duration::from_secs_f64(a.duration * 2.0 + 120.0);
    let mut pids: [Option<i32>; 3] = [None; 3];
    let mut samples: Samples = Default::default();
    let mut next_sample = 0.0;
    loop {
        if let Some(s) = child.try_wait()? {
            return Ok((s, pids, samples));
        }
        if t0.elapsed() > limit {
            // SAFETY: kill(2) on our own child, not yet reaped.
            unsafe { libc::kill(child.id() as libc::pid_t, libc::SIGTERM) };
            std::thread::sleep(Duration::from_secs(3));
            let _ = child.kill();
            let _ = child.wait();
            bail!(
                "uam run did not finish within {:.0} s (see {})",
                limit.as_secs_f64(),
                a.out.join("run.stderr").display()
            );
        }
        let t = t0.elapsed().as_secs_f64();
        for (i, p) in PROCESSES.iter().enumerate() {
            if pids[i].is_none() {
                pids[i] = ready_pid(run_dir, p);
            }
        }
        if t >= next_sample && pids.iter().all(Option::is_some) {
            // Sample on the grid from the moment all three are up; a late wake skips ahead.
            next_sample = if next_sample == 0.0 { t } else { next_sample };
            while next_sample <= t {
                next_sample += a.sample;
            }
            sample(t, &pids, &mut samples, rss)?;
        }
        std::thread::sleep(Duration::from_millis(100));
    }
}

/// One row of `rss.csv`: each process's VmRSS and VmHWM now.
fn sample(
    t: f64,
    pids: &[Option<i32>; 3],
    samples: &mut Samples,
    rss: &mut impl Write,
) -> Result<()> {
    write!(rss, "{t:.1}")?;
    for (i, pid) in pids.iter().enumerate() {
        let pid = pid.unwrap_or(0);
        match memory_kb(pid) {
            Some((r, h)) => {
                samples[i].push((t, r, h));
                write!(rss, ",{pid},{r},{h}")?;
            }
            None => write!(rss, ",{pid},,")?,
        }
    }
    writeln!(rss)?;
    rss.flush()?;
    Ok(())
}

/// The run's figures (its latency.json, summary.json, processes.json) and the memory per
/// process; the machine's figures and the run's exit are the caller's to fill in.
fn results(a: &Args, run_dir: &Path, pids: &[Option<i32>; 3], samples: &Samples) -> Result<Soak> {
    let report: Report = serde_json::from_value(json(&run_dir.join("latency.json"))?)
        .with_context(|| format!("parsing {}/latency.json", run_dir.display()))?;
    let summary = json(&run_dir.join("summary.json"))?;
    let processes = json(&run_dir.join("processes.json"))?;
    let failsafe = |role: &str| summary[role]["failsafe_entries"].as_u64().unwrap_or(0);
    let rows_dropped = processes["processes"]
        .as_array()
        .and_then(|v| v.iter().find(|p| p["name"] == "uam-plant"))
        .and_then(|p| p["counters"]["rows_dropped"].as_u64())
        .unwrap_or(0);
    // Samples are taken from when all three are ready; the warm-up counts from the first.
    let start = samples
        .iter()
        .filter_map(|s| s.first().map(|x| x.0))
        .fold(f64::INFINITY, f64::min);
    let mut memory = Vec::new();
    for (i, p) in PROCESSES.iter().enumerate() {
        let m = memory_of(p, pids[i].unwrap_or(0), &samples[i], start + a.warmup).with_context(
            || {
                format!(
                    "{p}: no memory sample after the {} s warm-up ({} samples)",
                    a.warmup,
                    samples[i].len()
                )
            },
        )?;
        memory.push(m);
    }
    let memory_growth = memory.iter().any(|m| {
        m.growth_kb > 0 || m.peak_above_baseline_kb > 0 || m.hwm_last_kb > m.hwm_at_baseline_kb
    });
    let m = &report.misses;
    Ok(Soak {
        duration_s: a.duration,
        rate_hz: a.rate,
        hogs: a.hogs,
        hog_cpu_s: Vec::new(),
        log_every: None,
        steal_s: Vec::new(),
        load_start: f64::NAN,
        load_end: f64::NAN,
        run_dir: run_dir.to_path_buf(),
        run_exit: String::new(),
        wall_s: 0.0,
        deadline_checks: m.checks,
        deadline_misses: m.misses,
        misses_per_million: m.per_million,
        machine_stall: m.machine_stall,
        ours_late: m.ours_late,
        ours_other: m.ours_other,
        unclassified: m.unclassified,
        ours: m.ours(),
        failsafe_entries_leader: failsafe("leader"),
        failsafe_entries_follower: failsafe("follower"),
        rows_dropped,
        warmup_s: a.warmup,
        sample_s: a.sample,
        memory,
        memory_growth,
    })
}
