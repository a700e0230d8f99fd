//! The command line every process of a run takes (the launcher passes it), what to fly and
//! with which parameters (declared once: `uam sim`, `uam run`, the plant and the leader take
//! these same flags), the knob policy, and the reading of the launcher's parameter file.

use std::path::PathBuf;

use uam_control::scenario::ScenarioKind;
use uam_control::{LeaderLaw, RunSpec};
use uam_model::params::{ActuatorParams, ObjectModel, Params, SensorParams};
use uam_rt::WaitStrategy;

use crate::wait::{Mode, LOCKSTEP_SPIN_NS};

/// The flags every process of a run takes, plant side and controllers alike (the launcher
/// passes them).
#[derive(clap::Args, Debug, Clone)]
pub struct ProcessArgs {
    /// The run's plan (run.plan.toml, written by `uam run`): the instance, parameters, mode
    /// and loop knobs of this process's role come from it, whatever the other flags say.
    #[arg(long)]
    pub plan: Option<PathBuf>,
    /// Run instance: services under uam/<instance>/, iceoryx2 prefix uam_<instance>_.
    #[arg(
        long,
        required_unless_present = "plan",
        default_value = "",
        hide_default_value = true
    )]
    pub instance: String,
    /// Resolved parameters (TOML written by the launcher).
    #[arg(long, required_unless_present = "plan", default_value = "", hide_default_value = true,
        value_parser = any_path)]
    pub params: PathBuf,
    /// lockstep | realtime
    #[arg(long, default_value = "lockstep", value_parser = choice::<Mode>("mode"))]
    pub mode: Mode,
    /// Realtime wait: sleep | spin | spin:NS | event (event: lockstep waits block on events).
    #[arg(long, default_value = "sleep")]
    pub strategy: WaitStrategy,
    /// Stats file written at exit.
    #[arg(long)]
    pub stats: Option<PathBuf>,
    /// Pin to this CPU.
    #[arg(long)]
    pub cpu: Option<usize>,
    /// SCHED_FIFO priority in realtime (default: plant side 80, controllers 70).
    #[arg(long)]
    pub fifo_priority: Option<i32>,
    /// Do not ask for SCHED_FIFO/mlockall in realtime.
    #[arg(long)]
    pub no_rt: bool,
    /// Give up if the peers (and a backend's bring-up) are not there within this, ms.
    #[arg(long, default_value_t = 20_000)]
    pub startup_timeout_ms: u64,
    /// Give up if a peer falls silent for this long, ms.
    #[arg(long, default_value_t = 2_000)]
    pub peer_timeout_ms: u64,
    /// Lockstep: yield-poll this long before sleeping, us (longer: faster on an idle machine,
    /// slower on a loaded one).
    #[arg(long, default_value_t = LOCKSTEP_SPIN_NS / 1000)]
    pub spin_us: u64,
    /// The parameters a plan carries (set when `--plan` is applied).
    #[arg(skip)]
    pub planned_params: Option<Box<Params>>,
}

impl ProcessArgs {
    /// The plan's parameters when there is one, else the launcher's parameter file, read and
    /// validated.
    pub fn read_params(&self) -> Result<Params, String> {
        match &self.planned_params {
            Some(p) => Ok((**p).clone()),
            None => read_params(&self.params).map_err(|e| format!("parameters: {e}")),
        }
    }

    /// The RT knobs to ask for, with `fifo_default` unless a priority was given.
    pub fn knobs(&self, fifo_default: i32) -> uam_rt::RtKnobs {
        knobs_for(
            self.mode,
            !self.no_rt,
            self.fifo_priority.unwrap_or(fifo_default),
            self.cpu,
        )
    }
}

/// The flags of a controller process.
#[derive(clap::Args, Debug, Clone)]
pub struct ControllerArgs {
    #[command(flatten)]
    pub p: ProcessArgs,
    /// Realtime phase after the plant's tick, us (default: half a period; 0 with event).
    #[arg(long)]
    pub offset_us: Option<u64>,
    /// The role the launcher starts this process as (`leader` or `follower`); a binary given
    /// another role than its own refuses to start. Every controller takes it, so a built-in
    /// binary and a replacement (`uam run --follower-bin`) share one command line.
    #[arg(long)]
    pub role: Option<String>,
}

/// What to fly: the plant, the leader, `uam sim` and `uam run` take these.
#[derive(clap::Args, Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct FlightArgs {
    /// study1 | study2 | study3 | hover | step
    #[arg(long, default_value = "study1", value_parser = choice::<ScenarioKind>("scenario"))]
    #[serde(with = "crate::plan::by_name")]
    pub scenario: ScenarioKind,
    /// Leader law: model (eqs. 18-19) | baseline (RotorS Lee SE(3) + joint PD).
    #[arg(long, default_value = "model", value_parser = choice::<LeaderLaw>("controller"))]
    #[serde(with = "crate::plan::by_name")]
    pub controller: LeaderLaw,
    /// Override the scenario's (or a recording's) duration, s.
    #[arg(long)]
    pub duration: Option<f64>,
    /// Fly the leader along a file's waypoints instead of a scenario: CSV `t,x,y,z,yaw` (yaw in
    /// degrees) or TOML `[[waypoint]]`, offsets from the start pose (examples/trajectories/).
    #[arg(long, conflicts_with = "scenario")]
    pub trajectory: Option<PathBuf>,
}

