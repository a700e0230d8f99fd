//! `uam-fake-autopilot`: plays both vehicles of a bridge config on this machine, so
//! `uam-bridge-mavlink` (and `uam run --plant mavlink`) can run without hardware. Per `[[uam]]`
//! a fake PX4 on the config's MAVLink endpoint (it binds the bridge's `udpout` address, or
//! sends to its `udpin` address) and a fake arm adapter + wrist sensor (binds `arm.send_to`,
//! sends joint and wrench frames to `arm.listen` and `wrench.listen`). The vehicles do not
//! move: each reports the scenario's start pose (with `--params`) or NED (0, 0, -1).
//!
//!     uam-fake-autopilot --bridge-config bridge.toml [--params params.toml] [--duration S]
//!         [--heartbeat-hz 1] [--drop-heartbeat N] [--first-frame-ms MS] [--reject-offboard N]
//!         [--deny-offboard]

use std::net::{IpAddr, Ipv4Addr, SocketAddr};
use std::process::ExitCode;
use std::time::{Duration, Instant};

use anyhow::{Context, Result};
use clap::Parser;

use uam_bridge_mavlink::config::{resolve, Endpoint};
use uam_bridge_mavlink::fake::{FakeAdapter, FakeAutopilot, FakeConfig, PoseNed};
use uam_bridge_mavlink::frames;
use uam_bridge_mavlink::BridgeConfig;
use uam_model::pair::{PairModel, UamView};
use uam_node as ipc;

#[derive(Parser, Debug)]
#[command(
    name = "uam-fake-autopilot",
    about = "Fake PX4 autopilots, arm adapters and wrist sensors for a bridge config (loopback)"
)]
struct Args {
    /// The bridge's TOML (the same file uam-bridge-mavlink reads).
    #[arg(long)]
    bridge_config: std::path::PathBuf,
    /// Report the scenario's start pose and arm angles of these parameters.
    #[arg(long)]
    params: Option<std::path::PathBuf>,
    /// Exit after this many seconds (default: until SIGINT/SIGTERM).
    #[arg(long)]
    duration: Option<f64>,
    /// Joint state and wrench frames per second.
    #[arg(long, default_value_t = 500.0)]
    adapter_hz: f64,
    /// Telemetry rate before the bridge asks for one, Hz.
    #[arg(long, default_value_t = 50.0)]
    stream_hz: f64,
    /// The autopilots' HEARTBEAT rate, Hz (PX4 sends 1 Hz).
    #[arg(long, default_value_t = 1.0)]
    heartbeat_hz: f64,
    /// Lose the Nth HEARTBEAT of each autopilot (1-based), as a lossy radio would.
    #[arg(long)]
    drop_heartbeat: Option<u64>,
    /// Send nothing for this long after starting (an autopilot meeting a `udpin` bridge late).
    #[arg(long, default_value_t = 0)]
    first_frame_ms: u64,
    /// Answer the first N OFFBOARD requests MAV_RESULT_TEMPORARILY_REJECTED (PX4 answers so
    /// until its offboard signal is fresh; that rule holds anyway).
    #[arg(long, default_value_t = 0)]
    reject_offboard: u32,
    /// Answer OFFBOARD MAV_RESULT_DENIED.
    #[arg(long)]
    deny_offboard: bool,
}

/// An unspecified address (0.0.0.0) is reached on loopback.
fn reachable(a: SocketAddr) -> SocketAddr {
    if a.ip().is_unspecified() {
        SocketAddr::new(IpAddr::V4(Ipv4Addr::LOCALHOST), a.port())
    } else {
        a
    }
}

