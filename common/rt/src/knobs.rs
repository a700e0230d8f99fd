//! The real-time knobs (SCHED_FIFO, mlockall, affinity, timer slack) and what each gave.

use std::fmt;

use serde::{Deserialize, Serialize};

/// Scheduler settings a process asks for; each is optional and may be refused.
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct RtKnobs {
    /// SCHED_FIFO with this priority (1..=99).
    pub fifo_priority: Option<i32>,
    /// mlockall(MCL_CURRENT | MCL_FUTURE): no page faults in the loop.
    pub mlockall: bool,
    /// Pin the process to this CPU.
    pub cpu: Option<usize>,
    /// prctl(PR_SET_TIMERSLACK); 0 is sent as 1 ns because the kernel reads 0 as "default".
    /// SCHED_FIFO tasks have no slack anyway.
    pub timer_slack_ns: Option<u64>,
}

/// Outcome of one knob: applied, or refused with the OS error text (a warning, never fatal).
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct KnobResult {
    pub knob: String,
    pub applied: bool,
    pub error: Option<String>,
}

impl fmt::Display for KnobResult {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match &self.error {
            None => write!(f, "{}: applied", self.knob),
            Some(e) => write!(f, "{}: refused ({e})", self.knob),
        }
    }
}

pub(crate) fn knob(knob: String, rc: libc::c_int) -> KnobResult {
    if rc == 0 {
        KnobResult {
            knob,
            applied: true,
            error: None,
        }
    } else {
        KnobResult {
            knob,
            applied: false,
            error: Some(std::io::Error::last_os_error().to_string()),
        }
    }
}

/// A refused knob's error with what would grant it to a user who is not root.
fn with_remedy(mut r: KnobResult, remedy: &str) -> KnobResult {
    if let Some(e) = &mut r.error {
        e.push_str("; ");
        e.push_str(remedy);
    }
    r
}

/// Applies the requested knobs to the calling process (its main thread and threads created
/// afterwards), in the order affinity, timer slack, mlockall, SCHED_FIFO. Never panics.
/// The CPU the caller runs pinned to: the one `k` asked for, if `applied` says it was granted.
pub fn pinned_cpu(k: &RtKnobs, applied: &[KnobResult]) -> Option<usize> {
    let name = format!("cpu affinity {}", k.cpu?);
    applied
        .iter()
        .any(|r| r.applied && r.knob == name)
        .then_some(k.cpu?)
}

pub fn apply(k: &RtKnobs) -> Vec<KnobResult> {
    let mut out = Vec::new();
    if let Some(cpu) = k.cpu {
        let name = format!("cpu affinity {cpu}");
        // SAFETY: a zeroed cpu_set_t is an empty set; CPU_SET is bounds-checked below.
        let rc = unsafe {
            let mut set: libc::cpu_set_t = std::mem::zeroed();
            if cpu >= 8 * std::mem::size_of::<libc::cpu_set_t>() {
                *libc::__errno_location() = libc::EINVAL;
                -1
            } else {
                libc::CPU_SET(cpu, &mut set);
                libc::sched_setaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &set)
            }
        };
        out.push(knob(name, rc));
    }
    if let Some(ns) = k.timer_slack_ns {
        // SAFETY: PR_SET_TIMERSLACK takes an unsigned long by value.
        let rc =
            unsafe { libc::prctl(libc::PR_SET_TIMERSLACK, ns.max(1) as libc::c_ulong, 0, 0, 0) };
        out.push(knob(format!("timer slack {ns} ns"), rc));
    }
    if k.mlockall {
        // SAFETY: plain syscall.
        let rc = unsafe { libc::mlockall(libc::MCL_CURRENT | libc::MCL_FUTURE) };
        out.push(with_remedy(
            knob("mlockall".to_string(), rc),
            "without root: raise the memlock limit (`ulimit -l unlimited`, or `memlock` in \
             /etc/security/limits.conf), or give the binary CAP_IPC_LOCK",
        ));
    }
    if let Some(prio) = k.fifo_priority {
        let param = libc::sched_param {
            sched_priority: prio,
        };
        // SAFETY: valid sched_param pointer.
        let rc = unsafe { libc::sched_setscheduler(0, libc::SCHED_FIFO, &param) };
        out.push(with_remedy(
            knob(format!("SCHED_FIFO priority {prio}"), rc),
            "without root: an rtprio limit of at least the priority (`ulimit -r 99`, or \
             `rtprio` in /etc/security/limits.conf), or \
             `sudo setcap cap_sys_nice+ep` on the binary; --no-rt runs without",
        ));
    }
    out
}
