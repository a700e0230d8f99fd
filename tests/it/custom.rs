//! Your own path and your own controller: `--trajectory FILE`, `--follower-cmd` (the Python
//! follower on the iceoryx2 bindings), `--follower-bin` (the example Rust crate). Each test has
//! its own iceoryx2 instance and output folder.

use crate::support;

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use support::{check, instance, json, out_dir, uam, uam_exe};

/// The iceoryx2 version of the workspace (Cargo.toml); the Python bindings must match it.
const ICEORYX2: &str = "0.10.0";

fn run(name: &str, extra: &[&str]) -> (support::Scratch, Output) {
    let out = out_dir(name);
    let inst = instance(name);
    let mut args = vec!["run", "--instance", &inst, "--out", out.to_str().unwrap()];
    args.extend_from_slice(extra);
    let o = uam(&args);
    (out, o)
}

/// Held: completed, not diverged, the mixer limited in under 1 % of periods, the pair at its
/// beam's length (formation error a few centimetres).
fn assert_held(out: &Path) -> serde_json::Value {
    let s = json(&out.join("summary.json"));
    assert_eq!(s["diverged"], false, "{s}");
    let sat = s["saturation_fraction"].as_f64().unwrap();
    assert!(
        sat < 0.01,
        "mixer limited in {:.2} % of periods",
        sat * 100.0
    );
    let f = s["formation_rms_m"].as_f64().unwrap();
    assert!(f < 0.05, "formation rms {f} m");
    s
}

#[test]
fn sim_flies_the_figure_eight_and_holds_the_pair() {
    let out = out_dir("fig8");
    let o = uam(&[
        "sim",
        "--trajectory",
        "examples/trajectories/figure8.csv",
        "--out",
        out.to_str().unwrap(),
    ]);
    check(&o, "uam sim --trajectory");
    let s = assert_held(&out);
    assert_eq!(s["scenario"], "trajectory");
    // The file's 28 s plus the 3 s hold.
    assert_eq!(s["periods"], 31000);
    // The leader really flew it: its x reaches the eight's far lobes (0.8 m each side).
    let text = std::fs::read_to_string(out.join("trajectory.csv")).unwrap();
    let mut lines = text.lines();
    let head: Vec<&str> = lines.next().unwrap().split(',').collect();
    let col = head.iter().position(|h| *h == "l_x").expect("l_x column");
    let xs: Vec<f64> = lines
        .map(|l| l.split(',').nth(col).unwrap().parse().unwrap())
        .collect();
    let (lo, hi) = xs
        .iter()
        .fold((f64::MAX, f64::MIN), |(a, b), x| (a.min(*x), b.max(*x)));
    assert!(hi > 0.7 && lo < -0.7, "leader x spans [{lo}, {hi}]");
    for f in [
        "path3d.png",
        "tracking_leader.png",
        "tracking_follower.png",
        "wrench.png",
    ] {
        assert!(out.join(f).is_file(), "figure {f} not drawn");
    }
}

#[test]
fn every_shipped_trajectory_holds_the_pair() {
    for f in ["slalom.csv", "climb_turn.toml"] {
        let out = out_dir(&format!("ship-{f}"));
        let path = format!("examples/trajectories/{f}");
        let o = uam(&[
            "sim",
            "--trajectory",
            &path,
            "--no-plot",
            "--out",
            out.to_str().unwrap(),
        ]);
        check(&o, &path);
        assert_held(&out);
    }
}

#[test]
fn malformed_trajectories_are_one_line_errors_naming_the_row() {
    let dir = out_dir("bad");
    std::fs::create_dir_all(&dir).unwrap();
    for (name, text, want) in [
        (
            "unsorted",
            "t,x,y,z,yaw\n0,0,0,0,0\n5,1,0,0,0\n4,2,0,0,0\n",
            "row 4",
        ),
        ("nan", "t,x,y,z,yaw\n0,0,0,0,0\n5,1,NaN,0,0\n", "row 3"),
        (
            "jump",
            "t,x,y,z,yaw\n0,0,0,0,0\n5,0.2,0,0,0\n5.3,4,0,0,0\n",
            "row 4",
        ),
    ] {
        let f = dir.join(format!("{name}.csv"));
        std::fs::write(&f, text).unwrap();
        for cmd in ["sim", "run"] {
            let inst = instance(&format!("bad{name}"));
            let out = dir.join(format!("out-{name}-{cmd}"));
            let mut args = vec![
                cmd,
                "--trajectory",
                f.to_str().unwrap(),
                "--out",
                out.to_str().unwrap(),
            ];
            if cmd == "run" {
                args.extend(["--instance", &inst]);
            }
            let o = uam(&args);
            assert!(!o.status.success(), "{name}: {cmd} accepted it");
            let err = String::from_utf8_lossy(&o.stderr);
            let lines: Vec<&str> = err.lines().filter(|l| !l.trim().is_empty()).collect();
            assert_eq!(lines.len(), 1, "{name} ({cmd}): not one line:\n{err}");
            assert!(lines[0].contains(want), "{name} ({cmd}): {err}");
            assert!(!err.contains("panicked"), "{err}");
        }
    }
}

