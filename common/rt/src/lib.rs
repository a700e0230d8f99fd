//! Real-time support: the monotonic clock, absolute-deadline pacing with phase
//! offsets and overrun skipping, the real-time knobs, and the per-process latency statistics
//! that each process hands to the launcher at the end of a run.
//!
//! Everything called once per cycle ([`Pacer::wait`], [`Pacer::wait_event`], the `record_*`
//! methods of [`LatencyStats`]) allocates nothing and blocks at most until a deadline the caller
//! chose. Definitions of every reported number: `docs/ARCHITECTURE.md`, "Deadline report".

use std::cell::{Cell, RefCell};
use std::collections::VecDeque;
use std::fmt;
use std::path::Path;
use std::str::FromStr;

use hdrhistogram::serialization::{Deserializer, Serializer, V2Serializer};
use hdrhistogram::Histogram;
use serde::{Deserialize, Serialize};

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

const NS_PER_S: u64 = 1_000_000_000;

/// How often an interrupted `clock_nanosleep` is resumed before giving up: a signal storm must
/// not turn a bounded sleep into an unbounded one.
const MAX_EINTR_RETRIES: u32 = 1000;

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

/// A shared clock: lets a test keep driving the [`FakeClock`] a [`Pacer`] uses.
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
    now: Cell<u64>,
    wake_delays: RefCell<VecDeque<u64>>,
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
    clock: C,
    period_ns: u64,
    offset_ns: u64,
    epoch_ns: u64,
    strategy: WaitStrategy,
    next_cycle: u64,
    last_cycle: Option<u64>,
    cycles: u64,
    overruns: u64,
    skipped: u64,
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
    fn target(&mut self, now: u64) -> (u64, u64, u64, bool) {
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

    fn finish(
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

    fn sleep_or_spin(&mut self, t_ns: u64) {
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

// ---------------------------------------------------------------------------------------------
// Witness

/// Process name prefix of a witness's [`LatencyStats`].
pub const WITNESS_PREFIX: &str = "witness";

/// A probe that tells the machine's stalls from ours (cyclictest's idea): a thread pinned to
/// `cpu` at SCHED_FIFO `priority`, above every loop of ours, that wakes every `period_ns` and
/// records its own lateness until `stop`. Nothing of ours can delay it, so a miss during which
/// a witness was late too was caused by the kernel, an interrupt or the hypervisor (steal).
/// Its record is named `witness-cpu<N>` and is kept apart in the report.
pub fn run_witness(
    cpu: usize,
    period_ns: u64,
    priority: i32,
    late_threshold_ns: u64,
    stop: &std::sync::atomic::AtomicBool,
) -> (LatencyStats, Vec<KnobResult>) {
    let knobs = apply(&RtKnobs {
        fifo_priority: Some(priority),
        mlockall: false,
        cpu: Some(cpu),
        timer_slack_ns: Some(1),
    });
    let mut stats = LatencyStats::new(&format!("{WITNESS_PREFIX}-cpu{cpu}"), period_ns)
        .with_late_threshold(late_threshold_ns)
        .on_cpu(Some(cpu));
    if let Ok(mut pacer) = Pacer::new(MonotonicClock, period_ns, 0, 0, WaitStrategy::Sleep) {
        while !stop.load(std::sync::atomic::Ordering::Relaxed) {
            let t = pacer.wait();
            stats.record_tick(&t);
        }
    }
    (stats, knobs)
}

// ---------------------------------------------------------------------------------------------
// Real-time knobs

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

fn knob(knob: String, rc: libc::c_int) -> KnobResult {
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
        out.push(knob("mlockall".to_string(), rc));
    }
    if let Some(prio) = k.fifo_priority {
        let param = libc::sched_param {
            sched_priority: prio,
        };
        // SAFETY: valid sched_param pointer.
        let rc = unsafe { libc::sched_setscheduler(0, libc::SCHED_FIFO, &param) };
        out.push(knob(format!("SCHED_FIFO priority {prio}"), rc));
    }
    out
}

// ---------------------------------------------------------------------------------------------
// Latency statistics

/// Histogram bounds: 1 ns .. 10 s at 3 significant digits, fixed so recording never resizes.
pub const HIST_LOW_NS: u64 = 1;
pub const HIST_HIGH_NS: u64 = 10 * NS_PER_S;
pub const HIST_SIGFIG: u8 = 3;
/// Late-event records kept per process (6 MB, preallocated); further ones are counted in
/// `events_dropped`. A 10-minute 1 kHz run on a loaded host produced 52 708 misses.
pub const EVENT_CAPACITY: usize = 1 << 18;

/// The histograms of a process.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Metric {
    /// Wake-up minus deadline of each loop cycle (clamped at 0).
    Lateness,
    /// Work of one cycle, wake-up to publish.
    Compute,
    /// State published (plant) to state received (controller).
    IpcState,
    /// Command published (controller) to command received (plant).
    IpcCommand,
    /// State published to the command answering it applied by the plant.
    SensorToActuation,
}

impl Metric {
    pub const ALL: [Metric; 5] = [
        Metric::Lateness,
        Metric::Compute,
        Metric::IpcState,
        Metric::IpcCommand,
        Metric::SensorToActuation,
    ];
    pub fn name(self) -> &'static str {
        match self {
            Metric::Lateness => "lateness",
            Metric::Compute => "compute",
            Metric::IpcState => "ipc_state",
            Metric::IpcCommand => "ipc_command",
            Metric::SensorToActuation => "sensor_to_actuation",
        }
    }
    fn from_name(s: &str) -> Option<Metric> {
        Metric::ALL.into_iter().find(|m| m.name() == s)
    }
}

/// What a late event records.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum EventKind {
    /// The loop woke more than the late threshold after its deadline.
    LateWake,
    /// One cycle's compute took more than the late threshold.
    LongCompute,
    /// The plant found a command missing at its tick (a deadline miss).
    Miss,
}

