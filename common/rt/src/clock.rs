//! The monotonic clock: `now_ns`, absolute sleeps, and the [`Clock`] a pacer runs on (the
//! real one or a fake for tests).

use std::cell::{Cell, RefCell};
use std::collections::VecDeque;

/// Errors of this module; none of them is raised on a per-cycle path except [`RtError::Sleep`].
#[derive(Debug, thiserror::Error)]
pub enum RtError {
    #[error("clock_nanosleep: {0}")]
    Sleep(std::io::Error),
    #[error("clock_nanosleep: interrupted {0} times in a row")]
    Interrupted(u32),
    #[error("invalid pacer: {0}")]
    Pacer(&'static str),
    #[error("unknown wait strategy '{0}' (expected sleep, spin, spin:NS or event)")]
    Strategy(String),
    #[error("latency stats: {0}")]
    Stats(String),
    #[error("latency stats file {path}: {source}")]
    Io {
        path: String,
        source: std::io::Error,
    },
    #[error("latency stats: {0}")]
    Json(#[from] serde_json::Error),
}

pub(crate) const NS_PER_S: u64 = 1_000_000_000;

/// How often an interrupted `clock_nanosleep` is resumed before giving up: a signal storm must
/// not turn a bounded sleep into an unbounded one.
pub(crate) const MAX_EINTR_RETRIES: u32 = 1000;

/// CLOCK_MONOTONIC in nanoseconds. System-wide, so stamps taken in different processes compare.
#[inline]
pub fn now_ns() -> u64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: `ts` is a valid out-pointer; CLOCK_MONOTONIC always exists on Linux.
    unsafe { libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut ts) };
    (ts.tv_sec as u64)
        .wrapping_mul(NS_PER_S)
        .wrapping_add(ts.tv_nsec as u64)
}

/// Sleeps until CLOCK_MONOTONIC reaches `t_ns` (absolute, so no drift accumulates), resuming
/// after signals at most [`MAX_EINTR_RETRIES`] times. Returns at once if `t_ns` has passed.
pub fn sleep_until_ns(t_ns: u64) -> Result<(), RtError> {
    let ts = libc::timespec {
        tv_sec: (t_ns / NS_PER_S) as libc::time_t,
        tv_nsec: (t_ns % NS_PER_S) as libc::c_long,
    };
    for _ in 0..MAX_EINTR_RETRIES {
        // SAFETY: valid timespec, null remainder is allowed with TIMER_ABSTIME.
        let rc = unsafe {
            libc::clock_nanosleep(
                libc::CLOCK_MONOTONIC,
                libc::TIMER_ABSTIME,
                &ts,
                std::ptr::null_mut(),
            )
        };
        match rc {
            0 => return Ok(()),
            libc::EINTR => continue,
            e => return Err(RtError::Sleep(std::io::Error::from_raw_os_error(e))),
        }
    }
    Err(RtError::Interrupted(MAX_EINTR_RETRIES))
}

/// A monotonic nanosecond clock the pacer can sleep on; [`FakeClock`] makes lateness testable.
pub trait Clock {
    fn now_ns(&self) -> u64;
    /// Blocks until `t_ns` (or returns at once if it has passed).
    fn sleep_until_ns(&self, t_ns: u64) -> Result<(), RtError>;
    /// Busy-waits until `t_ns`; bounded by `t_ns` itself.
    fn spin_until_ns(&self, t_ns: u64) {
        while self.now_ns() < t_ns {
            std::hint::spin_loop();
        }
    }
}

/// A shared clock: lets a test keep driving the [`FakeClock`] a [`crate::Pacer`] uses.
impl<C: Clock + ?Sized> Clock for &C {
    fn now_ns(&self) -> u64 {
        (**self).now_ns()
    }
    fn sleep_until_ns(&self, t_ns: u64) -> Result<(), RtError> {
        (**self).sleep_until_ns(t_ns)
    }
    fn spin_until_ns(&self, t_ns: u64) {
        (**self).spin_until_ns(t_ns)
    }
}

/// The real CLOCK_MONOTONIC.
#[derive(Debug, Clone, Copy, Default)]
pub struct MonotonicClock;

impl Clock for MonotonicClock {
    #[inline]
    fn now_ns(&self) -> u64 {
        now_ns()
    }
    fn sleep_until_ns(&self, t_ns: u64) -> Result<(), RtError> {
        sleep_until_ns(t_ns)
    }
}

/// A clock for tests: time moves only when told to. A sleep ends exactly at its target plus
/// the next queued wake-up delay (the scheduler's lateness), so tests script lateness exactly.
#[derive(Debug, Default)]
pub struct FakeClock {
    pub(crate) now: Cell<u64>,
    pub(crate) wake_delays: RefCell<VecDeque<u64>>,
}

impl FakeClock {
    pub fn new(start_ns: u64) -> FakeClock {
        FakeClock {
            now: Cell::new(start_ns),
            wake_delays: RefCell::new(VecDeque::new()),
        }
    }
    /// Simulates work (or a stall) taking `ns`.
    pub fn advance(&self, ns: u64) {
        self.now.set(self.now.get() + ns);
    }
    pub fn set(&self, t_ns: u64) {
        self.now.set(t_ns);
    }
    /// The next sleep wakes `ns` after its target.
    pub fn push_wake_delay(&self, ns: u64) {
        self.wake_delays.borrow_mut().push_back(ns);
    }
}

impl Clock for FakeClock {
    fn now_ns(&self) -> u64 {
        self.now.get()
    }
    fn sleep_until_ns(&self, t_ns: u64) -> Result<(), RtError> {
        let delay = self.wake_delays.borrow_mut().pop_front().unwrap_or(0);
        self.now.set(self.now.get().max(t_ns) + delay);
        Ok(())
    }
    fn spin_until_ns(&self, t_ns: u64) {
        self.now.set(self.now.get().max(t_ns));
    }
}
