//! Around a run's processes: its entry for `uam ls` while they fly, the instances released
//! after them, and the MCAP log and figures of a simulated run.

use uam::mcap_follow::McapFollow;
use uam_model::params::Params;
use uam_node::{self as ipc, PlantKind, RunPlan};

use super::args::RunArgs;
use super::children::Proc;
use super::registry;

/// Listed for `uam ls` while it runs; the entry goes when the registration drops (a launcher
/// killed meanwhile leaves it, and is then shown dead).
pub(super) fn register(plan: &RunPlan, procs: &[Proc], what: &str) -> registry::Registration {
    let out = &plan.out;
    registry::Registration::write(&registry::Entry {
        instance: plan.instance.clone(),
        launcher_pid: std::process::id(),
        mode: plan.mode.name().to_string(),
        scenario: what.to_string(),
        out: std::path::absolute(out)
            .unwrap_or_else(|_| out.clone())
            .display()
            .to_string(),
        started_unix_s: std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map(|d| d.as_secs_f64())
            .unwrap_or(0.0),
        processes: procs
            .iter()
            .map(|p| registry::EntryProcess {
                role: p.role.clone(),
                binary: p.name.clone(),
                pid: p.child.id(),
            })
            .collect(),
    })
}

/// Releases the run's iceoryx2 instances (the remote side's too) once every child is reaped.
pub(super) fn release(instance: &str, remote: Option<&str>) {
    if let Some(r) = remote {
        if let Err(e) = ipc::release_instance(r) {
            errln!("uam run: warning: releasing instance {r}: {e}");
        }
    }
    match ipc::release_instance(instance) {
        Ok(r) => {
            if r.dead_cleaned > 0 {
                errln!(
                    "uam run: cleaned up {} dead iceoryx2 node(s)",
                    r.dead_cleaned
                );
            }
            if r.alive > 0 {
                errln!(
                    "uam run: warning: {} node(s) of instance {instance} that this run did not \
                     start are still alive; its node counter stays in /dev/shm until they have \
                     left and the instance is released again",
                    r.alive
                );
            }
        }
        Err(e) => errln!("uam run: warning: releasing instance {instance}: {e}"),
    }
}

/// The MCAP log (`mcap`, following the trajectory while the run went) is made from the
/// trajectory's complete lines, so it is finalised whatever ended the run (also with
/// --no-plot); figures only for a run that ran to its end.
pub(super) fn after_run(
    a: &RunArgs,
    p: &Params,
    started: std::time::SystemTime,
    clean: bool,
    mcap: Option<McapFollow>,
) {
    if a.plant == PlantKind::Sim && a.out.join("trajectory.csv").is_file() {
        let finish = mcap.map(|m| -> crate::outputs::Finish { Box::new(move || m.finish()) });
        crate::outputs::after_run(&a.out, p, started, !a.no_plot && clean, finish);
    }
}

/// Starts the MCAP log of a simulated run, following its trajectory while it goes.
pub(super) fn follow_mcap(
    a: &RunArgs,
    p: &Params,
    started: std::time::SystemTime,
) -> Option<McapFollow> {
    (a.plant == PlantKind::Sim)
        .then(|| McapFollow::start(&a.out, p, uam::mcap_log::unix_ns(started)))
}
