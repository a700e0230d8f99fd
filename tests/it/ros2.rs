//! `uam run --ros2` seen and steered by ROS 2's own Python client: rclpy and the message
//! packages from PyPI (.ci/run installs them) subscribe to every topic of a realtime run, send
//! three bad setpoints and a good one 0.5 m away, then two bad timed paths and a good one
//! (tests/it/ros2/probe.py), and this test checks rates, frames and values against the run's
//! trajectory.csv, the refusals, the leader's arrival and the path it flew. DDS discovers and
//! talks inside a network namespace of the test's own that has only a loopback interface
//! (multicast on it, nothing else); without root or `ip`, or without rclpy, the test says why
//! and skips.

use crate::support;

use std::path::Path;
use std::process::Command;

use serde_json::Value;
use support::{check, instance, json, out_dir, uam_exe};

/// The ROS 2 Python packages the probe imports (PyPI names in .ci/run).
const IMPORTS: &str = "import rclpy, nav_msgs.msg, sensor_msgs.msg, geometry_msgs.msg, \
                       diagnostic_msgs.msg, rosgraph_msgs.msg, std_msgs.msg, trajectory_msgs.msg";

/// Why the test cannot run here, if it cannot.
fn missing() -> Option<String> {
    // SAFETY: geteuid(2) cannot fail.
    if unsafe { libc::geteuid() } != 0 {
        return Some("a network namespace of its own needs root".into());
    }
    if !Command::new("ip")
        .arg("-V")
        .output()
        .is_ok_and(|o| o.status.success())
    {
        return Some("no `ip` (package iproute2) for the network namespace".into());
    }
    let py = Command::new("python3").args(["-c", IMPORTS]).output();
    match py {
        Ok(o) if o.status.success() => None,
        Ok(o) => Some(format!(
            "python3 cannot import rclpy and the message packages ({}); .ci/run installs them",
            String::from_utf8_lossy(&o.stderr)
                .lines()
                .last()
                .unwrap_or("")
        )),
        Err(e) => Some(format!("no python3 ({e})")),
    }
}

/// A network namespace with only its loopback, up and multicast-capable (DDS discovery
/// multicasts), deleted on drop.
struct Netns(String);

