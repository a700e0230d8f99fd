//! Output for pipes and tools: a closed stdout ends the printing quietly and the run still
//! writes all its files; negative numbers are values; a run reports only the steps it flew;
//! runs never silently replace earlier results.

use std::io::{BufRead, BufReader};
use std::process::{Command, Stdio};

use crate::support::{json, out_dir, uam, uam_exe};

#[test]
fn a_closed_stdout_ends_the_printing_and_the_run_writes_all_its_files() {
    let out = out_dir("pipe");
    let dir = out.join("run");
    let mut child = Command::new(uam_exe())
        .args(["sim", "--duration", "2", "--out", dir.to_str().unwrap()])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    // `| head -3`: three lines, then the reading end closes.
    let mut lines = BufReader::new(child.stdout.take().unwrap()).lines();
    for _ in 0..3 {
        lines.next().expect("a line").unwrap();
    }
    drop(lines);
    let o = child.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{}: {err}", o.status);
    assert!(!err.contains("panicked"), "{err}");
    for f in [
        "trajectory.csv",
        "summary.json",
        "run.mcap",
        "tracking_leader.png",
    ] {
        assert!(dir.join(f).is_file(), "{f} missing after a closed stdout");
    }
    uam::mcap_log::count_messages(&dir.join("run.mcap")).expect("a whole run.mcap");
}

#[test]
fn a_negative_number_is_a_value_and_gets_the_options_range_error() {
    let o = uam(&["sim", "--duration", "-1"]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success());
    assert!(
        err.contains("--duration: -1 must be a positive number of seconds"),
        "{err}"
    );
    assert_eq!(err.trim().lines().count(), 1, "{err}");
}

#[test]
fn a_short_run_reports_only_the_steps_it_flew() {
    let out = out_dir("short");
    let o = uam(&[
        "sim",
        "--duration",
        "3",
        "--no-plot",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let s = json(&out.join("summary.json"));
    let steps = s["leader_settling"].as_array().unwrap();
    // Study I steps at 0, 5 and 10 s: only the first happened in 3 s.
    assert_eq!(steps.len(), 1, "{s}");
    assert_eq!(steps[0]["step_time_s"], 0.0);
    let text = String::from_utf8_lossy(&o.stdout);
    let line = text.lines().find(|l| l.contains("settling [")).unwrap();
    let shown = line
        .split("settling [")
        .nth(1)
        .unwrap()
        .trim_end_matches(']');
    assert_eq!(shown.split(", ").count(), 1, "{line}");
}

#[test]
fn runs_get_folders_of_their_own_and_a_given_folder_is_not_written_over() {
    let cwd = out_dir("folders");
    let sim = |extra: &[&str]| {
        Command::new(uam_exe())
            .args(["sim", "--duration", "0.05", "--no-plot"])
            .args(extra)
            .current_dir(&*cwd)
            .output()
            .unwrap()
    };
    for _ in 0..2 {
        let o = sim(&[]);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    }
    let base = cwd.join("out/sim");
    let runs: Vec<_> = std::fs::read_dir(&base)
        .unwrap()
        .flatten()
        .filter(|e| e.file_type().unwrap().is_dir())
        .collect();
    assert_eq!(runs.len(), 2, "two runs, two folders");
    let latest = base.join("latest").canonicalize().unwrap();
    assert!(latest.join("summary.json").is_file());
    let given = cwd.join("given");
    assert!(sim(&["--out", given.to_str().unwrap()]).status.success());
    let o = sim(&["--out", given.to_str().unwrap()]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success() && err.contains("--force"), "{err}");
    assert!(sim(&["--out", given.to_str().unwrap(), "--force"])
        .status
        .success());
}
