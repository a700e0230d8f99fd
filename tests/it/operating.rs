//! Operating uam: an installed uam finds its processes on PATH, several users' runs coexist,
//! the disk budget, the instance listing.

use crate::support;

use std::path::{Path, PathBuf};
use std::process::Command;

use support::*;

/// The directory cargo built the process binaries into (beside `uam`).
fn built_dir() -> PathBuf {
    Path::new(uam_exe()).parent().unwrap().to_path_buf()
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
    std::fs::copy(uam_exe(), lone.join("uam")).unwrap();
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
    assert!(
        text.contains(&bin.join("uam-plant").display().to_string()),
        "{text}"
    );
    assert_eq!(rows(&cwd.join("o")).len(), 200);
    let _ = std::fs::remove_dir_all(&root);
}

/// Whether this test process runs as root (the tests that switch users or mount need it).
fn is_root() -> bool {
    // SAFETY: geteuid(2) cannot fail.
    unsafe { libc::geteuid() == 0 }
}

/// The uid and gid of an unprivileged user for the tests, created with useradd if missing.
fn test_user() -> Option<(u32, u32)> {
    let name = "uam-ci";
    let ids = || -> Option<(u32, u32)> {
        let id = |flag: &str| -> Option<u32> {
            let o = Command::new("id").args([flag, name]).output().ok()?;
            String::from_utf8_lossy(&o.stdout).trim().parse().ok()
        };
        Some((id("-u")?, id("-g")?))
    };
    if ids().is_none() {
        let o = Command::new("useradd")
            .args([
                "--system",
                "--no-create-home",
                "--shell",
                "/usr/sbin/nologin",
                name,
            ])
            .output();
        match o {
            Ok(o) if o.status.success() => {}
            // Another test process may have created it meanwhile.
            Ok(o) if ids().is_some() => drop(o),
            other => {
                eprintln!("\n*** SKIPPED: useradd {name} failed: {other:?}\n");
                return None;
            }
        }
    }
    ids()
}

/// Root's runs and an unprivileged user's, one after the other and at once: each user's
/// iceoryx2 files live under a root of their own, so none is refused, and each run writes
/// its own complete results.
#[test]
fn root_and_a_user_run_side_by_side() {
    if !is_root() {
        eprintln!(
            "\n*** SKIPPED: root_and_a_user_run_side_by_side needs root (it switches users)\n"
        );
        return;
    }
    let Some((uid, gid)) = test_user() else {
        return;
    };
    use std::os::unix::fs::{chown, PermissionsExt};
    use std::os::unix::process::CommandExt;
    let root = out_dir("users");
    // The user's own iceoryx2 root, which the user's runs create: gone after the test unless
    // it was there before.
    let mine = Path::new("/tmp").join(format!("uam-{uid}"));
    let _made = (!mine.exists()).then(|| support::Scratch::adopt(mine.clone()));
    // Binaries and folders the user can reach (the build tree may not be).
    let bin = root.join("bin");
    std::fs::create_dir_all(&bin).unwrap();
    for b in ["uam", "uam-plant", "uam-leader", "uam-follower"] {
        std::fs::copy(built_dir().join(b), bin.join(b)).unwrap();
    }
    for d in [&*root, bin.as_path()] {
        std::fs::set_permissions(d, std::fs::Permissions::from_mode(0o755)).unwrap();
    }
    let start = |who: &str, as_user: bool| {
        let out = root.join(who);
        std::fs::create_dir_all(&out).unwrap();
        if as_user {
            chown(&out, Some(uid), Some(gid)).unwrap();
        }
        let mut c = Command::new(bin.join("uam"));
        c.args(["run", "--duration", "0.3", "--no-plot", "--out"])
            .arg(&out)
            .args(["--instance", &instance(who)])
            .env_remove("XDG_RUNTIME_DIR")
            .env_remove(uam_node::root::ROOT_ENV)
            .env("HOME", &out);
        if as_user {
            c.uid(uid).gid(gid);
        }
        (
            out,
            c.stdout(std::process::Stdio::piped())
                .stderr(std::process::Stdio::piped())
                .spawn()
                .unwrap(),
        )
    };
    let finish = |(out, child): (PathBuf, std::process::Child), what: &str| {
        check(&child.wait_with_output().unwrap(), what);
        assert_eq!(rows(&out).len(), 300, "{what}: rows");
        assert!(out.join("summary.json").is_file(), "{what}: no summary");
    };
    finish(start("root1", false), "root's run");
    finish(start("user1", true), "the user's run after root's");
    let (a, b) = (start("root2", false), start("user2", true));
    finish(a, "root's run beside the user's");
    finish(b, "the user's run beside root's");
    let m = std::fs::metadata(&mine).expect("the user's own iceoryx2 root");
    use std::os::unix::fs::MetadataExt;
    assert_eq!(
        (m.uid(), m.mode() & 0o777),
        (uid, 0o700),
        "{}",
        mine.display()
    );
    let _ = std::fs::remove_dir_all(&root);
}

