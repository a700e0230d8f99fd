//! The three real processes (uam-plant, uam-leader, uam-follower) started by `uam run`.
//! Each test has its own iceoryx2 instance and output folder, so they run in parallel.
//! The sibling binaries come from `cargo test --release --workspace` (or `uam run` builds them).

mod backends;
mod faults;

use crate::support;

use std::path::Path;
use std::process::Output;

use support::{check, instance, json, out_dir, uam};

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

#[test]
fn lockstep_with_lagging_rotors_is_bit_identical_to_sim() {
    let sim = out_dir("rotors-sim");
    let lag = [
        "--actuators",
        "realistic",
        "--sensors",
        "realistic",
        "--seed",
        "3",
        "--duration",
        "2",
    ];
    let mut args = vec!["sim", "--no-plot", "--out", sim.to_str().unwrap()];
    args.extend_from_slice(&lag);
    check(&uam(&args), "uam sim");
    let (out, o) = run("rotors", &lag);
    check(&o, "uam run");
    let a = std::fs::read(sim.join("trajectory.csv")).unwrap();
    let b = std::fs::read(out.join("trajectory.csv")).unwrap();
    assert!(
        a == b,
        "trajectory.csv with rotor lag of `uam run` differs from `uam sim`"
    );
    let header =
        String::from_utf8_lossy(&a[..a.iter().position(|&c| c == b'\n').unwrap()]).to_string();
    assert!(
        header.contains(",l_w1,") && header.contains(",f_w4,"),
        "{header}"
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
