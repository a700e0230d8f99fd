//! `--live`: Foxglove's WebSocket server (subprotocol `foxglove.sdk.v1`) streaming the run's
//! channels while it goes. It is fed from the logger side: a thread here follows
//! `trajectory.csv` as the trajectory logger writes it and, at the display rate, decodes the
//! newest complete row and logs it on the same channels as the MCAP file. The control loops
//! never see it: they hand rows to their logger as before, and a slow or absent viewer only
//! makes the SDK drop messages for that client.

use std::io::Read;
use std::net::SocketAddr;
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use anyhow::{anyhow, Context as _, Result};
use foxglove::{Context, WebSocketServer, WebSocketServerHandle};

use super::{log_time_ns, RowLayout, RunChannels};
use uam_model::params::Params;

/// The address `--live` binds when given none.
pub const DEFAULT_ADDR: &str = "127.0.0.1:8765";

/// Rows streamed per second of wall time (the newest row each time; the rest are skipped).
pub const DISPLAY_HZ: f64 = 40.0;

/// What the follower thread did.
#[derive(Debug, Clone, Copy, Default)]
pub struct LiveStats {
    /// Complete rows seen in the file.
    pub rows_seen: u64,
    /// Rows decoded and streamed.
    pub rows_streamed: u64,
}

/// A running live view: the server and the thread following the trajectory.
pub struct Live {
    server: WebSocketServerHandle,
    stop: Arc<AtomicBool>,
    thread: JoinHandle<Result<LiveStats>>,
    addr: SocketAddr,
}

/// Parses `--live`'s address (`HOST:PORT`; port 0 picks a free one).
pub fn parse_addr(s: &str) -> Result<SocketAddr, String> {
    s.parse()
        .map_err(|e| format!("`{s}` is not an address like {DEFAULT_ADDR}: {e}"))
}

impl Live {
    /// Starts the server on `addr` and follows `csv` (which the run is about to create).
    pub fn start(addr: SocketAddr, csv: PathBuf, p: &Params, start_unix_ns: u64) -> Result<Live> {
        let ctx = Context::new();
        let server = WebSocketServer::new()
            .name("uam")
            .bind(addr.ip().to_string(), addr.port())
            .context(&ctx)
            .start_blocking()
            .map_err(|e| anyhow!("--live {addr}: {e}"))?;
        let addr = SocketAddr::new(addr.ip(), server.port());
        let stop = Arc::new(AtomicBool::new(false));
        let channels = RunChannels::new(&ctx, p);
        let flag = stop.clone();
        let thread = std::thread::Builder::new()
            .name("uam-live".into())
            // The thread owns the context: the server only holds it weakly.
            .spawn(move || {
                let _ctx = ctx;
                follow(&csv, channels, start_unix_ns, &flag)
            })
            .context("starting the live view's thread")?;
        Ok(Live {
            server,
            stop,
            thread,
            addr,
        })
    }

    /// The bound address (the port chosen when 0 was asked for).
    pub fn addr(&self) -> SocketAddr {
        self.addr
    }

    /// After the run: streams the last row, stops the server, returns what was streamed.
    pub fn finish(self) -> Result<LiveStats> {
        self.stop.store(true, Ordering::Release);
        let stats = self
            .thread
            .join()
            .map_err(|_| anyhow!("live view thread panicked"))?;
        self.server.stop().detach_all();
        stats
    }
}

/// Follows `csv` until `stop` is set and the file has no more complete lines.
fn follow(
    csv: &std::path::Path,
    mut ch: RunChannels,
    start_unix_ns: u64,
    stop: &AtomicBool,
) -> Result<LiveStats> {
    let period = Duration::from_secs_f64(1.0 / DISPLAY_HZ);
    let poll = Duration::from_millis(5);
    let origin = csv.display().to_string();
    // Wait for the logger to create the file.
    let mut file = loop {
        match std::fs::File::open(csv) {
            Ok(f) => break f,
            Err(_) if !stop.load(Ordering::Acquire) => std::thread::sleep(poll),
            Err(_) => return Ok(LiveStats::default()),
        }
    };
    let mut stats = LiveStats::default();
    let mut layout: Option<RowLayout> = None;
    let mut pending: Vec<u8> = Vec::with_capacity(1 << 16);
    let mut chunk = vec![0u8; 1 << 16];
    let mut newest: Option<Vec<u8>> = None;
    let mut next = Instant::now();
    let mut row = Vec::new();
    loop {
        let stopping = stop.load(Ordering::Acquire);
        let n = file.read(&mut chunk).with_context(|| origin.clone())?;
        pending.extend_from_slice(&chunk[..n]);
        // Complete lines only; a partial last line waits for the rest.
        let mut start = 0;
        while let Some(nl) = pending[start..].iter().position(|&b| b == b'\n') {
            let line = &pending[start..start + nl];
            start += nl + 1;
            if layout.is_none() {
                let names: Vec<String> = String::from_utf8_lossy(line)
                    .trim()
                    .split(',')
                    .map(|s| s.trim().to_string())
                    .collect();
                layout = Some(RowLayout::new(&names, &origin)?);
                continue;
            }
            stats.rows_seen += 1;
            newest = Some(line.to_vec());
        }
        pending.drain(..start);
        let now = Instant::now();
        if let (Some(l), Some(line)) = (&layout, &newest) {
            if now >= next || (stopping && n == 0) {
                row.clear();
                let text = String::from_utf8_lossy(line);
                row.extend(
                    text.split(',')
                        .map(|v| v.trim().parse().unwrap_or(f64::NAN)),
                );
                if row.len() >= l.width() {
                    let s = l.sample(&row);
                    let ns = log_time_ns(start_unix_ns, s.t);
                    ch.log_data(&s, ns);
                    ch.log_scene(&s, ns);
                    stats.rows_streamed += 1;
                }
                newest = None;
                next = now + period;
            }
        }
        if n == 0 {
            if stopping {
                return Ok(stats);
            }
            std::thread::sleep(poll);
        }
    }
}
