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

use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use anyhow::{bail, ensure, Context, Result};
use serde::Serialize;
use uam_rt::Report;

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

/// One process's memory over the soak, kB.
#[derive(Serialize, Debug)]
struct Memory {
    process: String,
    pid: i32,
    samples: usize,
    /// Time of the baseline sample (the first at or after the warm-up), s since start.
    baseline_at_s: f64,
    baseline_rss_kb: u64,
    last_rss_kb: u64,
    max_rss_kb: u64,
    /// last - baseline.
    growth_kb: i64,
    /// max after the warm-up - baseline.
    peak_above_baseline_kb: i64,
    hwm_at_baseline_kb: u64,
    hwm_last_kb: u64,
}

#[derive(Serialize, Debug)]
struct Soak {
    duration_s: f64,
    rate_hz: f64,
    hogs: usize,
    /// CPU seconds each hog used (it really competed for the cores).
    hog_cpu_s: Vec<f64>,
    log_every: Option<u64>,
    /// Time the hypervisor took from each CPU during the run (/proc/stat steal), s: a VM's
    /// host preemption, which no priority inside the guest can prevent.
    steal_s: Vec<f64>,
    /// 1-minute load average at the start and at the end (other work on the machine).
    load_start: f64,
    load_end: f64,
    run_dir: PathBuf,
    run_exit: String,
    wall_s: f64,
    deadline_checks: u64,
    deadline_misses: u64,
    misses_per_million: f64,
    machine_stall: u64,
    ours_late: u64,
    ours_other: u64,
    unclassified: u64,
    ours: u64,
    failsafe_entries_leader: u64,
    failsafe_entries_follower: u64,
    rows_dropped: u64,
    warmup_s: f64,
    sample_s: f64,
    memory: Vec<Memory>,
    memory_growth: bool,
}

/// Busy loops at normal priority, killed (by pid) when dropped.
struct Hogs(Vec<Child>);

impl Hogs {
    fn start(n: usize) -> Result<Hogs> {
        let mut hogs = Hogs(Vec::new());
        for _ in 0..n {
            let c = Command::new("sh")
                .args(["-c", "while :; do :; done"])
                .stdin(Stdio::null())
                .stdout(Stdio::null())
                .stderr(Stdio::null())
                .spawn()
                .context("starting a CPU hog (sh)")?;
            hogs.0.push(c);
        }
        Ok(hogs)
    }

    fn cpu_s(&self) -> Vec<f64> {
        self.0.iter().map(|c| cpu_seconds(c.id() as i32)).collect()
    }
}

impl Drop for Hogs {
    fn drop(&mut self) {
        for c in &mut self.0 {
            let _ = c.kill();
            let _ = c.wait();
        }
    }
}

/// utime + stime of a process, s (0 if it is gone).
fn cpu_seconds(pid: i32) -> f64 {
    let Ok(stat) = std::fs::read_to_string(format!("/proc/{pid}/stat")) else {
        return 0.0;
    };
    // Fields after the `(comm)`, which may contain spaces: state is field 3, utime 14, stime 15.
    let Some(rest) = stat.rsplit_once(") ").map(|(_, r)| r) else {
        return 0.0;
    };
    let f: Vec<&str> = rest.split_whitespace().collect();
    let ticks = |i: usize| f.get(i).and_then(|v| v.parse::<f64>().ok()).unwrap_or(0.0);
    // SAFETY: sysconf has no preconditions.
    let hz = unsafe { libc::sysconf(libc::_SC_CLK_TCK) }.max(1) as f64;
    (ticks(11) + ticks(12)) / hz
}

/// Steal time of each CPU so far (/proc/stat `cpuN` field 8), s.
fn steal_seconds() -> Vec<f64> {
    // SAFETY: sysconf has no preconditions.
    let hz = unsafe { libc::sysconf(libc::_SC_CLK_TCK) }.max(1) as f64;
    std::fs::read_to_string("/proc/stat")
        .unwrap_or_default()
        .lines()
        .filter(|l| l.starts_with("cpu") && !l.starts_with("cpu "))
        .map(|l| {
            l.split_whitespace()
                .nth(8)
                .and_then(|v| v.parse::<f64>().ok())
                .unwrap_or(0.0)
                / hz
        })
        .collect()
}

