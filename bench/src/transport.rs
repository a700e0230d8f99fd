//! `uam-bench transport`: ping-pong round trips between two processes over iceoryx2 and over a
//! Unix datagram socket, in the same run, busy-polling and blocking.
//!
//! The ping has the size of `StateV2`, the pong that of `CommandV1` (or `--size` both ways);
//! both transports move the same bytes. iceoryx2 uses the system's QoS (history 0, subscriber
//! buffer 1, safe overflow) with `[u8]` slices, and an event service per direction for the
//! blocking variant. The peer is this binary itself (hidden `echo-peer` subcommand). Service
//! names, socket paths and the iceoryx2 prefix carry the pid, so parallel runs never collide.

mod endpoint;
mod iox;
mod uds;

use std::path::PathBuf;
use std::process::{Child, Command, Stdio};
use std::time::Duration;

use anyhow::{bail, ensure, Context, Result};
use clap::ValueEnum;
use hdrhistogram::Histogram;
use serde::Serialize;
use uam_msg::{CommandV1, StateV2};
use uam_rt::{self as rt, now_ns, RtKnobs};

pub use endpoint::WaitMode;
use endpoint::{seq_of, set_seq, Endpoint};
use iox::Iox;
use uds::{socket_paths, Uds};

#[derive(clap::Args)]
pub struct Args {
    /// Measured seconds per variant (four variants, plus a short warm-up each).
    #[arg(long, default_value_t = 3.0)]
    duration: f64,
    /// The four variants run this many times in turn, each for duration / rounds, and each
    /// variant's rounds are merged: load that drifts during the run hits all of them alike.
    #[arg(long, default_value_t = 3)]
    rounds: u32,
    /// Message size in bytes, both directions (default: StateV2 ping, CommandV1 pong).
    #[arg(long)]
    size: Option<usize>,
    /// Pin this process to CPU 0 and the peer to CPU 1 (cross-core, like the real system).
    #[arg(long)]
    pin: bool,
    /// Run both processes SCHED_FIFO at this priority (with mlockall), so other load on the
    /// machine does not preempt them. Busy-poll variants then hold both cores: keep them short.
    #[arg(long)]
    fifo: Option<i32>,
    /// Also write the results as JSON here.
    #[arg(long)]
    json: Option<PathBuf>,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Transport {
    Iceoryx2,
    Socket,
}

#[derive(clap::Args)]
pub struct PeerArgs {
    #[arg(long, value_enum)]
    transport: Transport,
    #[arg(long, value_enum)]
    wait: WaitMode,
    /// iceoryx2 service base name, or the socket path base.
    #[arg(long)]
    name: String,
    /// iceoryx2 global prefix.
    #[arg(long)]
    prefix: String,
    #[arg(long)]
    ping_size: usize,
    #[arg(long)]
    pong_size: usize,
    #[arg(long)]
    cpu: Option<usize>,
    #[arg(long)]
    fifo: Option<i32>,
}

/// Applies the requested knobs; refusals are warnings, as everywhere.
fn apply_knobs(who: &str, cpu: Option<usize>, fifo: Option<i32>) {
    let knobs = RtKnobs {
        cpu,
        fifo_priority: fifo,
        mlockall: fifo.is_some(),
        timer_slack_ns: None,
    };
    for r in rt::apply(&knobs) {
        if !r.applied {
            eprintln!("warning: {who}: {r}");
        }
    }
}

/// Sequence number that tells the peer to exit.
const STOP: u64 = u64::MAX;
/// Bound on every wait for one echo: far above any sane round trip, finite so nothing hangs.
const ECHO_TIMEOUT_NS: u64 = 1_000_000_000;
/// The peer gives up when the parent has been silent this long (it died).
const PEER_IDLE_NS: u64 = 10_000_000_000;
const HANDSHAKE_NS: u64 = 10_000_000_000;
const WARMUP_NS: u64 = 200_000_000;

// ---------------------------------------------------------------------------------------------
// Peer (the endpoints: `endpoint`, `iox`, `uds`)

/// The echo peer: answers every ping with a pong carrying the same sequence number.
pub fn peer(a: &PeerArgs) -> Result<()> {
    apply_knobs("echo peer", a.cpu, a.fifo);
    let mut ep: Box<dyn Endpoint> = match a.transport {
        Transport::Iceoryx2 => Box::new(Iox::open(
            &a.prefix,
            &a.name,
            "pong",
            "ping",
            a.pong_size,
            a.wait,
        )?),
        Transport::Socket => {
            let (pa, pb) = socket_paths(&a.name);
            let mut u = Uds::bind(&pb, a.wait)?;
            u.sock
                .connect(&pa)
                .with_context(|| format!("connecting to {}", pa.display()))?;
            // The parent learns we are up from this first datagram.
            u.send(&vec![0u8; a.pong_size])?;
            Box::new(u)
        }
    };
    let mut ping = vec![0u8; a.ping_size];
    let mut pong = vec![0u8; a.pong_size];
    let mut last = now_ns();
    loop {
        if ep.recv(&mut ping, now_ns() + 100_000_000)? {
            let seq = seq_of(&ping);
            if seq == STOP {
                return Ok(());
            }
            set_seq(&mut pong, seq);
            ep.send(&pong)?;
            last = now_ns();
        } else {
            ep.refresh()?;
            if now_ns() - last > PEER_IDLE_NS {
                bail!(
                    "echo peer: no ping for {} s, parent gone",
                    PEER_IDLE_NS / 1_000_000_000
                );
            }
        }
    }
}

/// Kills the peer if the parent leaves early.
struct PeerProcess(Option<Child>);

impl PeerProcess {
    fn finish(mut self) -> Result<()> {
        let Some(mut child) = self.0.take() else {
            return Ok(());
        };
        let until = now_ns() + 3_000_000_000;
        loop {
            if let Some(status) = child.try_wait()? {
                ensure!(status.success(), "echo peer exited with {status}");
                return Ok(());
            }
            if now_ns() > until {
                let _ = child.kill();
                let _ = child.wait();
                bail!("echo peer did not stop within 3 s");
            }
            std::thread::sleep(Duration::from_millis(5));
        }
    }
}

impl Drop for PeerProcess {
    fn drop(&mut self) {
        if let Some(c) = self.0.as_mut() {
            let _ = c.kill();
            let _ = c.wait();
        }
    }
}

// ---------------------------------------------------------------------------------------------
// Parent

#[derive(Serialize)]
struct VariantResult {
    transport: Transport,
    wait: WaitMode,
    round_trips: u64,
    p50_ns: u64,
    p90_ns: u64,
    p99_ns: u64,
    p99_9_ns: u64,
    max_ns: u64,
}

#[derive(Serialize)]
struct TransportReport {
    ping_bytes: usize,
    pong_bytes: usize,
    duration_s: f64,
    pinned: bool,
    fifo_priority: Option<i32>,
    variants: Vec<VariantResult>,
    /// iceoryx2 round trip over socket round trip, p50 and p99.
    ratio_busy_p50: f64,
    ratio_busy_p99: f64,
    ratio_block_p50: f64,
    ratio_block_p99: f64,
}

struct Ctx {
    prefix: String,
    base: String,
    ping: usize,
    pong: usize,
    duration_ns: u64,
    pin: bool,
    fifo: Option<i32>,
}

fn spawn_peer(ctx: &Ctx, t: Transport, w: WaitMode, name: &str) -> Result<PeerProcess> {
    let exe = std::env::current_exe().context("locating uam-bench")?;
    let mut cmd = Command::new(exe);
    cmd.arg("echo-peer")
        .arg("--transport")
        .arg(
            t.to_possible_value()
                .map(|v| v.get_name().to_string())
                .unwrap_or_default(),
        )
        .arg("--wait")
        .arg(
            w.to_possible_value()
                .map(|v| v.get_name().to_string())
                .unwrap_or_default(),
        )
        .args(["--name", name, "--prefix", &ctx.prefix])
        .args([
            "--ping-size",
            &ctx.ping.to_string(),
            "--pong-size",
            &ctx.pong.to_string(),
        ])
        .stdin(Stdio::null());
    if ctx.pin {
        cmd.args(["--cpu", "1"]);
    }
    if let Some(p) = ctx.fifo {
        cmd.args(["--fifo", &p.to_string()]);
    }
    Ok(PeerProcess(Some(
        cmd.spawn().context("spawning the echo peer")?,
    )))
}

fn round_trip(ep: &mut dyn Endpoint, ping: &mut [u8], pong: &mut [u8], seq: u64) -> Result<u64> {
    set_seq(ping, seq);
    let t0 = now_ns();
    ep.send(ping)?;
    loop {
        if !ep.recv(pong, t0 + ECHO_TIMEOUT_NS)? {
            bail!("no echo of ping {seq} within 1 s");
        }
        // Latest-value QoS may hand us an older pong first; only ours ends the round trip.
        if seq_of(pong) == seq {
            return Ok(now_ns() - t0);
        }
    }
}

fn run_variant(ctx: &Ctx, t: Transport, w: WaitMode) -> Result<Histogram<u64>> {
    let tag = format!("{t:?}-{w:?}").to_lowercase();
    let (mut ep, peer): (Box<dyn Endpoint>, PeerProcess) = match t {
        Transport::Iceoryx2 => {
            let name = format!("{}/{tag}", ctx.base);
            let ep = Iox::open(&ctx.prefix, &name, "ping", "pong", ctx.ping, w)?;
            (Box::new(ep), spawn_peer(ctx, t, w, &name)?)
        }
        Transport::Socket => {
            let base = std::env::temp_dir()
                .join(format!("uam-bench-{}-{tag}", std::process::id()))
                .display()
                .to_string();
            let (pa, pb) = socket_paths(&base);
            let mut u = Uds::bind(&pa, w)?;
            let peer = spawn_peer(ctx, t, w, &base)?;
            let mut hello = vec![0u8; ctx.pong];
            ensure!(
                u.recv(&mut hello, now_ns() + HANDSHAKE_NS)?,
                "socket echo peer did not start within 10 s"
            );
            u.sock
                .connect(&pb)
                .with_context(|| format!("connecting to {}", pb.display()))?;
            (Box::new(u), peer)
        }
    };
    let mut ping = vec![0u8; ctx.ping];
    let mut pong = vec![0u8; ctx.pong];
    // Handshake: until the peer echoes, it may not be connected yet.
    let until = now_ns() + HANDSHAKE_NS;
    let mut seq = 1;
    'handshake: loop {
        ep.refresh()?;
        set_seq(&mut ping, seq);
        ep.send(&ping)?;
        // A socket queues every echo: drain older ones, or a slow start leaves us behind forever.
        let attempt_end = now_ns() + 10_000_000;
        while ep.recv(&mut pong, attempt_end)? {
            if seq_of(&pong) == seq {
                break 'handshake;
            }
        }
        ensure!(
            now_ns() < until,
            "{tag}: echo peer did not answer within 10 s"
        );
        seq += 1;
    }
    let mut h = Histogram::<u64>::new_with_bounds(1, 10_000_000_000, 3)?;
    let warm_end = now_ns() + WARMUP_NS;
    while now_ns() < warm_end {
        seq += 1;
        round_trip(ep.as_mut(), &mut ping, &mut pong, seq)?;
    }
    let end = now_ns() + ctx.duration_ns;
    while now_ns() < end {
        seq += 1;
        let rtt =
            round_trip(ep.as_mut(), &mut ping, &mut pong, seq).with_context(|| tag.clone())?;
        h.saturating_record(rtt);
    }
    set_seq(&mut ping, STOP);
    ep.send(&ping)?;
    peer.finish().with_context(|| tag.clone())?;
    Ok(h)
}

