//! The declared run: what `uam run` decided (roles, programs, instance, services, timing mode,
//! loop knobs, the resolved parameters), written once into the run's folder as
//! `run.plan.toml` and read by every process it starts (`--plan FILE`). A process started by
//! hand takes the same decisions as flags; a program that does not read plans (a gateway, a
//! `--follower-cmd` script) is given them as flags by [`controller_flags`].

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};
use uam_model::params::Params;
use uam_msg::Role;
use uam_rt::WaitStrategy;

use crate::args::LoopArgs;
use crate::args::{ControllerArgs, FlightArgs, ProcessArgs};
use crate::wait::Mode;

/// The plan's file name in a run's folder.
pub const PLAN_FILE: &str = "run.plan.toml";

/// What stands behind the plant side of the contract.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum PlantKind {
    /// The simulated pair (uam-plant).
    Sim,
    /// A recorded trajectory.csv played to the controllers (uam-plant --backend replay).
    Replay,
    /// The MAVLink hardware bridge (uam-bridge-mavlink), realtime only.
    Mavlink,
}

/// One run, as the launcher declared it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunPlan {
    /// The plant side's iceoryx2 instance (a remote controller's own is in its entry).
    pub instance: String,
    #[serde(with = "by_name")]
    pub mode: Mode,
    pub strategy: WaitStrategy,
    /// Realtime without SCHED_FIFO, mlockall and pinning.
    pub no_rt: bool,
    /// Lockstep yield-poll before sleeping, us (none: each process's default).
    pub spin_us: Option<u64>,
    /// Controllers' realtime phase after the plant's tick, us (none: their default).
    pub offset_us: Option<u64>,
    /// The run's folder: the plant side's outputs.
    pub out: PathBuf,
    /// Where the plant writes the iceoryx2 listing of the instance's services.
    pub services: PathBuf,
    /// The parameters below as a file of their own, for programs that read one.
    pub params_file: PathBuf,
    pub plant: PlantPlan,
    /// What to fly (a trajectory file by its absolute path).
    pub flight: FlightArgs,
    /// Every process, in start order: the plant side first.
    pub processes: Vec<PlannedProcess>,
    /// The resolved parameters, exactly (every process flies these numbers).
    pub params: Params,
}

/// The plant side's own part.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PlantPlan {
    pub kind: PlantKind,
    /// One trajectory row in this many periods.
    pub log_every: u64,
    /// Lockstep: sim seconds per wall second.
    pub pace: Option<f64>,
    /// replay: the recording played.
    pub replay: Option<PathBuf>,
    /// mavlink: the bridge's TOML and the one vehicle driven.
    pub bridge_config: Option<PathBuf>,
    pub vehicle: Option<String>,
}

/// One process of the run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PlannedProcess {
    /// plant | leader | follower | gateway
    pub role: String,
    /// The slot's built-in binary: names its log and stats file.
    pub binary: String,
    /// What runs (the binary, a replacement, or `ip netns exec ...`) and its leading words.
    pub program: PathBuf,
    pub lead: Vec<String>,
    /// Its iceoryx2 instance (the remote side's for a remote controller).
    pub instance: String,
    pub cpu: Option<usize>,
    pub stats: PathBuf,
    /// Reads this plan (`--plan FILE`, controllers also `--role R`); otherwise it is given
    /// `args` alone.
    pub reads_plan: bool,
    /// The flags of a program that does not read the plan.
    pub args: Vec<String>,
}

impl RunPlan {
    /// Reads a plan (complete TOML; its parameters validated).
    pub fn read(path: &Path) -> Result<RunPlan, String> {
        let text = std::fs::read_to_string(path).map_err(|e| format!("{}: {e}", path.display()))?;
        let plan: RunPlan = toml::from_str(&text)
            .map_err(|e| format!("{}: {}", path.display(), e.to_string().replace('\n', " ")))?;
        plan.params
            .validate()
            .map_err(|e| format!("{}: {e}", path.display()))?;
        Ok(plan)
    }

