//! `uam-ros2`: joins a running uam instance to a ROS 2 graph (docs/BRIDGE.md, "ROS 2").
//! Each vehicle's odometry, joint states, gripper wrench, rotor speeds and commands, `/tf` for
//! every body, the URDFs (transient local) and `/diagnostics` with each loop's deadline
//! health go out; `geometry_msgs/PoseStamped` setpoints and `trajectory_msgs/
//! MultiDOFJointTrajectory` timed paths for the leader come in, screened (`screen.rs`,
//! `path.rs`; `steer.rs`), for a leader flying `--scenario setpoint`. Latest value both ways: the
//! bridge reads iceoryx2 without waiting, and the loops never wait for it.
//!
//!     uam-ros2 --instance X --params P [--domain-id 0] [--rate-hz 100] [--urdf ROLE=FILE]

mod convert;
mod diagnostics;
mod feeds;
mod graph;
mod msgs;
mod path;
mod screen;
mod steer;

use std::path::PathBuf;
use std::time::Duration;

use anyhow::{Context, Result};
use clap::Parser;
use uam_msg::Role;
use uam_node::{self as ipc, End, IoCounters};

use convert::Vehicle;
use feeds::{PathOut, SetpointOut, StatsFeed, VehicleFeed};
use graph::{Graph, VehicleTopics};
use msgs::*;

#[derive(Parser, Debug)]
#[command(name = "uam-ros2", about = "Joins a uam instance to a ROS 2 graph")]
struct Args {
    /// The iceoryx2 instance (services uam/<instance>/...).
    #[arg(long)]
    instance: String,
    /// The run's parameters (the vehicles' arms and frames).
    #[arg(long)]
    params: PathBuf,
    /// The DDS domain (ROS_DOMAIN_ID; default: that variable, else 0).
    #[arg(long)]
    domain_id: Option<u16>,
    /// Rate of the vehicle topics and /tf, Hz (each carries the newest state).
    #[arg(long, default_value_t = 100.0)]
    rate_hz: f64,
    /// Rate of /diagnostics, Hz.
    #[arg(long, default_value_t = 2.0)]
    diagnostics_hz: f64,
    /// Header stamps: sim (the state's simulated time; /clock carries it) | wall.
    #[arg(long, default_value = "sim", value_parser = ["sim", "wall"])]
    stamp: String,
    /// A vehicle's URDF for /uam/<role>/robot_description, ROLE=FILE (`uam model --urdf`).
    #[arg(long)]
    urdf: Vec<String>,
    /// Setpoints: the frame they must be given in.
    #[arg(long, default_value = convert::WORLD)]
    setpoint_frame: String,
    /// Setpoints: oldest stamp accepted, ms behind the bridge's clock.
    #[arg(long, default_value_t = 500)]
    setpoint_stale_ms: u64,
    /// Setpoints: farthest from the last good one (or the leader, before any), m.
    #[arg(long, default_value_t = 2.0)]
    setpoint_max_jump_m: f64,
    /// Stats file written at exit (JSON).
    #[arg(long)]
    stats: Option<PathBuf>,
    /// The iceoryx2 and ROS 2 node name, and the name on the `ready` line.
    #[arg(long, default_value = "uam_ros2")]
    name: String,
}

/// What went out and came in, for the stats file.
#[derive(Debug, Default, serde::Serialize)]
struct Published {
    states: u64,
    commands: u64,
    diagnostics: u64,
}

/// The whole bridge: the run's side, the graph's side, and the counters.
struct Bridge {
    vehicles: Vec<(Vehicle, VehicleFeed, VehicleTopics)>,
    stats: StatsFeed,
    setpoint_out: SetpointOut,
    tf: ros2_client::Publisher<TfMessage>,
    clock: Option<ros2_client::Publisher<Clock>>,
    diagnostics: ros2_client::Publisher<DiagnosticArray>,
    setpoints: ros2_client::Subscription<PoseStamped>,
    paths: ros2_client::Subscription<MultiDofJointTrajectory>,
    path_out: PathOut,
    screen: screen::Screen,
    /// What a path must stay within (a `--trajectory` file's limits).
    limits: uam_control::waypoints::FlightLimits,
    /// The last good setpoint or path end: where the leader's reference will rest.
    target: Option<screen::Target>,
    counts: screen::Counts,
    path_counts: screen::Counts,
    io: IoCounters,
    published: Published,
}

fn main() -> std::process::ExitCode {
    ipc::exit(run(&Args::parse()))
}

