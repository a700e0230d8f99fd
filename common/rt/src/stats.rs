//! Per-process latency statistics (HDR histograms, late events), allocation-free per cycle,
//! and their serialised form.

use std::fmt;

use hdrhistogram::serialization::{Deserializer, Serializer, V2Serializer};
use hdrhistogram::Histogram;
use serde::{Deserialize, Serialize};

use crate::clock::{RtError, NS_PER_S};
use crate::divergence::Divergence;
use crate::pacer::PacerTick;
use crate::window::{Window, WindowSummary};

/// Histogram bounds: 1 ns .. 10 s at 3 significant digits, fixed so recording never resizes.
pub const HIST_LOW_NS: u64 = 1;
pub const HIST_HIGH_NS: u64 = 10 * NS_PER_S;
pub const HIST_SIGFIG: u8 = 3;
/// Late-event records kept per process (6 MB, preallocated); further ones are counted in
/// `events_dropped`. A 10-minute 1 kHz run on a loaded host produced 52 708 misses.
pub const EVENT_CAPACITY: usize = 1 << 18;

/// Process name prefix of a witness's [`LatencyStats`].
pub const WITNESS_PREFIX: &str = "witness";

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
    pub(crate) fn from_name(s: &str) -> Option<Metric> {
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
    pub(crate) process: String,
    /// The CPU the loop was pinned to (for the miss classification), if it was.
    pub(crate) cpu: Option<usize>,
    pub(crate) period_ns: u64,
    pub(crate) late_threshold_ns: u64,
    pub(crate) hist: [Histogram<u64>; 5],
    pub(crate) counters: LatencyCounters,
    pub(crate) events: Vec<LateEvent>,
    /// Plant only: the first tick whose command was not the answer to its state.
    pub(crate) first_divergence: Option<Divergence>,
    /// The last second, for live monitors (not serialised, not merged).
    pub(crate) live: LiveWindows,
}

/// The last second of lateness and compute, and the whole run's late wake-ups and long
/// computes (values past the late threshold), as the stats service publishes them.
#[derive(Debug, Clone, Default)]
pub struct LiveWindows {
    pub lateness: Window,
    pub compute: Window,
    pub late_wakes: u64,
    pub long_computes: u64,
}

/// [`LatencyStats::live_summary`]: the window figures and the late counts.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct LiveSummary {
    pub lateness: WindowSummary,
    pub compute: WindowSummary,
    pub late_wakes: u64,
    pub long_computes: u64,
}

pub(crate) fn new_hist() -> Histogram<u64> {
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
            first_divergence: None,
            live: LiveWindows::default(),
        }
    }

    /// The live window's figures (a sweep of fixed counters: no allocation).
    pub fn live_summary(&self) -> LiveSummary {
        LiveSummary {
            lateness: self.live.lateness.summary(),
            compute: self.live.compute.summary(),
            late_wakes: self.live.late_wakes,
            long_computes: self.live.long_computes,
        }
    }

    /// Starts a new slot of the live window, forgetting its oldest.
    pub fn rotate_live(&mut self) {
        self.live.lateness.rotate();
        self.live.compute.rotate();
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
    pub fn first_divergence(&self) -> Option<&Divergence> {
        self.first_divergence.as_ref()
    }

    /// Plant: records `d` if it is the run's first divergence from lockstep.
    pub fn note_divergence(&mut self, d: Divergence) {
        if self.first_divergence.is_none() {
            self.first_divergence = Some(d);
        }
    }

    /// A witness's record (see [`crate::run_witness`]): kept apart from our loops' in the report.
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
    pub(crate) fn event_within(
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

    pub(crate) fn push_event(&mut self, kind: EventKind, t_ns: u64, value_ns: u64) {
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
        self.live.lateness.record(late);
        if late > self.late_threshold_ns {
            self.live.late_wakes += 1;
            self.push_event(EventKind::LateWake, t.woke_ns, late);
        }
    }

    /// Records one cycle's compute time, `start_ns` (wake-up) to `end_ns` (publish).
    pub fn record_compute(&mut self, start_ns: u64, end_ns: u64) {
        let d = end_ns.saturating_sub(start_ns);
        self.record(Metric::Compute, d);
        self.live.compute.record(d);
        if d > self.late_threshold_ns {
            self.live.long_computes += 1;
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
        if let Some(d) = other.first_divergence {
            if self.first_divergence.is_none_or(|m| d.tick < m.tick) {
                self.first_divergence = Some(d);
            }
        }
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
            first_divergence: self.first_divergence,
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
        s.first_divergence = file.first_divergence;
        Ok(s)
    }
}

pub(crate) const STATS_FORMAT: &str = "uam-latency-stats-v1";

#[derive(Serialize, Deserialize)]
pub(crate) struct HistBlob {
    pub(crate) metric: String,
    pub(crate) v2_hex: String,
}

#[derive(Serialize, Deserialize)]
pub(crate) struct StatsFile {
    pub(crate) format: String,
    pub(crate) process: String,
    #[serde(default)]
    pub(crate) cpu: Option<usize>,
    pub(crate) period_ns: u64,
    pub(crate) late_threshold_ns: u64,
    pub(crate) counters: LatencyCounters,
    pub(crate) events: Vec<LateEvent>,
    #[serde(default)]
    pub(crate) first_divergence: Option<Divergence>,
    pub(crate) histograms: Vec<HistBlob>,
}

pub(crate) fn to_hex(b: &[u8]) -> String {
    use fmt::Write;
    let mut s = String::with_capacity(2 * b.len());
    for x in b {
        let _ = write!(s, "{x:02x}");
    }
    s
}

pub(crate) fn from_hex(s: &str) -> Option<Vec<u8>> {
    if !s.len().is_multiple_of(2) {
        return None;
    }
    (0..s.len())
        .step_by(2)
        .map(|i| s.get(i..i + 2).and_then(|h| u8::from_str_radix(h, 16).ok()))
        .collect()
}
