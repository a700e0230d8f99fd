//! The child processes: spawning with their log and ready/progress lines, exits, signals.

use std::fs::OpenOptions;
use std::io::{BufRead, BufReader, Write};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::sync::mpsc::Sender;
use std::time::{Duration, Instant};

use anyhow::{Context, Result};

/// A fresh instance name: pid and time, so parallel and successive runs never share one.
pub(super) fn fresh_instance() -> String {
    let t = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_nanos())
        .unwrap_or(0);
    format!("r{}_{:x}", std::process::id(), (t % (1 << 40)) as u64)
}

pub(super) enum Event {
    Ready(usize),
    /// The plant's heartbeat: ticks done.
    Progress(u64),
}

pub(super) struct Proc {
    /// plant | leader | follower | gateway.
    pub(super) role: String,
    /// The binary (its log is `logs/<name>.log`).
    pub(super) name: String,
    /// What ran in this slot: the built-in binary or a replacement, with its own arguments.
    pub(super) command: String,
    pub(super) child: Child,
    pub(super) log: PathBuf,
    pub(super) stats: PathBuf,
    pub(super) exit: Option<(ExitStatus, f64)>,
    pub(super) ready: bool,
    /// A gateway that has been told to stop (the run is over).
    pub(super) ready_to_stop: bool,
}

pub(super) fn describe(status: &ExitStatus) -> String {
    use std::os::unix::process::ExitStatusExt;
    match (status.code(), status.signal()) {
        (Some(c), _) => format!("exit status {c}"),
        (None, Some(s)) => format!(
            "killed by signal {s}{}",
            if s == libc::SIGKILL {
                " (SIGKILL)"
            } else if s == libc::SIGTERM {
                " (SIGTERM)"
            } else if s == libc::SIGSEGV {
                " (SIGSEGV)"
            } else {
                ""
            }
        ),
        _ => status.to_string(),
    }
}

/// The last non-empty line of a process's log (its one-line error, usually).
pub(super) fn last_line(path: &Path) -> String {
    std::fs::read_to_string(path)
        .ok()
        .and_then(|s| {
            s.lines()
                .rev()
                .find(|l| !l.trim().is_empty() && !l.starts_with("progress"))
                .map(str::to_string)
        })
        .unwrap_or_default()
}

pub(super) fn spawn(
    i: usize,
    bin: &Path,
    args: &[String],
    log: &Path,
    events: Sender<Event>,
) -> Result<Child> {
    let err = OpenOptions::new()
        .create(true)
        .append(true)
        .open(log)
        .with_context(|| format!("{}", log.display()))?;
    let mut cmd = Command::new(bin);
    // Every process of the run, a replacement too, works under the launcher's iceoryx2 root.
    cmd.args(args)
        .env(uam_node::root::ROOT_ENV, uam_node::root::user_root())
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(err);
    // A launcher that dies (kill -9, a crash) must not leave its processes flying on their
    // own: each child gets SIGTERM when the launcher's thread that started it exits.
    // SAFETY: prctl(2) is async-signal-safe; this runs in the child between fork and exec.
    unsafe {
        use std::os::unix::process::CommandExt;
        cmd.pre_exec(|| {
            if libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGTERM) == -1 {
                return Err(std::io::Error::last_os_error());
            }
            Ok(())
        });
    }
    let mut child = cmd
        .spawn()
        .with_context(|| format!("starting {}", bin.display()))?;
    let out = child.stdout.take().context("child stdout")?;
    let mut logf = OpenOptions::new()
        .create(true)
        .append(true)
        .open(log)
        .with_context(|| format!("{}", log.display()))?;
    // Reads the child's stdout: `ready` and `progress` lines are events, everything goes to
    // its log.
    std::thread::spawn(move || {
        for line in BufReader::new(out).lines() {
            let Ok(line) = line else { break };
            // One write per line: the child's stderr appends to the same log, and a line
            // written in two pieces (text, then its newline) let a stderr line in between.
            let _ = logf.write_all(format!("{line}\n").as_bytes());
            let ev = if line.starts_with("ready ") {
                Some(Event::Ready(i))
            } else {
                line.strip_prefix("progress ")
                    .map(|t| Event::Progress(t.trim().parse().unwrap_or(0)))
            };
            if let Some(ev) = ev {
                if events.send(ev).is_err() {
                    break;
                }
            }
        }
    });
    Ok(child)
}

pub(super) fn signal_all(procs: &[Proc], sig: libc::c_int) {
    for p in procs.iter().filter(|p| p.exit.is_none()) {
        // SAFETY: plain kill(2) on a child we started and have not reaped.
        unsafe { libc::kill(p.child.id() as libc::pid_t, sig) };
    }
}

/// Reaps exited children; returns the index of one that just exited.
pub(super) fn poll_exits(procs: &mut [Proc], t0: Instant) -> Vec<usize> {
    let mut out = Vec::new();
    for (i, p) in procs.iter_mut().enumerate() {
        if p.exit.is_none() {
            if let Ok(Some(st)) = p.child.try_wait() {
                p.exit = Some((st, t0.elapsed().as_secs_f64()));
                out.push(i);
            }
        }
    }
    out
}

/// SIGTERM to every live child, then SIGKILL after `grace`.
pub(super) fn tear_down(procs: &mut [Proc], t0: Instant, grace: Duration) {
    signal_all(procs, libc::SIGTERM);
    let until = Instant::now() + grace;
    while procs.iter().any(|p| p.exit.is_none()) && Instant::now() < until {
        poll_exits(procs, t0);
        std::thread::sleep(Duration::from_millis(10));
    }
    signal_all(procs, libc::SIGKILL);
    for p in procs.iter_mut().filter(|p| p.exit.is_none()) {
        if let Ok(st) = p.child.wait() {
            p.exit = Some((st, t0.elapsed().as_secs_f64()));
        }
    }
}
