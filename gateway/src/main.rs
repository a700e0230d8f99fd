//! `uam-gateway`: forwards the services of one uam instance between iceoryx2 on this host and
//! Zenoh, so a controller on another computer (or in another network namespace) answers the
//! plant here. docs/BRIDGE.md ("Over a network: Zenoh") documents keys and payloads.
//!
//! Per service, `--export ROLE/TOPIC` (iceoryx2 to Zenoh) or `--import ROLE/TOPIC` (Zenoh to
//! iceoryx2), on key `uam/<key-instance>/<role>/<topic>`. A gateway that exports a role's state
//! and imports its command stands beside the plant; one that does the reverse stands beside
//! the controller. The two meet in a start-up handshake, so the plant's first state is never
//! lost (iceoryx2 services keep no history): the controller's gateway declares the liveliness
//! token `uam/<key-instance>/<role>/connected` once its controller is connected to it and
//! Zenoh matches its command key; the plant's gateway opens that role's iceoryx2 ports only
//! then, and the plant's own handshake waits for those ports.

mod forward;
mod gate;
mod stats;
mod wire;
mod zconfig;

use std::path::PathBuf;
use std::time::Duration;

use anyhow::{bail, Context, Result};
use clap::Parser;
use uam_msg::Role;
use uam_node::{self as ipc, End, IoCounters, Topic};
use zenoh::Wait;

use forward::{Export, Import, Route};
use gate::{Fwd, Gate, Side};
use stats::{GatewayStats, ServiceStats};

#[derive(Parser, Debug)]
#[command(
    name = "uam-gateway",
    about = "Forwards a uam instance's services over Zenoh"
)]
struct Args {
    /// The iceoryx2 instance on this host (services uam/<instance>/..., prefix uam_<instance>_).
    #[arg(long)]
    instance: String,
    /// The instance name in the Zenoh keys (default: --instance): both gateways of a link use
    /// the plant's, whatever their local instances are called.
    #[arg(long)]
    key_instance: Option<String>,
    /// The run's parameters (the joint count every message is validated against).
    #[arg(long)]
    params: PathBuf,
    /// iceoryx2 to Zenoh: leader/state, follower/command, ...
    #[arg(long)]
    export: Vec<String>,
    /// Zenoh to iceoryx2.
    #[arg(long)]
    import: Vec<String>,
    #[command(flatten)]
    zenoh: zconfig::ZenohArgs,
    /// Open every iceoryx2 port at once, without the start-up handshake with the other gateway
    /// (e.g. to serve a Python client that only reads states).
    #[arg(long)]
    no_wait: bool,
    /// Also notify the iceoryx2 event service after each import (processes that run with
    /// `--strategy event` block on it).
    #[arg(long)]
    event: bool,
    /// Stats file written at exit (JSON).
    #[arg(long)]
    stats: Option<PathBuf>,
    /// The iceoryx2 node name, and the name on the `ready` line.
    #[arg(long, default_value = "uam-gateway")]
    name: String,
    /// After forwarding, yield-poll this long before sleeping, us.
    #[arg(long, default_value_t = 100)]
    spin_us: u64,
    /// Sleep step while idle, us (a message from Zenoh wakes the gateway at once).
    #[arg(long, default_value_t = 20)]
    poll_us: u64,
}

fn parse_service(s: &str) -> Result<(Role, Topic)> {
    let (r, t) = s
        .split_once('/')
        .with_context(|| format!("`{s}`: expected ROLE/TOPIC, e.g. follower/state"))?;
    let role = Role::from_name(r)
        .with_context(|| format!("`{s}`: unknown role `{r}` (expected leader or follower)"))?;
    let topic = match t {
        "state" => Topic::State,
        "command" => Topic::Command,
        _ => bail!("`{s}`: unknown topic `{t}` (expected state or command)"),
    };
    Ok((role, topic))
}

fn main() -> std::process::ExitCode {
    let a = Args::parse();
    serialise_zenoh_for_tls(&a.zenoh);
    ipc::exit(run(&a))
}

