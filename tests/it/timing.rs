//! The timing model: in simulated time a realtime run applies each command to the period whose
//! state it answers, as lockstep does, so the two are the same run until the first tick whose
//! command was not that answer (`first_divergence`); an actuation delay is part of the plant
//! model and the same in `uam sim`, lockstep and realtime.

use crate::support;

use std::path::{Path, PathBuf};
use std::time::Duration;

use support::{check, instance, json, out_dir, pid_of, rows, spawn, uam};

/// A 100 Hz configuration (slow enough to meet every deadline on a quiet machine), with
/// `delay` periods of actuation delay.
fn config(name: &str, delay: u32) -> Config {
    let dir = out_dir(&format!("{name}-cfg"));
    let path = dir.join("timing.toml");
    std::fs::write(
        &path,
        format!("[timing]\ncontrol_hz = 100.0\nactuation_delay_periods = {delay}\n"),
    )
    .unwrap();
    Config { _dir: dir, path }
}

/// A configuration file, removed with its folder when the test ends.
struct Config {
    _dir: support::Scratch,
    path: PathBuf,
}

impl std::ops::Deref for Config {
    type Target = Path;
    fn deref(&self) -> &Path {
        &self.path
    }
}

fn run_args<'a>(
    out: &'a Path,
    inst: &'a str,
    cfg: &'a Path,
    mode: &'a str,
    duration: &'a str,
) -> Vec<&'a str> {
    vec![
        "run",
        "--no-plot",
        "--scenario",
        "step",
        "--duration",
        duration,
        "--mode",
        mode,
        "--config",
        cfg.to_str().unwrap(),
        "--instance",
        inst,
        "--out",
        out.to_str().unwrap(),
    ]
}

fn run(name: &str, cfg: &Path, mode: &str) -> support::Scratch {
    let out = out_dir(name);
    let inst = instance(name);
    let _alone = (mode == "realtime").then(support::realtime_alone);
    check(
        &uam(&run_args(&out, &inst, cfg, mode, "2")),
        &format!("uam run {mode}"),
    );
    out
}

fn sim(name: &str, cfg: &Path) -> support::Scratch {
    let out = out_dir(name);
    check(
        &uam(&[
            "sim",
            "--no-plot",
            "--scenario",
            "step",
            "--duration",
            "2",
            "--config",
            cfg.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ]),
        "uam sim",
    );
    out
}

/// The realtime run's first divergence (tick), checked to be where its trajectory first
/// differs from lockstep's, up to `delay` rows later with `actuation_delay_periods = delay`
/// (the other command reaches the rotors that many periods on); `None` (all rows identical)
/// when every deadline was met.
fn first_divergence_is_where_the_rows_part(
    realtime: &Path,
    lockstep: &Path,
    delay: usize,
) -> Option<u64> {
    let s = json(&realtime.join("summary.json"));
    let d = &s["first_divergence"];
    assert!(
        s.as_object().unwrap().contains_key("first_divergence"),
        "summary.json has no first_divergence: {s}"
    );
    let (a, b) = (rows(lockstep), rows(realtime));
    assert_eq!(a.len(), b.len(), "row counts differ");
    let first_diff = a.iter().zip(&b).position(|(x, y)| x != y);
    if d.is_null() {
        assert_eq!(
            first_diff, None,
            "every deadline was met, yet the realtime trajectory differs from lockstep"
        );
        return None;
    }
    let tick = d["tick"].as_u64().unwrap() as usize;
    // Rows before the divergence are the same run; its own row logs the other command, or,
    // when the command missed is the very first (tick 0: the HOLD a controller would have
    // sent at the exact hover it starts from is bitwise the same), the next row shows it (the
    // controller's filters were primed a period late).
    // A miss that acts after the last row (at the run's last ticks) cannot show.
    if first_diff.is_none() && tick + 1 + delay >= a.len() {
        return Some(tick as u64);
    }
    let f = first_diff.unwrap_or_else(|| panic!("reported first divergence {d}, rows identical"));
    let last = tick + delay + usize::from(tick == 0);
    assert!(
        (tick..=last).contains(&f),
        "first differing row {f} vs reported first divergence {d} (actuation delay {delay})"
    );
    Some(tick as u64)
}

#[test]
fn realtime_reproduces_lockstep_until_its_first_divergence() {
    let cfg = config("rt-repro", 0);
    let rt = run("rt-repro-rt", &cfg, "realtime");
    let ls = run("rt-repro-ls", &cfg, "lockstep");
    let lat = json(&rt.join("latency.json"));
    match first_divergence_is_where_the_rows_part(&rt, &ls, 0) {
        None => assert_eq!(lat["misses"]["misses"], 0, "{lat}"),
        Some(_) => assert!(lat["misses"]["misses"].as_u64().unwrap() > 0, "{lat}"),
    }
    // Lockstep waits for every answer: nothing ever diverges there.
    assert!(json(&ls.join("summary.json"))["first_divergence"].is_null());
}