impl Netns {
    fn new(name: &str) -> Netns {
        let ns = Netns(name.to_string());
        let ip = |args: &[&str]| {
            let o = Command::new("ip").args(args).output().unwrap();
            assert!(
                o.status.success(),
                "ip {args:?}: {}",
                String::from_utf8_lossy(&o.stderr)
            );
        };
        ip(&["netns", "add", name]);
        ip(&["-n", name, "link", "set", "lo", "up", "multicast", "on"]);
        ip(&["-n", name, "route", "add", "224.0.0.0/4", "dev", "lo"]);
        let links = Command::new("ip")
            .args(["-n", name, "-o", "link"])
            .output()
            .unwrap();
        let links = String::from_utf8_lossy(&links.stdout).to_string();
        assert_eq!(
            links.lines().count(),
            1,
            "the namespace has more than lo: {links}"
        );
        ns
    }
    fn exec(&self, program: &str) -> Command {
        let mut c = Command::new("ip");
        c.args(["netns", "exec", &self.0, program]);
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

/// trajectory.csv as columns by name.
struct Csv {
    head: Vec<String>,
    rows: Vec<Vec<f64>>,
}

impl Csv {
    fn read(out: &Path) -> Csv {
        let text = std::fs::read_to_string(out.join("trajectory.csv")).unwrap();
        let mut lines = text.lines();
        let head = lines.next().unwrap().split(',').map(String::from).collect();
        let rows = lines
            .map(|l| l.split(',').map(|v| v.parse().unwrap()).collect())
            .collect();
        Csv { head, rows }
    }
    fn col(&self, name: &str) -> usize {
        self.head
            .iter()
            .position(|h| h == name)
            .unwrap_or_else(|| panic!("no column {name}"))
    }
    /// The row of simulated time `ns` (one row per 1 ms period).
    fn at(&self, ns: u64) -> &[f64] {
        let r = &self.rows[(ns / 1_000_000) as usize];
        assert_eq!((r[0] * 1e9).round() as u64, ns, "row time");
        r
    }
}

/// Equal but for the last bit a JSON float's parse may differ in (serde_json's fast path).
fn same(a: f64, b: f64) -> bool {
    (a - b).abs() <= 1e-12 * b.abs().max(1.0)
}

fn f(v: &Value) -> f64 {
    v.as_f64().unwrap_or_else(|| panic!("not a number: {v}"))
}

/// Messages per second by header stamp (simulated time: realtime runs at 1x) and by arrival.
fn rates(seen: &Value) -> (f64, f64) {
    let n = seen["count"].as_u64().unwrap() as f64;
    let wall = (n - 1.0) / (f(&seen["last_wall"]) - f(&seen["first_wall"]));
    let stamps = match (
        seen["first_stamp_ns"].as_u64(),
        seen["last_stamp_ns"].as_u64(),
    ) {
        (Some(a), Some(b)) if b > a => (n - 1.0) / ((b - a) as f64 * 1e-9),
        _ => wall,
    };
    (stamps, wall)
}

#[test]
fn rclpy_sees_every_topic_and_steers_the_leader_to_a_setpoint_and_along_a_path() {
    if let Some(why) = missing() {
        eprintln!("skipped: the ROS 2 test: {why}");
        return;
    }
    // A realtime run is at the machine's mercy: one whose topics fell short of their rates
    // while its deadline report names machine stalls or skipped cycles says nothing of the
    // bridge and is flown again (at most three times); one short on a quiet machine fails.
    let mut short = Vec::new();
    let (out, p, csv, run) = loop {
        let flight = steered_run(short.len() + 1);
        check_topics(&flight.1);
        match topic_rates(&flight.1) {
            Ok(()) => break flight,
            Err(e) => {
                let stalls = machine_stalls(&flight.0);
                assert!(
                    stalls > 0,
                    "{e}, and no machine stall or skipped cycle named"
                );
                short.push(format!("{e} ({stalls} stalls or skipped cycles)"));
                assert!(
                    short.len() < 3,
                    "every run fell short of its rates: {short:?}"
                );
            }
        }
    };
    for (role, pre) in [("leader", "l_"), ("follower", "f_")] {
        check_values(&p, &csv, role, pre);
        let urdf = std::fs::read_to_string(out.join(format!("{role}.urdf"))).unwrap();
        let description = p["descriptions"][role].as_str();
        assert_eq!(description, Some(urdf.as_str()), "{role} URDF");
    }
    check_refusals(&p, &out);
    // What the machine did to the run, for a failure's message.
    let summary = json(&out.join("summary.json"));
    let latency = json(&out.join("latency.json"));
    let machine = format!(
        "failsafe entries: leader {}, follower {}; first divergence: {}\n{}",
        summary["leader"]["failsafe_entries"],
        summary["follower"]["failsafe_entries"],
        latency["first_divergence"],
        String::from_utf8_lossy(&run.stdout)
    );
    if let Err(miss) = arrival(&p, &csv).and_then(|()| path_followed(&p, &csv)) {
        panic!("{miss}; {machine}");
    }
}

/// One realtime `--scenario setpoint --ros2` run with the rclpy probe beside it, both in a
/// namespace of their own: its folder, what the probe saw, trajectory.csv, the run's output.
fn steered_run(attempt: usize) -> (support::Scratch, Value, Csv, std::process::Output) {
    let _rt = support::realtime_alone();
    let out = out_dir(&format!("ros2-{attempt}"));
    let inst = instance(&format!("ros2{attempt}"));
    let ns = Netns::new(&format!("uam-{inst}"));
    let run = ns
        .exec(uam_exe())
        .args(["run", "--no-plot", "--mode", "realtime"])
        .args(["--scenario", "setpoint", "--duration", "26", "--ros2"])
        .args(["--instance", &inst, "--out"])
        .arg(&*out)
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let probe_py = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/it/ros2/probe.py");
    let probe = ns
        .exec("python3")
        .arg(&probe_py)
        .arg("--out")
        .arg(&*out)
        .args(["--dx", "0.5", "--path-after", "10", "--timeout", "80"])
        .output()
        .unwrap();
    let run = run.wait_with_output().unwrap();
    check(&run, "uam run --ros2");
    check(&probe, "the rclpy probe");
    let p = json(&out.join("probe.json"));
    let csv = Csv::read(&out);
    (out, p, csv, run)
}

/// The machine stalls and skipped cycles a run's deadline report names.
fn machine_stalls(out: &Path) -> u64 {
    let l = json(&out.join("latency.json"));
    let skipped: u64 = l["processes"]
        .as_array()
        .unwrap()
        .iter()
        .map(|p| p["counters"]["skipped_cycles"].as_u64().unwrap())
        .sum();
    l["misses"]["machine_stall"].as_u64().unwrap() + skipped
}

/// A vehicle's topics under `/uam/{role}/` and the frame each message names.
fn vehicle_topics(role: &str) -> [(&'static str, String); 6] {
    [
        ("odom", "world".into()),
        ("joint_states", String::new()),
        ("gripper_wrench", format!("{role}/gripper")),
        ("rotor_speeds", role.into()),
        ("command/wrench", role.into()),
        ("command/joints", String::new()),
    ]
}

/// Every vehicle topic at its rate (100 Hz) by arrival, its stamps on the run's clock.
fn topic_rates(p: &Value) -> Result<(), String> {
    for role in ["leader", "follower"] {
        for (leaf, _) in vehicle_topics(role) {
            let t = format!("/uam/{role}/{leaf}");
            let (stamps, wall) = rates(&p["seen"][&t]);
            eprintln!("{t}: {stamps:.1} Hz by stamp, {wall:.1} Hz by arrival");
            // uam-ros2 publishes on the wall clock and stamps simulated time: a realtime run
            // under load skips cycles and its clock falls behind the wall, never ahead (112.9
            // Hz by stamp at 97.2 by arrival was seen beside the suite's other tests).
            let pace = wall / stamps;
            if !(90.0..110.0).contains(&wall) || !(0.8..1.02).contains(&pace) {
                return Err(format!(
                    "{t}: {stamps:.1} Hz by stamp, {wall:.1} Hz by arrival"
                ));
            }
        }
    }
    Ok(())
}

/// Every topic with its frames (/diagnostics at 2 Hz); /tf on the graph.
fn check_topics(p: &Value) {
    let seen = &p["seen"];
    for role in ["leader", "follower"] {
        for (leaf, frame) in vehicle_topics(role) {
            let t = format!("/uam/{role}/{leaf}");
            assert_eq!(seen[&t]["frames"], serde_json::json!([frame]), "{t}");
        }
        let names = &p["rotors"][role][0][0];
        assert_eq!(names[3], format!("{role}/rotor4"));
        for w in p["rotors"][role][0][1].as_array().unwrap() {
            assert!(f(w) > 100.0, "{role} rotor speed {w} rad/s");
        }
    }
    let (_, diag) = rates(&seen["/diagnostics"]);
    assert!((1.5..2.5).contains(&diag), "/diagnostics: {diag} Hz");
    assert_eq!(
        p["graph"]["/tf"],
        serde_json::json!(["tf2_msgs/msg/TFMessage"])
    );
    assert_eq!(
        p["graph"]["/clock"],
        serde_json::json!(["rosgraph_msgs/msg/Clock"])
    );
    let loops: Vec<&str> = p["diagnostics"]
        .as_array()
        .unwrap()
        .iter()
        .map(|s| s["name"].as_str().unwrap())
        .collect();
    assert_eq!(
        loops,
        [
            "uam/plant loop",
            "uam/leader loop",
            "uam/follower loop",
            "uam/ros2 setpoints",
            "uam/ros2 paths"
        ]
    );
    let plant = &p["diagnostics"][0]["values"];
    assert_eq!(plant["period_ns"], "1000000");
    assert!(plant["ticks"].as_str().unwrap().parse::<u64>().unwrap() > 13_000);
}

/// Each odometry, joint state and wrench sample is the state trajectory.csv logged at its stamp.
fn check_values(p: &Value, csv: &Csv, role: &str, pre: &str) {
    let c = |n: &str| csv.col(&format!("{pre}{n}"));
    let odom = p["odom"][role].as_array().unwrap();
    assert!(odom.len() > 1200, "{role}: {} odometry samples", odom.len());
    for s in odom {
        let r = csv.at(s[0].as_u64().unwrap());
        for (k, n) in ["x", "y", "z"].iter().enumerate() {
            assert!(same(f(&s[1 + k]), r[c(n)]), "{role} odometry {n} at {s}");
        }
        assert_eq!(s[8], role);
    }
    for s in p["joints"][role].as_array().unwrap() {
        let r = csv.at(s[0].as_u64().unwrap());
        assert_eq!(
            s[1],
            serde_json::json!([format!("{role}/joint1"), format!("{role}/joint2")])
        );
        assert!(same(f(&s[2][0]), r[c("q1")]), "{role} q1 at {s}");
        assert!(same(f(&s[2][1]), r[c("q2")]), "{role} q2 at {s}");
        assert!(same(f(&s[3][0]), r[c("qd1")]), "{role} qd1 at {s}");
    }
    // The gripper frame turns the world-frame wrench; its size stays.
    for s in p["wrench"][role].as_array().unwrap() {
        let r = csv.at(s[0].as_u64().unwrap());
        let ros = (f(&s[1]).powi(2) + f(&s[2]).powi(2) + f(&s[3]).powi(2)).sqrt();
        let ours = (r[c("fx")].powi(2) + r[c("fy")].powi(2) + r[c("fz")].powi(2)).sqrt();
        assert!((ros - ours).abs() < 1e-9, "{role} wrench {ros} vs {ours} N");
    }
}

/// Three bad setpoints and two bad paths refused and counted (the bridge's stats,
/// /diagnostics), the good ones taken by the leader, and the pair flying to the end.
fn check_refusals(p: &Value, out: &Path) {
    let stats = json(&out.join("logs/uam-ros2.stats.json"));
    let sp = &stats["ros2"]["setpoints"];
    for (k, n) in [
        ("accepted", 1),
        ("refused_non_finite", 1),
        ("refused_jump", 1),
        ("refused_frame", 1),
        ("refused_stale", 0),
    ] {
        assert_eq!(sp[k], n, "setpoints {k}: {sp}");
    }
    let paths = &stats["ros2"]["paths"];
    for (k, n) in [
        ("accepted", 1),
        ("refused_path", 1),
        ("refused_stale", 1),
        ("refused_shape", 0),
    ] {
        assert_eq!(paths[k], n, "paths {k}: {paths}");
    }
    assert_eq!(p["diagnostics"][3]["message"], "1 accepted, 3 refused");
    assert_eq!(p["diagnostics"][4]["message"], "1 accepted, 2 refused");
    let leader_log = std::fs::read_to_string(out.join("logs/uam-leader.log")).unwrap();
    for line in [
        "setpoints accepted 1, refused 0",
        "paths accepted 1, refused 0",
    ] {
        assert!(leader_log.contains(line), "{line}: {leader_log}");
    }
    let summary = json(&out.join("summary.json"));
    assert_eq!(summary["diverged"], false);
}

/// The leader's position and reference at a row.
fn leader_at(csv: &Csv, r: &[f64]) -> ([f64; 3], [f64; 3]) {
    let c = |n: &str| r[csv.col(n)];
    (
        [c("l_x"), c("l_y"), c("l_z")],
        [c("l_xr"), c("l_yr"), c("l_zr")],
    )
}

fn dist(a: &[f64], b: &[f64]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).powi(2))
        .sum::<f64>()
        .sqrt()
}

/// The setpoint 0.5 m away flown to within 2 cm by the time the path is sent (the reference
/// resting on it through the refused paths), the mixer never limiting; or what missed.
fn arrival(p: &Value, csv: &Csv) -> Result<(), String> {
    let target: Vec<f64> = p["target"].as_array().unwrap().iter().map(f).collect();
    let at = p["path_sent_stamp_ns"].as_u64().unwrap();
    let (pos, reference) = leader_at(csv, csv.at(at));
    if !(0..3).all(|k| same(reference[k], target[k])) {
        return Err(format!(
            "the reference {reference:?} is not the setpoint {target:?} at t = {:.3} s",
            at as f64 * 1e-9
        ));
    }
    let err = dist(&pos, &target);
    eprintln!("setpoint 0.5 m away reached within {:.1} mm", err * 1e3);
    let limited = [csv.col("l_sat"), csv.col("f_sat")]
        .iter()
        .any(|&sat| csv.rows.iter().any(|r| r[sat] != 0.0));
    match (err < 0.02, limited) {
        (true, false) => Ok(()),
        (_, true) => Err("the mixer limited a command".into()),
        (false, _) => Err(format!(
            "leader at {pos:?}, setpoint {target:?}: {:.1} mm",
            err * 1e3
        )),
    }
}

/// The timed path flown: the reference in trajectory.csv passes through each point at its
/// time from the path's start and rests on the last; the leader stays within 5 cm of it on
/// the way and ends within 2 cm of the last point.
fn path_followed(p: &Value, csv: &Csv) -> Result<(), String> {
    let points: Vec<(f64, [f64; 3])> = p["path"]
        .as_array()
        .unwrap()
        .iter()
        .map(|q| (f(&q[0]), [f(&q[1]), f(&q[2]), f(&q[3])]))
        .collect();
    let sent = (p["path_sent_stamp_ns"].as_u64().unwrap() / 1_000_000) as usize;
    // The path's start: where the reference passes the first point, less its time.
    let (t1, p1) = points[0];
    let (r1, d1) = (sent..csv.rows.len())
        .map(|i| (i, dist(&leader_at(csv, &csv.rows[i]).1, &p1)))
        .min_by(|a, b| a.1.total_cmp(&b.1))
        .unwrap();
    if d1 > 1e-6 {
        return Err(format!("the reference misses {p1:?} by {d1:e} m"));
    }
    let start = r1 - (t1 * 1e3).round() as usize;
    eprintln!(
        "path sent at t = {:.3} s, started at t = {:.3} s",
        sent as f64 * 1e-3,
        start as f64 * 1e-3
    );
    let mut worst = 0.0f64;
    for (t, point) in &points {
        let i = start + (t * 1e3).round() as usize;
        let (_, reference) = leader_at(csv, &csv.rows[i]);
        if dist(&reference, point) > 1e-6 {
            return Err(format!(
                "reference {reference:?} at {t} s into the path: {point:?}"
            ));
        }
    }
    let end = start + (points.last().unwrap().0 * 1e3).round() as usize;
    for r in &csv.rows[start..=end] {
        let (pos, reference) = leader_at(csv, r);
        worst = worst.max(dist(&pos, &reference));
    }
    eprintln!(
        "path followed within {:.1} mm of its reference",
        worst * 1e3
    );
    let last = points.last().unwrap().1;
    let (pos, _) = leader_at(csv, csv.rows.last().unwrap());
    let settle = (csv.rows.len() - end) as f64 * 1e-3;
    match (worst < 0.05, dist(&pos, &last) < 0.02, settle >= 3.0) {
        (true, true, true) => Ok(()),
        (false, _, _) => Err(format!(
            "the leader strayed {:.1} mm from the path",
            worst * 1e3
        )),
        (_, _, false) => Err(format!("the path ended {settle:.1} s before the run")),
        (_, false, _) => Err(format!(
            "leader at {pos:?} after the path, its end {last:?}: {:.1} mm",
            dist(&pos, &last) * 1e3
        )),
    }
}
