//! `uam-bench ros2`: what `uam-ros2` costs the control loops. The same realtime run (`uam run
//! --mode realtime`, default 20 s at 1 kHz) twice, without and with `--ros2` and an rclpy
//! subscriber on every topic it publishes; misses of ours and loop lateness p99 from each
//! run's `latency.json`, and their ratios (with / without). Both runs are inside a network
//! namespace of their own with only a loopback (DDS discovery never leaves it); needs root,
//! `ip` and rclpy.

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};

use anyhow::{ensure, Context, Result};
use uam_rt::Report;

use crate::live::print_pair;

/// The subscriber, run with `python3 -c`.
const SUBSCRIBER: &str = include_str!("ros2_subscriber.py");

#[derive(clap::Args)]
pub struct Args {
    /// Control rate, Hz.
    #[arg(long, default_value_t = 1000.0)]
    rate: f64,
    /// Seconds per run.
    #[arg(long, default_value_t = 20.0)]
    duration: f64,
    /// Directory for the two runs (`off/`, `on/`).
    #[arg(long, default_value = "out/ros2-bench")]
    out: PathBuf,
    /// The launcher (default: `uam` next to this executable).
    #[arg(long)]
    uam: Option<PathBuf>,
    /// Further arguments passed to both `uam run`s (after `--`).
    #[arg(last = true)]
    extra: Vec<String>,
}

/// A network namespace with only its loopback (multicast on it), deleted on drop.
struct Netns(String);

impl Netns {
    fn new() -> Result<Netns> {
        let ns = Netns(format!("uam-bench-ros2-{}", std::process::id()));
        let ip = |args: &[&str]| -> Result<()> {
            let o = Command::new("ip")
                .args(args)
                .output()
                .context("running `ip` (package iproute2)")?;
            let why = String::from_utf8_lossy(&o.stderr);
            ensure!(o.status.success(), "ip {}: {}", args.join(" "), why.trim());
            Ok(())
        };
        ip(&["netns", "add", &ns.0])?;
        ip(&["-n", &ns.0, "link", "set", "lo", "up", "multicast", "on"])?;
        ip(&["-n", &ns.0, "route", "add", "224.0.0.0/4", "dev", "lo"])?;
        Ok(ns)
    }
    fn exec(&self, program: &Path) -> Command {
        let mut c = Command::new("ip");
        c.args(["netns", "exec", &self.0]).arg(program);
        c
    }
}

impl Drop for Netns {
    fn drop(&mut self) {
        let _ = Command::new("ip")
            .args(["netns", "delete", &self.0])
            .status();
    }
}

/// One run; with `ros2`, also the subscriber's message count.
fn run_one(a: &Args, ns: &Netns, uam: &Path, ros2: bool) -> Result<(Report, u64)> {
    let dir = a.out.join(if ros2 { "on" } else { "off" });
    std::fs::create_dir_all(&dir).with_context(|| format!("creating {}", dir.display()))?;
    let latency = dir.join("latency.json");
    // A report left by an earlier run must never pass for this one's.
    let _ = std::fs::remove_file(&latency);
    let log = std::fs::File::create(dir.join("run.log"))?;
    let mut cmd = ns.exec(uam);
    cmd.args(["run", "--mode", "realtime", "--no-plot", "--force"])
        .args(["--rate", &a.rate.to_string()])
        .args(["--duration", &a.duration.to_string(), "--out"])
        .arg(&dir);
    if ros2 {
        cmd.arg("--ros2");
    }
    let mut child = cmd
        .args(&a.extra)
        .stdin(Stdio::null())
        .stdout(log)
        .stderr(Stdio::piped())
        .spawn()
        .with_context(|| format!("starting {} run", uam.display()))?;
    let subscriber = if ros2 {
        let limit = (a.duration + 60.0).to_string();
        let s = ns
            .exec(Path::new("python3"))
            .args(["-c", SUBSCRIBER, &limit])
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .context("starting the rclpy subscriber")?;
        Some(s)
    } else {
        None
    };
    let what = if ros2 { "uam run --ros2" } else { "uam run" };
    crate::child::wait_run(&mut child, a.duration + 60.0, what)?;
    let received = match subscriber {
        Some(s) => {
            let o = s.wait_with_output().context("the rclpy subscriber")?;
            let text = String::from_utf8_lossy(&o.stdout);
            let last = String::from_utf8_lossy(&o.stderr);
            text.trim().parse().with_context(|| {
                format!(
                    "the rclpy subscriber: {}",
                    last.lines().last().unwrap_or("")
                )
            })?
        }
        None => 0,
    };
    let bytes =
        std::fs::read(&latency).with_context(|| format!("reading {}", latency.display()))?;
    let report: Report =
        serde_json::from_slice(&bytes).with_context(|| format!("parsing {}", latency.display()))?;
    Ok((report, received))
}

pub fn run(a: &Args) -> Result<()> {
    let uam = crate::paired_launcher(a.duration, a.rate, &a.uam)?;
    let ns = Netns::new()?;
    eprintln!(
        "realtime {} s at {} Hz without --ros2 ...",
        a.duration, a.rate
    );
    let (off, _) = run_one(a, &ns, &uam, false)?;
    eprintln!("... and with --ros2 and an rclpy subscriber on every topic ...");
    let (on, got) = run_one(a, &ns, &uam, true)?;
    print_pair(["without --ros2", "with --ros2 + subscriber"], &off, &on);
    println!("the subscriber received {got} ROS 2 messages during the --ros2 run");
    ensure!(got > 0, "the rclpy subscriber received nothing");
    Ok(())
}