/// Over a TLS link, all of Zenoh's runtimes on one worker thread. Zenoh 1.10's TLS link reads
/// and writes its `TlsStream` from two tasks at once (its RX and TX runtimes), which rustls does
/// not support (upstream zenoh issue 2557): under load a gateway here died with a
/// "memory allocation of 1.4e14 bytes failed" inside rustls' write path. One thread runs the
/// two tasks in turn; two messages a period need no more. Set before Zenoh starts (it reads
/// the variable once) and only if the user has not set `ZENOH_RUNTIME` themselves.
fn serialise_zenoh_for_tls(z: &zconfig::ZenohArgs) {
    let in_file = z
        .zenoh_config
        .as_ref()
        .and_then(|f| std::fs::read_to_string(f).ok())
        .is_some_and(|t| t.contains("tls/"));
    let tls = in_file
        || z.listen
            .iter()
            .chain(&z.connect)
            .any(|e| e.starts_with("tls/"));
    if tls && std::env::var_os(ZENOH_RUNTIME).is_none() {
        // The process is still single-threaded here.
        std::env::set_var(
            ZENOH_RUNTIME,
            "(app: (worker_threads: 1), acc: (handover: app), tx: (handover: app), rx: (handover: app), net: (handover: app))",
        );
    }
}

/// Zenoh's runtime configuration variable.
const ZENOH_RUNTIME: &str = "ZENOH_RUNTIME";

fn run(a: &Args) -> Result<End> {
    ipc::check_instance(&a.instance).context("--instance")?;
    let key_instance = a.key_instance.clone().unwrap_or_else(|| a.instance.clone());
    ipc::check_instance(&key_instance).context("--key-instance")?;
    let p = ipc::read_params(&a.params).map_err(anyhow::Error::msg)?;
    let wanted = wanted(a)?;
    ipc::install_signal_handlers();
    let (node, cleaned) = ipc::node(&a.instance, &a.name)?;
    if cleaned > 0 {
        uam_node::errln!(
            "{}: removed {cleaned} dead iceoryx2 node(s) of instance {}",
            a.name,
            a.instance
        );
    }
    let config = zconfig::build(&a.zenoh)?;
    let session = zenoh::open(config)
        .wait()
        .map_err(|e| anyhow::anyhow!("opening the Zenoh session: {e}"))?;
    let mut fwd = forwards(a, &key_instance, &session, &wanted, p.n_joints())?;
    let mut gates = gate::gates(&session, &key_instance, &wanted, a.no_wait)?;
    // Ports that wait for nothing open now (the controller side's and plain ones).
    for f in fwd.iter_mut() {
        let role = f.route().role;
        if gates[role.index()].side != Side::Plant {
            f.open(&node, a.event)?;
        }
    }
    // The idle loop's short sleeps: without this, Linux stretches each by its 50 us default
    // timer slack (the loop thread only; Zenoh's own threads keep theirs).
    let knobs = uam_rt::apply(&uam_rt::RtKnobs {
        fifo_priority: None,
        mlockall: false,
        cpu: None,
        timer_slack_ns: Some(1),
    });
    for k in knobs.iter().filter(|k| !k.applied) {
        uam_node::errln!("{}: warning: {k}", a.name);
    }
    uam_node::outln!("ready {} {}", a.name, std::process::id());
    use std::io::Write;
    let _ = std::io::stdout().flush();

    let result = serve(a, &key_instance, &session, &node, &mut fwd, &mut gates);
    let end = match &result {
        Ok(()) => End::Stopped,
        Err(e) => End::Failed(ipc::chain(e)),
    };
    if let Some(path) = &a.stats {
        if let Err(e) = write_stats(path, a, &key_instance, &p, &fwd, end) {
            uam_node::errln!("{}: writing stats: {e}", a.name);
        }
    }
    for g in gates.iter_mut() {
        if let Some(t) = g.token.take() {
            let _ = t.undeclare().wait();
        }
    }
    drop(fwd);
    let _ = session.close().wait();
    result.map(|()| End::Stopped)
}

