//! `uam-bench deadlines`: runs the three processes in realtime mode through the launcher
//! (`uam run --mode realtime --rate HZ --strategy S --duration D --out DIR`) across rates and
//! wait strategies, reads each run's `DIR/latency.json` (a [`Report`]) and prints one table.

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};

use anyhow::{ensure, Context, Result};
use serde::Serialize;
use uam_rt::{Report, WaitStrategy};

use crate::plot;

#[derive(clap::Args)]
pub struct Args {
    /// Control rate, Hz (repeatable).
    #[arg(long = "rate", default_values_t = [250.0, 500.0, 1000.0, 2000.0])]
    rates: Vec<f64>,
    /// Wait strategy: sleep | spin | spin:NS | event (repeatable).
    #[arg(long = "strategy", default_values = ["sleep", "spin", "event"])]
    strategies: Vec<WaitStrategy>,
    /// Seconds per run.
    #[arg(long, default_value_t = 10.0)]
    duration: f64,
    /// Directory for the runs (one subdirectory each), the summary and the picture.
    #[arg(long, default_value = "out/deadlines")]
    out: PathBuf,
    /// The launcher (default: `uam` next to this executable).
    #[arg(long)]
    uam: Option<PathBuf>,
    /// Further arguments passed to every `uam run` (after `--`), e.g. real-time knobs.
    #[arg(last = true)]
    extra: Vec<String>,
}

#[derive(Serialize)]
struct Row {
    rate_hz: f64,
    strategy: String,
    dir: PathBuf,
    report: Report,
}

const NEEDED_FLAGS: [&str; 5] = ["--mode", "--rate", "--strategy", "--duration", "--out"];

/// Fails in one line unless the launcher exists and `uam run` takes the sweep's flags.
fn check_launcher(uam: &Path) -> Result<()> {
    ensure!(
        uam.is_file(),
        "launcher {} not found (build it: cargo build --release -p uam)",
        uam.display()
    );
    let out = Command::new(uam)
        .args(["run", "--help"])
        .stdin(Stdio::null())
        .output()
        .with_context(|| format!("running {} run --help", uam.display()))?;
    let help = String::from_utf8_lossy(&out.stdout);
    let missing: Vec<&str> = NEEDED_FLAGS
        .iter()
        .copied()
        .filter(|f| !help.contains(f))
        .collect();
    ensure!(
        out.status.success() && missing.is_empty(),
        "`{} run` does not support realtime sweeps yet (missing {})",
        uam.display(),
        if missing.is_empty() {
            "a working `run --help`".to_string()
        } else {
            missing.join(", ")
        }
    );
    Ok(())
}

fn last_line(s: &[u8]) -> String {
    String::from_utf8_lossy(s)
        .lines()
        .rev()
        .find(|l| !l.trim().is_empty())
        .unwrap_or("")
        .trim()
        .to_string()
}

fn run_one(a: &Args, uam: &Path, rate: f64, strategy: WaitStrategy) -> Result<Row> {
    let dir = a
        .out
        .join(format!("r{rate}-{}", strategy.to_string().replace(':', "")));
    std::fs::create_dir_all(&dir).with_context(|| format!("creating {}", dir.display()))?;
    let latency = dir.join("latency.json");
    // A report left by an earlier sweep must never pass for this run's.
    let _ = std::fs::remove_file(&latency);
    let log = std::fs::File::create(dir.join("run.log"))
        .with_context(|| format!("creating {}/run.log", dir.display()))?;
    let mut child = Command::new(uam)
        .args([
            "run",
            "--mode",
            "realtime",
            "--no-plot",
            "--rate",
            &rate.to_string(),
            "--strategy",
            &strategy.to_string(),
        ])
        .args(["--duration", &a.duration.to_string(), "--out"])
        .arg(&dir)
        // At most ~100k trajectory rows: a 10-minute run would otherwise write gigabytes.
        .args([
            "--log-every",
            &((a.duration * rate / 100_000.0).ceil().max(1.0) as u64).to_string(),
        ])
        .args(&a.extra)
        .stdin(Stdio::null())
        .stdout(log.try_clone()?)
        .stderr(Stdio::piped())
        .spawn()
        .with_context(|| format!("starting {} run", uam.display()))?;
    // Bounded: the run's own duration plus generous start-up and shutdown time.
    let status = crate::child::wait_bounded(
        &mut child,
        a.duration + 60.0,
        &format!("uam run at {rate} Hz / {strategy}"),
    )?;
    let mut stderr = Vec::new();
    if let Some(mut e) = child.stderr.take() {
        use std::io::Read;
        let _ = e.read_to_end(&mut stderr);
    }
    let _ = std::fs::write(dir.join("run.stderr"), &stderr);
    ensure!(
        status.success(),
        "uam run at {rate} Hz / {strategy} failed ({status}): {}",
        last_line(&stderr)
    );
    let bytes =
        std::fs::read(&latency).with_context(|| format!("reading {}", latency.display()))?;
    let report: Report =
        serde_json::from_slice(&bytes).with_context(|| format!("parsing {}", latency.display()))?;
    Ok(Row {
        rate_hz: rate,
        strategy: strategy.to_string(),
        dir,
        report,
    })
}

