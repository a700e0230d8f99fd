//! Absolute-deadline pacing with phase offsets and overrun skipping: [`Pacer`].

use std::fmt;
use std::str::FromStr;

use serde::{Deserialize, Serialize};

use crate::clock::{Clock, MonotonicClock, RtError};

/// Default spin window of [`WaitStrategy::SpinThenSleep`]: above the measured p99 sleep
/// lateness here (40-70 us), so the spin usually absorbs the wake-up jitter.
pub const DEFAULT_SPIN_NS: u64 = 100_000;

/// How a loop waits for its next deadline.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(into = "String", try_from = "String")]
pub enum WaitStrategy {
    /// `clock_nanosleep(TIMER_ABSTIME)` to the deadline.
    Sleep,
    /// Sleep to `spin_ns` before the deadline, then busy-wait: trades a core for less jitter.
    SpinThenSleep { spin_ns: u64 },
    /// Block on an event (the iceoryx2 listener's descriptor, ppoll) driven by the caller via
    /// [`Pacer::wait_event`], bounded by a timeout; [`Pacer::wait`] sleeps instead.
    Event,
}

impl fmt::Display for WaitStrategy {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            WaitStrategy::Sleep => f.write_str("sleep"),
            WaitStrategy::SpinThenSleep { spin_ns } if *spin_ns == DEFAULT_SPIN_NS => {
                f.write_str("spin")
            }
            WaitStrategy::SpinThenSleep { spin_ns } => write!(f, "spin:{spin_ns}"),
            WaitStrategy::Event => f.write_str("event"),
        }
    }
}

impl FromStr for WaitStrategy {
    type Err = RtError;
    /// `sleep`, `spin` (100 us window), `spin:NS`, `event`.
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s {
            "sleep" => Ok(WaitStrategy::Sleep),
            "spin" => Ok(WaitStrategy::SpinThenSleep {
                spin_ns: DEFAULT_SPIN_NS,
            }),
            "event" => Ok(WaitStrategy::Event),
            _ => match s.strip_prefix("spin:").map(str::parse::<u64>) {
                Some(Ok(spin_ns)) => Ok(WaitStrategy::SpinThenSleep { spin_ns }),
                _ => Err(RtError::Strategy(s.to_string())),
            },
        }
    }
}

impl From<WaitStrategy> for String {
    fn from(w: WaitStrategy) -> String {
        w.to_string()
    }
}

impl TryFrom<String> for WaitStrategy {
    type Error = RtError;
    fn try_from(s: String) -> Result<Self, Self::Error> {
        s.parse()
    }
}

/// One cycle as the pacer saw it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct PacerTick {
    /// Cycle index k: deadline = epoch + offset + k * period. Skipped cycles leave gaps.
    pub cycle: u64,
    pub deadline_ns: u64,
    /// When the wait returned.
    pub woke_ns: u64,
    /// `woke_ns - deadline_ns`; negative only if an event woke the loop before its deadline.
    pub lateness_ns: i64,
    /// Whole cycles dropped before this one because the loop fell more than a period behind.
    pub skipped: u64,
    /// The wait began after the deadline had already passed (the previous cycle overran).
    pub overrun: bool,
    /// [`Pacer::wait_event`] only: whether the event came before its bound.
    pub event: Option<bool>,
}

/// Fixed-rate loop on absolute deadlines `epoch + offset + k * period`.
///
/// Processes that share `epoch_ns` (CLOCK_MONOTONIC is system-wide) keep a fixed phase: the
/// plant uses offset 0, controllers a fixed offset after it. A late cycle runs at once; if the
/// loop fell a whole period or more behind, the missed cycles are skipped (counted) instead of
/// run back to back, so an overrun never turns into a burst.
#[derive(Debug)]
pub struct Pacer<C: Clock = MonotonicClock> {
    pub(crate) clock: C,
    pub(crate) period_ns: u64,
    pub(crate) offset_ns: u64,
    pub(crate) epoch_ns: u64,
    pub(crate) strategy: WaitStrategy,
    pub(crate) next_cycle: u64,
    pub(crate) last_cycle: Option<u64>,
    pub(crate) cycles: u64,
    pub(crate) overruns: u64,
    pub(crate) skipped: u64,
}

impl<C: Clock> Pacer<C> {
    /// The first cycle is the first deadline not before the clock's current time.
    pub fn new(
        clock: C,
        period_ns: u64,
        offset_ns: u64,
        epoch_ns: u64,
        strategy: WaitStrategy,
    ) -> Result<Self, RtError> {
        if period_ns == 0 {
            return Err(RtError::Pacer("period must be positive"));
        }
        if offset_ns >= period_ns {
            return Err(RtError::Pacer("phase offset must be below the period"));
        }
        let base = epoch_ns.saturating_add(offset_ns);
        let now = clock.now_ns();
        let next_cycle = if now > base {
            (now - base).div_ceil(period_ns)
        } else {
            0
        };
        Ok(Pacer {
            clock,
            period_ns,
            offset_ns,
            epoch_ns,
            strategy,
            next_cycle,
            last_cycle: None,
            cycles: 0,
            overruns: 0,
            skipped: 0,
        })
    }