/// An interval during which a loop was late: `[t_ns - value_ns, t_ns]`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct LateEvent {
    pub kind: EventKind,
    /// CLOCK_MONOTONIC when observed (wake-up, end of compute, plant tick).
    pub t_ns: u64,
    /// How late / how long, ns (0 for a miss).
    pub value_ns: u64,
}

/// LatencyCounters of a process, summed by [`LatencyStats::merge`].
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct LatencyCounters {
    /// Loop cycles recorded.
    pub cycles: u64,
    /// Cycles whose wait began after their deadline.
    pub overruns: u64,
    /// Whole cycles dropped to catch up.
    pub skipped_cycles: u64,
    /// Event wake-ups before the deadline (recorded as lateness 0).
    pub early_wakes: u64,
    /// Commands the plant checked for at a tick, and those that had not arrived.
    pub deadline_checks: u64,
    pub deadline_misses: u64,
    /// Late events not kept because the buffer was full.
    pub events_dropped: u64,
    /// Event-driven cycles whose event did not come before its bound.
    #[serde(default)]
    pub event_timeouts: u64,
}

/// Per-process latency record: preallocated histograms, counters and late events.
#[derive(Debug, Clone)]
pub struct LatencyStats {
    process: String,
    /// The CPU the loop was pinned to (for the miss classification), if it was.
    cpu: Option<usize>,
    period_ns: u64,
    late_threshold_ns: u64,
    hist: [Histogram<u64>; 5],
    counters: LatencyCounters,
    events: Vec<LateEvent>,
}

fn new_hist() -> Histogram<u64> {
    // Constant, valid bounds: cannot fail.
    Histogram::new_with_bounds(HIST_LOW_NS, HIST_HIGH_NS, HIST_SIGFIG)
        .unwrap_or_else(|_| unreachable!())
}

impl LatencyStats {
    /// `period_ns` is the control period; the late threshold defaults to a quarter of it.
    pub fn new(process: &str, period_ns: u64) -> LatencyStats {
        LatencyStats {
            process: process.to_string(),
            cpu: None,
            period_ns,
            late_threshold_ns: period_ns / 4,
            hist: [new_hist(), new_hist(), new_hist(), new_hist(), new_hist()],
            counters: LatencyCounters::default(),
            events: Vec::with_capacity(EVENT_CAPACITY),
        }
    }
    /// Lateness or compute above this is kept as a [`LateEvent`] for miss classification.
    pub fn with_late_threshold(mut self, ns: u64) -> LatencyStats {
        self.late_threshold_ns = ns;
        self
    }

    /// Records that the loop runs pinned to `cpu` (None: not pinned).
    pub fn on_cpu(mut self, cpu: Option<usize>) -> LatencyStats {
        self.cpu = cpu;
        self
    }

    pub fn process(&self) -> &str {
        &self.process
    }
    pub fn cpu(&self) -> Option<usize> {
        self.cpu
    }
    pub fn period_ns(&self) -> u64 {
        self.period_ns
    }
    pub fn late_threshold_ns(&self) -> u64 {
        self.late_threshold_ns
    }
    pub fn histogram(&self, m: Metric) -> &Histogram<u64> {
        &self.hist[m as usize]
    }
    pub fn counters(&self) -> &LatencyCounters {
        &self.counters
    }
    pub fn events(&self) -> &[LateEvent] {
        &self.events
    }

    /// A witness's record (see [`run_witness`]): kept apart from our loops' in the report.
    pub fn is_witness(&self) -> bool {
        self.process.starts_with(WITNESS_PREFIX)
    }

    /// The longest late interval recorded (bounds the search of [`LatencyStats::late_within`]).
    pub fn longest_late_ns(&self) -> u64 {
        self.events
            .iter()
            .filter(|e| e.kind != EventKind::Miss)
            .map(|e| e.value_ns)
            .max()
            .unwrap_or(0)
    }

    /// Whether one of this process's late wake-ups or long computes `[t - value, t]` overlaps
    /// `[lo, hi]`; `longest` is [`LatencyStats::longest_late_ns`]. Events are in time order,
    /// so a binary search finds the first candidate.
    pub fn late_within(&self, longest: u64, lo: u64, hi: u64) -> bool {
        self.event_within(longest, lo, hi, |k| k != EventKind::Miss)
    }

    /// Like [`LatencyStats::late_within`], for the events of the kinds `want` accepts.
    fn event_within(
        &self,
        longest: u64,
        lo: u64,
        hi: u64,
        want: impl Fn(EventKind) -> bool,
    ) -> bool {
        let from = self.events.partition_point(|e| e.t_ns < lo);
        self.events[from..]
            .iter()
            .take_while(|e| e.t_ns.saturating_sub(longest) <= hi)
            .any(|e| want(e.kind) && e.t_ns.saturating_sub(e.value_ns) <= hi)
    }

    fn push_event(&mut self, kind: EventKind, t_ns: u64, value_ns: u64) {
        // A late interval touching the previous one of its kind extends it: a long stall stays
        // one record, and the overlap test of the classification is unchanged.
        if kind != EventKind::Miss {
            if let Some(last) = self.events.last_mut().filter(|e| e.kind == kind) {
                let start = t_ns.saturating_sub(value_ns);
                if start <= last.t_ns {
                    let first = start.min(last.t_ns.saturating_sub(last.value_ns));
                    last.t_ns = last.t_ns.max(t_ns);
                    last.value_ns = last.t_ns - first;
                    return;
                }
            }
        }
        // Capacity reserved up front: never reallocates.
        if self.events.len() < self.events.capacity() {
            self.events.push(LateEvent {
                kind,
                t_ns,
                value_ns,
            });
        } else {
            self.counters.events_dropped += 1;
        }
    }