fn load_average() -> f64 {
    std::fs::read_to_string("/proc/loadavg")
        .ok()
        .and_then(|t| t.split_whitespace().next()?.parse().ok())
        .unwrap_or(f64::NAN)
}

/// (VmRSS, VmHWM) of a live process, kB.
fn memory_kb(pid: i32) -> Option<(u64, u64)> {
    let status = std::fs::read_to_string(format!("/proc/{pid}/status")).ok()?;
    let field = |name: &str| -> Option<u64> {
        status
            .lines()
            .find_map(|l| l.strip_prefix(name))?
            .split_whitespace()
            .next()?
            .parse()
            .ok()
    };
    Some((field("VmRSS:")?, field("VmHWM:")?))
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

/// Memory figures of one process from its samples `(t_s, rss, hwm)`.
fn memory_of(name: &str, pid: i32, samples: &[(f64, u64, u64)], warmup: f64) -> Option<Memory> {
    let base = samples.iter().position(|s| s.0 >= warmup)?;
    let (t0, rss0, hwm0) = samples[base];
    let &(_, last, hwm_last) = samples.last()?;
    let max = samples[base..].iter().map(|s| s.1).max()?;
    Some(Memory {
        process: name.into(),
        pid,
        samples: samples.len(),
        baseline_at_s: t0,
        baseline_rss_kb: rss0,
        last_rss_kb: last,
        max_rss_kb: samples.iter().map(|s| s.1).max()?,
        growth_kb: last as i64 - rss0 as i64,
        peak_above_baseline_kb: max as i64 - rss0 as i64,
        hwm_at_baseline_kb: hwm0,
        hwm_last_kb: hwm_last,
    })
}

pub fn run(a: &Args) -> Result<()> {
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
    std::fs::create_dir_all(&a.out).with_context(|| format!("creating {}", a.out.display()))?;
    let run_dir = a.out.join("run");
    // Outputs of an earlier soak must never pass for this one's.
    for f in ["latency.json", "summary.json", "processes.json"] {
        let _ = std::fs::remove_file(run_dir.join(f));
    }
    let _ = std::fs::remove_dir_all(run_dir.join("logs"));
    let rss_path = a.out.join("rss.csv");
    let mut rss = std::io::BufWriter::new(
        std::fs::File::create(&rss_path)
            .with_context(|| format!("creating {}", rss_path.display()))?,
    );
    write!(rss, "t_s")?;
    for p in PROCESSES {
        write!(rss, ",{p}_pid,{p}_vmrss_kb,{p}_vmhwm_kb")?;
    }
    writeln!(rss)?;

    let load_start = load_average();
    let steal0 = steal_seconds();
    let hogs = Hogs::start(a.hogs)?;
    let log = std::fs::File::create(a.out.join("run.log"))
        .with_context(|| format!("creating {}/run.log", a.out.display()))?;
    let err = std::fs::File::create(a.out.join("run.stderr"))
        .with_context(|| format!("creating {}/run.stderr", a.out.display()))?;
    let mut cmd = Command::new(&uam);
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
    .arg(&run_dir);
    if let Some(n) = log_every {
        cmd.args(["--log-every", &n.to_string()]);
    }
    let mut child = cmd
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

    let t0 = Instant::now();
    // A realtime run is duration x rate periods; cycles skipped under load stretch its wall
    // time (a first 30-minute soak beside builds skipped 13 %), so the bound is generous. On
    // the bound the launcher gets SIGTERM (it stops its processes and writes its report).
    let limit = Duration::from_secs_f64(a.duration * 2.0 + 120.0);
    let mut pids: [Option<i32>; 3] = [None; 3];
    let mut samples: [Vec<(f64, u64, u64)>; 3] = Default::default();
    let mut next_sample = 0.0;
    let status = loop {
        if let Some(s) = child.try_wait()? {
            break s;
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
                pids[i] = ready_pid(&run_dir, p);
            }
        }
        if t >= next_sample && pids.iter().all(Option::is_some) {
            // Sample on the grid from the moment all three are up; a late wake skips ahead.
            next_sample = if next_sample == 0.0 { t } else { next_sample };
            while next_sample <= t {
                next_sample += a.sample;
            }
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
        }
        std::thread::sleep(Duration::from_millis(100));
    };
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
    let soak = Soak {
        duration_s: a.duration,
        rate_hz: a.rate,
        hogs: a.hogs,
        hog_cpu_s,
        log_every,
        steal_s,
        load_start,
        load_end,
        run_dir: run_dir.clone(),
        run_exit: status.to_string(),
        wall_s,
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
    };
    let path = a.out.join("soak.json");
    std::fs::write(&path, serde_json::to_vec_pretty(&soak)?)
        .with_context(|| format!("writing {}", path.display()))?;

    println!(
        "soak {} s at {} Hz, {} hog(s) (CPU s: {}), wall {:.1} s",
        soak.duration_s,
        soak.rate_hz,
        soak.hogs,
        soak.hog_cpu_s
            .iter()
            .map(|c| format!("{c:.1}"))
            .collect::<Vec<_>>()
            .join(", "),
        soak.wall_s
    );
    println!(
        "machine: CPU steal {} s; load average {:.2} at start, {:.2} at end",
        soak.steal_s
            .iter()
            .map(|c| format!("{c:.1}"))
            .collect::<Vec<_>>()
            .join(" / "),
        soak.load_start,
        soak.load_end
    );
    println!(
        "deadline misses {} of {} checks ({:.1} per million): machine_stall {}, ours_late {}, ours_other {}, unclassified {}",
        soak.deadline_misses,
        soak.deadline_checks,
        soak.misses_per_million,
        soak.machine_stall,
        soak.ours_late,
        soak.ours_other,
        soak.unclassified
    );
    println!(
        "failsafe entries: leader {}, follower {}; trajectory rows dropped {}",
        soak.failsafe_entries_leader, soak.failsafe_entries_follower, soak.rows_dropped
    );
    println!(
        "{:<13} {:>8} | {:>12} {:>10} {:>10} {:>10} | {:>10} {:>9} | {:>11}",
        "process",
        "samples",
        "VmRSS kB@t s",
        "last",
        "max",
        "growth",
        "peak-base",
        "VmHWM",
        "HWM last"
    );
    for m in &soak.memory {
        println!(
            "{:<13} {:>8} | {:>7}@{:<4.0} {:>10} {:>10} {:>10} | {:>10} {:>9} | {:>11}",
            m.process,
            m.samples,
            m.baseline_rss_kb,
            m.baseline_at_s,
            m.last_rss_kb,
            m.max_rss_kb,
            m.growth_kb,
            m.peak_above_baseline_kb,
            m.hwm_at_baseline_kb,
            m.hwm_last_kb
        );
    }
    println!(
        "memory growth after the {} s warm-up: {}",
        soak.warmup_s,
        if soak.memory_growth { "YES" } else { "none" }
    );
    println!("wrote {} and {}", rss_path.display(), path.display());
    // None allowed: the exit status says so too.
    ensure!(
        !soak.memory_growth,
        "memory grew after the warm-up: {}",
        soak.memory
            .iter()
            .map(|m| format!(
                "{} {:+} kB (peak {:+} kB, VmHWM {} -> {} kB)",
                m.process,
                m.growth_kb,
                m.peak_above_baseline_kb,
                m.hwm_at_baseline_kb,
                m.hwm_last_kb
            ))
            .collect::<Vec<_>>()
            .join(", ")
    );
    Ok(())
}
