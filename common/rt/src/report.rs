//! The deadline report the launcher merges from every process's statistics.

use std::fmt;
use std::path::Path;

use hdrhistogram::Histogram;
use serde::{Deserialize, Serialize};

#[allow(unused_imports)]
use crate::*;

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
pub(crate) fn cpu_stalled(running: &[(&LatencyStats, u64)], lo: u64, hi: u64) -> bool {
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

/// The cause of one miss (the buckets of [`MissReport`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum MissClass {
    Witnessed,
    CpuStall,
    MachineStall,
    OursLate,
    OursOther,
}

impl MissClass {
    fn report_name(self) -> &'static str {
        match self {
            MissClass::Witnessed | MissClass::CpuStall | MissClass::MachineStall => "machine_stall",
            MissClass::OursLate => "ours_late",
            MissClass::OursOther => "ours_other",
        }
    }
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
    /// Realtime: the first tick whose command was not the answer to its state (the run equals
    /// lockstep before it); `None` when every deadline was met, or in lockstep.
    #[serde(default)]
    pub first_divergence: Option<FirstDivergence>,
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
        let classify = |lo: u64, hi: u64| -> MissClass {
            let late = running
                .iter()
                .filter(|(q, l)| q.late_within(*l, lo, hi))
                .count();
            if witnesses.iter().any(|(w, l)| w.late_within(*l, lo, hi)) {
                // A witness outranks our loops: whatever delayed it was not one of them.
                MissClass::Witnessed
            } else if cpu_stalled(&running, lo, hi) {
                MissClass::CpuStall
            } else if running.len() >= 2 && late == running.len() {
                MissClass::MachineStall
            } else if late > 0 {
                MissClass::OursLate
            } else {
                MissClass::OursOther
            }
        };
        for p in &ours {
            for miss in p.events.iter().filter(|e| e.kind == EventKind::Miss) {
                let (lo, hi) = (miss.t_ns.saturating_sub(p.period_ns), miss.t_ns);
                match classify(lo, hi) {
                    MissClass::Witnessed => {
                        misses.machine_stall += 1;
                        misses.witnessed += 1;
                    }
                    MissClass::CpuStall => {
                        misses.machine_stall += 1;
                        misses.cpu_stall += 1;
                    }
                    MissClass::MachineStall => misses.machine_stall += 1,
                    MissClass::OursLate => misses.ours_late += 1,
                    MissClass::OursOther => misses.ours_other += 1,
                }
            }
        }
        // The first divergence is classified like a miss over the period before it.
        let first_divergence = total.first_divergence.map(|d| FirstDivergence {
            tick: d.tick,
            t_s: d.sim_time_ns as f64 / 1e9,
            role: d.role,
            reason: d.reason,
            class: classify(d.t_ns.saturating_sub(period_ns), d.t_ns)
                .report_name()
                .to_string(),
        });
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
            first_divergence,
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

pub(crate) fn us(ns: u64) -> f64 {
    ns as f64 / 1e3
}

pub(crate) fn summary_row(
    f: &mut fmt::Formatter<'_>,
    name: &str,
    s: &LatencySummary,
) -> fmt::Result {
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
