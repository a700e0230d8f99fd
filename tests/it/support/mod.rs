//! What the integration tests that start `uam` share: a private output folder and iceoryx2
//! instance per test (they run in parallel), running `uam`, reading its outputs.

#![allow(dead_code)] // each test file uses its own subset

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};

/// The `uam` under test, with the process binaries it starts built beside it first.
///
/// `cargo test` builds a package's own binaries for its integration tests, not those of other
/// workspace members: the plant, leader and follower processes, the test-only `uam-impostor`
/// and the example `my-follower`. Built once per test process, in the profile and target
/// directory of this `uam`, they are never missing on a fresh clone nor older than their
/// source (a no-op build when they are current).
pub fn uam_exe() -> &'static str {
    static BUILT: std::sync::OnceLock<()> = std::sync::OnceLock::new();
    BUILT.get_or_init(build_siblings);
    env!("CARGO_BIN_EXE_uam")
}

/// The packages whose binaries the tests start from beside `uam`, besides those `cargo test`
/// builds (uam, uam-gateway, uam-bridge-mavlink).
const SIBLINGS: [&str; 6] = [
    "uam-plant-process",
    "uam-leader",
    "uam-follower",
    "uam-impostor",
    "my-follower",
    "uam-ros2",
];

fn build_siblings() {
    let dir = Path::new(env!("CARGO_BIN_EXE_uam")).parent().unwrap();
    let cargo = std::env::var_os("CARGO").unwrap_or_else(|| "cargo".into());
    let mut c = Command::new(cargo);
    c.arg("build")
        .arg("--manifest-path")
        .arg(Path::new(env!("CARGO_MANIFEST_DIR")).join("Cargo.toml"));
    match dir.file_name().and_then(|n| n.to_str()) {
        Some("debug") => {}
        Some("release") => {
            c.arg("--release");
        }
        Some(p) => {
            c.args(["--profile", p]);
        }
        None => {}
    }
    // With `uam` in the build, the binaries get a workspace build's feature set.
    c.args(["-p", "uam"]);
    for p in SIBLINGS {
        c.args(["-p", p]);
    }
    if let Some(t) = dir.parent() {
        c.env("CARGO_TARGET_DIR", t);
    }
    let o = c.output().expect("cargo runs");
    assert!(
        o.status.success(),
        "building the process binaries beside uam failed:\n{}",
        String::from_utf8_lossy(&o.stderr)
    );
}

/// A test's output folder: a fresh, empty folder under the temporary directory, removed when
/// the test ends, passed or failed (the guard's drop runs while a failing test unwinds).
pub struct Scratch(PathBuf);

impl std::ops::Deref for Scratch {
    type Target = Path;
    fn deref(&self) -> &Path {
        &self.0
    }
}

impl AsRef<Path> for Scratch {
    fn as_ref(&self) -> &Path {
        &self.0
    }
}

impl AsRef<std::ffi::OsStr> for Scratch {
    fn as_ref(&self) -> &std::ffi::OsStr {
        self.0.as_os_str()
    }
}