fn run(a: &Args) -> Result<End> {
    ipc::check_instance(&a.instance).context("--instance")?;
    anyhow::ensure!(
        a.rate_hz > 0.0 && a.rate_hz <= 1000.0,
        "--rate-hz {}: between 0 and 1000",
        a.rate_hz
    );
    anyhow::ensure!(
        a.diagnostics_hz > 0.0 && a.diagnostics_hz <= 100.0,
        "--diagnostics-hz {}: between 0 and 100",
        a.diagnostics_hz
    );
    let p = ipc::read_params(&a.params).map_err(anyhow::Error::msg)?;
    let urdfs = read_urdfs(&a.urdf)?;
    let domain = match a.domain_id {
        Some(d) => d,
        None => domain_from_env()?,
    };
    ipc::install_signal_handlers();
    let (node, _) = ipc::node(&a.instance, &a.name)?;
    let mut g = Graph::new(domain, &a.name)?;
    let mut b = Bridge::new(a, &p, &node, &mut g)?;
    for (role, text) in urdfs {
        let (_, _, t) = &b.vehicles[role.index()];
        t.description
            .publish(StringMsg { data: text })
            .map_err(|e| anyhow::anyhow!("/uam/{}/robot_description: {e:?}", role.name()))?;
    }
    uam_node::outln!(
        "ready {} {} (ROS 2 domain {domain})",
        a.name,
        std::process::id()
    );
    use std::io::Write;
    let _ = std::io::stdout().flush();
    let result = b.serve(a);
    let end = match &result {
        Ok(()) => End::Stopped,
        Err(e) => End::Failed(ipc::chain(e)),
    };
    if let Some(path) = &a.stats {
        if let Err(e) = b.write_stats(path, a, &p, domain, &end) {
            uam_node::errln!("{}: writing stats: {e}", a.name);
        }
    }
    result.map(|()| End::Stopped)
}

fn domain_from_env() -> Result<u16> {
    match std::env::var("ROS_DOMAIN_ID") {
        Ok(v) if !v.is_empty() => v
            .parse()
            .with_context(|| format!("ROS_DOMAIN_ID `{v}`: expected 0-232")),
        _ => Ok(0),
    }
}

/// `--urdf ROLE=FILE`, each read once.
fn read_urdfs(list: &[String]) -> Result<Vec<(Role, String)>> {
    let mut out = Vec::new();
    for s in list {
        let (r, f) = s
            .split_once('=')
            .with_context(|| format!("--urdf `{s}`: expected ROLE=FILE"))?;
        let role = Role::from_name(r).with_context(|| {
            format!("--urdf `{s}`: unknown role `{r}` (expected leader or follower)")
        })?;
        let text = std::fs::read_to_string(f).with_context(|| format!("--urdf {f}"))?;
        out.push((role, text));
    }
    Ok(out)
}

impl Bridge {
    fn new(
        a: &Args,
        p: &uam_model::params::Params,
        node: &iceoryx2::node::Node<ipc::Ipc>,
        g: &mut Graph,
    ) -> Result<Bridge> {
        let mut vehicles = Vec::new();
        for role in Role::ALL {
            vehicles.push((
                Vehicle::new(role, p),
                VehicleFeed::new(node, &a.instance, role, p.n_joints())?,
                VehicleTopics::new(g, role.name())?,
            ));
        }
        Ok(Bridge {
            vehicles,
            stats: StatsFeed::new(node, &a.instance)?,
            tf: g.publisher("/tf", "tf2_msgs", "TFMessage")?,
            clock: match a.stamp.as_str() {
                "sim" => Some(g.publisher("/clock", "rosgraph_msgs", "Clock")?),
                _ => None,
            },
            diagnostics: g.publisher("/diagnostics", "diagnostic_msgs", "DiagnosticArray")?,
            setpoints: g.subscription("/uam/leader/setpoint", "geometry_msgs", "PoseStamped")?,
            paths: g.subscription(
                "/uam/leader/trajectory",
                "trajectory_msgs",
                "MultiDOFJointTrajectory",
            )?,
            path_out: PathOut::new(node, &a.instance)?,
            limits: uam_control::waypoints::FlightLimits::from_params(p),
            screen: screen::Screen {
                frame: a.setpoint_frame.clone(),
                stale_ns: (a.setpoint_stale_ms * 1_000_000) as i64,
                max_jump_m: a.setpoint_max_jump_m,
            },
            target: None,
            counts: screen::Counts::default(),
            path_counts: screen::Counts::default(),
            io: IoCounters::default(),
            published: Published::default(),
            // Last: a leader flying setpoints waits for this publisher before it starts, so
            // the run begins once the bridge's start-up work is done.
            setpoint_out: SetpointOut::new(node, &a.instance)?,
        })
    }

