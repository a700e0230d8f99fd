//! The shared memory and files of a run are owner-only (docs/ARCHITECTURE.md "Shared
//! memory and trust"): during a realtime run every file of the instance in `/dev/shm` and
//! under the user's iceoryx2 root (`/tmp/iceoryx2` for root; each directory holding them too)
//! has no group or other bits.

use std::os::unix::fs::PermissionsExt;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use crate::support::{self, uam_exe};

fn out_dir(name: &str) -> support::Scratch {
    support::out_dir(&format!("perm-{name}"))
}

fn mode(p: &Path) -> Option<u32> {
    std::fs::symlink_metadata(p)
        .ok()
        .map(|m| m.permissions().mode() & 0o7777)
}

/// Everything under `dir` (recursively) whose name starts with `prefix`, with its mode.
fn entries_of(dir: &Path, prefix: &str, found: &mut Vec<(PathBuf, u32)>) {
    let Ok(rd) = std::fs::read_dir(dir) else {
        return;
    };
    for e in rd.flatten() {
        let path = e.path();
        if e.file_type().map(|t| t.is_dir()).unwrap_or(false) {
            entries_of(&path, prefix, found);
        }
        if e.file_name()
            .to_str()
            .is_some_and(|n| n.starts_with(prefix))
        {
            // Files may vanish between listing and stat (a node cleaning up): skip those.
            if let Some(m) = mode(&path) {
                found.push((path, m));
            }
        }
    }
}

/// The directories of the instance's nodes: `<root>/nodes/<node id>` (the user's iceoryx2
/// root) holding its files (named by the node's id, not by the instance). The root, `nodes`
/// and `services` themselves are shared by all of the user's instances, not the instance's.
fn node_dirs(files: &[(PathBuf, u32)]) -> Vec<(PathBuf, u32)> {
    let root = uam_node::root::user_root();
    let nodes = root.join("nodes");
    let nodes = nodes.as_path();
    let mut dirs: Vec<PathBuf> = files
        .iter()
        .filter_map(|(p, _)| p.parent())
        .filter(|d| d.parent() == Some(nodes))
        .map(Path::to_path_buf)
        .collect();
    dirs.sort();
    dirs.dedup();
    dirs.into_iter()
        .filter_map(|d| mode(&d).map(|m| (d, m)))
        .collect()
}

fn check_run(name: &str, extra: &[&str]) {
    let _rt = support::realtime_alone();
    let inst = format!("m{}_{name}", std::process::id());
    let out = out_dir(name);
    let child = Command::new(uam_exe())
        .args(["run", "--mode", "realtime", "--duration", "3"])
        .args(["--instance", &inst, "--out", out.to_str().unwrap()])
        .args(extra)
        .env("RUST_BACKTRACE", "1")
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("uam runs");
    // All three up (each prints `ready` once its ports exist), then a little more.
    let t0 = Instant::now();
    for p in ["uam-plant", "uam-leader", "uam-follower"] {
        let log = out.join("logs").join(format!("{p}.log"));
        while !std::fs::read_to_string(&log)
            .map(|t| t.lines().any(|l| l.starts_with(&format!("ready {p} "))))
            .unwrap_or(false)
        {
            assert!(
                t0.elapsed() < Duration::from_secs(30),
                "{p} never became ready"
            );
            std::thread::sleep(Duration::from_millis(10));
        }
    }
    std::thread::sleep(Duration::from_millis(500));
    let prefix = format!("uam_{inst}_");
    let mut shm = Vec::new();
    entries_of(Path::new("/dev/shm"), &prefix, &mut shm);
    let mut files = Vec::new();
    entries_of(&uam_node::root::user_root(), &prefix, &mut files);
    let dirs = node_dirs(&files);
    let o = child.wait_with_output().unwrap();
    assert!(
        o.status.success(),
        "run failed: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    // The listing found the run's resources at all: data segments, the node counter, service
    // files, one directory per node.
    assert!(
        shm.iter()
            .any(|(p, _)| p.to_string_lossy().ends_with(".data")),
        "no data segment of {inst} in /dev/shm: {shm:?}"
    );
    assert!(
        shm.iter()
            .any(|(p, _)| p.to_string_lossy().ends_with(".global_mgmt")),
        "no node counter of {inst} in /dev/shm: {shm:?}"
    );
    assert!(
        files
            .iter()
            .any(|(p, _)| p.to_string_lossy().ends_with(".service")),
        "no service file of {inst} under {}: {files:?}",
        uam_node::root::user_root().display()
    );
    assert!(dirs.len() >= 3, "{} node directories: {dirs:?}", dirs.len());
    files.extend(dirs);
    let open: Vec<String> = shm
        .iter()
        .chain(&files)
        .filter(|(_, m)| m & 0o077 != 0)
        .map(|(p, m)| format!("{:o} {}", m, p.display()))
        .collect();
    assert!(
        open.is_empty(),
        "group/other access to {} of {} resources:\n{}",
        open.len(),
        shm.len() + files.len(),
        open.join("\n")
    );
}

#[test]
fn shared_memory_and_files_of_a_realtime_run_are_owner_only() {
    let a = std::thread::spawn(|| check_run("sleep", &["--no-rt"]));
    // With events: iceoryx2 adds event services, their sockets and management segments.
    check_run("event", &["--no-rt", "--strategy", "event"]);
    a.join().unwrap();
}

/// The instance's `*.global_mgmt` files in /dev/shm.
fn node_counters(inst: &str) -> Vec<PathBuf> {
    let mut shm = Vec::new();
    entries_of(Path::new("/dev/shm"), &format!("uam_{inst}_"), &mut shm);
    shm.into_iter()
        .map(|(p, _)| p)
        .filter(|p| p.to_string_lossy().ends_with(".global_mgmt"))
        .collect()
}

#[test]
fn node_counter_is_removed_once_no_node_of_the_instance_is_alive() {
    // A run alone leaves nothing of its instance's node counter.
    let inst = format!("permgm{}", std::process::id());
    let out = out_dir("gm");
    let run = |inst: &str| {
        Command::new(uam_exe())
            .args(["run", "--no-plot", "--duration", "0.2", "--instance", inst])
            .arg("--force")
            .arg("--out")
            .arg(&out)
            .output()
            .unwrap()
    };
    let o = run(&inst);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_eq!(node_counters(&inst), Vec::<PathBuf>::new());
    // A node the launcher did not start (a third-party client) is alive at release: the
    // counter stays, and the launcher says so.
    let inst = format!("permgf{}", std::process::id());
    let (foreign, _) = uam_node::node(&inst, "foreign").unwrap();
    let o = run(&inst);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{err}");
    assert!(err.contains("still alive"), "{err}");
    assert_eq!(node_counters(&inst).len(), 1, "{err}");
    // Once it has left, releasing the instance removes the counter.
    drop(foreign);
    let r = uam_node::release_instance(&inst).unwrap();
    assert_eq!((r.alive, r.files_removed), (0, 1), "{r:?}");
    assert_eq!(node_counters(&inst), Vec::<PathBuf>::new());
}