fn us(ns: u64) -> f64 {
    ns as f64 / 1e3
}

pub fn run(a: &Args) -> Result<()> {
    ensure!(
        !a.rates.is_empty()
            && a.rates
                .iter()
                .all(|r| r.is_finite() && *r > 0.0 && *r <= 20_000.0),
        "--rate: each must be in (0, 20000] Hz"
    );
    ensure!(
        a.duration.is_finite() && a.duration > 0.0,
        "--duration {}: must be positive",
        a.duration
    );
    let uam = match &a.uam {
        Some(p) => p.clone(),
        None => crate::exe_dir()?.join("uam"),
    };
    check_launcher(&uam)?;
    std::fs::create_dir_all(&a.out).with_context(|| format!("creating {}", a.out.display()))?;
    let mut rows = Vec::new();
    for &rate in &a.rates {
        for &s in &a.strategies {
            eprintln!("running {rate} Hz / {s} for {} s ...", a.duration);
            rows.push(run_one(a, &uam, rate, s)?);
        }
    }
    println!(
        "{:>7} {:<10} | {:>8} {:>8} {:>8} {:>9} | {:>9} {:>9} | {:>7} {:>9} {:>6} {:>6} | p99.9<=2T",
        "rate Hz", "strategy", "s2a p50", "p99", "p99.9", "max", "late p99", "late max", "misses", "per 1e6", "stall", "ours"
    );
    for r in &rows {
        let (s, l, m) = (
            &r.report.sensor_to_actuation,
            &r.report.lateness,
            &r.report.misses,
        );
        let two_periods = 2.0 * 1e9 / r.rate_hz;
        println!(
            "{:>7} {:<10} | {:>8.1} {:>8.1} {:>8.1} {:>9.1} | {:>9.1} {:>9.1} | {:>7} {:>9.1} {:>6} {:>6} | {}",
            r.rate_hz,
            r.strategy,
            us(s.p50),
            us(s.p99),
            us(s.p99_9),
            us(s.max),
            us(l.p99),
            us(l.max),
            m.misses,
            m.per_million,
            m.machine_stall,
            m.ours(),
            if s.count > 0 && (s.p99_9 as f64) <= two_periods { "yes" } else { "NO" }
        );
    }
    println!("(us; s2a = sensor-to-actuation; misses classified per docs/ARCHITECTURE.md \"Deadline report\")");
    for s in &a.strategies {
        let s = s.to_string();
        let best = rows
            .iter()
            .filter(|r| {
                r.strategy == s && r.report.misses.ours() == 0 && r.report.misses.checks > 0
            })
            .map(|r| r.rate_hz)
            .fold(None, |b: Option<f64>, x| Some(b.map_or(x, |b| b.max(x))));
        match best {
            Some(hz) => println!("{s}: highest rate with zero misses of ours: {hz} Hz"),
            None => println!("{s}: misses of ours at every rate tried"),
        }
    }
    let summary = a.out.join("deadlines.json");
    std::fs::write(&summary, serde_json::to_vec_pretty(&rows)?)
        .with_context(|| format!("writing {}", summary.display()))?;
    let png = a.out.join("sensor_to_actuation.png");
    let panels: Vec<plot::Panel> = a
        .rates
        .iter()
        .map(|&hz| plot::Panel {
            title: format!("{hz} Hz"),
            mark_us: 1e6 / hz,
            series: rows
                .iter()
                .filter(|r| r.rate_hz == hz)
                .map(|r| (r.strategy.clone(), &r.report.sensor_to_actuation))
                .collect(),
        })
        .collect();
    plot::latency_png(
        &png,
        "sensor-to-actuation latency per rate and wait strategy",
        &panels,
    )?;
    println!("wrote {} and {}", summary.display(), png.display());
    Ok(())
}
