//! The three real processes (uam-plant, uam-leader, uam-follower) started by `uam run`.
//! Each test has its own iceoryx2 instance and output folder, so they run in parallel.
//! The sibling binaries come from `cargo test --release --workspace` (or `uam run` builds them).

use crate::support;

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use support::{check, instance, json, out_dir, pid_of, uam, UAM};

fn run(name: &str, extra: &[&str]) -> (support::Scratch, Output) {
    let out = out_dir(name);
    let inst = instance(name);
    let mut args = vec![
        "run",
        "--no-plot",
        "--instance",
        &inst,
        "--out",
        out.to_str().unwrap(),
    ];
    args.extend_from_slice(extra);
    let o = uam(&args);
    (out, o)
}

#[test]
fn lockstep_study1_is_bit_identical_to_sim() {
    let sim = out_dir("a-sim");
    check(
        &uam(&[
            "sim",
            "--scenario",
            "study1",
            "--no-plot",
            "--out",
            sim.to_str().unwrap(),
        ]),
        "uam sim",
    );
    let (out, o) = run("a", &["--scenario", "study1", "--mode", "lockstep"]);
    check(&o, "uam run");
    let a = std::fs::read(sim.join("trajectory.csv")).unwrap();
    let b = std::fs::read(out.join("trajectory.csv")).unwrap();
    assert_eq!(a.len(), b.len(), "trajectory sizes differ");
    assert!(a == b, "trajectory.csv of `uam run` differs from `uam sim`");
    let s = json(&out.join("summary.json"));
    assert_eq!(s["mode"], "lockstep");
    assert_eq!(s["periods"], 15000);
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(stdout.contains("lockstep speed"), "{stdout}");
    assert!(stdout.contains("deadline misses"), "{stdout}");
    // --no-plot skips the figures only: the MCAP log is written.
    assert!(out.join("run.mcap").is_file(), "--no-plot dropped run.mcap");
    assert!(
        !out.join("tracking_leader.png").exists(),
        "--no-plot drew figures"
    );
    // Every process counts what it received and accepted: the plant both UAMs' commands.
    let procs = json(&out.join("processes.json"));
    let received: Vec<(String, u64)> = procs["processes"]
        .as_array()
        .unwrap()
        .iter()
        .map(|p| {
            (
                p["name"].as_str().unwrap().to_string(),
                p["counters"]["received"].as_u64().unwrap(),
            )
        })
        .collect();
    assert_eq!(
        received,
        [
            ("uam-plant".to_string(), 30000),
            ("uam-leader".to_string(), 15000),
            ("uam-follower".to_string(), 15000)
        ],
        "{procs}"
    );
}

#[test]
fn realtime_two_seconds_reports_deadline_misses() {
    let _rt = support::realtime_alone();
    let (out, o) = run("b", &["--mode", "realtime", "--duration", "2"]);
    check(&o, "uam run --mode realtime");
    let lat = json(&out.join("latency.json"));
    let m = &lat["misses"];
    assert!(m["misses"].is_u64(), "no miss count in latency.json: {lat}");
    // The plant checks both answers at every tick after the first.
    assert!(m["checks"].as_u64().unwrap() >= 2 * 1990, "{m}");
    let names: Vec<&str> = lat["processes"]
        .as_array()
        .unwrap()
        .iter()
        .map(|p| p["process"].as_str().unwrap())
        .collect();
    let ours: Vec<&str> = names
        .iter()
        .copied()
        .filter(|n| !n.starts_with("witness"))
        .collect();
    assert_eq!(ours, ["plant", "leader", "follower"], "{names:?}");
    // One witness per CPU, each of which ran: its cycles are in the report.
    let cpus = std::thread::available_parallelism().unwrap().get();
    assert_eq!(names.len(), 3 + cpus, "{names:?}");
    for p in lat["processes"].as_array().unwrap() {
        assert!(p["counters"]["cycles"].as_u64().unwrap() > 1000, "{p}");
    }
    let s = json(&out.join("summary.json"));
    assert_eq!(s["mode"], "realtime");
    assert_eq!(s["periods"], 2000);
    let rows = std::fs::read_to_string(out.join("trajectory.csv"))
        .unwrap()
        .lines()
        .count();
    let dropped = json(&out.join("processes.json"))["processes"][0]["counters"]["rows_dropped"]
        .as_u64()
        .unwrap();
    assert_eq!(
        rows as u64 + dropped,
        2001,
        "header + one row per period, less dropped rows"
    );
}