    /// Records one value (values above 10 s saturate at the top bucket).
    #[inline]
    pub fn record(&mut self, m: Metric, ns: u64) {
        self.hist[m as usize].saturating_record(ns);
    }

    /// Records `to_ns - from_ns` (0 if the stamps are reversed, e.g. a corrupt peer stamp).
    #[inline]
    pub fn record_span(&mut self, m: Metric, from_ns: u64, to_ns: u64) {
        self.record(m, to_ns.saturating_sub(from_ns));
    }

    /// Records one pacer cycle: lateness, skips, overruns, and a late event past the threshold.
    pub fn record_tick(&mut self, t: &PacerTick) {
        self.counters.cycles += 1;
        self.counters.skipped_cycles += t.skipped;
        self.counters.overruns += u64::from(t.overrun);
        if t.event == Some(false) {
            self.counters.event_timeouts += 1;
        }
        if t.lateness_ns < 0 {
            self.counters.early_wakes += 1;
        }
        let late = t.lateness_ns.max(0) as u64;
        self.record(Metric::Lateness, late);
        if late > self.late_threshold_ns {
            self.push_event(EventKind::LateWake, t.woke_ns, late);
        }
    }

    /// Records one cycle's compute time, `start_ns` (wake-up) to `end_ns` (publish).
    pub fn record_compute(&mut self, start_ns: u64, end_ns: u64) {
        let d = end_ns.saturating_sub(start_ns);
        self.record(Metric::Compute, d);
        if d > self.late_threshold_ns {
            self.push_event(EventKind::LongCompute, end_ns, d);
        }
    }

    /// Plant, once per tick and role: the answer to state `due_seq` (the previous tick's state)
    /// is due now; `answered` is the `state_seq` of the newest command received so far. Counts
    /// a miss (and records a miss event at `now_ns`) unless `answered >= due_seq`.
    pub fn check_deadline(&mut self, due_seq: u64, answered: Option<u64>, now_ns: u64) -> bool {
        self.counters.deadline_checks += 1;
        let on_time = answered.is_some_and(|a| a >= due_seq);
        if !on_time {
            self.counters.deadline_misses += 1;
            self.push_event(EventKind::Miss, now_ns, 0);
        }
        on_time
    }

    /// Adds `other` into `self`: histograms, counters and events. Fails only if `other` was
    /// built with bounds that do not fit (a foreign file).
    pub fn merge(&mut self, other: &LatencyStats) -> Result<(), RtError> {
        for (a, b) in self.hist.iter_mut().zip(other.hist.iter()) {
            a.add(b)
                .map_err(|e| RtError::Stats(format!("merging {}: {e:?}", other.process)))?;
        }
        let (a, b) = (&mut self.counters, &other.counters);
        a.cycles += b.cycles;
        a.overruns += b.overruns;
        a.skipped_cycles += b.skipped_cycles;
        a.early_wakes += b.early_wakes;
        a.deadline_checks += b.deadline_checks;
        a.deadline_misses += b.deadline_misses;
        a.events_dropped += b.events_dropped;
        a.event_timeouts += b.event_timeouts;
        self.events.extend_from_slice(&other.events);
        if self.process != other.process {
            self.process = format!("{}+{}", self.process, other.process);
        }
        Ok(())
    }

    /// JSON with each histogram V2-serialized (hex): what a process writes to `--stats FILE`.
    pub fn to_bytes(&self) -> Result<Vec<u8>, RtError> {
        let mut histograms = Vec::with_capacity(Metric::ALL.len());
        for m in Metric::ALL {
            let mut buf = Vec::new();
            V2Serializer::new()
                .serialize(self.histogram(m), &mut buf)
                .map_err(|e| RtError::Stats(format!("serializing {}: {e:?}", m.name())))?;
            histograms.push(HistBlob {
                metric: m.name().to_string(),
                v2_hex: to_hex(&buf),
            });
        }
        let file = StatsFile {
            format: STATS_FORMAT.to_string(),
            process: self.process.clone(),
            cpu: self.cpu,
            period_ns: self.period_ns,
            late_threshold_ns: self.late_threshold_ns,
            counters: self.counters,
            events: self.events.clone(),
            histograms,
        };
        Ok(serde_json::to_vec(&file)?)
    }

    pub fn from_bytes(bytes: &[u8]) -> Result<LatencyStats, RtError> {
        let file: StatsFile = serde_json::from_slice(bytes)?;
        if file.format != STATS_FORMAT {
            return Err(RtError::Stats(format!(
                "format '{}', expected '{STATS_FORMAT}'",
                file.format
            )));
        }
        let mut s = LatencyStats::new(&file.process, file.period_ns)
            .with_late_threshold(file.late_threshold_ns)
            .on_cpu(file.cpu);
        for blob in &file.histograms {
            let m = Metric::from_name(&blob.metric)
                .ok_or_else(|| RtError::Stats(format!("unknown histogram '{}'", blob.metric)))?;
            let bytes = from_hex(&blob.v2_hex)
                .ok_or_else(|| RtError::Stats(format!("histogram '{}': bad hex", blob.metric)))?;
            let h: Histogram<u64> = Deserializer::new()
                .deserialize(&mut bytes.as_slice())
                .map_err(|e| RtError::Stats(format!("histogram '{}': {e:?}", blob.metric)))?;
            s.hist[m as usize]
                .add(&h)
                .map_err(|e| RtError::Stats(format!("histogram '{}': {e:?}", blob.metric)))?;
        }
        s.counters = file.counters;
        s.events = file.events;
        Ok(s)
    }

    /// This process alone (no cross-process miss classification possible).
    pub fn report(&self) -> Report {
        Report::from_parts(std::slice::from_ref(self))
    }
}

const STATS_FORMAT: &str = "uam-latency-stats-v1";

#[derive(Serialize, Deserialize)]
struct HistBlob {
    metric: String,
    v2_hex: String,
}