impl FlightArgs {
    pub fn study1() -> FlightArgs {
        FlightArgs {
            scenario: ScenarioKind::Study1,
            controller: LeaderLaw::Model,
            duration: None,
            trajectory: None,
        }
    }

    /// What to fly; a trajectory file is read and checked against the vehicles of `p`.
    pub fn spec(&self, p: &Params) -> anyhow::Result<RunSpec> {
        let trajectory = match &self.trajectory {
            Some(f) => Some(uam_control::waypoints::WaypointPath::load_for_run(f, p)?),
            None => None,
        };
        Ok(RunSpec {
            scenario: self.scenario,
            law: self.controller,
            duration_s: self.duration,
            trajectory,
        })
    }

    /// The run's name: the scenario's, or the trajectory file's.
    pub fn what(&self) -> String {
        match &self.trajectory {
            Some(f) => format!("trajectory {}", f.display()),
            None => self.scenario.name().to_string(),
        }
    }
}

/// What to fly and with which parameters: `uam sim`, `uam run` and `uam sweep` take these
/// (the processes of a run get the resolved parameters instead).
#[derive(clap::Args, Debug, Clone)]
pub struct ScenarioArgs {
    #[command(flatten)]
    pub flight: FlightArgs,
    /// Object model: rigid (44 states) | spring (the paper's 32) | none (the UAMs fly free).
    #[arg(long, value_parser = parse::<ObjectModel>)]
    pub object: Option<ObjectModel>,
    /// Follower admittance gain beta of eq. (21), m/s per N.
    #[arg(long)]
    pub beta: Option<f64>,
    /// Parameter preset: paper (Table 1) | rod.
    #[arg(long, default_value = "paper")]
    pub preset: String,
    /// TOML file overriding any subset of the preset.
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// What the state and wrench messages carry: ideal (the true values) | realistic (wrist
    /// F/T noise and bias, motion capture at 240 Hz with latency, IMU noise and bias, joint
    /// encoders; docs/MODEL.md). The preset a `[sensors]` section of --config refines.
    #[arg(long, value_parser = parse_sensors)]
    pub sensors: Option<String>,
    /// Seed of the plant's sensor noise (sensors.seed).
    #[arg(long)]
    pub seed: Option<u64>,
    /// How the rotors follow their commands: ideal (at once) | realistic (first-order lag,
    /// 12.5 ms up / 25 ms down; docs/MODEL.md). The preset an `[actuators]` section of --config
    /// refines.
    #[arg(long, value_parser = parse_actuators)]
    pub actuators: Option<String>,
    /// Control rate of plant and controllers, Hz (overrides timing.control_hz; the physics
    /// step must still divide the period).
    #[arg(long)]
    pub rate: Option<f64>,
}

fn parse_sensors(s: &str) -> Result<String, String> {
    SensorParams::preset(s).map(|_| s.to_string())
}

fn parse_actuators(s: &str) -> Result<String, String> {
    ActuatorParams::preset(s).map(|_| s.to_string())
}

fn parse<T: std::str::FromStr<Err = String>>(s: &str) -> Result<T, String> {
    s.parse()
}

impl ScenarioArgs {
    pub fn study1() -> ScenarioArgs {
        ScenarioArgs {
            flight: FlightArgs::study1(),
            object: None,
            beta: None,
            preset: "paper".into(),
            config: None,
            sensors: None,
            seed: None,
            actuators: None,
            rate: None,
        }
    }

    /// The resolved, validated parameters.
    pub fn params(&self) -> anyhow::Result<Params> {
        // The presets first, a config file's keys over them, then the flags that set one value.
        let mut base = Params::preset(&self.preset)?;
        if let Some(s) = &self.sensors {
            base.sensors = SensorParams::preset(s).map_err(anyhow::Error::msg)?;
        }
        if let Some(a) = &self.actuators {
            base.actuators = ActuatorParams::preset(a).map_err(anyhow::Error::msg)?;
        }
        let mut p = Params::load_over(base, self.config.as_deref())?;
        if let Some(o) = self.object {
            p.object.model = o;
        }
        if let Some(b) = self.beta {
            p.control.beta = b;
        }
        if let Some(seed) = self.seed {
            p.sensors.seed = seed;
        }
        if let Some(d) = self.flight.duration {
            anyhow::ensure!(
                d.is_finite() && d > 0.0,
                "--duration: {d} must be a positive number of seconds"
            );
        }
        p.validate()?;
        if let Some(r) = self.rate {
            anyhow::ensure!(
                r.is_finite() && r > 0.0,
                "--rate: {r} must be a positive number of Hz"
            );
            p.timing.control_hz = r;
            p.validate().map_err(|e| anyhow::anyhow!("--rate: {e}"))?;
        }
        Ok(p)
    }

