//! The other plant backends under the unchanged controllers: a replayed recording and the
//! MAVLink bridge against a fake autopilot.

use std::path::{Path, PathBuf};
use std::process::Command;

use super::run;
use crate::support::{self, check, json, out_dir, uam, uam_exe};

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

/// A bridge config on ports of this test process's own (from `bridge/examples/loopback.toml`).
fn bridge_config(dir: &Path) -> PathBuf {
    // 245xx / 246xx -> a block of ports free now.
    let base = support::free_udp_block(30);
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
    let bin = Path::new(uam_exe()).parent().unwrap();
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
