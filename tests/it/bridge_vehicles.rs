//! One vehicle per computer: two single-vehicle bridges side by side, each `uam run --plant
//! mavlink` of its own (own instance, own controller process, own fake autopilot on ports of
//! its own), as the leader's and the follower's companion computers would run them. The
//! follower's side must never open or name a leader service.

use crate::support;

use std::io::BufRead;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};

use support::{check, instance, json, out_dir, uam_exe};

/// `bridge/examples/loopback.toml` with its ports moved to a block of this test's own.
fn moved_config(base: u16) -> String {
    support::loopback_config_on(base)
}

fn write(dir: &Path, name: &str, text: &str) -> PathBuf {
    std::fs::create_dir_all(dir).unwrap();
    let f = dir.join(name);
    std::fs::write(&f, text).unwrap();
    f
}

/// Starts a fake autopilot process for `cfg`; returns it and its stdout lines.
fn fake(
    cfg: &Path,
) -> (
    std::process::Child,
    std::io::Lines<std::io::BufReader<std::process::ChildStdout>>,
) {
    let bin = Path::new(uam_exe()).parent().unwrap();
    let mut f = Command::new(bin.join("uam-fake-autopilot"))
        .args(["--bridge-config", cfg.to_str().unwrap(), "--duration", "60"])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("uam-fake-autopilot (cargo build --release --workspace)");
    let mut lines = std::io::BufReader::new(f.stdout.take().unwrap()).lines();
    let Some(Ok(ready)) = lines.next() else {
        let mut err = String::new();
        let _ = std::io::Read::read_to_string(&mut f.stderr.take().unwrap(), &mut err);
        panic!("uam-fake-autopilot ended before its ready line: {err}");
    };
    assert!(ready.starts_with("ready uam-fake-autopilot"), "{ready}");
    (f, lines)
}

/// Setpoints the fake received for `role`, from its report line.
fn setpoints(report: &[String], role: &str) -> usize {
    let line = report
        .iter()
        .find(|l| l.starts_with(&format!("{role}:")))
        .unwrap_or_else(|| panic!("no {role} line in {report:?}"));
    line.split_whitespace().nth(1).unwrap().parse().unwrap()
}

/// One side-by-side flight: each computer's run directory and its fake autopilot's report.
struct Flight {
    runs: [(&'static str, &'static str, support::Scratch, Vec<String>); 2],
}

/// Both computers' runs at once, each against a fake autopilot of its own; `attempt` keeps
/// each flight's directories and instances apart.
fn fly(attempt: u32) -> Flight {
    let work = out_dir(&format!("vehicles-cfg{attempt}"));
    let base = support::free_udp_block(50);
    // The leader's computer: the full config and `--vehicle leader`.
    let cfg_l = write(&work, "leader.toml", &moved_config(base));
    // The follower's computer: a config of its own vehicle only (no leader table at all), on
    // other ports, saying `vehicle = "follower"` itself (no flag).
    let full = moved_config(base + 25);
    let (head, tables) = full.split_at(full.find("[[uam]]").unwrap());
    let follower_table = &tables[tables.rfind("[[uam]]").unwrap()..];
    assert!(follower_table.contains("role = \"follower\"") && !follower_table.contains("leader"));
    let cfg_f = write(
        &work,
        "follower.toml",
        &format!("vehicle = \"follower\"\n{head}{follower_table}"),
    );
    let (mut fake_l, lines_l) = fake(&cfg_l);
    let (mut fake_f, lines_f) = fake(&cfg_f);
    let run = |role: &str, cfg: &Path, extra: &[&str]| {
        let out = out_dir(&format!("vehicles-{role}{attempt}"));
        let inst = instance(&format!("veh_{role}{attempt}"));
        let mut args = vec![
            "run",
            "--no-plot",
            "--instance",
            &inst,
            "--out",
            out.to_str().unwrap(),
            "--plant",
            "mavlink",
            "--bridge-config",
            cfg.to_str().unwrap(),
            "--mode",
            "realtime",
            "--duration",
            "3",
        ];
        args.extend_from_slice(extra);
        let child = Command::new(uam_exe())
            .args(&args)
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .expect("uam runs");
        (out, child)
    };
    let (out_l, child_l) = run("leader", &cfg_l, &["--vehicle", "leader"]);
    let (out_f, child_f) = run("follower", &cfg_f, &[]);
    let o_l = child_l.wait_with_output().unwrap();
    let o_f = child_f.wait_with_output().unwrap();
    for f in [&mut fake_l, &mut fake_f] {
        // SAFETY: kill(2) on our own child: SIGTERM makes the fake print what it received.
        unsafe { libc::kill(f.id() as libc::pid_t, libc::SIGTERM) };
    }
    let report_l: Vec<String> = lines_l.map_while(Result::ok).collect();
    let report_f: Vec<String> = lines_f.map_while(Result::ok).collect();
    let _ = (fake_l.wait(), fake_f.wait());
    check(&o_l, "the leader's computer");
    check(&o_f, "the follower's computer");
    Flight {
        runs: [
            ("leader", "follower", out_l, report_l),
            ("follower", "leader", out_f, report_f),
        ],
    }
}

