//! `uam run --remote`: a controller as if on another computer, joined to the plant only
//! through two uam-gateways over Zenoh (as root: in a network namespace over a veth link that
//! the run creates; the link-down test needs that and is skipped, saying why, without root).
//! Each test has its own instance, namespace and /30.

use crate::support;

use std::path::Path;
use std::process::Command;
use std::time::{Duration, Instant};

use support::{check, instance, json, out_dir, pid_of, rows, uam, uam_exe};

fn is_root() -> bool {
    // SAFETY: geteuid(2) cannot fail.
    let root = unsafe { libc::geteuid() } == 0;
    root && Command::new("ip")
        .arg("-V")
        .output()
        .is_ok_and(|o| o.status.success())
}

/// A /30 of 10.77.0.0/16 for test `k` of this test process.
fn net(k: u32) -> String {
    format!("10.77.{}.{}", std::process::id() % 250, 4 * k)
}

fn shm_left(inst: &str) -> Vec<String> {
    support::shm_files(&format!("uam_{inst}"))
}

fn netns_left(inst: &str) -> bool {
    Path::new("/run/netns").join(format!("uam-{inst}")).exists()
}

fn start(name: &str, k: u32, extra: &[&str]) -> (support::Scratch, String, std::process::Child) {
    let out = out_dir(name);
    let inst = instance(name);
    let n = net(k);
    let mut args = vec![
        "run",
        "--no-plot",
        "--instance",
        &inst,
        "--out",
        out.to_str().unwrap(),
        "--remote-net",
        &n,
    ];
    args.extend_from_slice(extra);
    let child = Command::new(uam_exe())
        .args(&args)
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .expect("uam runs");
    (out, inst, child)
}

/// Column `name` of trajectory.csv, one value per row.
/// Every stretch of failsafe periods: its first period and its length.
fn stretches(fs: &[f64]) -> Vec<(usize, usize)> {
    let mut out = Vec::new();
    let mut start = None;
    for (k, f) in fs.iter().chain([&0.0]).enumerate() {
        match (*f != 0.0, start) {
            (true, None) => start = Some(k),
            (false, Some(s)) => {
                out.push((s, k - s));
                start = None;
            }
            _ => {}
        }
    }
    out
}

/// The longest stretch of failsafe periods: its first period and its length.
fn longest_failsafe(fs: &[f64]) -> (usize, usize) {
    let (mut best, mut start) = ((0, 0), None);
    for (k, f) in fs.iter().chain([&0.0]).enumerate() {
        match (*f != 0.0, start) {
            (true, None) => start = Some(k),
            (false, Some(s)) => {
                if k - s > best.1 {
                    best = (s, k - s);
                }
                start = None;
            }
            _ => {}
        }
    }
    best
}

fn column(out: &Path, name: &str) -> Vec<f64> {
    let text = std::fs::read_to_string(out.join("trajectory.csv")).unwrap();
    let mut lines = text.lines();
    let head: Vec<&str> = lines.next().unwrap().split(',').collect();
    let i = head.iter().position(|h| *h == name).unwrap();
    lines
        .map(|l| l.split(',').nth(i).unwrap().parse().unwrap())
        .collect()
}

#[test]
fn remote_follower_lockstep_study1_is_byte_identical_to_sim() {
    if !is_root() {
        eprintln!("not root (or no `ip`): the remote side runs over loopback, not a namespace");
    }
    let sim = out_dir("r-sim");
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
    let (out, inst, child) = start(
        "r1",
        1,
        &[
            "--scenario",
            "study1",
            "--mode",
            "lockstep",
            "--remote",
            "follower",
            "--compare-local",
        ],
    );
    let o = child.wait_with_output().unwrap();
    check(&o, "uam run --remote follower");
    let a = std::fs::read(sim.join("trajectory.csv")).unwrap();
    let b = std::fs::read(out.join("trajectory.csv")).unwrap();
    assert!(
        a == b,
        "trajectory.csv through the gateways differs from `uam sim`"
    );
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(
        stdout.contains("loop speed through the gateways"),
        "{stdout}"
    );
    assert!(stdout.contains("network hop follower/state"), "{stdout}");
    // The follower ran on the remote side: its own instance, every state through a gateway.
    let procs = json(&out.join("processes.json"));
    let follower = procs["processes"]
        .as_array()
        .unwrap()
        .iter()
        .find(|p| p["name"] == "uam-follower")
        .unwrap()
        .clone();
    assert_eq!(follower["counters"]["received"], 15000, "{follower}");
    let gw = json(&out.join("logs/uam-gateway-remote.stats.json"));
    let imp = gw["gateway"]["services"]
        .as_array()
        .unwrap()
        .iter()
        .find(|s| s["direction"] == "import")
        .unwrap();
    assert_eq!(imp["service"], "follower/state", "{gw}");
    assert_eq!(imp["forwarded"], 15000, "{gw}");
    assert!(shm_left(&inst).is_empty(), "{:?}", shm_left(&inst));
    assert!(!netns_left(&inst), "namespace uam-{inst} left behind");
}