/// A run whose output cannot fit is refused before it starts, in one line naming the estimate,
/// the free space and the remedy.
#[test]
fn a_run_too_big_for_the_disk_is_refused_at_once() {
    let out = out_dir("huge");
    let o = uam(&["sim", "--duration", "1e9", "--out", out.to_str().unwrap()]);
    assert!(!o.status.success(), "a 1e9 s sim started");
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(err.trim().lines().count(), 1, "not one line: {err}");
    for w in [
        "would write about",
        "PB",
        "free",
        "--duration",
        "--log-every",
    ] {
        assert!(err.contains(w), "no `{w}` in: {err}");
    }
    assert!(!out.join("trajectory.csv").exists(), "it started writing");
}

/// Filling the output disk during a run (a 2 MB tmpfs): the run stops with a one-line error
/// saying so, trajectory.csv holds only complete rows, and the summaries and reports are
/// whole (the space held back is given to them); no half-written MCAP log stays.
#[test]
fn a_full_disk_stops_the_run_cleanly() {
    full_disk("run");
}

/// The same for `uam sim`, whose MCAP log is written while the rows are: it is whole or
/// absent, and does not take the space held back for the summary.
#[test]
fn a_full_disk_stops_uam_sim_cleanly() {
    full_disk("sim");
}

/// `uam CMD` (run or sim) of 5 s into a 2 MB tmpfs.
fn full_disk(cmd: &str) {
    if !is_root() {
        eprintln!(
            "\n*** SKIPPED: a_full_disk_stops_the_run_cleanly needs root (it mounts a tmpfs)\n"
        );
        return;
    }
    let mnt = out_dir(&format!("fulldisk-{cmd}"));
    std::fs::create_dir_all(&mnt).unwrap();
    let m = Command::new("mount")
        .args(["-t", "tmpfs", "-o", "size=2m", "tmpfs"])
        .arg(&mnt)
        .output()
        .unwrap();
    if !m.status.success() {
        eprintln!(
            "\n*** SKIPPED: mounting a tmpfs failed: {}\n",
            String::from_utf8_lossy(&m.stderr)
        );
        return;
    }
    // Unmounted when the test ends, passed or failed (before `mnt` is removed).
    struct Umount<'a>(&'a Path);
    impl Drop for Umount<'_> {
        fn drop(&mut self) {
            let _ = Command::new("umount").arg(self.0).status();
        }
    }
    let _mounted = Umount(&mnt);
    let out = mnt.join("run");
    let inst = instance("fulldisk");
    let mut args = vec![cmd, "--duration", "5", "--no-plot", "--no-disk-check"];
    if cmd == "run" {
        args.extend(["--instance", &inst]);
    }
    args.extend(["--out", out.to_str().unwrap()]);
    let o = uam(&args);
    let files = |f: &str| std::fs::read_to_string(out.join(f));
    let (csv, summary, processes) = (
        files("trajectory.csv"),
        files("summary.json"),
        files("processes.json"),
    );
    // Whether the MCAP fits depends on when the disk filled.
    // Either way it is whole and valid, or absent; never half-written.
    let mcap = out.join("run.mcap");
    let mcap = mcap
        .exists()
        .then(|| uam::mcap_log::count_messages(&mcap).map_err(|e| format!("{e:#}")));
    let partial = out.join(".run.mcap.partial").exists();
    let reserve = out.join(".uam-reserve").exists();
    assert!(!o.status.success(), "a run on a full disk succeeded");
    let err = String::from_utf8_lossy(&o.stderr);
    let errors: Vec<&str> = err.lines().filter(|l| l.starts_with("error")).collect();
    assert_eq!(errors.len(), 1, "{err}");
    assert!(errors[0].contains("output disk is full"), "{err}");
    let csv = csv.expect("trajectory.csv");
    assert!(csv.ends_with('\n'), "a partial row stayed");
    let mut lines = csv.lines();
    let width = lines.next().unwrap().split(',').count();
    let rows: Vec<&str> = lines.collect();
    assert!(
        !rows.is_empty() && rows.len() < 5000,
        "{} rows on a 2 MB disk",
        rows.len()
    );
    for (k, r) in rows.iter().enumerate() {
        assert_eq!(r.split(',').count(), width, "row {k} is incomplete");
        assert!(
            r.split(',').all(|v| v.parse::<f64>().is_ok()),
            "row {k}: {r}"
        );
    }
    for (name, text) in [("summary.json", summary), ("processes.json", processes)] {
        if cmd == "sim" && name == "processes.json" {
            continue;
        }
        let text = text.unwrap_or_else(|e| panic!("{name}: {e}"));
        serde_json::from_str::<serde_json::Value>(&text)
            .unwrap_or_else(|e| panic!("{name} is not whole: {e}"));
    }
    if let Some(counts) = mcap {
        let counts = counts.unwrap_or_else(|e| panic!("a run.mcap that is not whole stayed: {e}"));
        assert!(!counts.is_empty(), "an empty run.mcap stayed");
    }
    assert!(!partial, "a half-written MCAP stayed");
    assert!(!reserve, "the reserve file stayed");
}