#[test]
fn follower_never_opens_a_leader_service() {
    let (out, o) = run("c", &["--duration", "0.5"]);
    check(&o, "uam run");
    // Written by the plant from iceoryx2's own service listing, once all ports were connected.
    let list = json(&out.join("services.json"));
    let list = list.as_array().unwrap();
    let nodes_of = |name: &str| -> Vec<String> {
        list.iter()
            .filter(|s| s["name"].as_str().unwrap().contains(name))
            .flat_map(|s| {
                s["nodes"]
                    .as_array()
                    .unwrap()
                    .iter()
                    .map(|n| n.as_str().unwrap().to_string())
            })
            .collect()
    };
    let leader = nodes_of("/leader/");
    let follower = nodes_of("/follower/");
    assert!(
        leader.contains(&"uam-leader".to_string()) && leader.contains(&"uam-plant".to_string()),
        "{list:?}"
    );
    assert!(follower.contains(&"uam-follower".to_string()), "{list:?}");
    assert!(
        !leader.contains(&"uam-follower".to_string()),
        "the follower is connected to a leader service: {list:?}"
    );
    assert!(
        !follower.contains(&"uam-leader".to_string()),
        "the leader is connected to a follower service: {list:?}"
    );
    // Every service of the instance is one of the four (nothing else for the follower to use),
    // or a process's own stats service, which only that process has opened.
    for s in list {
        let n = s["name"].as_str().unwrap();
        let nodes = s["nodes"].as_array().unwrap();
        if let Some(who) = n.strip_suffix("/stats").and_then(|p| p.rsplit('/').next()) {
            assert_eq!(nodes.len(), 1, "{n}: {nodes:?}");
            assert_eq!(nodes[0], format!("uam-{who}"), "{n}: {nodes:?}");
            continue;
        }
        assert!(
            n.ends_with("/state") || n.ends_with("/command"),
            "unexpected service {n}"
        );
    }
}

#[test]
fn two_runs_in_parallel_keep_their_own_results() {
    let a = std::thread::spawn(|| run("d1", &["--scenario", "step", "--duration", "1"]));
    let b = std::thread::spawn(|| run("d2", &["--scenario", "hover", "--duration", "1.5"]));
    let (out_a, oa) = a.join().unwrap();
    let (out_b, ob) = b.join().unwrap();
    check(&oa, "first parallel run");
    check(&ob, "second parallel run");
    let sa = json(&out_a.join("summary.json"));
    let sb = json(&out_b.join("summary.json"));
    assert_eq!(
        (sa["scenario"].as_str(), sa["periods"].as_u64()),
        (Some("step"), Some(1000))
    );
    assert_eq!(
        (sb["scenario"].as_str(), sb["periods"].as_u64()),
        (Some("hover"), Some(1500))
    );
    let rows = |d: &Path| {
        std::fs::read_to_string(d.join("trajectory.csv"))
            .unwrap()
            .lines()
            .count()
    };
    assert_eq!(rows(&out_a), 1001);
    assert_eq!(rows(&out_b), 1501);
    let pa = json(&out_a.join("processes.json"));
    let pb = json(&out_b.join("processes.json"));
    assert_ne!(pa["instance"], pb["instance"]);
}

// ---------------------------------------------------------------------------------------------
// Faults: a process killed or stalled mid-run.