/// Removes what iceoryx2 leaves in /dev/shm for our private prefix after a clean exit.
fn remove_prefix_files(prefix: &str) {
    if let Ok(dir) = std::fs::read_dir("/dev/shm") {
        for e in dir.flatten() {
            if e.file_name().to_string_lossy().starts_with(prefix) {
                let _ = std::fs::remove_file(e.path());
            }
        }
    }
}

fn us(ns: u64) -> f64 {
    ns as f64 / 1e3
}

pub fn run(a: &Args) -> Result<()> {
    let (ping, pong) = match a.size {
        Some(n) => (n, n),
        None => (size_of::<StateV2>(), size_of::<CommandV1>()),
    };
    ensure!(
        (8..=65_536).contains(&ping),
        "--size {ping}: must be 8..=65536 bytes (the sequence number takes 8)"
    );
    ensure!(
        a.duration.is_finite() && a.duration > 0.0 && a.duration <= 3600.0,
        "--duration {}: must be in (0, 3600] s",
        a.duration
    );
    let pid = std::process::id();
    let ctx = Ctx {
        prefix: format!("uambench{pid}_"),
        base: format!("uam-bench/{pid}"),
        ping,
        pong,
        duration_ns: (a.duration * 1e9 / f64::from(a.rounds)) as u64,
        pin: a.pin,
        fifo: a.fifo,
    };
    apply_knobs("uam-bench", a.pin.then_some(0), a.fifo);
    println!(
        "round trip, ping {ping} B / pong {pong} B, {:.1} s per variant in {} rounds{}{}",
        a.duration,
        a.rounds,
        if a.pin { ", pinned to CPUs 0/1" } else { "" },
        a.fifo
            .map(|p| format!(", SCHED_FIFO {p}"))
            .unwrap_or_default()
    );
    println!(
        "{:<10} {:<6} {:>10} {:>8} {:>8} {:>8} {:>8} {:>9}",
        "transport", "wait", "count", "p50 us", "p90 us", "p99 us", "p99.9 us", "max us"
    );
    let result = measure(&ctx, a.rounds);
    remove_prefix_files(&ctx.prefix);
    let variants = result?;
    let ratio = |w: WaitMode, f: fn(&VariantResult) -> u64| {
        let get = |t| {
            variants
                .iter()
                .find(|v| v.transport == t && v.wait == w)
                .map(f)
                .unwrap_or(0) as f64
        };
        get(Transport::Iceoryx2) / get(Transport::Socket).max(1.0)
    };
    let report = TransportReport {
        ping_bytes: ping,
        pong_bytes: pong,
        duration_s: a.duration,
        pinned: a.pin,
        fifo_priority: a.fifo,
        ratio_busy_p50: ratio(WaitMode::Busy, |v| v.p50_ns),
        ratio_busy_p99: ratio(WaitMode::Busy, |v| v.p99_ns),
        ratio_block_p50: ratio(WaitMode::Block, |v| v.p50_ns),
        ratio_block_p99: ratio(WaitMode::Block, |v| v.p99_ns),
        variants,
    };
    println!(
        "iceoryx2/socket round-trip ratio: busy-poll p50 {:.2} p99 {:.2}; blocking p50 {:.2} p99 {:.2}",
        report.ratio_busy_p50, report.ratio_busy_p99, report.ratio_block_p50, report.ratio_block_p99
    );
    if let Some(path) = &a.json {
        std::fs::write(path, serde_json::to_vec_pretty(&report)?)
            .with_context(|| format!("writing {}", path.display()))?;
    }
    Ok(())
}