#[derive(Serialize, Deserialize)]
struct StatsFile {
    format: String,
    process: String,
    #[serde(default)]
    cpu: Option<usize>,
    period_ns: u64,
    late_threshold_ns: u64,
    counters: LatencyCounters,
    events: Vec<LateEvent>,
    histograms: Vec<HistBlob>,
}

fn to_hex(b: &[u8]) -> String {
    use fmt::Write;
    let mut s = String::with_capacity(2 * b.len());
    for x in b {
        let _ = write!(s, "{x:02x}");
    }
    s
}

fn from_hex(s: &str) -> Option<Vec<u8>> {
    if !s.len().is_multiple_of(2) {
        return None;
    }
    (0..s.len())
        .step_by(2)
        .map(|i| s.get(i..i + 2).and_then(|h| u8::from_str_radix(h, 16).ok()))
        .collect()
}

// ---------------------------------------------------------------------------------------------
// Report

/// Percentiles of one histogram, ns.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct LatencySummary {
    pub count: u64,
    pub p50: u64,
    pub p90: u64,
    pub p99: u64,
    pub p99_9: u64,
    pub p99_99: u64,
    pub max: u64,
    /// Mean, rounded to whole ns (exact through JSON).
    pub mean: u64,
    /// Log-spaced histogram for plots: (bucket upper edge ns, count), empty buckets left out.
    pub buckets: Vec<(u64, u64)>,
}

impl LatencySummary {
    pub fn of(h: &Histogram<u64>) -> LatencySummary {
        if h.is_empty() {
            return LatencySummary::default();
        }
        let q = |x: f64| h.value_at_quantile(x);
        let buckets = h
            .iter_log(1_000, 1.25)
            .filter(|v| v.count_since_last_iteration() > 0)
            .map(|v| (v.value_iterated_to(), v.count_since_last_iteration()))
            .collect();
        LatencySummary {
            count: h.len(),
            p50: q(0.5),
            p90: q(0.9),
            p99: q(0.99),
            p99_9: q(0.999),
            p99_99: q(0.9999),
            max: h.max(),
            mean: h.mean().round() as u64,
            buckets,
        }
    }
}

/// Deadline misses by cause (see `docs/ARCHITECTURE.md`, "Deadline report").
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct MissReport {
    pub checks: u64,
    pub misses: u64,
    pub per_million: f64,
    /// Every loop of the run was late during the miss's window: the machine stalled.
    pub machine_stall: u64,
    /// Some but not all of our loops were late or overran: one of ours, alone.
    pub ours_late: u64,
    /// No loop was late or overran: the state/command path itself (IPC, wake-up) was slow.
    pub ours_other: u64,
    /// Misses whose record was dropped (event buffer full): cause unknown.
    #[serde(default)]
    pub unclassified: u64,
    /// Of the machine stalls, those during which a witness (a higher-priority probe thread
    /// pinned to each CPU) was itself late.
    #[serde(default)]
    pub witnessed: u64,
    /// Of the machine stalls, those (not witnessed) during which every loop pinned to one CPU,
    /// at least two, woke late and none of them computed long: the CPU was taken away.
    #[serde(default)]
    pub cpu_stall: u64,
}

/// Whether, for some CPU with at least two of our loops pinned to it, every one of them woke
/// late in `[lo, hi]`, and no loop of ours had a long compute there (which would make a
/// neighbour, or an event-driven waiter, late: ours, not the machine's).
fn cpu_stalled(running: &[(&LatencyStats, u64)], lo: u64, hi: u64) -> bool {
    let mut cpus: Vec<usize> = running.iter().filter_map(|(p, _)| p.cpu).collect();
    cpus.sort_unstable();
    cpus.dedup();
    cpus.into_iter().any(|c| {
        let on: Vec<&(&LatencyStats, u64)> =
            running.iter().filter(|(p, _)| p.cpu == Some(c)).collect();
        on.len() >= 2
            && on
                .iter()
                .all(|(p, l)| p.event_within(*l, lo, hi, |k| k == EventKind::LateWake))
    }) && !running
        .iter()
        .any(|(p, l)| p.event_within(*l, lo, hi, |k| k == EventKind::LongCompute))
}