    /// What to fly; a trajectory file is read and checked against the vehicles of `p`.
    pub fn spec(&self, p: &Params) -> anyhow::Result<RunSpec> {
        self.flight.spec(p)
    }
}

/// The RT knobs a process asks for: SCHED_FIFO, mlockall and pinning in realtime, only a
/// 1 ns timer slack in lockstep (its short sleeps would otherwise be stretched by 50 us).
pub fn knobs_for(mode: Mode, rt: bool, fifo_priority: i32, cpu: Option<usize>) -> uam_rt::RtKnobs {
    match (mode, rt) {
        (Mode::Realtime, true) => uam_rt::RtKnobs {
            fifo_priority: Some(fifo_priority),
            mlockall: true,
            cpu,
            timer_slack_ns: Some(1),
        },
        _ => uam_rt::RtKnobs {
            fifo_priority: None,
            mlockall: false,
            cpu,
            timer_slack_ns: Some(1),
        },
    }
}

/// Reads the resolved parameters a launcher wrote (complete TOML, validated).
pub fn read_params(path: &std::path::Path) -> Result<uam_model::params::Params, String> {
    let text = std::fs::read_to_string(path).map_err(|e| format!("{}: {e}", path.display()))?;
    let p: uam_model::params::Params = toml::from_str(&text)
        .map_err(|e| format!("{}: {}", path.display(), e.to_string().replace('\n', " ")))?;
    p.validate()
        .map_err(|e| format!("{}: {e}", path.display()))?;
    Ok(p)
}

/// A path, the empty one too (a flag that `--plan` makes optional defaults to it; clap's own
/// path parser refuses an empty value).
pub fn any_path(s: &str) -> Result<PathBuf, String> {
    Ok(PathBuf::from(s))
}

/// A clap value parser for an enum that derives `clap::ValueEnum`, with the project's
/// one-line error (`unknown scenario `loop` (expected hover, study1, ... or step)`) instead of
/// clap's two-line one with its `[possible values: ...]` line.
pub fn choice<T: clap::ValueEnum + Clone + Send + Sync + 'static>(
    what: &'static str,
) -> impl Fn(&str) -> Result<T, String> + Clone + Send + Sync + 'static {
    move |s: &str| {
        T::from_str(s, false).map_err(|_| {
            let names: Vec<String> = T::value_variants()
                .iter()
                .filter_map(|v| v.to_possible_value())
                .map(|v| v.get_name().to_string())
                .collect();
            let expected = match names.split_last() {
                Some((last, rest)) if !rest.is_empty() => format!("{} or {last}", rest.join(", ")),
                Some((last, _)) => last.clone(),
                None => String::new(),
            };
            format!("unknown {what} `{s}` (expected {expected})")
        })
    }
}

/// The flags every plant-side process takes (the launcher passes them).
#[derive(clap::Args, Debug, Clone)]
pub struct LoopArgs {
    #[command(flatten)]
    pub p: ProcessArgs,
    /// Where the backend's outputs (trajectory.csv, summary.json, ...) go.
    #[arg(long, required_unless_present = "plan", default_value = "", hide_default_value = true,
        value_parser = crate::args::any_path)]
    pub out: PathBuf,
    /// Also write the iceoryx2 listing of this instance's services and their nodes here, once
    /// every port is connected.
    #[arg(long)]
    pub services: Option<PathBuf>,
    /// Lockstep: longest wait for one answer before the tick goes on without it (and the run
    /// is marked divergent), ms. A whole second: a controller starved by a loaded machine
    /// answers late, not never, and a lockstep run must stay bit-identical through it.
    #[arg(long, default_value_t = 1_000)]
    pub answer_timeout_ms: u64,
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A config's keys override the presets the flags pick; the flags that set one value
    /// override the config.
    #[test]
    fn a_config_refines_the_sensor_and_actuator_presets() {
        let path = std::env::temp_dir().join(format!("uam-args-{}.toml", std::process::id()));
        let text = "[sensors.imu]\ngyro_noise = 0.0\n[actuators]\ntime_constant_up_s = 0.02\n\
                    [sensors]\nseed = 5\n";
        std::fs::write(&path, text).unwrap();
        let mut a = ScenarioArgs::study1();
        a.config = Some(path.clone());
        a.sensors = Some("realistic".into());
        a.actuators = Some("realistic".into());
        let p = a.params();
        a.seed = Some(9);
        let seeded = a.params();
        let _ = std::fs::remove_file(&path);
        let p = p.unwrap();
        let realistic = SensorParams::realistic();
        assert_eq!(p.sensors.imu.gyro_noise, 0.0);
        assert_eq!(p.sensors.imu.accel_noise, realistic.imu.accel_noise);
        assert_eq!(p.sensors.pose, realistic.pose);
        assert_eq!(p.sensors.seed, 5);
        assert_eq!(p.actuators.time_constant_up_s, 0.02);
        let act = ActuatorParams::realistic();
        assert_eq!(p.actuators.time_constant_down_s, act.time_constant_down_s);
        assert_eq!(seeded.unwrap().sensors.seed, 9);
    }
}