#[test]
fn kill9_of_a_gateway_leaves_the_follower_in_failsafe_and_is_reported() {
    let _rt = support::realtime_alone();
    let (out, inst, child) = start(
        "r2",
        2,
        &[
            "--mode",
            "realtime",
            "--duration",
            "5",
            "--remote",
            "follower",
        ],
    );
    let pid = pid_of(&out, "uam-gateway-remote");
    pid_of(&out, "uam-plant");
    std::thread::sleep(Duration::from_millis(1000));
    // SAFETY: kill(2) on a pid our own run started.
    unsafe { libc::kill(pid, libc::SIGKILL) };
    let o = child.wait_with_output().unwrap();
    assert!(!o.status.success(), "run survived the kill of the gateway");
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("uam-gateway-remote failed") && err.contains("signal 9"),
        "{err}"
    );
    let s = json(&out.join("summary.json"));
    assert!(
        s["follower"]["failsafe_entries"].as_u64().unwrap() >= 1,
        "the plant did not hold the orphaned follower: {s}"
    );
    assert!(shm_left(&inst).is_empty(), "{:?}", shm_left(&inst));
    assert!(!netns_left(&inst), "namespace uam-{inst} left behind");
}

#[test]
fn veth_down_for_half_a_second_is_failsafe_then_recovery_with_nothing_lost() {
    let _rt = support::realtime_alone();
    if !is_root() {
        eprintln!("skipped: taking a veth link down needs root and `ip` (the run's namespace)");
        return;
    }
    let (out, inst, child) = start(
        "r3",
        3,
        &[
            "--mode",
            "realtime",
            "--duration",
            "12",
            "--remote",
            "follower",
        ],
    );
    pid_of(&out, "uam-plant");
    pid_of(&out, "uam-gateway-remote");
    let remote = json(&out.join("remote.json"));
    let veth = remote["veth_host"].as_str().unwrap().to_string();
    std::thread::sleep(Duration::from_millis(1200));
    let ip = |state: &str| {
        let st = Command::new("ip")
            .args(["link", "set", &veth, state])
            .status()
            .unwrap();
        assert!(st.success(), "ip link set {veth} {state}");
    };
    let t = Instant::now();
    ip("down");
    std::thread::sleep(Duration::from_millis(500).saturating_sub(t.elapsed()));
    ip("up");
    // Under load `ip` itself can take long: the outage is what was measured.
    let outage_ms = t.elapsed().as_millis() as usize;
    let o = child.wait_with_output().unwrap();
    check(&o, "uam run --remote follower with the link down for 0.5 s");
    let s = json(&out.join("summary.json"));
    assert!(
        s["follower"]["failsafe_entries"].as_u64().unwrap() >= 1,
        "no failsafe while the link was down: {s}"
    );
    // Recovery: the follower's commands came back after the outage and stayed back. The
    // outage is the longest failsafe stretch: under load the start-up or the run's end can
    // add a shorter one of its own, which a check of the last row alone would take for it.
    let fs = column(&out, "f_failsafe");
    let (first, len) = longest_failsafe(&fs);
    let periods = fs.iter().filter(|f| **f != 0.0).count();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        first + len < fs.len(),
        "still in failsafe at the end: from period {first}, {periods} periods in it; stderr:\n{err}"
    );
    // TCP's retransmission backoff decides when the first frame gets through again: its
    // retries double from 0.2 s, so the first after an outage of D s comes within 2 D of the
    // link going down (up to ~1.6 s after one of 0.5 s); the bound is what the loop
    // promises, with margin.
    assert!(
        len < 2 * outage_ms + 2000,
        "no recovery within 2 s of twice the outage ({outage_ms} ms): {len} periods"
    );
    // And it came back for good, not for a period: 0.1 s in a row out of failsafe after the
    // outage. Not more, and not at the run's very end: a remote command that misses its period
    // marks that period failsafe, and under load (the suite's other tests beside it) single
    // misses come every few tens of periods, more often after an outage.
    let after = &fs[first + len..];
    let held = after
        .split(|f| *f != 0.0)
        .map(<[f64]>::len)
        .max()
        .unwrap_or(0);
    assert!(
        held >= 100,
        "out of failsafe for at most {held} periods in a row after the outage \
         (from period {first}, {len} long; failsafe stretches {:?}); stderr:\n{err}",
        stretches(&fs)
    );
    // Nothing lost in the logs: one row per period, less what the logger counted dropped.
    let dropped = json(&out.join("processes.json"))["processes"][0]["counters"]["rows_dropped"]
        .as_u64()
        .unwrap();
    assert_eq!(rows(&out).len() as u64 + dropped, 12_000, "rows missing");
    assert_eq!(dropped, 0, "rows dropped");
    assert!(!netns_left(&inst), "namespace uam-{inst} left behind");
}