impl MissReport {
    /// Misses that are ours (not a whole-machine stall): the number that should be zero.
    pub fn ours(&self) -> u64 {
        self.ours_late + self.ours_other
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ProcessReport {
    pub process: String,
    pub counters: LatencyCounters,
    pub lateness: LatencySummary,
    pub compute: LatencySummary,
}

/// The merged deadline report of a run: `latency.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Report {
    pub processes: Vec<ProcessReport>,
    pub period_ns: u64,
    pub lateness: LatencySummary,
    pub compute: LatencySummary,
    pub ipc_state: LatencySummary,
    pub ipc_command: LatencySummary,
    pub sensor_to_actuation: LatencySummary,
    pub counters: LatencyCounters,
    pub misses: MissReport,
}

impl Report {
    /// Merges the per-process stats of one run and classifies each miss against the late
    /// intervals of every process: a miss at plant tick t answers the state of t - period, so
    /// its window is `[t - period, t]`; a process was late in it if one of its late wake-ups
    /// or long computes `[t_e - value, t_e]` overlaps the window.
    pub fn from_parts(parts: &[LatencyStats]) -> Report {
        let (witnesses, ours): (Vec<&LatencyStats>, Vec<&LatencyStats>) =
            parts.iter().partition(|p| p.is_witness());
        let period_ns = ours.iter().map(|p| p.period_ns).max().unwrap_or(0);
        let mut total = LatencyStats::new("all", period_ns);
        for p in &ours {
            // Same bounds everywhere (constructed here or checked on load): cannot fail.
            let _ = total.merge(p);
        }
        fn with_longest<'a>(v: &[&'a LatencyStats]) -> Vec<(&'a LatencyStats, u64)> {
            v.iter()
                .filter(|p| p.counters.cycles > 0)
                .map(|p| (*p, p.longest_late_ns()))
                .collect()
        }
        let running = with_longest(&ours);
        let witnesses = with_longest(&witnesses);
        let mut misses = MissReport {
            checks: total.counters.deadline_checks,
            misses: total.counters.deadline_misses,
            ..Default::default()
        };
        if misses.checks > 0 {
            misses.per_million = misses.misses as f64 * 1e6 / misses.checks as f64;
        }
        for p in &ours {
            for miss in p.events.iter().filter(|e| e.kind == EventKind::Miss) {
                let (lo, hi) = (miss.t_ns.saturating_sub(p.period_ns), miss.t_ns);
                let late = running
                    .iter()
                    .filter(|(q, l)| q.late_within(*l, lo, hi))
                    .count();
                if witnesses.iter().any(|(w, l)| w.late_within(*l, lo, hi)) {
                    // A witness outranks our loops: whatever delayed it was not one of them.
                    misses.machine_stall += 1;
                    misses.witnessed += 1;
                } else if cpu_stalled(&running, lo, hi) {
                    misses.machine_stall += 1;
                    misses.cpu_stall += 1;
                } else if running.len() >= 2 && late == running.len() {
                    misses.machine_stall += 1;
                } else if late > 0 {
                    misses.ours_late += 1;
                } else {
                    misses.ours_other += 1;
                }
            }
        }
        // Misses whose event was dropped (buffer full) cannot be classified.
        let classified = misses.machine_stall + misses.ours_late + misses.ours_other;
        misses.unclassified = misses.misses.saturating_sub(classified);
        let s = |m: Metric| LatencySummary::of(total.histogram(m));
        Report {
            processes: parts
                .iter()
                .map(|p| ProcessReport {
                    process: p.process.clone(),
                    counters: p.counters,
                    lateness: LatencySummary::of(p.histogram(Metric::Lateness)),
                    compute: LatencySummary::of(p.histogram(Metric::Compute)),
                })
                .collect(),
            period_ns,
            lateness: s(Metric::Lateness),
            compute: s(Metric::Compute),
            ipc_state: s(Metric::IpcState),
            ipc_command: s(Metric::IpcCommand),
            sensor_to_actuation: s(Metric::SensorToActuation),
            counters: total.counters,
            misses,
        }
    }

    /// Writes the report as pretty JSON (`latency.json`).
    pub fn write_json(&self, path: &Path) -> Result<(), RtError> {
        let bytes = serde_json::to_vec_pretty(self)?;
        std::fs::write(path, bytes).map_err(|source| RtError::Io {
            path: path.display().to_string(),
            source,
        })
    }

    pub fn summary(&self, m: Metric) -> &LatencySummary {
        match m {
            Metric::Lateness => &self.lateness,
            Metric::Compute => &self.compute,
            Metric::IpcState => &self.ipc_state,
            Metric::IpcCommand => &self.ipc_command,
            Metric::SensorToActuation => &self.sensor_to_actuation,
        }
    }

    /// The report as a text table (microseconds).
    pub fn text_table(&self) -> String {
        self.to_string()
    }
}

fn us(ns: u64) -> f64 {
    ns as f64 / 1e3
}

fn summary_row(f: &mut fmt::Formatter<'_>, name: &str, s: &LatencySummary) -> fmt::Result {
    writeln!(
        f,
        "{name:<28} {:>10} {:>9.1} {:>9.1} {:>9.1} {:>9.1} {:>9.1} {:>10.1}",
        s.count,
        us(s.p50),
        us(s.p90),
        us(s.p99),
        us(s.p99_9),
        us(s.p99_99),
        us(s.max)
    )
}

