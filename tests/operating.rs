//! Operating uam: an installed uam finds its processes on PATH, several users' runs coexist,
//! the disk budget, the instance listing.

mod support;

use std::path::{Path, PathBuf};
use std::process::Command;

use support::*;

/// The directory cargo built the process binaries into (beside `uam`).
fn built_dir() -> PathBuf {
    Path::new(UAM).parent().unwrap().to_path_buf()
}

/// An installed uam: the launcher alone in one directory, its processes in another that is
/// on PATH, run from a third directory; with the processes off PATH it is a one-line error
/// naming the install command.
#[test]
fn installed_uam_finds_its_processes_on_path() {
    let root = out_dir("install");
    let (bin, lone, cwd) = (root.join("bin"), root.join("lone"), root.join("cwd"));
    for d in [&bin, &lone, &cwd] {
        std::fs::create_dir_all(d).unwrap();
    }
    std::fs::copy(UAM, lone.join("uam")).unwrap();
    let path = format!("{}:/usr/bin:/bin", bin.display());
    let run = |path: &str| {
        Command::new(lone.join("uam"))
            .args(["run", "--duration", "0.2", "--no-plot", "--out", "o"])
            .args(["--instance", &instance("install")])
            .env("PATH", path)
            .current_dir(&cwd)
            .output()
            .unwrap()
    };
    let o = run(&path);
    assert!(!o.status.success(), "ran without its processes");
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(err.trim().lines().count(), 1, "not one line: {err}");
    assert!(
        err.contains("uam-plant") && err.contains("install.sh"),
        "{err}"
    );
    for b in ["uam-plant", "uam-leader", "uam-follower"] {
        std::fs::copy(built_dir().join(b), bin.join(b)).unwrap();
    }
    let o = run(&path);
    check(&o, "installed uam run");
    let procs = json(&cwd.join("o/processes.json"));
    let text = procs.to_string();
    assert!(text.contains(&bin.join("uam-plant").display().to_string()), "{text}");
    assert_eq!(rows(&cwd.join("o")).len(), 200);
    let _ = std::fs::remove_dir_all(&root);
}
