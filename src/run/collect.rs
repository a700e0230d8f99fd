//! Collecting a run: the stats files, processes.json, latency.json and the printed report.

use std::process::ExitCode;

use anyhow::{bail, Context, Result};
use uam_node::{self as ipc, End, Mode};
use uam_rt::{KnobResult, LatencyStats, Report};

use super::args::RunArgs;
use super::children::{describe, Proc};

#[derive(serde::Serialize)]
pub(super) struct ProcessEntry {
    pub(super) role: String,
    pub(super) name: String,
    pub(super) command: String,
    pub(super) pid: u32,
    pub(super) exit: String,
    pub(super) exit_at_s: Option<f64>,
    pub(super) end: Option<End>,
    pub(super) counters: Option<ipc::IoCounters>,
    pub(super) knobs: Vec<uam_rt::KnobResult>,
    pub(super) log: String,
}

#[derive(serde::Serialize)]
pub(super) struct ProcessesFile {
    pub(super) instance: String,
    pub(super) mode: Mode,
    pub(super) strategy: String,
    pub(super) control_hz: f64,
    pub(super) wall_s: f64,
    pub(super) failure: Option<String>,
    pub(super) processes: Vec<ProcessEntry>,
}

/// The run's record and report from what its processes left: processes.json, latency.json,
/// the summary's first divergence, and the printed report; the run's exit code.
pub(super) fn collect(
    a: &RunArgs,
    p: &uam_model::params::Params,
    instance: &str,
    procs: &[Proc],
    witnessed: Vec<(LatencyStats, Vec<KnobResult>)>,
    mut failure: Option<String>,
    wall: f64,
) -> Result<ExitCode> {
    let out = &a.out;
    let (entries, mut parts) = entries(procs);
    if failure.is_none() {
        if let Some(e) = entries.iter().find(|e| e.end.is_none()) {
            failure = Some(format!("{} wrote no stats file", e.name));
        }
    }
    for (w, knobs) in witnessed {
        for k in knobs.iter().filter(|k| !k.applied) {
            errln!("uam run: witness {}: warning: {k}", w.process());
        }
        parts.push(w);
    }
    let report = Report::from_parts(&parts);
    ipc::write_json(&out.join("latency.json"), &report).map_err(anyhow::Error::msg)?;
    let pf = ProcessesFile {
        instance: instance.into(),
        mode: a.mode,
        strategy: a.strategy.to_string(),
        control_hz: p.timing.control_hz,
        wall_s: wall,
        failure: failure.clone(),
        processes: entries,
    };
    ipc::write_json(&out.join("processes.json"), &pf).map_err(anyhow::Error::msg)?;
    add_first_divergence(&out.join("summary.json"), &report)?;
    let summary: Option<uam_node::SummaryCore> = std::fs::read_to_string(out.join("summary.json"))
        .ok()
        .and_then(|t| serde_json::from_str(&t).ok());
    print_report(a, procs, &pf, &report, parts.len());
    if let Some(s) = &summary {
        print_speed(a.mode, s, wall);
    }
    outln!("results in {}", out.display());
    if let Some(f) = failure {
        bail!("run failed: {f}");
    }
    let diverged = summary.is_some_and(|s| s.diverged);
    Ok(if diverged {
        ExitCode::from(2)
    } else {
        ExitCode::SUCCESS
    })
}

/// Each process's entry of processes.json, and the latency figures of those that are not
/// gateways (a gateway's own figures are its network hop, reported apart).
fn entries(procs: &[Proc]) -> (Vec<ProcessEntry>, Vec<LatencyStats>) {
    let mut parts = Vec::new();
    let mut entries = Vec::new();
    for pr in procs {
        let st = ipc::read_stats(&pr.stats);
        let (end, counters, knobs) = match &st {
            Ok(s) => (Some(s.end.clone()), Some(s.counters), s.knobs.clone()),
            Err(_) => (None, None, vec![]),
        };
        if let Ok(s) = st {
            if pr.role != "gateway" {
                parts.push(s.latency);
            }
        }
        entries.push(ProcessEntry {
            role: pr.role.clone(),
            name: pr.name.clone(),
            command: pr.command.clone(),
            pid: pr.child.id(),
            exit: pr
                .exit
                .map(|(s, _)| describe(&s))
                .unwrap_or_else(|| "running".into()),
            exit_at_s: pr.exit.map(|(_, t)| t),
            end,
            counters,
            knobs,
            log: pr.log.display().to_string(),
        });
    }
    (entries, parts)
}

/// The plant's summary, the deadline report, the network hop and one line per process.
fn print_report(a: &RunArgs, procs: &[Proc], pf: &ProcessesFile, report: &Report, n: usize) {
    if let Ok(text) = std::fs::read_to_string(a.out.join("summary.txt")) {
        outln!("{}", text.trim_end());
    }
    outln!(
        "\ndeadline report ({} mode; {n} process stats):",
        a.mode.name()
    );
    out!("{report}");
    let gateways: Vec<std::path::PathBuf> = procs
        .iter()
        .filter(|p| p.role == "gateway")
        .map(|p| p.stats.clone())
        .collect();
    if let Some(hop) = super::remote::hop_report(&gateways) {
        outln!("{hop}");
    }
    if a.mode == Mode::Realtime {
        match &report.first_divergence {
            Some(d) => outln!("{d}"),
            None => outln!(
                "every deadline met: each tick applied the answer to its own state, as lockstep does"
            ),
        }
    }
    for e in &pf.processes {
        let knobs: Vec<String> = e.knobs.iter().map(|k| k.to_string()).collect();
        let c = e.counters.unwrap_or_default();
        outln!(
            "  {:<13} {:<16} sent {:>6} received {:>6} rejected {} late {} stale periods {} holds {} rows dropped {}{}",
            e.name,
            e.exit,
            c.sent,
            c.received,
            c.rejected.total(),
            c.late_answers,
            c.stale_periods,
            c.holds,
            c.rows_dropped,
            if knobs.is_empty() { String::new() } else { format!(" [{}]", knobs.join("; ")) }
        );
    }
}

/// Simulated seconds per second of the plant's loop, and of the whole run.
fn print_speed(mode: Mode, s: &uam_node::SummaryCore, wall: f64) {
    let sim = s.duration_s;
    let loop_wall = s.wall_s;
    let label = if mode == Mode::Lockstep {
        "lockstep speed"
    } else {
        "realtime pace"
    };
    outln!(
        "{label}: {sim:.2} s simulated in {loop_wall:.2} s of loop ({:.1}x real time; {:.1}x including start-up, {wall:.2} s wall)",
        if loop_wall > 0.0 { sim / loop_wall } else { 0.0 },
        if wall > 0.0 { sim / wall } else { 0.0 }
    );
}

/// Adds the deadline report's `first_divergence` (classified only now, from every process's
/// stats) to the plant's summary.json; a missing summary (a failed run) is left missing.
fn add_first_divergence(path: &std::path::Path, report: &Report) -> Result<()> {
    let Ok(text) = std::fs::read_to_string(path) else {
        return Ok(());
    };
    let mut v: serde_json::Map<String, serde_json::Value> =
        serde_json::from_str(&text).with_context(|| format!("{}", path.display()))?;
    v.insert(
        "first_divergence".into(),
        serde_json::to_value(&report.first_divergence)?,
    );
    ipc::write_json(path, &v).map_err(anyhow::Error::msg)
}
