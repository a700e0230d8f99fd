//! `uam run --ros2`: uam-ros2 beside the run's processes, on the plant's instance, with the
//! run's parameters and both vehicles' URDFs (written into the run's folder). It joins like a
//! gateway: started with the others, told to stop once the plant and controllers are done.

use std::path::Path;

use anyhow::{Context, Result};
use uam_model::params::Params;
use uam_node::plan::PlannedProcess;
use uam_node::RunPlan;

use super::args::RunArgs;

/// The process's name: its log and stats file.
const NAME: &str = "uam-ros2";

pub(super) fn apply(a: &RunArgs, p: &Params, plan: &mut RunPlan, program: &Path) -> Result<()> {
    let path = |p: &Path| p.display().to_string();
    let stats = super::plan::stats_of(&plan.out, NAME);
    let mut args = vec![
        "--name".to_string(),
        "uam_ros2".into(),
        "--instance".into(),
        plan.instance.clone(),
        "--params".into(),
        path(&plan.params_file),
        "--stats".into(),
        path(&stats),
        "--rate-hz".into(),
        a.ros2_rate_hz.to_string(),
    ];
    if let Some(d) = a.ros2_domain_id {
        args.extend(["--domain-id".into(), d.to_string()]);
    }
    for role in ["leader", "follower"] {
        let f = plan.out.join(format!("{role}.urdf"));
        std::fs::write(&f, uam::urdf::urdf(p, role))
            .with_context(|| format!("writing {}", f.display()))?;
        args.extend(["--urdf".into(), format!("{role}={}", path(&f))]);
    }
    plan.processes.push(PlannedProcess {
        // Started with the run, stopped after it, as the gateways are.
        role: "gateway".into(),
        binary: NAME.into(),
        program: program.to_path_buf(),
        lead: Vec::new(),
        instance: plan.instance.clone(),
        cpu: None,
        stats,
        reads_plan: false,
        args,
    });
    Ok(())
}