fn run(a: &Args) -> Result<()> {
    ipc::install_signal_handlers();
    anyhow::ensure!(
        a.heartbeat_hz.is_finite() && a.heartbeat_hz > 0.0,
        "--heartbeat-hz must be a positive number"
    );
    let cfg = BridgeConfig::load(&a.bridge_config)?;
    let params = match &a.params {
        Some(p) => Some(
            ipc::read_params(p)
                .map_err(anyhow::Error::msg)
                .context("parameters")?,
        ),
        None => None,
    };
    let mut aps = Vec::new();
    let mut adapters = Vec::new();
    let mut roles = Vec::new();
    for (i, u) in cfg.served().into_iter().enumerate() {
        // A one-vehicle config (`vehicle`): play only that vehicle.
        let Some(u) = u else {
            continue;
        };
        roles.push(i);
        let mut fc = FakeConfig {
            system_id: u.system_id,
            component_id: u.component_id,
            default_stream_hz: a.stream_hz,
            heartbeat_hz: a.heartbeat_hz,
            drop_heartbeat: a.drop_heartbeat.unwrap_or(0),
            first_frame_ms: a.first_frame_ms,
            reject_offboard: a.reject_offboard,
            deny_offboard: a.deny_offboard,
            ..FakeConfig::default()
        };
        match Endpoint::parse(&u.mavlink).map_err(anyhow::Error::msg)? {
            Endpoint::Out(addr) => fc.bind = addr,
            Endpoint::In(addr) => fc.connect = Some(reachable(addr)),
        }
        // With the bridge's signing on, the fake signs too, with the same key (link id 0).
        let key = match &cfg.signing {
            Some(sc) => Some((sc.load_key().map_err(anyhow::Error::msg)?, 0u8)),
            None => None,
        };
        let ap = FakeAutopilot::spawn_signed(fc, key)
            .with_context(|| format!("{}: {}", u.role, u.mavlink))?;
        let n_joints = params.as_ref().map_or(2, |p| p.n_joints()) as u16;
        let mut ad = FakeAdapter::bind(
            resolve(&u.arm.send_to).map_err(anyhow::Error::msg)?,
            n_joints,
        )
        .with_context(|| format!("{}: bind {}", u.role, u.arm.send_to))?;
        if let Some(p) = &params {
            let m = PairModel::new(p);
            let pos = UamView::position(&m.initial, i);
            let att = UamView::attitude(&m.initial, i);
            let q = UamView::joints(&m.initial, i);
            let o = u.origin_enu_m;
            let c = att.quaternion().coords;
            ap.set_pose(PoseNed {
                position: frames::enu_to_ned([pos.x - o[0], pos.y - o[1], pos.z - o[2]]),
                velocity: [0.0; 3],
                q: frames::q_enu_flu_to_ned_frd([c.w, c.x, c.y, c.z]),
                rates: [0.0; 3],
            });
            ad.set(|s| s.q = q);
        }
        ad.start(
            reachable(resolve(&u.arm.listen).map_err(anyhow::Error::msg)?),
            reachable(resolve(&u.wrench.listen).map_err(anyhow::Error::msg)?),
            a.adapter_hz,
        )?;
        uam_node::errln!(
            "uam-fake-autopilot: {}: system {} on {}, adapter on {}",
            u.role,
            u.system_id,
            ap.addr,
            ad.torque_addr
        );
        aps.push(ap);
        adapters.push(ad);
    }
    uam_node::outln!("ready uam-fake-autopilot {}", std::process::id());
    let t0 = Instant::now();
    while !ipc::stop_requested() && a.duration.is_none_or(|d| t0.elapsed().as_secs_f64() < d) {
        std::thread::sleep(Duration::from_millis(10));
    }
    for (i, ap) in aps.iter().enumerate() {
        let (main, sub, armed) = ap.mode();
        let r = ap.record();
        let events: Vec<String> = r
            .events
            .iter()
            .filter(|(_, e)| !matches!(e, uam_bridge_mavlink::fake::Event::HeartbeatRx { .. }))
            .map(|(_, e)| format!("{e:?}"))
            .collect();
        uam_node::outln!(
            "{}: {} setpoints received, {} torque frames; mode {main}.{sub}, {}; events: {}",
            ["leader", "follower"][roles[i]],
            r.setpoints.len(),
            adapters[i].torques().len(),
            if armed { "armed" } else { "disarmed" },
            events.join(", ")
        );
    }
    Ok(())
}

fn main() -> ExitCode {
    let a = Args::parse();
    match run(&a) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            let chain: Vec<String> = e.chain().map(|c| c.to_string()).collect();
            uam_node::errln!("error: {}", chain.join(": "));
            ExitCode::FAILURE
        }
    }
}
