//! The launcher's decisions, made once into the run's [`RunPlan`]: which programs fill the
//! plant, leader and follower slots, on which CPU, with which instance, mode, loop knobs and
//! parameters. The processes read it (`--plan`); nothing else tells them.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use uam_model::params::Params;
use uam_node::plan::{controller_flags, PlannedProcess, PlantPlan};
use uam_node::{FlightArgs, Mode, PlantKind, RunPlan};

use super::args::RunArgs;
use super::binaries::{binaries, builtin, programs};

/// The stats file of binary `name` in a run's `logs/`.
pub(super) fn stats_of(out: &Path, name: &str) -> PathBuf {
    out.join("logs").join(format!("{name}.stats.json"))
}

/// The run's plan: its processes (one vehicle's computer: the plant side and that vehicle's
/// controller), the plant side's part and what to fly; `--remote` is applied afterwards.
pub(super) fn plan(
    a: &RunArgs,
    p: &Params,
    instance: &str,
    vehicle: Option<&str>,
    pace: Option<f64>,
) -> Result<RunPlan> {
    let out = &a.out;
    let flight = FlightArgs {
        trajectory: match &a.scenario.flight.trajectory {
            Some(f) => Some(std::fs::canonicalize(f).with_context(|| f.display().to_string())?),
            None => None,
        },
        ..a.scenario.flight.clone()
    };
    let mut plan = RunPlan {
        instance: instance.to_string(),
        mode: a.mode,
        strategy: a.strategy,
        no_rt: a.no_rt,
        spin_us: a.spin_us,
        offset_us: a.offset_us,
        out: out.clone(),
        services: out.join("services.json"),
        params_file: out.join("params.toml"),
        plant: PlantPlan {
            kind: a.plant,
            log_every: a.log_every,
            pace,
            replay: a.replay.clone(),
            bridge_config: a.bridge_config.clone(),
            vehicle: a.vehicle.clone(),
        },
        flight,
        processes: Vec::new(),
        params: p.clone(),
    };
    plan.processes = processes(a, &plan, vehicle)?;
    Ok(plan)
}

/// The plant side, leader and follower: the built-in binaries read the plan, a replacement
/// (`--leader-bin`, `--follower-bin`, `--follower-cmd`) gets the controller's flags.
fn processes(a: &RunArgs, plan: &RunPlan, vehicle: Option<&str>) -> Result<Vec<PlannedProcess>> {
    let bins = binaries_of(a.plant);
    // Only the built-in binaries that run are looked for (and built if missing).
    let found = binaries(a.bin_dir.as_deref(), &builtin(a, bins))?;
    let progs = programs(a, &found, bins)?;
    let replaced = [
        false,
        a.leader_bin.is_some(),
        a.follower_bin.is_some() || a.follower_cmd.is_some(),
    ];
    // Two cores: the plant side alone on CPU 0, both controllers (phase-shifted) on CPU 1.
    let ncpu = std::thread::available_parallelism().map_or(1, |n| n.get());
    let pin = a.mode == Mode::Realtime && !a.no_rt && ncpu >= 2;
    let mut out = Vec::new();
    for (i, ((role, (program, lead)), bin)) in ["plant", "leader", "follower"]
        .into_iter()
        .zip(progs)
        .zip(bins)
        .enumerate()
    {
        if role != "plant" && vehicle.is_some_and(|v| v != role) {
            continue;
        }
        let mut proc = PlannedProcess {
            role: role.into(),
            binary: bin.into(),
            program,
            lead,
            instance: plan.instance.clone(),
            cpu: pin.then_some(usize::from(i > 0)),
            stats: stats_of(&a.out, bin),
            reads_plan: !replaced[i],
            args: Vec::new(),
        };
        if replaced[i] {
            proc.args = controller_flags(plan, &proc);
        }
        out.push(proc);
    }
    Ok(out)
}

/// The three built-in binaries of a run: plant side, leader, follower.
pub(super) fn binaries_of(kind: PlantKind) -> [&'static str; 3] {
    match kind {
        PlantKind::Sim | PlantKind::Replay => ["uam-plant", "uam-leader", "uam-follower"],
        PlantKind::Mavlink => ["uam-bridge-mavlink", "uam-leader", "uam-follower"],
    }
}
