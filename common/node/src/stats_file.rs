//! What each process writes to its `--stats FILE` at exit and the launcher reads back:
//! its end, transport counters, RT knobs and latency statistics.

use uam_msg::RejectCounts;

use crate::wait::Mode;

/// Transport counters of one process, written to its stats file.
#[derive(Debug, Clone, Copy, Default, serde::Serialize, serde::Deserialize)]
pub struct IoCounters {
    /// Messages received and accepted.
    pub received: u64,
    /// Rejected by validation, by reason.
    #[serde(flatten)]
    pub rejected: RejectCounts,
    /// Commands that answered an older state than the one due (lockstep: late answers).
    pub late_answers: u64,
    /// Messages sent.
    pub sent: u64,
    /// Periods in which the input was stale (controllers: a hold was sent instead).
    pub stale_periods: u64,
    /// Hold commands sent (controllers).
    pub holds: u64,
    /// Stale episodes entered.
    pub stale_entries: u64,
    /// Trajectory rows the logger could not take in time (realtime; zero in lockstep).
    pub rows_dropped: u64,
}

/// How a process ended.
#[derive(Debug, Clone, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum End {
    /// Ran to the scenario's end.
    Completed,
    /// SIGINT/SIGTERM.
    Stopped,
    /// A fatal error (its one-line text).
    Failed(String),
}

/// What a process writes to its `--stats FILE` at exit (the launcher merges `latency`).
#[derive(Debug, serde::Serialize)]
pub struct ProcessStats<'a> {
    pub process: &'a str,
    pub mode: Mode,
    pub end: End,
    pub counters: IoCounters,
    pub knobs: &'a [uam_rt::KnobResult],
    /// `LatencyStats::to_bytes` as JSON.
    pub latency: serde_json::Value,
}

/// Writes the stats file; errors are returned as text (the caller reports them on stderr).
pub fn write_stats(
    path: &std::path::Path,
    stats: &ProcessStats,
    latency: &uam_rt::LatencyStats,
) -> Result<(), String> {
    let lat = latency.to_bytes().map_err(|e| e.to_string())?;
    let v: serde_json::Value = serde_json::from_slice(&lat).map_err(|e| e.to_string())?;
    let s = ProcessStats {
        latency: v,
        end: stats.end.clone(),
        ..*stats
    };
    let text = serde_json::to_string_pretty(&s).map_err(|e| e.to_string())?;
    std::fs::write(path, text).map_err(|e| format!("{}: {e}", path.display()))
}

/// A stats file read back by the launcher.
#[derive(Debug)]
pub struct ReadStats {
    pub process: String,
    pub end: End,
    pub counters: IoCounters,
    pub knobs: Vec<uam_rt::KnobResult>,
    pub latency: uam_rt::LatencyStats,
}

pub fn read_stats(path: &std::path::Path) -> Result<ReadStats, String> {
    #[derive(serde::Deserialize)]
    struct File {
        process: String,
        end: End,
        counters: IoCounters,
        knobs: Vec<uam_rt::KnobResult>,
        latency: serde_json::Value,
    }
    let text = std::fs::read(path).map_err(|e| format!("{}: {e}", path.display()))?;
    let f: File = serde_json::from_slice(&text).map_err(|e| format!("{}: {e}", path.display()))?;
    let bytes = serde_json::to_vec(&f.latency).map_err(|e| e.to_string())?;
    let latency =
        uam_rt::LatencyStats::from_bytes(&bytes).map_err(|e| format!("{}: {e}", path.display()))?;
    Ok(ReadStats {
        process: f.process,
        end: f.end,
        counters: f.counters,
        knobs: f.knobs,
        latency,
    })
}

/// Writes `v` as pretty JSON (for binaries without their own serde_json).
pub fn write_json<T: serde::Serialize>(path: &std::path::Path, v: &T) -> Result<(), String> {
    let text = serde_json::to_string_pretty(v).map_err(|e| e.to_string())?;
    std::fs::write(path, text + "\n").map_err(|e| format!("{}: {e}", path.display()))
}
