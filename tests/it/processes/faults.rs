//! Faults: a process killed or stalled mid-run, rogue publishers, a stop signal.

use std::process::Command;

use crate::support::{self, check, instance, json, out_dir, pid_of, uam, uam_exe};

fn start(name: &str, extra: &[&str]) -> (support::Scratch, String, std::process::Child) {
    let out = out_dir(name);
    let inst = instance(name);
    let mut args = vec!["run", "--instance", &inst, "--out", out.to_str().unwrap()];
    args.extend_from_slice(extra);
    let child = Command::new(uam_exe())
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
    // Each tick waits up to --answer-timeout-ms (1 s) for the stopped leader, goes on without
    // its command, and the run ends once it has been silent for --peer-timeout-ms (2 s).
    let s = json(&out.join("summary.json"));
    assert!(
        s["leader"]["commands_missing"].as_u64().unwrap() >= 1,
        "{s}"
    );
    assert_eq!(s["first_divergence"]["reason"], "missed", "{s}");
    assert!(
        shm_left(&inst).is_empty(),
        "iceoryx2 resources left: {:?}",
        shm_left(&inst)
    );
}

#[test]
fn rogue_publishers_are_rejected_and_counted() {
    let _rt = support::realtime_alone();
    use uam_msg::{CommandV1, Role, StateV2};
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
        let state = Tx::<StateV2>::new(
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
            let mut s = StateV2 {
                role: 1,
                n_joints: n,
                seq: 1 << 40,
                ..StateV2::ZERO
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