#[test]
fn run_flies_a_trajectory_through_the_three_processes_bit_identically() {
    let sim = out_dir("traj-sim");
    let f = "examples/trajectories/slalom.csv";
    check(
        &uam(&[
            "sim",
            "--trajectory",
            f,
            "--no-plot",
            "--out",
            sim.to_str().unwrap(),
        ]),
        "uam sim",
    );
    let (out, o) = run("traj", &["--trajectory", f, "--no-plot"]);
    check(&o, "uam run --trajectory");
    let a = std::fs::read(sim.join("trajectory.csv")).unwrap();
    let b = std::fs::read(out.join("trajectory.csv")).unwrap();
    assert!(
        a == b,
        "uam run --trajectory differs from uam sim --trajectory"
    );
}

/// The pinned Python bindings: present, or installed with pip; `None` (after a loud message)
/// when neither works.
fn python_with_bindings() -> Option<&'static str> {
    let version = || {
        Command::new("python3")
            .args([
                "-c",
                "import importlib.metadata as m, iceoryx2; print(m.version('iceoryx2'))",
            ])
            .output()
            .ok()
            .filter(|o| o.status.success())
            .map(|o| String::from_utf8_lossy(&o.stdout).trim().to_string())
    };
    if version().as_deref() == Some(ICEORYX2) {
        return Some("python3");
    }
    let pin = format!("iceoryx2=={ICEORYX2}");
    let installed = Command::new("python3")
        .args(["-m", "pip", "install", "--quiet", &pin])
        .status()
        .is_ok_and(|s| s.success());
    if installed && version().as_deref() == Some(ICEORYX2) {
        return Some("python3");
    }
    eprintln!(
        "\n\n*** SKIPPED: the Python follower test needs python3 (3.11+) with the iceoryx2 \
         bindings {ICEORYX2} (`python3 -m pip install {pin}` failed or found {:?}); .ci/run \
         installs them ***\n\n",
        version()
    );
    None
}

fn follower_compute_count(out: &Path) -> u64 {
    let l = json(&out.join("latency.json"));
    let text = l.to_string();
    // The report lists each process's compute; find the follower's.
    let procs = l["processes"]
        .as_array()
        .unwrap_or_else(|| panic!("latency.json: {text}"));
    let f = procs
        .iter()
        .find(|p| p["process"] == "follower")
        .unwrap_or_else(|| panic!("no follower in latency.json: {text}"));
    f["compute"]["count"].as_u64().unwrap()
}

#[test]
fn python_follower_flies_study1_in_lockstep_and_four_seconds_in_realtime() {
    let _rt = support::realtime_alone();
    let Some(py) = python_with_bindings() else {
        return;
    };
    let cmd = format!("{py} examples/python/follower.py");
    let (out, o) = run("py-lock", &["--follower-cmd", &cmd, "--no-plot"]);
    check(&o, "uam run --follower-cmd (lockstep)");
    let s = assert_held(&out);
    assert_eq!(s["periods"], 15000);
    let p = json(&out.join("processes.json"));
    let follower = &p["processes"][2];
    assert!(
        follower["command"]
            .as_str()
            .unwrap()
            .contains("follower.py"),
        "{p}"
    );
    assert_eq!(
        follower["counters"]["sent"], 15000,
        "one answer per state: {p}"
    );
    assert_eq!(follower["counters"]["holds"], 0);
    assert_eq!(follower_compute_count(&out), 15000);
    // The replacement, too, opened only the follower's services (iceoryx2's own listing).
    let list = json(&out.join("services.json"));
    for svc in list.as_array().unwrap() {
        let name = svc["name"].as_str().unwrap();
        let nodes: Vec<&str> = svc["nodes"]
            .as_array()
            .unwrap()
            .iter()
            .map(|n| n.as_str().unwrap())
            .collect();
        if name.contains("/leader/") {
            assert!(
                !nodes.contains(&"uam-follower"),
                "the Python follower is on {name}: {list}"
            );
        } else if name.contains("/follower/") {
            assert!(nodes.contains(&"uam-follower"), "{name}: {list}");
        } else {
            // The plant's own services (its stats): the plant alone.
            assert_eq!(nodes, ["uam-plant"], "{name}: {list}");
        }
    }

    let (out, o) = run(
        "py-rt",
        &[
            "--follower-cmd",
            &cmd,
            "--mode",
            "realtime",
            "--duration",
            "4",
            "--no-plot",
        ],
    );
    check(&o, "uam run --follower-cmd (realtime)");
    let s = json(&out.join("summary.json"));
    assert_eq!(s["diverged"], false, "{s}");
    // Its compute is in the deadline report, one sample per period it answered: most of the
    // 4000. Not all: beside the suite's other tests on two cores a Python loop misses some
    // (3594 seen); how many is the benchmark's figure, not this test's.
    let n = follower_compute_count(&out);
    assert!(n > 2000, "follower compute samples {n}");
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(stdout.contains("follower compute"), "{stdout}");
}

