//! `uam run --remote follower|leader|both`: the named controller(s) run as if on another
//! computer. As root, they run in a network namespace of their own, joined to this host's
//! namespace by one veth pair (a /30: this side `.1`, theirs `.2`); their iceoryx2 instance
//! is the run's with `-rmt` appended (its own prefix in `/dev/shm`), so they share no service
//! with the plant. Two `uam-gateway`s join the two sides over Zenoh: the plant's beside the
//! plant (exports the states, imports the commands, listens on `.1`), the controllers' in the
//! namespace (the reverse, connects to `.1`). Without root, or without `ip`, both sides stay on
//! this host's loopback, still with their own prefixes and gateways, and the launcher says so.
//! The namespace and its link are removed when the run ends, whatever ended it.

use std::net::Ipv4Addr;
use std::path::{Path, PathBuf};
use std::process::Command;

use anyhow::{bail, Context, Result};

use uam_node::plan::{controller_flags, PlannedProcess};
use uam_node::RunPlan;

use super::args::{RemoteKind, RunArgs};

/// The network the remote side is reached over.
pub(super) enum Link {
    Netns(Netns),
    Loopback,
}

/// A network namespace and the veth pair into it; removed on drop.
pub(super) struct Netns {
    pub(super) name: String,
    pub(super) veth_host: String,
    pub(super) veth_remote: String,
    pub(super) host_addr: Ipv4Addr,
    pub(super) remote_addr: Ipv4Addr,
}

fn ip(args: &[&str]) -> Result<()> {
    let o = Command::new("ip")
        .args(args)
        .output()
        .with_context(|| format!("running ip {}", args.join(" ")))?;
    if !o.status.success() {
        bail!(
            "ip {}: {}",
            args.join(" "),
            String::from_utf8_lossy(&o.stderr).trim()
        );
    }
    Ok(())
}

/// FNV-1a: short, stable names for the instance's veth pair (interface names are at most
/// 15 characters).
fn hash(s: &str) -> u32 {
    s.bytes().fold(0x811c_9dc5u32, |h, b| {
        (h ^ b as u32).wrapping_mul(0x0100_0193)
    })
}

impl Netns {
    fn create(instance: &str, net: Option<Ipv4Addr>) -> Result<Netns> {
        let h = hash(instance);
        let base = match net {
            Some(n) => {
                let o = n.octets();
                anyhow::ensure!(
                    o[3] % 4 == 0,
                    "--remote-net {n}: not the first address of a /30 (its last number must be a multiple of 4)"
                );
                n
            }
            None => Ipv4Addr::new(10, 77, (h >> 8) as u8, ((h & 0x3f) * 4) as u8),
        };
        let b = u32::from(base);
        let ns = Netns {
            name: format!("uam-{instance}"),
            veth_host: format!("uv{h:08x}h"),
            veth_remote: format!("uv{h:08x}r"),
            host_addr: Ipv4Addr::from(b + 1),
            remote_addr: Ipv4Addr::from(b + 2),
        };
        // A launcher killed with -9 leaves its namespace: a new run of the instance replaces it.
        ns.remove();
        let up = || -> Result<()> {
            ip(&["netns", "add", &ns.name])?;
            ip(&[
                "link",
                "add",
                &ns.veth_host,
                "type",
                "veth",
                "peer",
                "name",
                &ns.veth_remote,
            ])?;
            ip(&["link", "set", &ns.veth_remote, "netns", &ns.name])?;
            ip(&[
                "addr",
                "add",
                &format!("{}/30", ns.host_addr),
                "dev",
                &ns.veth_host,
            ])?;
            ip(&["link", "set", &ns.veth_host, "up"])?;
            let inside = |args: &[&str]| {
                let mut v = vec!["netns", "exec", &ns.name, "ip"];
                v.extend_from_slice(args);
                ip(&v)
            };
            inside(&[
                "addr",
                "add",
                &format!("{}/30", ns.remote_addr),
                "dev",
                &ns.veth_remote,
            ])?;
            inside(&["link", "set", &ns.veth_remote, "up"])?;
            inside(&["link", "set", "lo", "up"])?;
            Ok(())
        };
        up().context("setting up the remote side's network namespace")?;
        Ok(ns)
    }

    fn remove(&self) {
        let quiet = |args: &[&str]| {
            let _ = Command::new("ip")
                .args(args)
                .stdout(std::process::Stdio::null())
                .stderr(std::process::Stdio::null())
                .status();
        };
        quiet(&["netns", "del", &self.name]);
        quiet(&["link", "del", &self.veth_host]);
    }
}

impl Drop for Netns {
    fn drop(&mut self) {
        self.remove();
    }
}

/// Whether this process may make namespaces: root, with `ip` installed.
fn can_netns() -> bool {
    // SAFETY: geteuid(2) cannot fail.
    let root = unsafe { libc::geteuid() } == 0;
    root && Command::new("ip")
        .arg("-V")
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .status()
        .is_ok_and(|s| s.success())
}

