//! `docs/slurm_sweep.sh` under a real single-node Slurm (tests/slurm/local-slurm.sh starts a
//! private slurmctld, slurmd and munged as root): the documented small try, `--array=0-3` and
//! `--array=1-7:2` (its shards copied elsewhere by COPY_TO, as without a shared file system)
//! each complete with every task COMPLETED and merge into the unsharded sweep's rows byte for
//! byte; a merge missing a shard is refused naming it. Where the daemons
//! cannot run (not root, packages missing) the test prints SKIPPED and returns.

use crate::support::{check, json, out_dir, uam, uam_exe};

use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::time::{Duration, Instant};

const ROOT: &str = env!("CARGO_MANIFEST_DIR");
/// A short run keeps the three arrays and the unsharded sweep near a minute on two cores.
const DURATION_S: &str = "2";
const RUNS: &str = "40";

fn helper() -> PathBuf {
    Path::new(ROOT).join("tests/slurm/local-slurm.sh")
}

/// A port nobody on 127.0.0.1 listens on now.
fn free_port() -> u16 {
    let l = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
    l.local_addr().unwrap().port()
}

/// The private Slurm of one test: its daemons are stopped when this is dropped, also when
/// the test fails.
struct Slurm {
    dir: PathBuf,
    conf: PathBuf,
}

impl Slurm {
    /// `Err` with the reason when this machine cannot run the daemons.
    fn start(dir: &Path) -> Result<Slurm, String> {
        let dir = dir.join("slurm");
        let slurm = Slurm {
            conf: dir.join("slurm.conf"),
            dir,
        };
        let o = Command::new("bash")
            .arg(helper())
            .arg("start")
            .arg(&slurm.dir)
            .arg(free_port().to_string())
            .arg(free_port().to_string())
            .output()
            .expect("bash runs");
        let err = String::from_utf8_lossy(&o.stderr).trim().to_string();
        match o.status.code() {
            Some(0) => Ok(slurm),
            Some(77) => Err(err),
            _ => panic!("local Slurm did not start ({}): {err}", o.status),
        }
    }

    fn cmd(&self, program: &str) -> Command {
        let mut c = Command::new(program);
        c.env("SLURM_CONF", &self.conf);
        c
    }

    fn log_tail(&self) -> String {
        let mut s = String::new();
        for name in ["slurmctld", "slurmd"] {
            let text = std::fs::read_to_string(self.dir.join(format!("log/{name}.log")))
                .unwrap_or_default();
            let lines: Vec<&str> = text.lines().collect();
            s += &format!(
                "{name}.log:\n{}\n",
                lines[lines.len().saturating_sub(15)..].join("\n")
            );
        }
        s
    }
}

impl Drop for Slurm {
    fn drop(&mut self) {
        let _ = Command::new("bash")
            .arg(helper())
            .arg("stop")
            .arg(&self.dir)
            .status();
    }
}

/// `sbatch` from `submit` with `env`; the job id.
fn sbatch(slurm: &Slurm, submit: &Path, env: &[(&str, &str)], array: &str) -> String {
    let o = slurm
        .cmd("sbatch")
        .current_dir(submit)
        .envs(env.iter().copied())
        .args(["--parsable", array, "--cpus-per-task=1"])
        .arg(Path::new(ROOT).join("docs/slurm_sweep.sh"))
        .args(["--duration", DURATION_S])
        .output()
        .expect("sbatch runs");
    check(&o, "sbatch");
    let id = String::from_utf8_lossy(&o.stdout);
    id.trim().split(';').next().unwrap().to_string()
}

/// Waits (bounded, generously) until the queue is empty.
fn wait_empty(slurm: &Slurm, limit: Duration) {
    let t0 = Instant::now();
    loop {
        let o = slurm
            .cmd("squeue")
            .args(["-h", "-o", "%i %T"])
            .output()
            .unwrap();
        let q = String::from_utf8_lossy(&o.stdout).to_string();
        if o.status.success() && q.trim().is_empty() {
            return;
        }
        assert!(
            t0.elapsed() < limit,
            "queue not empty after {limit:?}:\n{q}\n{}",
            slurm.log_tail()
        );
        std::thread::sleep(Duration::from_millis(200));
    }
}

/// Each task's state of array job `id`, by task id.
fn task_states(slurm: &Slurm, id: &str) -> Vec<(u64, String)> {
    let o = slurm
        .cmd("scontrol")
        .args(["-o", "show", "job", id])
        .output()
        .unwrap();
    check(&o, "scontrol show job");
    let field = |l: &str, k: &str| {
        l.split(' ')
            .find_map(|f| f.strip_prefix(k))
            .map(str::to_string)
    };
    let mut v: Vec<(u64, String)> = String::from_utf8_lossy(&o.stdout)
        .lines()
        .filter_map(|l| {
            Some((
                field(l, "ArrayTaskId=")?.parse().ok()?,
                field(l, "JobState=")?,
            ))
        })
        .collect();
    v.sort();
    v
}

