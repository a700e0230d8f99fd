//! The launcher's command line.

use std::path::PathBuf;

use clap::Args;
use uam_node::{Mode, PlantKind, ScenarioArgs};
use uam_rt::WaitStrategy;

/// Which controllers `--remote` runs as if on another computer.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum RemoteKind {
    Follower,
    Leader,
    Both,
}

#[derive(Args, Debug, Clone)]
pub struct RunArgs {
    #[command(flatten)]
    pub scenario: ScenarioArgs,
    /// lockstep (the plant is the clock; bit-identical to `uam sim`) | realtime (each process
    /// on its own absolute-deadline CLOCK_MONOTONIC loop).
    #[arg(long, default_value = "lockstep", value_parser = uam_node::args::choice::<Mode>("mode"))]
    pub mode: Mode,
    /// How loops wait: sleep | spin (sleep, then busy-wait the last 100 us) | spin:NS | event
    /// (iceoryx2 wake-up events: controllers wake on the plant's state).
    #[arg(long, default_value = "sleep")]
    pub strategy: WaitStrategy,
    /// Where trajectory.csv, summary.json, latency.json, processes.json, services.json,
    /// params.toml and logs/ go.
    #[command(flatten)]
    pub out_args: uam::outdir::OutArgs,
    /// The folder resolved from `out_args` (by `launch`, before the run).
    #[arg(skip)]
    pub out: PathBuf,
    /// iceoryx2 instance name (letters, digits, _ and -); default: fresh from pid and time.
    #[arg(long)]
    pub instance: Option<String>,
    /// Realtime without SCHED_FIFO, mlockall and CPU pinning.
    #[arg(long)]
    pub no_rt: bool,
    /// Controllers' phase after the plant's tick in realtime, us (default: half a period).
    #[arg(long)]
    pub offset_us: Option<u64>,
    /// Lockstep: how long each waiter yield-polls before it sleeps in 20 us steps, us
    /// (default 150: fastest on an idle machine; try 50 on a loaded one).
    #[arg(long)]
    pub spin_us: Option<u64>,
    /// Seconds to wait for the three processes to report ready.
    #[arg(long, default_value_t = 30.0)]
    pub ready_timeout: f64,
    /// Seconds without a progress line from the plant before the run is declared hung.
    #[arg(long, default_value_t = 10.0)]
    pub stall_timeout: f64,
    /// Directory holding uam-plant, uam-leader and uam-follower (default: next to this
    /// executable; built there with cargo if this uam was built in its source tree; else on
    /// PATH).
    #[arg(long)]
    pub bin_dir: Option<PathBuf>,
    /// The plant side: sim | replay (needs --replay) | mavlink (needs --bridge-config and
    /// --mode realtime). The leader and follower are the same binaries in every case.
    #[arg(long, value_enum, default_value = "sim")]
    pub plant: PlantKind,
    /// --plant replay: the trajectory.csv to play to the controllers.
    #[arg(long, required_if_eq("plant", "replay"))]
    pub replay: Option<PathBuf>,
    /// --plant mavlink: the bridge's TOML (endpoints, ids, limits; docs/BRIDGE.md).
    #[arg(long, required_if_eq("plant", "mavlink"))]
    pub bridge_config: Option<PathBuf>,
    /// --plant mavlink: bring up and drive only this vehicle (leader | follower), with only its
    /// controller: one vehicle's own computer. Nothing of the other vehicle is started, opened
    /// or named.
    #[arg(long, value_parser = ["leader", "follower"])]
    pub vehicle: Option<String>,
    /// Realtime: a witness thread per CPU at SCHED_FIFO 90 wakes every this many us and
    /// records its own lateness, so a miss during which the machine itself stalled (kernel,
    /// interrupts, hypervisor steal) is told from one of ours; 0 turns the witnesses off.
    #[arg(long, default_value_t = 1000)]
    pub witness_us: u64,
    /// Write one trajectory row in this many periods (a 30-minute soak at 1 kHz would write
    /// gigabytes).
    #[arg(long, default_value_t = 1)]
    pub log_every: u64,
    /// Skip the figures made from the trajectory after the run (the MCAP log is still written).
    #[arg(long)]
    pub no_plot: bool,
    /// `--live [ADDR]` (the trajectory streamed to Foxglove as the plant's logger writes it)
    /// and `--pace F` (lockstep, sim plant only).
    #[command(flatten)]
    pub live: crate::live_view::LiveArgs,
    #[command(flatten)]
    pub disk: crate::disk::DiskArgs,
    /// Run this command as the follower instead of uam-follower, split at whitespace, e.g.
    /// "python3 examples/python/follower.py". It is given what uam-follower is given (the
    /// instance, `--role follower`, parameters, mode and loop flags; never anything of the
    /// leader's) and must keep its duties (docs/CONTROLLERS.md).
    #[arg(long, conflicts_with = "follower_bin")]
    pub follower_cmd: Option<String>,
    /// Run this binary as the follower instead of uam-follower (e.g. target/release/my-follower).
    #[arg(long)]
    pub follower_bin: Option<PathBuf>,
    /// Run this binary as the leader instead of uam-leader; it gets the leader's flags
    /// (scenario or trajectory, law, duration) as well.
    #[arg(long)]
    pub leader_bin: Option<PathBuf>,
    /// Run this controller (or both) as if on another computer: in a network namespace of
    /// its own (as root; else on loopback), with its own iceoryx2 prefix, joined to the plant
    /// only through two uam-gateways over Zenoh (docs/BRIDGE.md).
    #[arg(long, value_enum)]
    pub remote: Option<RemoteKind>,
    /// --remote: the /30 of the veth link, e.g. 10.77.3.0 (this side .1, the namespace .2);
    /// default: one derived from the instance name.
    #[arg(long)]
    pub remote_net: Option<std::net::Ipv4Addr>,
    /// --remote: the Zenoh link between the gateways: tcp | tls (tls needs certificates in
    /// the gateways' configs: --plant-gateway-config, --remote-gateway-config).
    #[arg(long, default_value = "tcp", value_parser = ["tcp", "tls"])]
    pub remote_proto: String,
    /// --remote: Zenoh config file (JSON5) of the plant's gateway (TLS, access control).
    #[arg(long)]
    pub plant_gateway_config: Option<PathBuf>,
    /// --remote: Zenoh config file (JSON5) of the remote side's gateway.
    #[arg(long)]
    pub remote_gateway_config: Option<PathBuf>,
    /// --remote: first run the same command locally (into OUT/local) and print both speeds.
    #[arg(long)]
    pub compare_local: bool,
    /// Also start uam-ros2: the run's vehicles on a ROS 2 graph, and the leader's setpoints
    /// from it with `--scenario setpoint` (docs/BRIDGE.md, "ROS 2").
    #[arg(long)]
    pub ros2: bool,
    /// --ros2: the DDS domain (default: ROS_DOMAIN_ID, else 0).
    #[arg(long, requires = "ros2")]
    pub ros2_domain_id: Option<u16>,
    /// --ros2: rate of the vehicle topics and /tf, Hz.
    #[arg(long, default_value_t = 100.0, requires = "ros2")]
    pub ros2_rate_hz: f64,
}

impl RunArgs {
    pub fn default_study1() -> RunArgs {
        RunArgs {
            scenario: ScenarioArgs::study1(),
            mode: Mode::Lockstep,
            strategy: WaitStrategy::Sleep,
            out_args: Default::default(),
            out: PathBuf::new(),
            instance: None,
            no_rt: false,
            offset_us: None,
            spin_us: None,
            ready_timeout: 30.0,
            stall_timeout: 10.0,
            bin_dir: None,
            plant: PlantKind::Sim,
            replay: None,
            bridge_config: None,
            vehicle: None,
            log_every: 1,
            witness_us: 1000,
            no_plot: false,
            live: Default::default(),
            disk: crate::disk::DiskArgs::default(),
            follower_cmd: None,
            follower_bin: None,
            leader_bin: None,
            remote: None,
            remote_net: None,
            remote_proto: "tcp".into(),
            plant_gateway_config: None,
            remote_gateway_config: None,
            compare_local: false,
            ros2: false,
            ros2_domain_id: None,
            ros2_rate_hz: 100.0,
        }
    }
}