/// The variants in turn, `rounds` times, each round's histogram merged into its variant's;
/// one line printed per variant.
fn measure(ctx: &Ctx, rounds: u32) -> Result<Vec<VariantResult>> {
    const ORDER: [(Transport, WaitMode); 4] = [
        (Transport::Iceoryx2, WaitMode::Busy),
        (Transport::Socket, WaitMode::Busy),
        (Transport::Iceoryx2, WaitMode::Block),
        (Transport::Socket, WaitMode::Block),
    ];
    let mut hists = Vec::new();
    for _ in 0..rounds {
        for (i, &(t, w)) in ORDER.iter().enumerate() {
            let h = run_variant(ctx, t, w)?;
            match hists.get_mut(i) {
                None => hists.push(h),
                Some(acc) => acc
                    .add(&h)
                    .map_err(|e| anyhow::anyhow!("merging rounds: {e:?}"))?,
            }
        }
    }
    let mut variants = Vec::new();
    for ((t, w), h) in ORDER.into_iter().zip(hists) {
        let v = VariantResult {
            transport: t,
            wait: w,
            round_trips: h.len(),
            p50_ns: h.value_at_quantile(0.5),
            p90_ns: h.value_at_quantile(0.9),
            p99_ns: h.value_at_quantile(0.99),
            p99_9_ns: h.value_at_quantile(0.999),
            max_ns: h.max(),
        };
        println!(
            "{:<10} {:<6} {:>10} {:>8.2} {:>8.2} {:>8.2} {:>8.2} {:>9.1}",
            format!("{t:?}").to_lowercase(),
            format!("{w:?}").to_lowercase(),
            v.round_trips,
            us(v.p50_ns),
            us(v.p90_ns),
            us(v.p99_ns),
            us(v.p99_9_ns),
            us(v.max_ns)
        );
        variants.push(v);
    }
    Ok(variants)
}