    /// Writes the plan and reads it back: the processes must see exactly these numbers.
    pub fn write(&self, path: &Path) -> Result<(), String> {
        let text = toml::to_string(self).map_err(|e| format!("{}: {e}", path.display()))?;
        std::fs::write(path, text).map_err(|e| format!("{}: {e}", path.display()))?;
        match RunPlan::read(path)? == *self {
            true => Ok(()),
            false => Err(format!(
                "{}: the plan does not survive the TOML round trip",
                path.display()
            )),
        }
    }

    /// The entry of `role` (plant, leader or follower).
    pub fn process(&self, role: &str) -> Result<&PlannedProcess, String> {
        self.processes
            .iter()
            .find(|p| p.role == role)
            .ok_or_else(|| format!("the run's plan has no {role} process"))
    }

    /// The command line of `proc`: its leading words, then `--plan` or its own flags.
    pub fn command_line(&self, proc: &PlannedProcess, plan_file: &Path) -> Vec<String> {
        let mut args = proc.lead.clone();
        if proc.reads_plan {
            args.extend(["--plan".into(), plan_file.display().to_string()]);
            if proc.role == "leader" || proc.role == "follower" {
                args.extend(["--role".into(), proc.role.clone()]);
            }
        } else {
            args.extend(proc.args.iter().cloned());
        }
        args
    }
}

/// The flags that tell a controller program which does not read plans what the plan tells
/// uam-leader and uam-follower (docs/CONTROLLERS.md): the instance, the parameter file,
/// mode and loop knobs, its role, and for the leader what to fly.
pub fn controller_flags(plan: &RunPlan, proc: &PlannedProcess) -> Vec<String> {
    let mut v: Vec<String> = vec![
        "--instance".into(),
        proc.instance.clone(),
        "--params".into(),
        plan.params_file.display().to_string(),
        "--mode".into(),
        plan.mode.name().into(),
        "--strategy".into(),
        plan.strategy.to_string(),
    ];
    if plan.no_rt {
        v.push("--no-rt".into());
    }
    if let Some(us) = plan.spin_us {
        v.extend(["--spin-us".into(), us.to_string()]);
    }
    v.extend(["--role".into(), proc.role.clone()]);
    v.extend(["--stats".into(), proc.stats.display().to_string()]);
    if proc.role == "leader" {
        v.extend(flight_flags(&plan.flight));
    }
    if let Some(o) = plan.offset_us {
        v.extend(["--offset-us".into(), o.to_string()]);
    }
    if let Some(c) = proc.cpu {
        v.extend(["--cpu".into(), c.to_string()]);
    }
    v
}

/// What to fly, as the leader's and the plant's flags.
fn flight_flags(f: &FlightArgs) -> Vec<String> {
    let mut v: Vec<String> = match &f.trajectory {
        Some(t) => vec!["--trajectory".into(), t.display().to_string()],
        None => vec!["--scenario".into(), f.scenario.name().into()],
    };
    v.extend(["--controller".into(), f.controller.name().into()]);
    if let Some(d) = f.duration {
        v.extend(["--duration".into(), d.to_string()]);
    }
    v
}

impl ProcessArgs {
    /// Takes this process's part of `--plan`, if given (the plan's entry of `role`).
    pub fn apply_plan(&mut self, role: &str) -> Result<Option<RunPlan>, String> {
        let Some(path) = &self.plan else {
            return Ok(None);
        };
        let plan = RunPlan::read(path)?;
        let me = plan.process(role)?;
        self.instance = me.instance.clone();
        self.params = plan.params_file.clone();
        self.mode = plan.mode;
        self.strategy = plan.strategy;
        self.stats = Some(me.stats.clone());
        self.cpu = me.cpu;
        self.no_rt = plan.no_rt;
        if let Some(us) = plan.spin_us {
            self.spin_us = us;
        }
        self.planned_params = Some(Box::new(plan.params.clone()));
        Ok(Some(plan))
    }
}