/// `my-follower` next to `uam` (the same profile; `uam_exe` builds it).
fn my_follower() -> PathBuf {
    Path::new(uam_exe()).with_file_name("my-follower")
}

#[test]
fn the_example_rust_follower_runs_and_lockstep_stays_byte_identical() {
    let bin = my_follower();
    let bin = bin.to_str().unwrap();
    let (a, o) = run("myf-a", &["--follower-bin", bin, "--no-plot"]);
    check(&o, "uam run --follower-bin (1)");
    assert_held(&a);
    let (b, o) = run("myf-b", &["--follower-bin", bin, "--no-plot"]);
    check(&o, "uam run --follower-bin (2)");
    let ta = std::fs::read(a.join("trajectory.csv")).unwrap();
    let tb = std::fs::read(b.join("trajectory.csv")).unwrap();
    assert!(ta == tb, "two lockstep runs of my-follower differ");
    let p = json(&a.join("processes.json"));
    assert!(
        p["processes"][2]["command"]
            .as_str()
            .unwrap()
            .ends_with("my-follower"),
        "{p}"
    );
}

#[test]
fn study_runs_its_comparisons_on_a_trajectory() {
    let out = out_dir("study");
    let o = uam(&[
        "study",
        "all",
        "--trajectory",
        "examples/trajectories/climb_turn.toml",
        "--out",
        out.to_str().unwrap(),
    ]);
    check(&o, "uam study all --trajectory");
    let index = std::fs::read_to_string(out.join("index.md")).unwrap();
    for v in [
        "trajectory_rigid",
        "trajectory_spring",
        "trajectory_baseline",
        "trajectory_beta2",
    ] {
        let s = json(&out.join(v).join("summary.json"));
        assert_eq!(s["scenario"], "trajectory");
        assert_eq!(s["diverged"], false, "{v}: {s}");
        assert!(index.contains(v), "{index}");
    }
    assert!(out.join("compare_trajectory_beta").is_dir());
    let bad = uam(&[
        "study",
        "all",
        "--trajectory",
        "/nonexistent.csv",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(!bad.status.success());
    assert_eq!(
        String::from_utf8_lossy(&bad.stderr).trim().lines().count(),
        1
    );
}

#[test]
fn a_leader_binary_in_the_leader_slot_flies_and_in_the_follower_slot_refuses() {
    let dir = Path::new(uam_exe()).parent().unwrap();
    let leader = dir.join("uam-leader");
    let (a, o) = run(
        "lbin",
        &["--leader-bin", leader.to_str().unwrap(), "--no-plot"],
    );
    check(&o, "uam run --leader-bin uam-leader");
    let (b, o) = run("lbin-ref", &["--no-plot"]);
    check(&o, "uam run");
    let ta = std::fs::read(a.join("trajectory.csv")).unwrap();
    let tb = std::fs::read(b.join("trajectory.csv")).unwrap();
    assert!(ta == tb, "the leader slot's replacement changed the run");
    // A leader binary started in the follower's slot is told its role and refuses, in one line.
    let (_, o) = run(
        "lbin-wrong",
        &["--follower-bin", leader.to_str().unwrap(), "--no-plot"],
    );
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("--role follower: this process is the leader"),
        "{err}"
    );
    assert_eq!(err.trim().lines().count(), 1, "{err}");
}