/// A TCP port free on `addr` now (the plant's gateway listens on it).
fn free_port(addr: Ipv4Addr) -> Result<u16> {
    Ok(std::net::TcpListener::bind((addr, 0))
        .with_context(|| format!("finding a free port on {addr}"))?
        .local_addr()?
        .port())
}

/// What `--remote` adds to a run.
pub(super) struct Remote {
    pub(super) roles: Vec<&'static str>,
    pub(super) instance: String,
    pub(super) link: Link,
    pub(super) endpoint: String,
}

/// The run directory's `remote.json`: where the remote side is (tests take the link down).
#[derive(serde::Serialize)]
struct RemoteFile<'a> {
    roles: &'a [&'static str],
    instance: &'a str,
    netns: Option<&'a str>,
    veth_host: Option<&'a str>,
    veth_remote: Option<&'a str>,
    endpoint: &'a str,
}

impl Remote {
    pub(super) fn setup(a: &RunArgs, instance: &str, out: &Path) -> Result<Option<Remote>> {
        let Some(kind) = a.remote else {
            return Ok(None);
        };
        let roles = match kind {
            RemoteKind::Follower => vec!["follower"],
            RemoteKind::Leader => vec!["leader"],
            RemoteKind::Both => vec!["leader", "follower"],
        };
        let remote_instance = format!("{instance}-rmt");
        uam_node::check_instance(&remote_instance).context("--instance (with -rmt appended)")?;
        let proto = a.remote_proto.as_str();
        let (link, endpoint) = if can_netns() {
            let ns = Netns::create(instance, a.remote_net)?;
            let port = free_port(ns.host_addr)?;
            let ep = format!("{proto}/{}:{port}", ns.host_addr);
            outln!(
                "uam run: remote {}: network namespace {} over veth {} ({}/30) <-> {} ({}/30), Zenoh {ep}",
                roles.join(" and "),
                ns.name,
                ns.veth_host,
                ns.host_addr,
                ns.veth_remote,
                ns.remote_addr
            );
            (Link::Netns(ns), ep)
        } else {
            let lo = Ipv4Addr::LOCALHOST;
            let ep = format!("{proto}/{lo}:{}", free_port(lo)?);
            outln!(
                "uam run: remote {}: not root (or no `ip`), so no network namespace: the remote side \
                 runs on this host's loopback with its own iceoryx2 prefix and gateways, Zenoh {ep}",
                roles.join(" and ")
            );
            (Link::Loopback, ep)
        };
        let r = Remote {
            roles,
            instance: remote_instance,
            link,
            endpoint,
        };
        let ns = match &r.link {
            Link::Netns(n) => Some(n),
            Link::Loopback => None,
        };
        uam_node::write_json(
            &out.join("remote.json"),
            &RemoteFile {
                roles: &r.roles,
                instance: &r.instance,
                netns: ns.map(|n| n.name.as_str()),
                veth_host: ns.map(|n| n.veth_host.as_str()),
                veth_remote: ns.map(|n| n.veth_remote.as_str()),
                endpoint: &r.endpoint,
            },
        )
        .map_err(anyhow::Error::msg)?;
        Ok(Some(r))
    }

    /// Moves the remote controllers to the remote side (their instance, their namespace) and
    /// adds the two gateways.
    pub(super) fn apply(&self, a: &RunArgs, plan: &mut RunPlan, gateway: &Path) {
        let moved: Vec<PlannedProcess> = plan
            .processes
            .iter()
            .filter(|s| self.roles.contains(&s.role.as_str()))
            .map(|s| {
                let mut s = s.clone();
                s.instance = self.instance.clone();
                if !s.reads_plan {
                    s.args = controller_flags(plan, &s);
                }
                self.wrap(&mut s);
                s
            })
            .collect();
        for m in moved {
            if let Some(s) = plan.processes.iter_mut().find(|s| s.role == m.role) {
                *s = m;
            }
        }
        let plant_side = self.gateway(a, plan, gateway, Side::Plant);
        let mut remote_side = self.gateway(a, plan, gateway, Side::Remote);
        self.wrap(&mut remote_side);
        plan.processes.push(plant_side);
        plan.processes.push(remote_side);
    }

    /// In the namespace, a process runs under `ip netns exec`.
    fn wrap(&self, spec: &mut PlannedProcess) {
        if let Link::Netns(ns) = &self.link {
            let mut lead = vec![
                "netns".to_string(),
                "exec".to_string(),
                ns.name.clone(),
                spec.program.display().to_string(),
            ];
            lead.append(&mut spec.lead);
            spec.lead = lead;
            spec.program = PathBuf::from("ip");
        }
    }

