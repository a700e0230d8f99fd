//! `uam-bench live`: what `--live` costs the control loops. The same realtime run (`uam run
//! --mode realtime`, default 20 s at 1 kHz) twice, without and with `--live` and a connected
//! Foxglove WebSocket client subscribed to every channel; misses of ours and loop lateness
//! p99 from each run's `latency.json`, and their ratios (with / without).

use std::io::{BufRead, BufReader, Write};
use std::net::TcpStream;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::mpsc;
use std::thread::JoinHandle;
use std::time::Duration;

use anyhow::{ensure, Context, Result};
use tungstenite::client::IntoClientRequest;
use tungstenite::Message;
use uam_rt::Report;

#[derive(clap::Args)]
pub struct Args {
    /// Control rate, Hz.
    #[arg(long, default_value_t = 1000.0)]
    rate: f64,
    /// Seconds per run.
    #[arg(long, default_value_t = 20.0)]
    duration: f64,
    /// Directory for the two runs (`off/`, `on/`).
    #[arg(long, default_value = "out/live-bench")]
    out: PathBuf,
    /// The launcher (default: `uam` next to this executable).
    #[arg(long)]
    uam: Option<PathBuf>,
    /// Further arguments passed to both `uam run`s (after `--`).
    #[arg(last = true)]
    extra: Vec<String>,
}

/// What the client received.
#[derive(Debug, Default, Clone, Copy)]
struct Received {
    messages: u64,
    bytes: u64,
}

/// Connects to the live view at `addr`, subscribes to every advertised channel and reads
/// until the server goes away.
fn client(addr: String) -> JoinHandle<Result<Received>> {
    std::thread::spawn(move || {
        let stream = TcpStream::connect(&addr).with_context(|| format!("connecting {addr}"))?;
        let mut req = format!("ws://{addr}").into_client_request()?;
        req.headers_mut()
            .insert("Sec-WebSocket-Protocol", "foxglove.sdk.v1".parse()?);
        let (mut ws, _) = tungstenite::client(req, stream).context("WebSocket handshake")?;
        let mut got = Received::default();
        let mut next_id = 1u32;
        loop {
            match ws.read() {
                Ok(Message::Text(t)) => {
                    let v: serde_json::Value = serde_json::from_str(t.as_str())?;
                    if v["op"] == "advertise" {
                        let subs: Vec<serde_json::Value> = v["channels"]
                            .as_array()
                            .into_iter()
                            .flatten()
                            .map(|c| {
                                next_id += 1;
                                serde_json::json!({"id": next_id, "channelId": c["id"]})
                            })
                            .collect();
                        let msg = serde_json::json!({"op": "subscribe", "subscriptions": subs});
                        ws.send(Message::Text(msg.to_string().into()))?;
                    }
                }
                Ok(Message::Binary(b)) => {
                    got.messages += 1;
                    got.bytes += b.len() as u64;
                }
                Ok(_) => {}
                Err(_) => return Ok(got),
            }
        }
    })
}

fn run_one(a: &Args, uam: &Path, live: bool) -> Result<(Report, Option<Received>)> {
    let dir = a.out.join(if live { "on" } else { "off" });
    std::fs::create_dir_all(&dir).with_context(|| format!("creating {}", dir.display()))?;
    let latency = dir.join("latency.json");
    let _ = std::fs::remove_file(&latency);
    let mut cmd = Command::new(uam);
    cmd.args(["run", "--mode", "realtime", "--no-plot"])
        .args(["--rate", &a.rate.to_string()])
        .args(["--duration", &a.duration.to_string(), "--out"])
        .arg(&dir);
    if live {
        cmd.args(["--live", "127.0.0.1:0"]);
    }
    let mut child = cmd
        .args(&a.extra)
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .with_context(|| format!("starting {} run", uam.display()))?;
    // stdout to run.log; the live view's address to the client.
    let (tx, rx) = mpsc::channel();
    let stdout = child.stdout.take().context("child stdout")?;
    let mut log = std::fs::File::create(dir.join("run.log"))?;
    let copier = std::thread::spawn(move || {
        for line in BufReader::new(stdout).lines().map_while(Result::ok) {
            if let Some(rest) = line.strip_prefix("live view: ws://") {
                let _ = tx.send(rest.split_whitespace().next().unwrap_or("").to_string());
            }
            let _ = writeln!(log, "{line}");
        }
    });
    let client = if live {
        let addr = rx
            .recv_timeout(Duration::from_secs(30))
            .context("the live view never printed its address")?;
        Some(client(addr))
    } else {
        None
    };
    let what = if live { "uam run --live" } else { "uam run" };
    let done = crate::child::wait_run(&mut child, a.duration + 60.0, what);
    let _ = copier.join();
    done?;
    let received = match client {
        Some(h) => Some(h.join().map_err(|_| anyhow::anyhow!("client panicked"))??),
        None => None,
    };
    let bytes =
        std::fs::read(&latency).with_context(|| format!("reading {}", latency.display()))?;
    let report: Report =
        serde_json::from_slice(&bytes).with_context(|| format!("parsing {}", latency.display()))?;
    Ok((report, received))
}

/// Lateness p99 of the controllers' loops (the plant's is in the merged figure).
/// The two runs of a paired realtime benchmark side by side, and their ratios.
pub(crate) fn print_pair(names: [&str; 2], off: &Report, on: &Report) {
    let us = |ns: u64| ns as f64 / 1e3;
    println!(
        "{:<26} {:>8} {:>12} {:>14} {:>11} {:>16}",
        "", "misses", "misses ours", "lateness p99", "max", "controllers p99"
    );
    for (name, r) in names.iter().zip([off, on]) {
        println!(
            "{:<26} {:>8} {:>12} {:>11.1} us {:>8.1} us {:>13.1} us",
            name,
            r.misses.misses,
            r.misses.ours(),
            us(r.lateness.p99),
            us(r.lateness.max),
            us(controllers_p99(r))
        );
    }
    println!(
        "ratio with/without: misses of ours {}, lateness p99 {}, controllers' lateness p99 {}",
        ratio(on.misses.ours() as f64, off.misses.ours() as f64),
        ratio(on.lateness.p99 as f64, off.lateness.p99 as f64),
        ratio(controllers_p99(on) as f64, controllers_p99(off) as f64)
    );
}

pub(crate) fn controllers_p99(r: &Report) -> u64 {
    r.processes
        .iter()
        .filter(|p| p.process.contains("leader") || p.process.contains("follower"))
        .map(|p| p.lateness.p99)
        .max()
        .unwrap_or(0)
}

pub(crate) fn ratio(on: f64, off: f64) -> String {
    if off > 0.0 {
        format!("{:.2}", on / off)
    } else if on == 0.0 {
        "1 (both 0)".into()
    } else {
        "inf (0 without)".into()
    }
}

pub fn run(a: &Args) -> Result<()> {
    let uam = crate::paired_launcher(a.duration, a.rate, &a.uam)?;
    eprintln!(
        "realtime {} s at {} Hz without --live ...",
        a.duration, a.rate
    );
    let (off, _) = run_one(a, &uam, false)?;
    eprintln!("... and with --live and a client subscribed to every channel ...");
    let (on, got) = run_one(a, &uam, true)?;
    let got = got.unwrap_or_default();
    print_pair(["without --live", "with --live + client"], &off, &on);
    println!(
        "the client received {} messages ({:.1} MB) during the live run",
        got.messages,
        got.bytes as f64 / 1e6
    );
    ensure!(got.messages > 0, "the live client received nothing");
    Ok(())
}