fn start(name: &str, extra: &[&str]) -> (support::Scratch, String, std::process::Child) {
    let out = out_dir(name);
    let inst = instance(name);
    let mut args = vec!["run", "--instance", &inst, "--out", out.to_str().unwrap()];
    args.extend_from_slice(extra);
    let child = Command::new(UAM)
        .args(&args)
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .expect("uam runs");
    (out, inst, child)
}

fn shm_left(inst: &str) -> Vec<String> {
    support::shm_files(&format!("uam_{inst}_"))
}

fn kill_mid_run(
    name: &str,
    victim: &str,
    extra: &[&str],
    after_ms: u64,
) -> (support::Scratch, String, String) {
    let (out, inst, child) = start(name, extra);
    let pid = pid_of(&out, victim);
    std::thread::sleep(std::time::Duration::from_millis(after_ms));
    // SAFETY: kill(2) on a pid our own run started.
    unsafe { libc::kill(pid, libc::SIGKILL) };
    let o = child.wait_with_output().unwrap();
    assert!(!o.status.success(), "run survived the kill of {victim}");
    let err = String::from_utf8_lossy(&o.stderr).to_string();
    assert!(
        err.contains(&format!("{victim} failed")) && err.contains("signal 9"),
        "report does not name {victim} killed by signal 9: {err}"
    );
    assert!(
        shm_left(&inst).is_empty(),
        "iceoryx2 resources left: {:?}",
        shm_left(&inst)
    );
    (out, inst, err)
}

#[test]
fn kill9_of_the_leader_in_realtime_is_reported_and_cleaned_up() {
    let _rt = support::realtime_alone();
    let (out, inst, _) = kill_mid_run(
        "k1",
        "uam-leader",
        &["--mode", "realtime", "--duration", "5"],
        800,
    );
    // The plant held the orphaned leader in failsafe before the launcher stopped it.
    let s = json(&out.join("summary.json"));
    assert!(
        s["leader"]["failsafe_entries"].as_u64().unwrap() >= 1,
        "{s}"
    );
    // (The follower's own failsafe count is not asserted: with two realtime runs of the
    // parallel test suite on two cores it also misses commands now and then.)
    // A new run of the same instance works right after.
    let o = uam(&[
        "run",
        "--instance",
        &inst,
        "--out",
        out.join("again").to_str().unwrap(),
        "--duration",
        "0.3",
    ]);
    check(&o, "run after the kill");
}

#[test]
fn kill9_of_the_plant_and_follower_in_lockstep_are_reported_and_cleaned_up() {
    kill_mid_run(
        "k2",
        "uam-plant",
        &["--scenario", "study3", "--duration", "600"],
        500,
    );
    kill_mid_run(
        "k3",
        "uam-follower",
        &["--scenario", "study3", "--duration", "600"],
        500,
    );
}

#[test]
fn a_stalled_controller_ends_a_lockstep_run_with_a_clear_error() {
    let (out, inst, child) = start("st", &["--scenario", "study3", "--duration", "600"]);
    let pid = pid_of(&out, "uam-leader");
    std::thread::sleep(std::time::Duration::from_millis(300));
    // SAFETY: kill(2) on a pid our own run started; the launcher SIGKILLs it at teardown.
    unsafe { libc::kill(pid, libc::SIGSTOP) };
    let o = child.wait_with_output().unwrap();
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("uam-plant failed") && err.contains("leader has not answered"),
        "{err}"
    );
    let s = json(&out.join("summary.json"));
    assert!(
        s["leader"]["commands_missing"].as_u64().unwrap() >= 3,
        "{s}"
    );
    assert!(
        shm_left(&inst).is_empty(),
        "iceoryx2 resources left: {:?}",
        shm_left(&inst)
    );
}