    /// One side's gateway: the plant's exports the states and imports the commands, listening;
    /// the remote side's the reverse, connecting.
    fn gateway(&self, a: &RunArgs, plan: &RunPlan, program: &Path, side: Side) -> PlannedProcess {
        let (name, instance, export, import, ep_flag, config) = match side {
            Side::Plant => (
                "uam-gateway-plant",
                &plan.instance,
                "state",
                "command",
                "--listen",
                &a.plant_gateway_config,
            ),
            Side::Remote => (
                "uam-gateway-remote",
                &self.instance,
                "command",
                "state",
                "--connect",
                &a.remote_gateway_config,
            ),
        };
        let path = |p: &Path| p.display().to_string();
        let stats = super::plan::stats_of(&plan.out, name);
        let mut args = vec![
            "--name".to_string(),
            name.to_string(),
            "--instance".into(),
            instance.clone(),
            "--key-instance".into(),
            plan.instance.clone(),
            "--params".into(),
            path(&plan.params_file),
            "--stats".into(),
            path(&stats),
            ep_flag.into(),
            self.endpoint.clone(),
        ];
        for r in &self.roles {
            args.extend(["--export".into(), format!("{r}/{export}")]);
        }
        for r in &self.roles {
            args.extend(["--import".into(), format!("{r}/{import}")]);
        }
        if let Some(c) = config {
            args.extend(["--zenoh-config".into(), path(c)]);
        }
        if plan.strategy == uam_rt::WaitStrategy::Event {
            args.push("--event".into());
        }
        PlannedProcess {
            role: "gateway".into(),
            binary: name.into(),
            program: program.to_path_buf(),
            lead: Vec::new(),
            instance: instance.clone(),
            cpu: None,
            stats,
            reads_plan: false,
            args,
        }
    }
}

/// Which side of the Zenoh link a gateway serves.
#[derive(Clone, Copy)]
enum Side {
    Plant,
    Remote,
}

/// Simulated seconds per wall second of a run's loop, from its summary.json.
fn speed_of(out: &Path) -> Option<f64> {
    let text = std::fs::read_to_string(out.join("summary.json")).ok()?;
    let s: uam_node::SummaryCore = serde_json::from_str(&text).ok()?;
    (s.wall_s > 0.0).then(|| s.duration_s / s.wall_s)
}

/// `--compare-local`: the same run with every process local, first, into OUT/local; its
/// loop speed.
pub(super) fn compare_local(
    a: &RunArgs,
    instance: &str,
    run: fn(RunArgs) -> Result<std::process::ExitCode>,
) -> Result<Option<f64>> {
    if !a.compare_local {
        return Ok(None);
    }
    anyhow::ensure!(
        a.remote.is_some(),
        "--compare-local compares a --remote run with a local one: add --remote"
    );
    let mut local = a.clone();
    local.remote = None;
    local.compare_local = false;
    local.out = a.out.join("local");
    local.instance = Some(format!("{instance}-loc"));
    outln!(
        "uam run: the same run with every process local first, into {}",
        local.out.display()
    );
    run(local).context("the local run of --compare-local")?;
    outln!();
    Ok(speed_of(&a.out.join("local")))
}

pub(super) fn print_comparison(out: &Path, local: Option<f64>) {
    if let (Some(l), Some(r)) = (local, speed_of(out)) {
        outln!(
            "loop speed through the gateways: {r:.1}x real time; every process local: {l:.1}x \
             ({:.2}x slower; the local run is in {})",
            l / r,
            out.join("local").display()
        );
    }
}

/// The deadline report's network hop: per direction, the original publisher's stamp to the
/// far gateway's re-publication, from the gateways' stats files.
pub(super) fn hop_report(stats: &[PathBuf]) -> Option<String> {
    let mut lines = Vec::new();
    for f in stats {
        let Ok(text) = std::fs::read_to_string(f) else {
            continue;
        };
        let Ok(v) = serde_json::from_str::<serde_json::Value>(&text) else {
            continue;
        };
        let Some(services) = v["gateway"]["services"].as_array() else {
            continue;
        };
        for s in services {
            let c = |k: &str| s[k].as_u64().unwrap_or(0);
            let rejected = c("rejected_type")
                + c("rejected_size")
                + c("rejected_non_finite")
                + c("rejected_magnitude")
                + c("rejected_sequence")
                + c("rejected_header");
            let svc = s["service"].as_str().unwrap_or("?");
            let dir = if svc.ends_with("/state") {
                "plant -> controller"
            } else {
                "controller -> plant"
            };
            let us = |k: &str| s["hop_ns"][k].as_u64().unwrap_or(0) as f64 / 1e3;
            if s["direction"] == "import" {
                lines.push(format!(
                    "  network hop {svc:<17} ({dir}): p50 {:>7.1} us  p99 {:>7.1} us  p99.9 {:>7.1} us  max {:>8.1} us  ({} forwarded, {} dropped, {} missing upstream, {} rejected)",
                    us("p50"),
                    us("p99"),
                    us("p99_9"),
                    us("max"),
                    c("forwarded"),
                    c("dropped"),
                    c("seq_gaps"),
                    rejected
                ));
            }
        }
    }
    if lines.is_empty() {
        return None;
    }
    lines.sort();
    Some(format!(
        "network hop, one way (publisher's stamp to re-published by the far gateway; one clock):\n{}",
        lines.join("\n")
    ))
}