fn merge(shards: &[PathBuf], out: &Path) -> Output {
    let mut args = vec!["sweep", "merge"];
    args.extend(shards.iter().map(|s| s.to_str().unwrap()));
    args.extend(["--out", out.to_str().unwrap()]);
    uam(&args)
}

/// The unsharded sweep of the same settings: its sweep.csv.
fn unsharded(dir: &Path, uncertainty: &str) -> String {
    let all = dir.join("all");
    let args = [
        "sweep",
        "--quiet",
        "--scenario",
        "study1",
        "--sensors",
        "realistic",
        "--uncertainty",
        uncertainty,
        "--runs",
        RUNS,
        "--duration",
        DURATION_S,
        "--out",
        all.to_str().unwrap(),
    ];
    check(&uam(&args), "unsharded sweep");
    std::fs::read_to_string(all.join("sweep.csv")).unwrap()
}

/// Every task of array job `id` (submitted as `spec`) COMPLETED with its log, and the four
/// shards in `shards_in` merge into `want`.
fn check_array(slurm: &Slurm, dir: &Path, spec: &str, id: &str, shards_in: &str, want: &str) {
    let states = task_states(slurm, id);
    assert_eq!(states.len(), 4, "{spec}: {states:?}");
    assert!(
        states.iter().all(|(_, s)| s == "COMPLETED"),
        "{spec}: {states:?}\n{}",
        slurm.log_tail()
    );
    for (task, _) in &states {
        let log = dir.join(format!("uam-sweep-{id}_{task}.out"));
        assert!(log.exists(), "{spec}: no log {}", log.display());
    }
    let shards: Vec<PathBuf> = (1..=4)
        .map(|k| dir.join(shards_in).join(format!("shard_{k}")))
        .collect();
    let merged = dir.join(shards_in).join("all");
    check(&merge(&shards, &merged), spec);
    let got = std::fs::read_to_string(merged.join("sweep.csv")).unwrap();
    assert_eq!(got.lines().count(), 41, "{spec}");
    assert!(
        got == want,
        "{spec}: merged rows differ from the unsharded sweep"
    );
    assert_eq!(json(&merged.join("sweep.json"))["partial"], false);
}

#[test]
fn slurm_sweep_arrays_complete_and_merge_into_the_unsharded_sweep() {
    let dir = out_dir("slurm");
    let slurm = match Slurm::start(&dir) {
        Ok(s) => s,
        Err(why) => {
            eprintln!("\n*** SKIPPED: the Slurm sweep test needs a local Slurm: {why}\n");
            return;
        }
    };
    let uncertainty = Path::new(ROOT).join("examples/uncertainty/realistic.toml");
    let u = uncertainty.to_str().unwrap();
    let bin = Path::new(uam_exe()).parent().unwrap().to_str().unwrap();
    let on_path = format!("{bin}:/usr/bin:/bin");
    let t0 = Instant::now();
    let copy_to = dir.join("c-copied");
    // The documented try with uam on PATH; --array=0-3 with UAM naming it on a PATH without
    // it; --array=1-7:2 with its shards copied to another folder.
    let jobs: Vec<(&str, String, &str)> = [
        ("--array=1-4", on_path.as_str(), "", "a", ""),
        ("--array=0-3", "/usr/bin:/bin", uam_exe(), "b", ""),
        (
            "--array=1-7:2",
            on_path.as_str(),
            "",
            "c",
            copy_to.to_str().unwrap(),
        ),
    ]
    .into_iter()
    .map(|(spec, path, bin, out, copy)| {
        let mut env = vec![
            ("PATH", path),
            ("RUNS", RUNS),
            ("UNCERTAINTY", u),
            ("OUT", out),
        ];
        if !bin.is_empty() {
            env.push(("UAM", bin));
        }
        if !copy.is_empty() {
            env.push(("COPY_TO", copy));
        }
        let shards_in = if copy.is_empty() { out } else { "c-copied" };
        (spec, sbatch(&slurm, &dir, &env, spec), shards_in)
    })
    .collect();
    let want = unsharded(&dir, u);
    wait_empty(&slurm, Duration::from_secs(600));
    eprintln!(
        "three arrays of 4 tasks x 10 runs, beside the unsharded sweep: {:.1} s from sbatch to an empty queue",
        t0.elapsed().as_secs_f64()
    );
    for (spec, id, shards_in) in &jobs {
        check_array(&slurm, &dir, spec, id, shards_in, &want);
    }
    // Shard 4 of the try left out: refused, naming it and its runs.
    let three: Vec<PathBuf> = (1..=3).map(|k| dir.join(format!("a/shard_{k}"))).collect();
    let o = merge(&three, &dir.join("a/three"));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success(), "merged without shard 4:\n{err}");
    assert!(
        err.contains("10 of 40 runs missing: shard 4/4 (runs 3, 7,"),
        "{err}"
    );
    assert_eq!(err.lines().count(), 1, "{err}");
}