    /// The bridge's clock: the newest simulated time, or the wall clock.
    fn now(&self, a: &Args) -> u64 {
        if a.stamp == "sim" {
            let t = self
                .vehicles
                .iter()
                .filter_map(|v| v.1.state())
                .map(|s| s.sim_time_ns);
            return t.max().unwrap_or(0);
        }
        std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map(|d| d.as_nanos() as u64)
            .unwrap_or(0)
    }

    /// Until a signal: read the run, publish at the rates, take setpoints; idle 1 ms a turn.
    fn serve(&mut self, a: &Args) -> Result<()> {
        let period = (1e9 / a.rate_hz) as u64;
        let diag_period = (1e9 / a.diagnostics_hz) as u64;
        let (mut next, mut next_diag) = (0u64, 0u64);
        while !ipc::stop_requested() {
            for (_, feed, _) in &mut self.vehicles {
                feed.poll(&mut self.io)?;
            }
            self.stats.poll()?;
            self.take_setpoints(a)?;
            self.take_paths(a)?;
            let mono = uam_rt::now_ns();
            if mono >= next {
                // On the rate's grid: a turn late by part of a period does not stretch it (the
                // 1 ms idle would cost up to a tenth of 100 Hz); one a period late skips ahead,
                // never a burst.
                next = if mono - next >= period {
                    mono + period
                } else {
                    next + period
                };
                self.publish_vehicles(a);
            }
            if mono >= next_diag {
                next_diag = mono + diag_period;
                self.publish_diagnostics(a, mono);
            }
            std::thread::sleep(Duration::from_millis(1));
        }
        Ok(())
    }

    fn publish_vehicles(&mut self, a: &Args) {
        let mut tf = TfMessage::default();
        let wall = a.stamp == "wall";
        let wall_now = Time::from_ns(self.now(a));
        for (v, feed, t) in &mut self.vehicles {
            if let Some(s) = feed.take_fresh_state() {
                let stamp = if wall {
                    wall_now
                } else {
                    Time::from_ns(s.sim_time_ns)
                };
                // A send that fails (no room, a peer gone) is the next sample's to make up.
                let _ = t.odom.publish(v.odometry(&s, stamp));
                let _ = t.joints.publish(v.joint_state(&s, stamp));
                let _ = t.wrench.publish(v.gripper_wrench(&s, stamp));
                tf.transforms.extend(v.tf(&s, stamp));
                self.published.states += 1;
                self.io.sent += 1;
            }
            if let Some(c) = feed.take_fresh_command() {
                let stamp = if wall {
                    wall_now
                } else {
                    Time::from_ns(feed.state().map_or(0, |s| s.sim_time_ns))
                };
                let _ = t.command_wrench.publish(v.command_wrench(&c, stamp));
                let _ = t.command_joints.publish(v.command_joints(&c, stamp));
                let _ = t.rotors.publish(v.rotor_speeds(&c, stamp));
                self.published.commands += 1;
            }
        }
        if !tf.transforms.is_empty() {
            if let Some(clock) = &self.clock {
                let _ = clock.publish(Clock {
                    clock: Time::from_ns(self.now(a)),
                });
            }
            let _ = self.tf.publish(tf);
        }
    }

    fn publish_diagnostics(&mut self, a: &Args, mono: u64) {
        let mut status: Vec<DiagnosticStatus> = self
            .stats
            .each()
            .map(|(p, s)| diagnostics::loop_status(p, s, mono, &a.instance))
            .collect();
        status.push(diagnostics::setpoint_status(&self.counts, &a.instance));
        status.push(diagnostics::path_status(&self.path_counts, &a.instance));
        let header = convert::header(Time::from_ns(self.now(a)), "");
        if self
            .diagnostics
            .publish(DiagnosticArray { header, status })
            .is_ok()
        {
            self.published.diagnostics += 1;
        }
    }

    fn write_stats(
        &self,
        path: &std::path::Path,
        a: &Args,
        p: &uam_model::params::Params,
        domain: u16,
        end: &End,
    ) -> Result<(), String> {
        let latency = uam_rt::LatencyStats::new(&a.name, p.control_period_ns())
            .to_bytes()
            .map_err(|e| e.to_string())?;
        let latency: serde_json::Value =
            serde_json::from_slice(&latency).map_err(|e| e.to_string())?;
        let file = serde_json::json!({
            "process": a.name,
            "end": end,
            "counters": self.io,
            "knobs": [],
            "latency": latency,
            "ros2": {
                "domain_id": domain,
                "rate_hz": a.rate_hz,
                "published": self.published,
                "setpoints": self.counts,
                "paths": self.path_counts,
            },
        });
        ipc::write_json(path, &file)
    }
}