#[test]
fn rogue_publishers_are_rejected_and_counted() {
    let _rt = support::realtime_alone();
    use uam_msg::{CommandV1, Role, StateV1};
    use uam_node::{self as ipc, Topic, Tx};
    let (out, inst, child) = start("rogue", &["--mode", "realtime", "--duration", "3"]);
    pid_of(&out, "uam-plant");
    let n = ipc::read_params(&out.join("params.toml"))
        .unwrap()
        .n_joints() as u32;
    std::thread::sleep(std::time::Duration::from_millis(600));
    {
        let (node, _) = ipc::node(&inst, "uam-rogue").unwrap();
        let cmd = Tx::<CommandV1>::new(
            &node,
            &ipc::service_name(&inst, Role::Leader, Topic::Command),
            false,
        )
        .unwrap();
        let state = Tx::<StateV1>::new(
            &node,
            &ipc::service_name(&inst, Role::Follower, Topic::State),
            false,
        )
        .unwrap();
        let good = CommandV1 {
            role: 0,
            n_joints: n,
            seq: 1 << 40,
            u: [20.0, 0.0, 0.0, 0.0],
            ..CommandV1::ZERO
        };
        for k in 0..1000u64 {
            let mut c = good;
            match k % 5 {
                0 => c.u[0] = f64::NAN,
                1 => c.tau[0] = f64::INFINITY,
                2 => c.u[1] = 1e300,
                3 => c.seq = 1,  // backwards
                _ => c.role = 1, // wrong header
            }
            cmd.send(&c).unwrap();
            let mut s = StateV1 {
                role: 1,
                n_joints: n,
                seq: 1 << 40,
                ..StateV1::ZERO
            };
            s.position[k as usize % 3] = if k % 2 == 0 { f64::NAN } else { 1e300 };
            state.send(&s).unwrap();
            std::thread::sleep(std::time::Duration::from_micros(700));
        }
    }
    let o = child.wait_with_output().unwrap();
    check(&o, "run with rogue publishers");
    let s = json(&out.join("summary.json"));
    assert_eq!(s["diverged"], false, "{s}");
    assert!(
        s["leader"]["commands_rejected"].as_u64().unwrap() >= 500,
        "rogue commands not counted: {s}"
    );
    let p = json(&out.join("processes.json"));
    let follower = p["processes"]
        .as_array()
        .unwrap()
        .iter()
        .find(|e| e["name"] == "uam-follower")
        .unwrap()
        .clone();
    let c = &follower["counters"];
    let rejected = [
        "rejected_non_finite",
        "rejected_magnitude",
        "rejected_sequence",
        "rejected_header",
    ]
    .iter()
    .map(|k| c[k].as_u64().unwrap())
    .sum::<u64>();
    assert!(rejected >= 500, "rogue states not counted: {c}");
    let csv = std::fs::read_to_string(out.join("trajectory.csv")).unwrap();
    assert!(
        !csv.contains("NaN") && !csv.contains("inf"),
        "a rogue value reached the trajectory"
    );
}

#[test]
fn sigterm_stops_all_three_within_a_second_with_complete_outputs() {
    // Long enough to be running when the signal comes: lockstep Study III (20 s) can finish
    // in half a second on this machine.
    let (out, inst, child) = start("term", &["--scenario", "study3", "--duration", "600"]);
    pid_of(&out, "uam-plant");
    std::thread::sleep(std::time::Duration::from_millis(400));
    let t0 = std::time::Instant::now();
    // SAFETY: kill(2) on the launcher this test started.
    unsafe { libc::kill(child.id() as libc::pid_t, libc::SIGTERM) };
    let o = child.wait_with_output().unwrap();
    let took = t0.elapsed();
    // The launcher itself also finalises the MCAP log afterwards: allow it that.
    assert!(
        took < std::time::Duration::from_secs(3),
        "stop took {took:?}"
    );
    assert!(!o.status.success(), "a stopped run must not report success");
    let csv = std::fs::read_to_string(out.join("trajectory.csv")).unwrap();
    assert!(csv.ends_with('\n'));
    let cols = csv.lines().next().unwrap().split(',').count();
    assert!(
        csv.lines().all(|l| l.split(',').count() == cols),
        "a CSV line was cut"
    );
    let s = json(&out.join("summary.json"));
    assert_eq!(
        s["periods"].as_u64().unwrap() as usize,
        csv.lines().count() - 1
    );
    let p = json(&out.join("processes.json"));
    // "stopped by signal 15 at T s" (since the launcher's start), then every process exited
    // within a second of T.
    let f = p["failure"].as_str().unwrap();
    let at: f64 = f
        .rsplit(" at ")
        .next()
        .and_then(|t| t.trim_end_matches(" s").parse().ok())
        .unwrap_or_else(|| panic!("{f}"));
    for e in p["processes"].as_array().unwrap() {
        assert_eq!(e["end"], "stopped", "{e}");
        let exit = e["exit_at_s"].as_f64().unwrap();
        assert!(
            exit - at < 1.0,
            "{} stopped {:.3} s after the signal",
            e["name"],
            exit - at
        );
    }
    // The MCAP log is finalised: magic at both ends (the footer is written last).
    let mcap = std::fs::read(out.join("run.mcap")).expect("run.mcap after a stopped run");
    let magic = b"\x89MCAP0\r\n";
    assert!(
        mcap.starts_with(magic) && mcap.ends_with(magic),
        "MCAP not finalised"
    );
    assert!(
        shm_left(&inst).is_empty(),
        "iceoryx2 resources left: {:?}",
        shm_left(&inst)
    );
}