/// What `--export` and `--import` ask for: (export?, role, topic), each service once.
fn wanted(a: &Args) -> Result<Vec<(bool, Role, Topic)>> {
    let mut wanted: Vec<(bool, Role, Topic)> = Vec::new();
    for (export, list) in [(true, &a.export), (false, &a.import)] {
        for s in list {
            let (r, t) =
                parse_service(s).with_context(|| if export { "--export" } else { "--import" })?;
            if wanted.iter().any(|w| w.1 == r && w.2 == t) {
                bail!("{s} is forwarded twice (each service goes one way)");
            }
            wanted.push((export, r, t));
        }
    }
    if wanted.is_empty() {
        bail!("nothing to forward: give --export or --import ROLE/TOPIC");
    }
    Ok(wanted)
}

/// One forwarder per wanted service, on the instance's service and the key instance's key.
fn forwards(
    a: &Args,
    key_instance: &str,
    session: &zenoh::Session,
    wanted: &[(bool, Role, Topic)],
    n_joints: usize,
) -> Result<Vec<Fwd>> {
    let me = std::thread::current();
    let mut fwd = Vec::new();
    for &(export, role, topic) in wanted {
        let route = Route {
            role,
            topic,
            service: ipc::service_name(&a.instance, role, topic),
            key: ipc::service_name(key_instance, role, topic),
        };
        fwd.push(match (export, topic) {
            (true, Topic::State) => Fwd::ExportState(Export::new(session, route)?),
            (true, Topic::Command) => Fwd::ExportCommand(Export::new(session, route)?),
            (false, Topic::State) => {
                Fwd::ImportState(Import::new(session, route, n_joints, me.clone())?)
            }
            (false, Topic::Command) => {
                Fwd::ImportCommand(Import::new(session, route, n_joints, me.clone())?)
            }
        });
    }
    Ok(fwd)
}

/// The loop: forward whatever is waiting, run the handshakes, idle briefly; until a signal.
fn serve(
    a: &Args,
    key_instance: &str,
    session: &zenoh::Session,
    node: &iceoryx2::node::Node<ipc::Ipc>,
    fwd: &mut [Fwd],
    gates: &mut [Gate],
) -> Result<()> {
    let mut idle_since: Option<u64> = None;
    let mut next_gate_check = 0u64;
    loop {
        if ipc::stop_requested() {
            return Ok(());
        }
        let mut busy = false;
        for f in fwd.iter_mut() {
            busy |= f.poll()?;
        }
        let now = uam_rt::now_ns();
        if now >= next_gate_check {
            next_gate_check = now + 1_000_000;
            gate::handshake(&a.name, a.event, key_instance, session, node, fwd, gates)?;
        }
        if busy {
            idle_since = None;
            continue;
        }
        let since = *idle_since.get_or_insert(now);
        if now - since < a.spin_us * 1000 {
            std::thread::yield_now();
        } else {
            std::thread::park_timeout(Duration::from_micros(a.poll_us));
        }
    }
}

fn write_stats(
    path: &std::path::Path,
    a: &Args,
    key_instance: &str,
    p: &uam_model::params::Params,
    fwd: &[Fwd],
    end: End,
) -> Result<(), String> {
    let services: Vec<ServiceStats> = fwd.iter().map(Fwd::stats).collect();
    let mut io = IoCounters::default();
    for s in &services {
        io.sent += s.counters.forwarded;
        io.received += s.counters.forwarded;
        io.rejected.rejected_non_finite += s.counters.rejected.rejected_non_finite;
        io.rejected.rejected_magnitude += s.counters.rejected.rejected_magnitude;
        io.rejected.rejected_sequence += s.counters.rejected.rejected_sequence;
        io.rejected.rejected_header += s.counters.rejected.rejected_header
            + s.counters.rejected_type
            + s.counters.rejected_size;
    }
    let latency = uam_rt::LatencyStats::new(&a.name, p.control_period_ns())
        .to_bytes()
        .map_err(|e| e.to_string())?;
    let latency: serde_json::Value = serde_json::from_slice(&latency).map_err(|e| e.to_string())?;
    let file = serde_json::json!({
        "process": a.name,
        "end": end,
        "counters": io,
        "knobs": [],
        "latency": latency,
        "gateway": GatewayStats {
            instance: a.instance.clone(),
            key_instance: key_instance.to_string(),
            mode: a.zenoh.mode.clone().unwrap_or_else(|| "peer".into()),
            services,
        },
    });
    ipc::write_json(path, &file)
}
