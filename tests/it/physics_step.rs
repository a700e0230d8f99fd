//! `physics_dt = "auto"` through the CLI: the accuracy search runs once per parameter set, is
//! kept on disk, read back by the next process as the same number, and a damaged cache entry
//! is searched again rather than trusted. The launcher hands the processes the resolved step.

use std::process::Command;

use crate::support;
use support::{check, out_dir, uam_exe};

/// `uam model modes` with its own cache folder: the line that names the chosen step.
fn step_line(cache: &std::path::Path, preset: &str) -> String {
    let o = Command::new(uam_exe())
        .args(["model", "modes", "--preset", preset])
        .env("UAM_CACHE_DIR", cache)
        .output()
        .expect("uam runs");
    check(&o, "uam model modes");
    String::from_utf8_lossy(&o.stdout)
        .lines()
        .find(|l| l.starts_with("physics_dt auto"))
        .expect("a physics_dt line")
        .to_string()
}

#[test]
fn the_search_is_kept_read_back_and_redone_when_damaged() {
    let cache = out_dir("step-cache");
    // `rod` links: stability alone allows 1 ms; accuracy needs 2 sub-steps (docs/MODEL.md).
    let first = step_line(&cache, "rod");
    assert!(first.contains("searched now"), "{first}");
    assert!(first.contains("5.0000e-4 s, 2 per period"), "{first}");
    assert!(first.contains("within"), "{first}");
    let second = step_line(&cache, "rod");
    assert!(second.contains("(cached)"), "{second}");
    assert_eq!(
        first.replace("searched now", "cached"),
        second,
        "the cached choice is the searched one"
    );
    let files: Vec<_> = std::fs::read_dir(&cache).unwrap().flatten().collect();
    assert_eq!(files.len(), 1, "one entry per parameter set");
    std::fs::write(files[0].path(), "{\"dt_s\": -1").unwrap();
    let third = step_line(&cache, "rod");
    assert_eq!(third, first, "a damaged entry is searched again");
    let _ = std::fs::remove_dir_all(&cache);
}

#[test]
fn the_launcher_hands_the_processes_the_resolved_step() {
    let out = out_dir("step-launch");
    let o = Command::new(uam_exe())
        .args([
            "run",
            "--scenario",
            "study1",
            "--duration",
            "0.2",
            "--no-plot",
            "--instance",
            &support::instance("step_launch"),
            "--out",
        ])
        .arg(&out)
        .output()
        .expect("uam runs");
    check(&o, "uam run");
    let params = std::fs::read_to_string(out.join("params.toml")).unwrap();
    assert!(
        params.contains("physics_dt = 0.001"),
        "params.toml carries the number, not \"auto\":\n{params}"
    );
    let _ = std::fs::remove_dir_all(&out);
}