#[test]
fn a_stopped_controller_is_the_first_divergence_and_the_rows_before_it_are_identical() {
    let cfg = config("rt-stop", 0);
    let ls = out_dir("rt-stop-ls");
    let ls_inst = instance("rt-stop-ls");
    check(
        &uam(&run_args(&ls, &ls_inst, &cfg, "lockstep", "3")),
        "uam run --mode lockstep",
    );
    // A realtime run is at the machine's mercy before the stop too: a run whose first
    // divergence came before the stop, from another process, says nothing of the stop and is
    // flown again (at most three times); every run's rows before its first divergence must
    // equal lockstep's all the same.
    let mut seen = Vec::new();
    for attempt in 1..=3 {
        let (tick, d) = stopped_follower_run(&cfg, attempt, &ls);
        let t_s = d["t_s"].as_f64().unwrap();
        assert!((t_s - tick as f64 * 0.01).abs() < 1e-9, "{d}");
        if d["class"] == "machine_stall" || (d["role"] == "follower" && tick >= 50) {
            if d["class"] != "machine_stall" {
                assert_eq!(d["reason"], "missed", "{d}");
            }
            return;
        }
        seen.push(format!("tick {tick}: {d}"));
    }
    panic!("every run diverged before the follower was stopped: {seen:?}");
}

/// A 3 s realtime run with the follower stopped for 150 ms a second in: the tick where its
/// rows part from lockstep's `ls`, and its summary's first divergence.
fn stopped_follower_run(cfg: &Path, attempt: u32, ls: &Path) -> (u64, serde_json::Value) {
    let out = out_dir(&format!("rt-stop-rt{attempt}"));
    let inst = instance(&format!("rt-stop-rt{attempt}"));
    let alone = support::realtime_alone();
    let child = spawn(&run_args(&out, &inst, cfg, "realtime", "3"));
    let pid = pid_of(&out, "uam-follower");
    std::thread::sleep(Duration::from_millis(1000));
    // SAFETY: kill(2) on a pid our own run started; 150 ms is 15 periods at 100 Hz, well
    // under the stale-peer timeout.
    unsafe { libc::kill(pid, libc::SIGSTOP) };
    std::thread::sleep(Duration::from_millis(150));
    unsafe { libc::kill(pid, libc::SIGCONT) };
    let o = child.wait_with_output().unwrap();
    drop(alone);
    check(&o, "uam run --mode realtime with a stopped follower");
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(
        stdout.contains("first divergence from lockstep at tick"),
        "{stdout}"
    );
    let tick = first_divergence_is_where_the_rows_part(&out, ls, 0)
        .expect("a follower stopped for 15 periods must miss a deadline");
    (
        tick,
        json(&out.join("summary.json"))["first_divergence"].clone(),
    )
}

#[test]
fn actuation_delay_is_the_same_in_sim_lockstep_and_realtime() {
    let cfg0 = config("delay0", 0);
    let cfg1 = config("delay1", 1);
    let s0 = sim("delay0-sim", &cfg0);
    let s1 = sim("delay1-sim", &cfg1);
    let ls1 = run("delay1-ls", &cfg1, "lockstep");
    let rt1 = run("delay1-rt", &cfg1, "realtime");
    assert!(
        rows(&s1) == rows(&ls1),
        "with actuation_delay_periods = 1, lockstep differs from uam sim"
    );
    first_divergence_is_where_the_rows_part(&rt1, &ls1, 1);

    // The delay acts: the step's first command reaches the rotors one period later. Rotor
    // speeds are the columns named `l_rotor1..4`.
    let header = std::fs::read_to_string(s0.join("trajectory.csv")).unwrap();
    let cols: Vec<&str> = header.lines().next().unwrap().split(',').collect();
    let rotor = cols.iter().position(|c| *c == "l_rotor1").unwrap();
    let cell = |rows: &[String], k: usize| -> Vec<String> {
        rows[k]
            .split(',')
            .skip(rotor)
            .take(4)
            .map(str::to_string)
            .collect()
    };
    let (r0, r1) = (rows(&s0), rows(&s1));
    assert_ne!(
        cell(&r0, 0),
        cell(&r1, 0),
        "the delay changed nothing at tick 0"
    );
    assert_eq!(
        cell(&r0, 0),
        cell(&r1, 1),
        "tick 0's command should act at tick 1 with one period of delay"
    );
}
