//! How a process is clocked ([`Mode`]) and how a lockstep process waits for its next
//! message ([`Poller`]).

use std::fmt::Debug;

use iceoryx2::prelude::*;

use crate::transport::Rx;

/// How the processes are clocked (docs/ARCHITECTURE.md).
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, clap::ValueEnum)]
#[serde(rename_all = "lowercase")]
pub enum Mode {
    /// The plant is the clock: each tick waits (bounded) for both answers. Deterministic.
    Lockstep,
    /// Each process on its own absolute-deadline loop; latest-value, non-blocking reads.
    Realtime,
}

impl Mode {
    pub fn name(self) -> &'static str {
        match self {
            Mode::Lockstep => "lockstep",
            Mode::Realtime => "realtime",
        }
    }
}

/// How a lockstep process waits for its next message: spin (yielding the core, since three
/// busy-polling processes on two cores starve each other) for `spin_ns`, then sleep in steps
/// of `sleep_ns`, or block on the wake-up event when the port has a listener.
#[derive(Debug, Clone, Copy)]
pub struct Poller {
    pub spin_ns: u64,
    pub sleep_ns: u64,
    idle_since: Option<u64>,
}

/// Longer than the plant's step (65-100 us), so a controller is still spinning when the next
/// state comes; measured best of 20-1000 us here (docs/ARCHITECTURE.md, "Processes and timing").
pub const LOCKSTEP_SPIN_NS: u64 = 150_000;
pub const LOCKSTEP_SLEEP_NS: u64 = 20_000;

impl Poller {
    pub fn new(spin_ns: u64, sleep_ns: u64) -> Poller {
        Poller {
            spin_ns,
            sleep_ns,
            idle_since: None,
        }
    }
    /// A message arrived: the next wait starts spinning again.
    pub fn reset(&mut self) {
        self.idle_since = None;
    }
    /// One bounded wait step: returns by `deadline_ns` at the latest.
    pub fn idle<T: Debug + ZeroCopySend + Copy + 'static>(
        &mut self,
        rx: Option<&Rx<T>>,
        deadline_ns: u64,
    ) {
        let now = uam_rt::now_ns();
        let since = *self.idle_since.get_or_insert(now);
        if now >= deadline_ns {
            return;
        }
        if let Some(rx) = rx.filter(|r| r.has_listener()) {
            let wait = (deadline_ns - now).min(10_000_000);
            rx.wait_event(std::time::Duration::from_nanos(wait));
        } else if now - since < self.spin_ns {
            std::thread::yield_now();
        } else {
            let _ = uam_rt::sleep_until_ns((now + self.sleep_ns).min(deadline_ns));
        }
    }
}
