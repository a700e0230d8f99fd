//! `uam ls`: the runs of this user alive on this machine, from the launchers' entries
//! (`run::registry`) and iceoryx2's node listing under the `uam_` prefixes; dead leftovers are
//! shown as such, and `--clean` removes them the way the launcher does.

use std::process::ExitCode;

use anyhow::Result;
use clap::Args;
use serde::Serialize;

use crate::run::registry::{self, Entry};

#[derive(Args, Debug)]
pub struct LsArgs {
    /// Only these instances (default: all of this user's).
    pub instances: Vec<String>,
    /// One JSON array instead of the table.
    #[arg(long)]
    pub json: bool,
    /// Remove what dead runs left: their entries, dead iceoryx2 nodes, the node counter.
    #[arg(long)]
    pub clean: bool,
}

#[derive(Debug, Serialize)]
struct ProcessRow {
    role: String,
    binary: String,
    pid: u32,
    /// running, sleeping, ... as /proc says; `gone` when no such process is left.
    state: String,
}

#[derive(Debug, Serialize)]
struct Row {
    instance: String,
    /// alive (its launcher runs) | dead (the launcher is gone, files stay).
    state: String,
    launcher_pid: Option<u32>,
    mode: Option<String>,
    scenario: Option<String>,
    uptime_s: Option<f64>,
    out: Option<String>,
    processes: Vec<ProcessRow>,
    /// iceoryx2 nodes of the instance: alive, dead.
    nodes_alive: usize,
    nodes_dead: usize,
    /// Set by --clean.
    cleaned: bool,
}

/// The state letter of `/proc/<pid>/stat` as a word, or `gone`.
fn proc_state(pid: u32) -> String {
    let Ok(stat) = std::fs::read_to_string(format!("/proc/{pid}/stat")) else {
        return "gone".into();
    };
    // `pid (comm) S ...`: the state follows the last `)` (comm may hold spaces and parens).
    let state = stat
        .rsplit_once(')')
        .and_then(|(_, rest)| rest.trim_start().chars().next());
    match state {
        Some('R') => "running",
        Some('S') => "sleeping",
        Some('D') => "disk-wait",
        Some('T') | Some('t') => "stopped",
        Some('Z') => "zombie",
        Some(_) => "other",
        None => "gone",
    }
    .into()
}

pub(crate) fn alive(pid: u32) -> bool {
    !matches!(proc_state(pid).as_str(), "gone" | "zombie")
}

/// Instances that have iceoryx2 node files under this user's root
/// (`nodes/uam_<instance>_<node id>.node_monitor`) or files in `/dev/shm`.
fn ipc_instances() -> Vec<String> {
    let mut all = node_file_instances();
    all.extend(uam_node::shm_instances());
    all.sort();
    all.dedup();
    all
}

fn node_file_instances() -> Vec<String> {
    let dir = uam_node::root::user_root().join("nodes");
    let Ok(rd) = std::fs::read_dir(dir) else {
        return Vec::new();
    };
    let mut out: Vec<String> = rd
        .flatten()
        .filter_map(|f| {
            let name = f.file_name().into_string().ok()?;
            let rest = name.strip_prefix("uam_")?.strip_suffix(".node_monitor")?;
            let (inst, id) = rest.rsplit_once('_')?;
            (!id.is_empty() && id.bytes().all(|b| b.is_ascii_digit())).then(|| inst.to_string())
        })
        .collect();
    out.sort();
    out.dedup();
    out
}

/// Alive and dead iceoryx2 nodes of `instance`.
fn node_counts(instance: &str) -> (usize, usize) {
    let Ok(cfg) = uam_node::config(instance) else {
        return (0, 0);
    };
    let (mut a, mut d) = (0, 0);
    let _ = iceoryx2::prelude::Node::<uam_node::Ipc>::list(&cfg, |s| {
        match s {
            iceoryx2::node::NodeState::Alive(_) => a += 1,
            iceoryx2::node::NodeState::Dead(_) => d += 1,
            _ => {}
        }
        iceoryx2::prelude::CallbackProgression::Continue
    });
    (a, d)
}