impl Drop for Scratch {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

impl Scratch {
    /// `dir`, removed with everything in it when the guard drops (a folder a test's runs make).
    pub fn adopt(dir: PathBuf) -> Scratch {
        Scratch(dir)
    }
}

/// A fresh output folder for test `name` of this test process.
pub fn out_dir(name: &str) -> Scratch {
    let d = std::env::temp_dir().join(format!("uam-test-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap_or_else(|e| panic!("{}: {e}", d.display()));
    Scratch(d)
}

/// The iceoryx2 instance of test `name` of this test process.
pub fn instance(name: &str) -> String {
    format!("t{}_{name}", std::process::id())
}

pub fn uam(args: &[&str]) -> Output {
    Command::new(uam_exe())
        .args(args)
        .output()
        .expect("uam runs")
}

/// Starts `uam args...` with its output captured.
pub fn spawn(args: &[&str]) -> Child {
    Command::new(uam_exe())
        .args(args)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("uam runs")
}

pub fn check(o: &Output, what: &str) {
    assert!(
        o.status.success(),
        "{what} failed ({}):\nstdout:\n{}\nstderr:\n{}",
        o.status,
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
}

pub fn json(path: &Path) -> serde_json::Value {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    serde_json::from_str(&text).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

/// The data lines of a run's trajectory.csv (line k is tick k).
pub fn rows(dir: &Path) -> Vec<String> {
    let p = dir.join("trajectory.csv");
    let text = std::fs::read_to_string(&p).unwrap_or_else(|e| panic!("{}: {e}", p.display()));
    text.lines().skip(1).map(str::to_string).collect()
}

/// The pid a process printed on its `ready` line (in its log), waiting up to 30 s.
pub fn pid_of(out: &Path, name: &str) -> libc::pid_t {
    let log = out.join("logs").join(format!("{name}.log"));
    let ready = format!("ready {name} ");
    for _ in 0..3000 {
        // Only whole lines: the log is read while its process writes it.
        let pid = std::fs::read_to_string(&log).ok().and_then(|text| {
            text.split_inclusive('\n')
                .filter(|l| l.ends_with('\n'))
                .find_map(|l| l.trim_end().strip_prefix(&ready)?.parse().ok())
        });
        if let Some(pid) = pid {
            return pid;
        }
        std::thread::sleep(std::time::Duration::from_millis(10));
    }
    // What the run said instead, to tell a slow start from a failed one.
    let said = |p: &Path| std::fs::read_to_string(p).unwrap_or_else(|e| format!("({e})"));
    panic!(
        "{name} never became ready within 30 s; its log {}:\n{}\nthe run's logs/: {:?}",
        log.display(),
        said(&log),
        std::fs::read_dir(out.join("logs"))
            .map(|d| d.flatten().map(|e| e.file_name()).collect::<Vec<_>>())
            .unwrap_or_default()
    );
}

/// Files in /dev/shm whose names start with `prefix` (what a run left behind).
pub fn shm_files(prefix: &str) -> Vec<String> {
    std::fs::read_dir("/dev/shm")
        .map(|d| {
            d.flatten()
                .filter_map(|e| e.file_name().to_str().map(str::to_string))
                .filter(|n| n.starts_with(prefix))
                .collect()
        })
        .unwrap_or_default()
}

/// A block of `span` UDP ports on 127.0.0.1 that are free now, from a start of this test
/// binary's own (its pid) upwards, never the same block twice in one test process (tests run
/// in parallel threads), below the ephemeral range: a port some other process holds
/// would make a fake autopilot or a bridge fail to bind.
pub fn free_udp_block(span: u16) -> u16 {
    // Tests run in parallel threads: each call takes blocks no other call of this process
    // takes (a block free now is free for every thread until one binds it).
    static TAKEN: std::sync::atomic::AtomicU16 = std::sync::atomic::AtomicU16::new(0);
    assert!(span <= 100, "a block is 100 ports");
    let first = (std::process::id() % 100) as u16;
    let free = |base: u16| {
        (base..base + span).all(|p| std::net::UdpSocket::bind(("127.0.0.1", p)).is_ok())
    };
    std::iter::repeat_with(|| TAKEN.fetch_add(1, std::sync::atomic::Ordering::Relaxed))
        .take_while(|&k| k < 100)
        .map(|k| 20_000 + (first + k) % 100 * 100)
        .find(|&b| free(b))
        .expect("no free block of UDP ports in 20000-29999")
}

/// `bridge/examples/loopback.toml` with its ports moved to a block starting at `base`.
pub fn loopback_config_on(base: u16) -> String {
    let text = std::fs::read_to_string(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("bridge/examples/loopback.toml"),
    )
    .unwrap();
    let ports = [
        ("24540", 0),
        ("24541", 1),
        ("24600", 10),
        ("24601", 11),
        ("24602", 12),
        ("24610", 20),
        ("24611", 21),
        ("24612", 22),
    ];
    // Through placeholders: a new port may be one of the old numbers (base 24600 makes
    // 24540 into 24600), which a later replacement would move again.
    let mut out = text.clone();
    for (old, off) in ports {
        out = out.replace(old, &format!("<port{off}>"));
    }
    for (_, off) in ports {
        out = out.replace(&format!("<port{off}>"), &(base + off).to_string());
    }
    assert_ne!(out, text);
    out
}

/// One realtime run at a time in the whole test binary: two at once put two SCHED_FIFO plants on
/// the same pinned CPU, and each makes the other late (a miss that is neither test's doing).
/// Every test that starts a realtime run holds this while its run lives.
pub fn realtime_alone() -> std::sync::MutexGuard<'static, ()> {
    static REALTIME: std::sync::Mutex<()> = std::sync::Mutex::new(());
    REALTIME.lock().unwrap_or_else(|e| e.into_inner())
}