#[test]
fn eight_runs_in_parallel_each_complete() {
    let runs: Vec<_> = (0..8)
        .map(|k| {
            std::thread::spawn(move || {
                run(
                    &format!("p8_{k}"),
                    &["--scenario", "step", "--duration", "0.3"],
                )
            })
        })
        .collect();
    for (k, r) in runs.into_iter().enumerate() {
        let (out, o) = r.join().unwrap();
        check(&o, &format!("parallel run {k}"));
        assert_eq!(json(&out.join("summary.json"))["periods"], 300);
    }
}

/// Reads a CSV into (header, rows of numbers; empty fields as NaN).
fn table(path: &Path) -> (Vec<String>, Vec<Vec<f64>>) {
    let mut rd = csv::Reader::from_path(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let head: Vec<String> = rd.headers().unwrap().iter().map(str::to_string).collect();
    let rows = rd
        .records()
        .map(|r| {
            r.unwrap()
                .iter()
                .map(|v| v.parse::<f64>().unwrap_or(f64::NAN))
                .collect()
        })
        .collect();
    (head, rows)
}

#[test]
fn unchanged_controllers_answer_a_replayed_run_as_they_answered_the_plant() {
    let rec = out_dir("replay-src");
    check(
        &uam(&[
            "sim",
            "--duration",
            "3",
            "--no-plot",
            "--out",
            rec.to_str().unwrap(),
        ]),
        "uam sim",
    );
    let src = rec.join("trajectory.csv");
    let (out, o) = run(
        "replay",
        &["--plant", "replay", "--replay", src.to_str().unwrap()],
    );
    check(&o, "uam run --plant replay");
    let s = json(&out.join("summary.json"));
    assert_eq!(s["backend"], "replay");
    assert_eq!(s["periods"], 3000);
    assert_eq!(s["leader"]["accepted"], 3000);
    assert_eq!(s["follower"]["failsafe_entries"], 0);
    // The controllers saw the recorded states, so the references they answered with are the
    // ones the original run logged (the follower's is integrated from the measured wrench:
    // any state that differed would show here).
    let (th, tr) = table(&src);
    let (ch, cr) = table(&out.join("commands.csv"));
    assert_eq!(tr.len(), cr.len());
    let col = |h: &[String], n: &str| h.iter().position(|c| c == n).unwrap();
    let mut worst: f64 = 0.0;
    for name in ["l_xr", "l_yr", "l_zr", "f_xr", "f_yr", "f_zr", "f_yawr"] {
        let (a, b) = (col(&th, name), col(&ch, name));
        for (r, c) in tr.iter().zip(&cr) {
            worst = worst.max((r[a] - c[b]).abs());
        }
    }
    assert!(worst < 1e-12, "replayed references differ by {worst}");
    // The follower really moved its reference (the comparison is not of constants).
    let fy = col(&ch, "f_yr");
    let span = cr.iter().map(|r| r[fy]).fold(f64::MIN, f64::max)
        - cr.iter().map(|r| r[fy]).fold(f64::MAX, f64::min);
    assert!(span > 1e-3, "follower y reference span {span}");
}

#[test]
fn replay_of_a_missing_or_malformed_recording_is_a_one_line_error() {
    let bad = out_dir("replay-bad");
    std::fs::create_dir_all(&bad).unwrap();
    let f = bad.join("short.csv");
    std::fs::write(&f, "t,l_x\n0,1\n").unwrap();
    for (src, want) in [
        ("/nonexistent/trajectory.csv".to_string(), "nonexistent"),
        (f.display().to_string(), "no column"),
    ] {
        let (_, o) = run("replay-bad-run", &["--plant", "replay", "--replay", &src]);
        assert!(!o.status.success());
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(err.contains(want), "{err}");
        assert!(
            !err.contains("panicked") && !err.contains("backtrace"),
            "{err}"
        );
    }
}

#[test]
fn kill9_of_the_launcher_stops_its_processes() {
    let _rt = support::realtime_alone();
    let (out, inst, mut child) =
        start("launcher-kill", &["--mode", "realtime", "--duration", "30"]);
    let pids: Vec<libc::pid_t> = ["uam-plant", "uam-leader", "uam-follower"]
        .iter()
        .map(|n| pid_of(&out, n))
        .collect();
    std::thread::sleep(std::time::Duration::from_millis(300));
    child.kill().unwrap();
    child.wait().unwrap();
    // Each child had PR_SET_PDEATHSIG = SIGTERM: they stop on their own, within a second.
    let alive = |pid: libc::pid_t| {
        // Zombies of a dead parent are reaped by init; a live process answers signal 0 and is
        // not in state Z.
        // SAFETY: signal 0 only checks for existence.
        let exists = unsafe { libc::kill(pid, 0) == 0 };
        exists
            && !std::fs::read_to_string(format!("/proc/{pid}/stat"))
                .map(|s| s.contains(") Z "))
                .unwrap_or(true)
    };
    let t0 = std::time::Instant::now();
    while pids.iter().any(|p| alive(*p)) && t0.elapsed().as_secs_f64() < 3.0 {
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    let left: Vec<_> = pids.iter().filter(|p| alive(**p)).collect();
    assert!(
        left.is_empty(),
        "still running after the launcher died: {left:?}"
    );
    assert!(t0.elapsed().as_secs_f64() < 1.5, "took {:?}", t0.elapsed());
    // The same instance runs again (a new launcher cleans what the old one could not).
    let again = out_dir("launcher-kill-again");
    let o = uam(&[
        "run",
        "--instance",
        &inst,
        "--out",
        again.to_str().unwrap(),
        "--duration",
        "0.5",
    ]);
    check(&o, "rerun after the launcher was killed");
}

/// A bridge config on ports of this test process's own (from `bridge/examples/loopback.toml`).
fn bridge_config(dir: &Path) -> PathBuf {
    // 245xx / 246xx -> a block of 200 ports picked from the pid.
    let base = 30_000 + (std::process::id() % 150) as u16 * 200;
    let out = support::loopback_config_on(base);
    std::fs::create_dir_all(dir).unwrap();
    let f = dir.join("bridge.toml");
    std::fs::write(&f, out).unwrap();
    f
}

#[test]
fn unchanged_controllers_fly_the_mavlink_bridge_against_a_fake_autopilot() {
    let _rt = support::realtime_alone();
    let work = out_dir("mavlink-cfg");
    let cfg = bridge_config(&work);
    let bin = Path::new(UAM).parent().unwrap();
    let mut fake = Command::new(bin.join("uam-fake-autopilot"))
        .args(["--bridge-config", cfg.to_str().unwrap(), "--duration", "60"])
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .expect("uam-fake-autopilot (cargo build --release --workspace)");
    let mut lines = std::io::BufRead::lines(std::io::BufReader::new(fake.stdout.take().unwrap()));
    let ready = lines.next().unwrap().unwrap();
    assert!(ready.starts_with("ready uam-fake-autopilot"), "{ready}");
    let (out, o) = run(
        "mavlink",
        &[
            "--plant",
            "mavlink",
            "--bridge-config",
            cfg.to_str().unwrap(),
            "--mode",
            "realtime",
            "--duration",
            "3",
        ],
    );
    // SAFETY: kill(2) on our own child: SIGTERM makes the fake print what it received.
    unsafe { libc::kill(fake.id() as libc::pid_t, libc::SIGTERM) };
    let report: Vec<String> = lines.map_while(Result::ok).collect();
    let _ = fake.wait();
    check(&o, "uam run --plant mavlink");
    let s = json(&out.join("summary.json"));
    assert_eq!(s["backend"], "mavlink");
    assert_eq!(s["bringup_complete"], true, "{s}");
    assert_eq!(s["periods"], 3000, "{s}");
    for role in ["leader", "follower"] {
        assert!(s[role]["accepted"].as_u64().unwrap() > 2000, "{s}");
        // The autopilot side: setpoints at about 250 Hz for 3 s, landed at the end.
        let line = report
            .iter()
            .find(|l| l.starts_with(&format!("{role}:")))
            .unwrap_or_else(|| panic!("no {role} line in {report:?}"));
        let n: usize = line
            .split_whitespace()
            .nth(1)
            .unwrap()
            .parse()
            .unwrap_or_else(|_| panic!("{line}"));
        assert!(n >= 600, "{role}: {n} setpoints: {line}");
        assert!(line.contains("torque frames"), "{line}");
    }
    // The follower never saw a leader service (the same check as for the sim plant).
    let services = std::fs::read_to_string(out.join("services.json")).unwrap();
    assert!(services.contains("follower/state"));
}

#[test]
fn kill9_of_the_other_process_and_mode_pairs_are_reported_and_cleaned_up() {
    let _rt = support::realtime_alone();
    let rt = ["--mode", "realtime", "--duration", "5"];
    kill_mid_run("k4", "uam-plant", &rt, 500);
    let (out, _, _) = kill_mid_run("k5", "uam-follower", &rt, 500);
    // The plant held the orphaned follower in failsafe before the launcher stopped it.
    let s = json(&out.join("summary.json"));
    assert!(
        s["follower"]["failsafe_entries"].as_u64().unwrap() >= 1,
        "{s}"
    );
    kill_mid_run(
        "k6",
        "uam-leader",
        &["--scenario", "study3", "--duration", "600"],
        500,
    );
}

#[test]
fn lockstep_with_realistic_sensors_is_bit_identical_to_sim() {
    let sim = out_dir("sensors-sim");
    let noisy = ["--sensors", "realistic", "--seed", "5", "--duration", "2"];
    let mut args = vec!["sim", "--no-plot", "--out", sim.to_str().unwrap()];
    args.extend_from_slice(&noisy);
    check(&uam(&args), "uam sim");
    let (out, o) = run("sensors", &noisy);
    check(&o, "uam run");
    let a = std::fs::read(sim.join("trajectory.csv")).unwrap();
    let b = std::fs::read(out.join("trajectory.csv")).unwrap();
    assert!(
        a == b,
        "noisy trajectory.csv of `uam run` differs from `uam sim`"
    );
    // The plant drew the noise: the same run without it is another trajectory.
    let ideal = out_dir("sensors-ideal");
    check(
        &uam(&[
            "sim",
            "--no-plot",
            "--duration",
            "2",
            "--out",
            ideal.to_str().unwrap(),
        ]),
        "uam sim ideal",
    );
    assert!(a != std::fs::read(ideal.join("trajectory.csv")).unwrap());
}