    pub fn clock(&self) -> &C {
        &self.clock
    }
    pub fn period_ns(&self) -> u64 {
        self.period_ns
    }
    pub fn offset_ns(&self) -> u64 {
        self.offset_ns
    }
    pub fn epoch_ns(&self) -> u64 {
        self.epoch_ns
    }
    pub fn strategy(&self) -> WaitStrategy {
        self.strategy
    }
    pub fn deadline_of(&self, cycle: u64) -> u64 {
        self.epoch_ns
            .saturating_add(self.offset_ns)
            .saturating_add(cycle.saturating_mul(self.period_ns))
    }
    /// Deadline of the next cycle before any skipping.
    pub fn next_deadline_ns(&self) -> u64 {
        self.deadline_of(self.next_cycle)
    }
    /// Cycles run, cycles whose wait began late, cycles skipped, sleeps that failed (the pacer
    /// then spun to the deadline instead).
    pub fn cycles(&self) -> u64 {
        self.cycles
    }
    pub fn overruns(&self) -> u64 {
        self.overruns
    }
    pub fn skipped(&self) -> u64 {
        self.skipped
    }

    /// Picks this cycle's deadline at time `now`, skipping whole missed periods.
    pub(crate) fn target(&mut self, now: u64) -> (u64, u64, u64, bool) {
        let mut cycle = self.next_cycle;
        let mut deadline = self.deadline_of(cycle);
        let mut skipped = 0;
        if now >= deadline.saturating_add(self.period_ns) {
            skipped = (now - deadline) / self.period_ns;
            cycle += skipped;
            deadline = self.deadline_of(cycle);
        }
        (cycle, deadline, skipped, now > deadline)
    }

    pub(crate) fn finish(
        &mut self,
        cycle: u64,
        deadline: u64,
        skipped: u64,
        overrun: bool,
        event: Option<bool>,
    ) -> PacerTick {
        let woke = self.clock.now_ns();
        self.next_cycle = cycle + 1;
        self.last_cycle = Some(cycle);
        self.cycles += 1;
        self.skipped += skipped;
        self.overruns += u64::from(overrun);
        PacerTick {
            cycle,
            deadline_ns: deadline,
            woke_ns: woke,
            lateness_ns: (woke as i128 - deadline as i128).clamp(i64::MIN as i128, i64::MAX as i128)
                as i64,
            skipped,
            overrun,
            event,
        }
    }

    pub(crate) fn sleep_or_spin(&mut self, t_ns: u64) {
        // A refused sleep (never seen: clock_nanosleep on CLOCK_MONOTONIC fails only on a
        // bad argument) still meets the deadline by spinning.
        if self.clock.sleep_until_ns(t_ns).is_err() {
            self.clock.spin_until_ns(t_ns);
        }
    }

    /// Waits for the next deadline with the pacer's strategy ([`WaitStrategy::Event`] sleeps
    /// here; use [`Pacer::wait_event`] for it).
    pub fn wait(&mut self) -> PacerTick {
        let now = self.clock.now_ns();
        let (cycle, deadline, skipped, overrun) = self.target(now);
        if !overrun {
            match self.strategy {
                WaitStrategy::Sleep | WaitStrategy::Event => self.sleep_or_spin(deadline),
                WaitStrategy::SpinThenSleep { spin_ns } => {
                    let wake = deadline.saturating_sub(spin_ns);
                    if wake > now {
                        self.sleep_or_spin(wake);
                    }
                    self.clock.spin_until_ns(deadline);
                }
            }
        }
        self.finish(cycle, deadline, skipped, overrun, None)
    }

    /// Event-driven wait: `wait(deadline_ns, bound_ns)` must block until its event arrives or
    /// CLOCK_MONOTONIC reaches `bound_ns` (= deadline + period / 2), returning whether the event
    /// came; when `bound_ns` has already passed it must only poll. The deadline is where the
    /// event is expected (the plant's tick plus this pacer's offset), so lateness measures the
    /// publish-notify-wake chain. The wake-up is booked to the cycle whose deadline is nearest
    /// (never before the previous tick's; cycles passed over count as skipped).
    ///
    /// `ipc::Rx::wait_event` bounds the wait with ppoll(2) on the listener's descriptor:
    /// iceoryx2's own bounded waits round up (WaitSet: epoll, whole milliseconds;
    /// `Listener::timed_wait`: SO_RCVTIMEO, jiffies — a 100 us timeout measured 8 ms here).
    pub fn wait_event<F: FnOnce(u64, u64) -> bool>(&mut self, wait: F) -> PacerTick {
        let now = self.clock.now_ns();
        let (cycle, deadline, skipped, overrun) = self.target(now);
        let bound = deadline.saturating_add(self.period_ns / 2);
        let got = wait(deadline, bound);
        // An event wake belongs to the cycle whose deadline is nearest (a wake exactly at the
        // bound stays in its own cycle). Booking it to the cycle the wait was for instead would
        // lock the loop one cycle behind after an overlong wait (a stall, or a timeout the kernel
        // rounded up: iceoryx2's `Listener::timed_wait` uses SO_RCVTIMEO, counted in jiffies),
        // or one cycle ahead after a stale pending event, for good.
        let woke = self.clock.now_ns();
        let base = self.epoch_ns.saturating_add(self.offset_ns);
        let nearest = woke
            .saturating_sub(base)
            .saturating_add(self.period_ns / 2)
            .saturating_sub(1)
            / self.period_ns;
        // Never before the previous tick's cycle: a second event within one cycle repeats it.
        let nearest = match self.last_cycle {
            Some(last) => nearest.max(last),
            None => nearest,
        };
        let skipped = skipped + nearest.saturating_sub(cycle);
        self.finish(
            nearest,
            self.deadline_of(nearest),
            skipped,
            overrun,
            Some(got),
        )
    }
}