impl fmt::Display for Report {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(f, "period {:.1} us", us(self.period_ns))?;
        writeln!(
            f,
            "{:<28} {:>10} {:>9} {:>9} {:>9} {:>9} {:>9} {:>10}",
            "(us)", "count", "p50", "p90", "p99", "p99.9", "p99.99", "max"
        )?;
        for m in Metric::ALL {
            summary_row(f, m.name(), self.summary(m))?;
        }
        for p in &self.processes {
            summary_row(f, &format!("{} lateness", p.process), &p.lateness)?;
            summary_row(f, &format!("{} compute", p.process), &p.compute)?;
        }
        let c = &self.counters;
        writeln!(
            f,
            "cycles {} overruns {} skipped {} early wakes {} event timeouts {} late events dropped {}",
            c.cycles, c.overruns, c.skipped_cycles, c.early_wakes, c.event_timeouts, c.events_dropped
        )?;
        let m = &self.misses;
        writeln!(
            f,
            "deadline misses {} of {} ({:.1} per million): machine stall {} ({} seen by a witness, {} a stalled CPU), ours late {}, ours other {}, unclassified {}",
            m.misses,
            m.checks,
            m.per_million,
            m.machine_stall,
            m.witnessed,
            m.cpu_stall,
            m.ours_late,
            m.ours_other,
            m.unclassified
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const P: u64 = 1_000_000;

    #[test]
    fn strategy_round_trips_and_rejects_garbage() {
        for s in ["sleep", "spin", "spin:2000", "event"] {
            let w: WaitStrategy = s.parse().unwrap();
            assert_eq!(w.to_string(), s);
        }
        assert_eq!(
            "spin".parse::<WaitStrategy>().unwrap(),
            WaitStrategy::SpinThenSleep {
                spin_ns: DEFAULT_SPIN_NS
            }
        );
        assert!("spin:x".parse::<WaitStrategy>().is_err());
        assert!("busy".parse::<WaitStrategy>().is_err());
    }

    #[test]
    fn pacer_rejects_bad_timing() {
        assert!(Pacer::new(FakeClock::new(0), 0, 0, 0, WaitStrategy::Sleep).is_err());
        assert!(Pacer::new(FakeClock::new(0), P, P, 0, WaitStrategy::Sleep).is_err());
    }

    #[test]
    fn fake_clock_lateness_arithmetic() {
        // Epoch 10 ms, offset 200 us: deadlines at 10.2, 11.2, 12.2 ms ...
        let mut p = Pacer::new(
            FakeClock::new(10 * P),
            P,
            200_000,
            10 * P,
            WaitStrategy::Sleep,
        )
        .unwrap();
        p.clock().push_wake_delay(0);
        p.clock().push_wake_delay(37_000);
        let t0 = p.wait();
        assert_eq!(
            (t0.cycle, t0.deadline_ns, t0.woke_ns, t0.lateness_ns),
            (0, 10_200_000, 10_200_000, 0)
        );
        p.clock().advance(300_000); // compute
        let t1 = p.wait();
        assert_eq!(
            (
                t1.cycle,
                t1.deadline_ns,
                t1.lateness_ns,
                t1.overrun,
                t1.skipped
            ),
            (1, 11_200_000, 37_000, false, 0)
        );
        assert_eq!(t1.woke_ns, 11_237_000);
    }

    #[test]
    fn pacer_starts_at_first_future_deadline() {
        let p = Pacer::new(FakeClock::new(5 * P + 1), P, 0, 0, WaitStrategy::Sleep).unwrap();
        assert_eq!(p.next_deadline_ns(), 6 * P);
    }

    #[test]
    fn overrun_runs_late_once_then_skips_whole_periods() {
        let mut p = Pacer::new(FakeClock::new(0), P, 0, 0, WaitStrategy::Sleep).unwrap();
        assert_eq!(p.wait().cycle, 0);
        // Compute overruns by 0.4 period: cycle 1 runs at once, late, nothing skipped.
        p.clock().advance(P + 400_000);
        let t = p.wait();
        assert_eq!(
            (t.cycle, t.lateness_ns, t.overrun, t.skipped),
            (1, 400_000, true, 0)
        );
        // A 3.5-period stall: cycles 2, 3, 4 are gone; cycle 5 runs late by 0.5 period.
        p.clock().set(5 * P + 500_000);
        let t = p.wait();
        assert_eq!(
            (t.cycle, t.lateness_ns, t.overrun, t.skipped),
            (5, 500_000, true, 3)
        );
        // Back on the grid, no burst: the next cycle waits for its own deadline.
        let t = p.wait();
        assert_eq!(
            (t.cycle, t.deadline_ns, t.lateness_ns, t.overrun),
            (6, 6 * P, 0, false)
        );
        assert_eq!((p.cycles(), p.overruns(), p.skipped()), (4, 2, 3));
    }

    #[test]
    fn spin_strategy_sleeps_then_spins_to_the_deadline() {
        let mut p = Pacer::new(
            FakeClock::new(0),
            P,
            0,
            0,
            WaitStrategy::SpinThenSleep { spin_ns: 100_000 },
        )
        .unwrap();
        p.wait();
        // The sleep (to 1.9 ms) wakes 80 us late; the spin still ends exactly on the deadline.
        p.clock().push_wake_delay(80_000);
        let t = p.wait();
        assert_eq!(t.lateness_ns, 0);
        // A wake-up later than the spin window shows up as lateness.
        p.clock().push_wake_delay(130_000);
        assert_eq!(p.wait().lateness_ns, 30_000);
    }

    #[test]
    fn event_wait_gets_deadline_and_bound() {
        let mut p = Pacer::new(FakeClock::new(0), P, 0, 0, WaitStrategy::Event).unwrap();
        let mut seen = (0, 0);
        let t = p.wait_event(|d, b| {
            seen = (d, b);
            false
        });
        assert_eq!(seen, (0, P / 2));
        assert_eq!(t.event, Some(false));
    }

    #[test]
    fn event_wait_that_overshoots_is_booked_to_its_own_cycle() {
        // Offset 0: the plant's state (and its event) arrives 300 us after each tick.
        let clock = FakeClock::new(0);
        let mut p = Pacer::new(&clock, P, 0, 0, WaitStrategy::Event).unwrap();
        let t0 = p.wait_event(|d, _| {
            clock.set(d + 300_000);
            true
        });
        assert_eq!((t0.cycle, t0.lateness_ns, t0.overrun), (0, 300_000, false));
        clock.advance(20_000); // compute
                               // The wait for cycle 1 should end at its bound (1.5 ms), but the timeout overshoots and
                               // the event of cycle 2 ends it at 2.3 ms: booked to cycle 2, one cycle skipped.
        let t1 = p.wait_event(|d, b| {
            assert_eq!((d, b), (P, P + P / 2));
            clock.set(2 * P + 300_000);
            true
        });
        assert_eq!((t1.cycle, t1.lateness_ns, t1.skipped), (2, 300_000, 1));
        // Back in phase: the next wait is for cycle 3, which has not begun.
        clock.advance(20_000);
        let t2 = p.wait_event(|d, _| {
            assert_eq!(d, 3 * P);
            clock.set(d + 300_000);
            true
        });
        assert_eq!(
            (t2.cycle, t2.lateness_ns, t2.overrun, t2.skipped),
            (3, 300_000, false, 0)
        );
        // A timeout that ends inside its own cycle stays there, marked as no event.
        clock.advance(20_000);
        let t3 = p.wait_event(|_, b| {
            clock.set(b);
            false
        });
        assert_eq!(
            (t3.cycle, t3.lateness_ns, t3.event),
            (4, (P / 2) as i64, Some(false))
        );
        let t4 = p.wait_event(|d, _| {
            assert_eq!(d, 5 * P);
            clock.set(d + 300_000);
            true
        });
        assert_eq!((t4.cycle, t4.lateness_ns), (5, 300_000));
        // A second, stale event makes the wait for cycle 6 return at once: it belongs to cycle
        // 5 (booked there again), so the next wait is for cycle 6 itself, not one ahead.
        clock.advance(20_000);
        let t5 = p.wait_event(|d, _| {
            assert_eq!(d, 6 * P);
            true
        });
        assert_eq!((t5.cycle, t5.lateness_ns, t5.skipped), (5, 320_000, 0));
        let t6 = p.wait_event(|d, _| {
            assert_eq!(d, 6 * P);
            clock.set(d + 300_000);
            true
        });
        assert_eq!((t6.cycle, t6.lateness_ns), (6, 300_000));
    }

    fn command_miss_at(stats: &mut LatencyStats, tick: u64) {
        assert!(!stats.check_deadline(tick - 1, Some(tick - 2), tick * P));
    }

    #[test]
    fn late_command_is_a_miss() {
        let mut plant = LatencyStats::new("plant", P);
        // PacerTick 1: the answer to state 0 arrived.
        assert!(plant.check_deadline(0, Some(0), P));
        // PacerTick 2: the newest command still answers state 0 -- the answer to state 1 is late.
        assert!(!plant.check_deadline(1, Some(0), 2 * P));
        // PacerTick 3: nothing ever arrived for another role is a miss too.
        assert!(!plant.check_deadline(2, None, 3 * P));
        assert_eq!(plant.counters().deadline_checks, 3);
        assert_eq!(plant.counters().deadline_misses, 2);
        let r = plant.report();
        assert_eq!(r.misses.misses, 2);
        assert_eq!(r.misses.ours(), 2);
        assert!((r.misses.per_million - 2e6 / 3.0).abs() < 1e-6);
    }

    fn tick_late(s: &mut LatencyStats, cycle: u64, late: u64) {
        s.record_tick(&PacerTick {
            cycle,
            deadline_ns: cycle * P,
            woke_ns: cycle * P + late,
            lateness_ns: late as i64,
            skipped: 0,
            overrun: false,
            event: None,
        });
    }

    #[test]
    fn misses_are_classified_against_every_loop() {
        let (mut plant, mut leader, mut follower) = (
            LatencyStats::new("plant", P),
            LatencyStats::new("leader", P),
            LatencyStats::new("follower", P),
        );
        for k in 1..100 {
            for s in [&mut plant, &mut leader, &mut follower] {
                tick_late(s, k, 10_000);
            }
        }
        // PacerTick 10: every loop woke 3 ms late -> machine stall.
        for s in [&mut plant, &mut leader, &mut follower] {
            tick_late(s, 10, 3 * P);
        }
        command_miss_at(&mut plant, 13);
        // PacerTick 30: only the leader was late -> ours, late.
        tick_late(&mut leader, 29, 600_000);
        command_miss_at(&mut plant, 30);
        // PacerTick 50: nobody late -> ours, other.
        command_miss_at(&mut plant, 50);
        let r = Report::from_parts(&[plant, leader, follower]);
        assert_eq!(r.misses.misses, 3);
        assert_eq!(
            (
                r.misses.machine_stall,
                r.misses.ours_late,
                r.misses.ours_other
            ),
            (1, 1, 1)
        );
        assert_eq!(r.processes.len(), 3);
    }

    #[test]
    fn a_late_witness_makes_a_miss_the_machines() {
        let (mut plant, mut leader, mut follower) = (
            LatencyStats::new("plant", P),
            LatencyStats::new("leader", P),
            LatencyStats::new("follower", P),
        );
        let mut witness = LatencyStats::new("witness-cpu1", P / 5).with_late_threshold(P / 4);
        for k in 1..100 {
            for s in [&mut plant, &mut leader, &mut follower] {
                tick_late(s, k, 10_000);
            }
        }
        // PacerTick 20: the leader alone woke 0.6 ms late, and so did the witness on its CPU.
        tick_late(&mut leader, 19, 600_000);
        tick_late(&mut witness, 19, 600_000);
        command_miss_at(&mut plant, 20);
        // PacerTick 40: the leader alone, the witness on time (late 0.1 ms: below its threshold).
        tick_late(&mut leader, 39, 600_000);
        tick_late(&mut witness, 39, 100_000);
        command_miss_at(&mut plant, 40);
        let r = Report::from_parts(&[plant, leader, follower, witness]);
        let m = r.misses;
        assert_eq!(
            (m.misses, m.machine_stall, m.witnessed, m.ours_late),
            (2, 1, 1, 1)
        );
        // The witness is reported, but its wake-ups are not counted as our loops' lateness.
        assert_eq!(r.processes.len(), 4);
        assert_eq!(r.lateness.count, 3 * 99 + 2);
    }

    #[test]
    fn both_loops_of_one_cpu_late_is_a_stalled_cpu_unless_one_computed_long() {
        let mk = |n: &str, cpu| LatencyStats::new(n, P).on_cpu(Some(cpu));
        let (mut plant, mut leader, mut follower) =
            (mk("plant", 0), mk("leader", 1), mk("follower", 1));
        for k in 1..100 {
            for s in [&mut plant, &mut leader, &mut follower] {
                tick_late(s, k, 10_000);
            }
        }
        // PacerTick 20: both loops of CPU 1 woke 0.6 ms late, the plant on time: CPU 1 stalled.
        tick_late(&mut leader, 19, 600_000);
        tick_late(&mut follower, 19, 600_000);
        command_miss_at(&mut plant, 20);
        // PacerTick 40: the same, but the leader computed 0.7 ms first: ours.
        leader.record_compute(38 * P + 500_000, 39 * P + 200_000);
        tick_late(&mut leader, 39, 600_000);
        tick_late(&mut follower, 39, 600_000);
        command_miss_at(&mut plant, 40);
        let r = Report::from_parts(&[plant, leader, follower]);
        let m = r.misses;
        assert_eq!(
            (m.misses, m.machine_stall, m.cpu_stall, m.ours_late),
            (2, 1, 1, 1)
        );
    }

    #[test]
    fn touching_late_intervals_coalesce() {
        let mut s = LatencyStats::new("leader", P);
        // Late 0.9 ms at tick 1 ([1 ms, 1.9 ms]) and 0.5 ms at tick 2 ([2 ms, 2.5 ms]): apart.
        tick_late(&mut s, 1, 900_000);
        tick_late(&mut s, 2, 500_000);
        assert_eq!(s.events().len(), 2);
        // A compute of 0.8 ms ending at 3.3 ms is another kind: kept on its own.
        s.record_compute(2_500_000, 3_300_000);
        // Late 1.4 ms at tick 3 ([3 ms, 4.4 ms]) ...
        tick_late(&mut s, 3, 1_400_000);
        // ... and late 0.6 ms at tick 4 ([4 ms, 4.6 ms]) overlaps it: one interval [3, 4.6] ms.
        tick_late(&mut s, 4, 600_000);
        assert_eq!(s.events().len(), 4);
        let last = s.events()[3];
        assert_eq!(
            (last.kind, last.t_ns, last.value_ns),
            (EventKind::LateWake, 4_600_000, 1_600_000)
        );
    }

    #[test]
    fn merged_histograms_are_the_sum_of_their_parts() {
        let mut a = LatencyStats::new("leader", P);
        let mut b = LatencyStats::new("follower", P);
        for v in 1..=1000u64 {
            a.record(Metric::SensorToActuation, v * 100);
            b.record(Metric::SensorToActuation, v * 37);
            b.record(Metric::Compute, v);
        }
        b.record(Metric::SensorToActuation, 7_654_321);
        a.check_deadline(3, None, P);
        let mut m = a.clone();
        m.merge(&b).unwrap();
        for metric in Metric::ALL {
            assert_eq!(
                m.histogram(metric).len(),
                a.histogram(metric).len() + b.histogram(metric).len()
            );
            assert_eq!(
                m.histogram(metric).max(),
                a.histogram(metric).max().max(b.histogram(metric).max())
            );
        }
        assert_eq!(m.histogram(Metric::SensorToActuation).len(), 2001);
        assert!(m
            .histogram(Metric::SensorToActuation)
            .equivalent(m.histogram(Metric::SensorToActuation).max(), 7_654_321));
        assert_eq!(m.counters().deadline_misses, 1);
        assert_eq!(m.events().len(), 1);
        let r = Report::from_parts(&[a, b]);
        assert_eq!(r.sensor_to_actuation.count, 2001);
        assert_eq!(
            r.sensor_to_actuation.max,
            m.histogram(Metric::SensorToActuation).max()
        );
        assert_eq!(
            r.sensor_to_actuation
                .buckets
                .iter()
                .map(|b| b.1)
                .sum::<u64>(),
            2001
        );
    }

    #[test]
    fn stats_survive_serialization() {
        let mut s = LatencyStats::new("plant", P);
        for v in [0, 1, 999, 25_000, 1_000_000, 20 * NS_PER_S] {
            s.record(Metric::IpcCommand, v);
        }
        tick_late(&mut s, 4, 700_000);
        s.check_deadline(4, Some(2), 5 * P);
        let back = LatencyStats::from_bytes(&s.to_bytes().unwrap()).unwrap();
        assert_eq!(back.process(), "plant");
        assert_eq!(back.counters(), s.counters());
        assert_eq!(back.events(), s.events());
        for m in Metric::ALL {
            assert_eq!(back.histogram(m), s.histogram(m));
        }
        // Values beyond the 10 s bound saturate instead of being dropped.
        assert_eq!(back.histogram(Metric::IpcCommand).len(), 6);
        assert!(LatencyStats::from_bytes(b"{}").is_err());
        let json = serde_json::to_string(&back.report()).unwrap();
        let r: Report = serde_json::from_str(&json).unwrap();
        assert_eq!(r, back.report());
        assert!(r.text_table().contains("deadline misses 1 of 1"));
    }

    #[test]
    fn report_merges_the_processes_stats() {
        let dir = std::env::temp_dir().join(format!("uam-rt-test-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let mut parts = Vec::new();
        for (i, name) in ["plant", "leader", "follower"].iter().enumerate() {
            let mut s = LatencyStats::new(name, P);
            for k in 0..=(10 * i as u64) {
                s.record(Metric::SensorToActuation, 1_000 + k);
            }
            // Through the bytes a stats file carries (uam_node::stats_file).
            parts.push(LatencyStats::from_bytes(&s.to_bytes().unwrap()).unwrap());
        }
        let r = Report::from_parts(&parts);
        assert_eq!(r.sensor_to_actuation.count, 1 + 11 + 21);
        assert_eq!(r.processes.len(), 3);
        r.write_json(&dir.join("latency.json")).unwrap();
        let back: Report =
            serde_json::from_slice(&std::fs::read(dir.join("latency.json")).unwrap()).unwrap();
        assert_eq!(back, r);
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn real_sleep_until_past_returns_at_once() {
        let t = now_ns();
        sleep_until_ns(t.saturating_sub(1)).unwrap();
        assert!(now_ns() >= t);
    }

    #[test]
    fn knobs_report_each_request() {
        // Affinity to a CPU that cannot exist is refused with an errno text, never a panic.
        let r = apply(&RtKnobs {
            cpu: Some(100_000),
            ..Default::default()
        });
        assert_eq!(r.len(), 1);
        assert!(!r[0].applied);
        assert!(r[0].error.is_some());
        assert!(r[0].to_string().contains("refused"));
        let r = apply(&RtKnobs {
            timer_slack_ns: Some(50_000),
            ..Default::default()
        });
        assert!(r[0].applied, "{}", r[0]);
        assert!(apply(&RtKnobs::default()).is_empty());
    }
}
