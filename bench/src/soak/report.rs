//! The soak's result: memory per process, misses and failsafe entries (`soak.json`), and its
//! printed table.

use anyhow::{ensure, Result};
use serde::Serialize;
use std::path::PathBuf;

/// One process's memory over the soak, kB.
#[derive(Serialize, Debug)]
pub(super) struct Memory {
    pub(super) process: String,
    pub(super) pid: i32,
    pub(super) samples: usize,
    /// Time of the baseline sample (the first at or after the warm-up), s since start.
    pub(super) baseline_at_s: f64,
    pub(super) baseline_rss_kb: u64,
    pub(super) last_rss_kb: u64,
    pub(super) max_rss_kb: u64,
    /// last - baseline.
    pub(super) growth_kb: i64,
    /// max after the warm-up - baseline.
    pub(super) peak_above_baseline_kb: i64,
    pub(super) hwm_at_baseline_kb: u64,
    pub(super) hwm_last_kb: u64,
}

#[derive(Serialize, Debug)]
pub(super) struct Soak {
    pub(super) duration_s: f64,
    pub(super) rate_hz: f64,
    pub(super) hogs: usize,
    /// CPU seconds each hog used (it really competed for the cores).
    pub(super) hog_cpu_s: Vec<f64>,
    pub(super) log_every: Option<u64>,
    /// Time the hypervisor took from each CPU during the run (/proc/stat steal), s: a VM's
    /// host preemption, which no priority inside the guest can prevent.
    pub(super) steal_s: Vec<f64>,
    /// 1-minute load average at the start and at the end (other work on the machine).
    pub(super) load_start: f64,
    pub(super) load_end: f64,
    pub(super) run_dir: PathBuf,
    pub(super) run_exit: String,
    pub(super) wall_s: f64,
    pub(super) deadline_checks: u64,
    pub(super) deadline_misses: u64,
    pub(super) misses_per_million: f64,
    pub(super) machine_stall: u64,
    pub(super) ours_late: u64,
    pub(super) ours_other: u64,
    pub(super) unclassified: u64,
    pub(super) ours: u64,
    pub(super) failsafe_entries_leader: u64,
    pub(super) failsafe_entries_follower: u64,
    pub(super) rows_dropped: u64,
    pub(super) warmup_s: f64,
    pub(super) sample_s: f64,
    pub(super) memory: Vec<Memory>,
    pub(super) memory_growth: bool,
}

/// Memory figures of one process from its samples `(t_s, rss, hwm)`.
pub(super) fn memory_of(
    name: &str,
    pid: i32,
    samples: &[(f64, u64, u64)],
    warmup: f64,
) -> Option<Memory> {
    let base = samples.iter().position(|s| s.0 >= warmup)?;
    let (t0, rss0, hwm0) = samples[base];
    let &(_, last, hwm_last) = samples.last()?;
    let max = samples[base..].iter().map(|s| s.1).max()?;
    Some(Memory {
        process: name.into(),
        pid,
        samples: samples.len(),
        baseline_at_s: t0,
        baseline_rss_kb: rss0,
        last_rss_kb: last,
        max_rss_kb: samples.iter().map(|s| s.1).max()?,
        growth_kb: last as i64 - rss0 as i64,
        peak_above_baseline_kb: max as i64 - rss0 as i64,
        hwm_at_baseline_kb: hwm0,
        hwm_last_kb: hwm_last,
    })
}

impl Soak {
    /// The soak's lines on stdout: the run, the machine, misses, failsafe, memory per process.
    pub(super) fn print(&self) {
        let soak = self;
        println!(
            "soak {} s at {} Hz, {} hog(s) (CPU s: {}), wall {:.1} s",
            soak.duration_s,
            soak.rate_hz,
            soak.hogs,
            soak.hog_cpu_s
                .iter()
                .map(|c| format!("{c:.1}"))
                .collect::<Vec<_>>()
                .join(", "),
            soak.wall_s
        );
        println!(
            "machine: CPU steal {} s; load average {:.2} at start, {:.2} at end",
            soak.steal_s
                .iter()
                .map(|c| format!("{c:.1}"))
                .collect::<Vec<_>>()
                .join(" / "),
            soak.load_start,
            soak.load_end
        );
        println!(
            "deadline misses {} of {} checks ({:.1} per million): machine_stall {}, ours_late {}, ours_other {}, unclassified {}",
            soak.deadline_misses,
            soak.deadline_checks,
            soak.misses_per_million,
            soak.machine_stall,
            soak.ours_late,
            soak.ours_other,
            soak.unclassified
        );
        println!(
            "failsafe entries: leader {}, follower {}; trajectory rows dropped {}",
            soak.failsafe_entries_leader, soak.failsafe_entries_follower, soak.rows_dropped
        );
        println!(
            "{:<13} {:>8} | {:>12} {:>10} {:>10} {:>10} | {:>10} {:>9} | {:>11}",
            "process",
            "samples",
            "VmRSS kB@t s",
            "last",
            "max",
            "growth",
            "peak-base",
            "VmHWM",
            "HWM last"
        );
        for m in &soak.memory {
            println!(
                "{:<13} {:>8} | {:>7}@{:<4.0} {:>10} {:>10} {:>10} | {:>10} {:>9} | {:>11}",
                m.process,
                m.samples,
                m.baseline_rss_kb,
                m.baseline_at_s,
                m.last_rss_kb,
                m.max_rss_kb,
                m.growth_kb,
                m.peak_above_baseline_kb,
                m.hwm_at_baseline_kb,
                m.hwm_last_kb
            );
        }
        println!(
            "memory growth after the {} s warm-up: {}",
            soak.warmup_s,
            if soak.memory_growth { "YES" } else { "none" }
        );
    }

    /// No memory growth is allowed: the exit status says so too.
    pub(super) fn check_memory(&self) -> Result<()> {
        let soak = self;
        ensure!(
            !soak.memory_growth,
            "memory grew after the warm-up: {}",
            soak.memory
                .iter()
                .map(|m| format!(
                    "{} {:+} kB (peak {:+} kB, VmHWM {} -> {} kB)",
                    m.process,
                    m.growth_kb,
                    m.peak_above_baseline_kb,
                    m.hwm_at_baseline_kb,
                    m.hwm_last_kb
                ))
                .collect::<Vec<_>>()
                .join(", ")
        );
        Ok(())
    }
}