impl ControllerArgs {
    /// Takes the controller's part of `--plan`, if given: the entry of `--role`, else of
    /// `own` (the binary's own role).
    pub fn apply_plan(&mut self, own: Role) -> Result<Option<RunPlan>, String> {
        let role = self.role.clone().unwrap_or_else(|| own.name().to_string());
        let plan = self.p.apply_plan(&role)?;
        if let Some(plan) = &plan {
            self.offset_us = plan.offset_us;
            self.role = Some(role);
        }
        Ok(plan)
    }
}

impl LoopArgs {
    /// Takes the plant side's part of `--plan`, if given.
    pub fn apply_plan(&mut self) -> Result<Option<RunPlan>, String> {
        let plan = self.p.apply_plan("plant")?;
        if let Some(plan) = &plan {
            self.out = plan.out.clone();
            self.services = Some(plan.services.clone());
        }
        Ok(plan)
    }
}

/// Serde of a `clap::ValueEnum` by its command-line name (`lockstep`, `study1`, `model`).
pub(crate) mod by_name {
    use serde::{Deserialize, Deserializer, Serializer};

    pub fn serialize<T: clap::ValueEnum, S: Serializer>(v: &T, s: S) -> Result<S::Ok, S::Error> {
        let name = v
            .to_possible_value()
            .map(|p| p.get_name().to_string())
            .unwrap_or_default();
        s.serialize_str(&name)
    }

    pub fn deserialize<'de, T: clap::ValueEnum, D: Deserializer<'de>>(d: D) -> Result<T, D::Error> {
        let name = String::deserialize(d)?;
        T::from_str(&name, false).map_err(serde::de::Error::custom)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn plan(dir: &Path) -> RunPlan {
        let params = Params::load("paper", None).unwrap();
        let proc = |role: &str, reads_plan| PlannedProcess {
            role: role.into(),
            binary: format!("uam-{role}"),
            program: PathBuf::from(format!("/bin/uam-{role}")),
            lead: Vec::new(),
            instance: "t1".into(),
            cpu: None,
            stats: dir.join(format!("uam-{role}.stats.json")),
            reads_plan,
            args: Vec::new(),
        };
        RunPlan {
            instance: "t1".into(),
            mode: Mode::Lockstep,
            strategy: WaitStrategy::Sleep,
            no_rt: false,
            spin_us: Some(50),
            offset_us: None,
            out: dir.to_path_buf(),
            services: dir.join("services.json"),
            params_file: dir.join("params.toml"),
            plant: PlantPlan {
                kind: PlantKind::Sim,
                log_every: 1,
                pace: None,
                replay: None,
                bridge_config: None,
                vehicle: None,
            },
            flight: FlightArgs::study1(),
            processes: vec![
                proc("plant", true),
                proc("leader", true),
                proc("follower", false),
            ],
            params,
        }
    }

    #[test]
    fn a_plan_reads_back_exactly_and_names_each_process_its_part() {
        let dir = std::env::temp_dir().join(format!("uam-plan-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let mut pl = plan(&dir);
        let f = dir.join(PLAN_FILE);
        pl.write(&f).unwrap();
        assert_eq!(RunPlan::read(&f).unwrap(), pl);
        let leader = pl.process("leader").unwrap();
        let cmd = pl.command_line(leader, &f);
        assert_eq!(cmd, ["--plan", f.to_str().unwrap(), "--role", "leader"]);
        let follower = pl.processes[2].clone();
        pl.processes[2].args = controller_flags(&pl, &follower);
        let flags = pl.command_line(&pl.processes[2], &f);
        assert!(
            flags.windows(2).any(|w| w == ["--role", "follower"]),
            "{flags:?}"
        );
        assert!(!flags.iter().any(|a| a == "--scenario"), "{flags:?}");
        use clap::Parser;
        #[derive(clap::Parser)]
        struct Cli {
            #[command(flatten)]
            p: ProcessArgs,
        }
        let mut a = Cli::parse_from(["x", "--plan", f.to_str().unwrap()]).p;
        a.apply_plan("leader").unwrap();
        assert_eq!((a.instance.as_str(), a.spin_us), ("t1", 50));
        assert_eq!(a.read_params().unwrap(), pl.params);
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