fn row_of(e: Option<&Entry>, instance: &str, now: f64) -> Row {
    let (nodes_alive, nodes_dead) = node_counts(instance);
    let processes: Vec<ProcessRow> = e
        .map(|e| {
            e.processes
                .iter()
                .map(|p| ProcessRow {
                    role: p.role.clone(),
                    binary: p.binary.clone(),
                    pid: p.pid,
                    state: proc_state(p.pid),
                })
                .collect()
        })
        .unwrap_or_default();
    let launcher_alive = e.is_some_and(|e| alive(e.launcher_pid));
    // Without an entry, only iceoryx2's word remains: alive nodes are a run (a third-party
    // client, or a launcher of another revision).
    let is_alive = launcher_alive || (e.is_none() && nodes_alive > 0);
    Row {
        instance: instance.to_string(),
        state: if is_alive { "alive" } else { "dead" }.into(),
        launcher_pid: e.map(|e| e.launcher_pid),
        mode: e.map(|e| e.mode.clone()),
        scenario: e.map(|e| e.scenario.clone()),
        uptime_s: e.map(|e| (now - e.started_unix_s).max(0.0)),
        out: e.map(|e| e.out.clone()),
        processes,
        nodes_alive,
        nodes_dead,
        cleaned: false,
    }
}

/// Removes what a dead run left: dead nodes, the instance's node counter, its entry.
fn clean(row: &mut Row, entry: Option<&std::path::Path>) -> Result<()> {
    if let Ok(cfg) = uam_node::config(&row.instance) {
        uam_node::cleanup_stale(&cfg)?;
    }
    let r = uam_node::release_instance(&row.instance)?;
    if r.alive == 0 {
        if let Some(p) = entry {
            let _ = std::fs::remove_file(p);
        }
        row.cleaned = true;
    }
    Ok(())
}

pub fn run(a: LsArgs) -> Result<ExitCode> {
    let now = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_secs_f64())
        .unwrap_or(0.0);
    let entries = registry::read_all();
    let mut rows: Vec<(Row, Option<std::path::PathBuf>)> = entries
        .iter()
        .map(|(p, e)| (row_of(Some(e), &e.instance, now), Some(p.clone())))
        .collect();
    for inst in ipc_instances() {
        if !entries.iter().any(|(_, e)| e.instance == inst) {
            rows.push((row_of(None, &inst, now), None));
        }
    }
    if !a.instances.is_empty() {
        rows.retain(|(r, _)| a.instances.contains(&r.instance));
    }
    if a.clean {
        for (row, path) in rows.iter_mut().filter(|(r, _)| r.state == "dead") {
            if let Err(e) = clean(row, path.as_deref()) {
                errln!("uam ls: cleaning {}: {e:#}", row.instance);
            }
        }
    }
    let rows: Vec<Row> = rows.into_iter().map(|(r, _)| r).collect();
    // Written in one go, and a closed pipe (`uam ls | head`) is no error.
    let text = if a.json {
        serde_json::to_string_pretty(&rows)? + "\n"
    } else {
        table(&rows)
    };
    use std::io::Write;
    let _ = std::io::stdout().lock().write_all(text.as_bytes());
    Ok(ExitCode::SUCCESS)
}

fn table(rows: &[Row]) -> String {
    use std::fmt::Write;
    let mut t = String::new();
    if rows.is_empty() {
        let _ = writeln!(
            t,
            "no uam runs of this user (iceoryx2 root {})",
            uam_node::root::user_root().display()
        );
        return t;
    }
    let _ = writeln!(
        t,
        "{:<24} {:<6} {:<9} {:<10} {:>8}  {:<16} {:<16} {:<16} {:<6} OUTPUT",
        "INSTANCE", "STATE", "MODE", "SCENARIO", "UPTIME", "PLANT", "LEADER", "FOLLOWER", "NODES"
    );
    let dash = || "-".to_string();
    for r in rows {
        let proc_of = |role: &str| {
            r.processes
                .iter()
                .find(|p| p.role == role)
                .map(|p| format!("{} {}", p.pid, p.state))
                .unwrap_or_else(dash)
        };
        // Processes beside the loops (uam-ros2, gateways) follow the output folder.
        let beside: String = r
            .processes
            .iter()
            .filter(|p| !["plant", "leader", "follower"].contains(&p.role.as_str()))
            .map(|p| format!("  {} {} {}", p.binary, p.pid, p.state))
            .collect();
        let _ = writeln!(
            t,
            "{:<24} {:<6} {:<9} {:<10} {:>8}  {:<16} {:<16} {:<16} {:<6} {}{}{}",
            r.instance,
            r.state,
            r.mode.clone().unwrap_or_else(dash),
            r.scenario.clone().unwrap_or_else(dash),
            r.uptime_s.map(|u| format!("{u:.0} s")).unwrap_or_else(dash),
            proc_of("plant"),
            proc_of("leader"),
            proc_of("follower"),
            format!("{}/{}", r.nodes_alive, r.nodes_alive + r.nodes_dead),
            r.out.clone().unwrap_or_else(dash),
            beside,
            if r.cleaned { "  (cleaned)" } else { "" }
        );
    }
    t
}