/// `uam ls --json INSTANCE...` as JSON.
fn ls(args: &[&str]) -> Vec<serde_json::Value> {
    let mut all = vec!["ls", "--json"];
    all.extend_from_slice(args);
    let o = uam(&all);
    check(&o, "uam ls");
    serde_json::from_slice::<serde_json::Value>(&o.stdout)
        .expect("uam ls --json prints JSON")
        .as_array()
        .expect("an array")
        .clone()
}

/// Two runs started in parallel are listed with their processes' pids; after a kill -9 of one
/// launcher and its children that run shows dead, and `--clean` removes what it left (its
/// entry, dead nodes, the node counter in /dev/shm) while the other run goes on.
#[test]
fn ls_lists_parallel_runs_and_cleans_a_killed_one() {
    let _rt = support::realtime_alone();
    let (ia, ib) = (instance("ls_a"), instance("ls_b"));
    let (oa, ob) = (out_dir("ls-a"), out_dir("ls-b"));
    let start = |inst: &str, out: &Path| {
        spawn(&[
            "run",
            "--mode",
            "realtime",
            "--no-rt",
            "--duration",
            "4",
            "--no-plot",
            "--instance",
            inst,
            "--out",
            out.to_str().unwrap(),
        ])
    };
    let (a, mut b) = (start(&ia, &oa), start(&ib, &ob));
    let pids_a: Vec<i32> = ["uam-plant", "uam-leader", "uam-follower"]
        .iter()
        .map(|n| pid_of(&oa, n))
        .collect();
    let pids_b: Vec<i32> = ["uam-plant", "uam-leader", "uam-follower"]
        .iter()
        .map(|n| pid_of(&ob, n))
        .collect();
    let listed = ls(&[&ia, &ib]);
    let find = |rows: &[serde_json::Value], inst: &str| {
        rows.iter()
            .find(|r| r["instance"] == inst)
            .cloned()
            .unwrap_or_else(|| panic!("{inst} not listed: {rows:?}"))
    };
    for (inst, pids, pid, out) in [(&ia, &pids_a, a.id(), &oa), (&ib, &pids_b, b.id(), &ob)] {
        let r = find(&listed, inst);
        assert_eq!(r["state"], "alive", "{r}");
        assert_eq!(r["launcher_pid"], pid, "{r}");
        assert_eq!(r["mode"], "realtime", "{r}");
        assert_eq!(r["scenario"], "study1", "{r}");
        assert_eq!(r["out"], out.display().to_string(), "{r}");
        let listed_pids: Vec<i64> = r["processes"]
            .as_array()
            .unwrap()
            .iter()
            .map(|p| p["pid"].as_i64().unwrap())
            .collect();
        assert_eq!(
            listed_pids,
            pids.iter().map(|&p| p as i64).collect::<Vec<_>>(),
            "{r}"
        );
    }
    // SAFETY: kill(2) of processes this test started (the launcher) and its children.
    unsafe {
        libc::kill(b.id() as i32, libc::SIGKILL);
        for &p in &pids_b {
            libc::kill(p, libc::SIGKILL);
        }
    }
    let _ = b.wait();
    std::thread::sleep(std::time::Duration::from_millis(200));
    let after = ls(&[&ia, &ib]);
    assert_eq!(find(&after, &ib)["state"], "dead", "{after:?}");
    assert_eq!(find(&after, &ia)["state"], "alive", "{after:?}");
    let cleaned = ls(&["--clean", &ib]);
    assert_eq!(find(&cleaned, &ib)["cleaned"], true, "{cleaned:?}");
    let left = ls(&[&ib]);
    assert!(left.is_empty(), "{ib} still listed after --clean: {left:?}");
    let shm_left: Vec<String> = std::fs::read_dir("/dev/shm")
        .unwrap()
        .flatten()
        .filter_map(|f| f.file_name().into_string().ok())
        .filter(|n| n.starts_with(&format!("uam_{ib}_")))
        .collect();
    assert!(shm_left.is_empty(), "left in /dev/shm: {shm_left:?}");
    check(
        &a.wait_with_output().unwrap(),
        "the run beside the killed one",
    );
    assert!(ls(&[&ia]).is_empty(), "{ia} still listed after it ended");
    let _ = std::fs::remove_dir_all(&oa);
    let _ = std::fs::remove_dir_all(&ob);
}