/// Whether the bridge of `role` was answered by its controller in time: more than two thirds
/// of the periods carried a command, and the vehicle got its setpoints (about 250 Hz for 3 s).
/// A run on a loaded machine can fall short of that; it is then told apart by its deadline
/// report.
fn in_time(out: &Path, report: &[String], role: &str) -> Result<(), String> {
    let s = json(&out.join("summary.json"));
    let accepted = s[role]["accepted"].as_u64().unwrap();
    let missing = s[role]["missing"].as_u64().unwrap();
    // Every period is accounted for: a command applied or one missed.
    assert_eq!(accepted + missing, 3000, "{s}");
    // The controller is in the loop even on a loaded machine.
    assert!(accepted > 0, "{role}: no command was applied: {s}");
    let n = setpoints(report, role);
    if accepted > 2000 && n >= 600 {
        Ok(())
    } else {
        Err(format!(
            "{role}: {accepted} commands applied, {n} setpoints sent"
        ))
    }
}

/// The machine stalls a run's deadline report names (every loop late at once).
fn machine_stalls(out: &Path) -> u64 {
    json(&out.join("latency.json"))["misses"]["machine_stall"]
        .as_u64()
        .unwrap()
}

#[test]
fn two_single_vehicle_bridges_side_by_side_each_with_its_own_controller() {
    let _rt = support::realtime_alone();
    // A realtime run is at the machine's mercy: one that fell short of its periods while its
    // own deadline report names machine stalls says nothing of the bridges and is flown again
    // (at most three times); one that fell short on a quiet machine fails.
    let mut short = Vec::new();
    for attempt in 1..=3 {
        let flight = fly(attempt);
        for (role, other, out, report) in &flight.runs {
            layout(out, report, role, other);
        }
        let late: Vec<(String, u64)> = flight
            .runs
            .iter()
            .filter_map(|(role, _, out, report)| {
                in_time(out, report, role)
                    .err()
                    .map(|e| (e, machine_stalls(out)))
            })
            .collect();
        if late.is_empty() {
            return;
        }
        assert!(
            late.iter().all(|(_, stalls)| *stalls > 0),
            "short of its periods with no machine stall named: {late:?}"
        );
        short.push(late);
    }
    panic!("every flight fell short of its periods: {short:?}");
}

/// What each computer's run must be whatever the machine's load: the vehicle's own bridge and
/// controller, its own services, nothing that names the other vehicle.
fn layout(out: &Path, report: &[String], role: &str, other: &str) {
    let s = json(&out.join("summary.json"));
    assert_eq!(s["backend"], "mavlink");
    assert_eq!(s["vehicle"], role, "{s}");
    assert_eq!(s["bringup_complete"], true, "{s}");
    assert_eq!(s["periods"], 3000, "{s}");
    assert!(
        s.get(other).is_none(),
        "{role}'s bridge reports a {other}: {s}"
    );
    // Two processes: the bridge and this vehicle's controller.
    let p = json(&out.join("processes.json"));
    let names: Vec<&str> = p["processes"]
        .as_array()
        .unwrap()
        .iter()
        .map(|e| e["name"].as_str().unwrap())
        .collect();
    assert_eq!(names, ["uam-bridge-mavlink", &format!("uam-{role}")[..]]);
    // The instance's services: this vehicle's state and command (and the plant's stats),
    // nothing that names the other vehicle.
    let services = std::fs::read_to_string(out.join("services.json")).unwrap();
    assert!(services.contains(&format!("{role}/state")), "{services}");
    assert!(services.contains(&format!("{role}/command")), "{services}");
    assert!(
        !services.contains(other),
        "{role}'s instance names {other}: {services}"
    );
    // Nor do its bridge's log lines.
    let log = std::fs::read_to_string(out.join("logs/uam-bridge-mavlink.log")).unwrap();
    assert!(!log.contains(other), "{log}");
    // The follower's computer's fake played only the follower (its config has no leader).
    if role == "follower" {
        assert!(
            !report.iter().any(|l| l.starts_with("leader:")),
            "{report:?}"
        );
    }
}
