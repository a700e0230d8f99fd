//! `--live`: a Foxglove WebSocket client (subprotocol `foxglove.sdk.v1`) subscribes to `/tf`
//! and receives frame transforms while the run goes, for `uam sim` and for the three-process
//! `uam run` (loopback only; port 0, so each run gets a free port and prints it).

use std::io::{BufRead, BufReader};
use std::net::TcpStream;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use foxglove::messages::FrameTransforms;
use prost::Message as _;
use tungstenite::client::IntoClientRequest;
use tungstenite::Message;

fn now_ns() -> u64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .unwrap()
        .as_nanos() as u64
}

/// What the client saw: `/tf` messages received while the run was still going, their log
/// times, and the transforms of the last one.
struct Seen {
    during_run: usize,
    /// Wall time from the subscription to the end of the run, s.
    subscribed_s: f64,
    stamps: Vec<u64>,
    last: Option<FrameTransforms>,
}

impl Seen {
    /// What the live view promises: the newest row at its display rate for as long as the
    /// client was subscribed while the run went. How early the subscription came, and how
    /// often a loaded machine lets the streaming thread wake, depend on the load, so the count
    /// is held against that window at an eighth of the rate (quiet: 33 a second; 8.4 a second
    /// was seen beside two builds), not against the run's length.
    fn assert_streamed(&self) {
        let want = (self.subscribed_s * uam::viz::live::DISPLAY_HZ * 0.125).floor() as usize;
        assert!(
            self.during_run >= 1 && self.during_run >= want,
            "{} /tf messages in the {:.2} s subscribed while the run went (at least {want})",
            self.during_run,
            self.subscribed_s
        );
    }
}

fn watch(args: &[&str], out: &std::path::Path) -> Seen {
    let before = now_ns();
    let mut child = Command::new(crate::support::uam_exe())
        .args(args)
        .args(["--live", "127.0.0.1:0", "--no-plot", "--out"])
        .arg(out)
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let mut lines = BufReader::new(child.stdout.take().unwrap()).lines();
    let addr = loop {
        let l = lines
            .next()
            .expect("uam exited before the live view")
            .unwrap();
        if let Some(rest) = l.strip_prefix("live view: ws://") {
            break rest.split_whitespace().next().unwrap().to_string();
        }
    };
    // Drain the rest of stdout so the child never blocks on a full pipe.
    let drain = std::thread::spawn(move || lines.count());

    let stream = TcpStream::connect(&addr).unwrap();
    stream
        .set_read_timeout(Some(Duration::from_millis(200)))
        .unwrap();
    let mut req = format!("ws://{addr}").into_client_request().unwrap();
    req.headers_mut()
        .insert("Sec-WebSocket-Protocol", "foxglove.sdk.v1".parse().unwrap());
    let (mut ws, resp) = tungstenite::client(req, stream).unwrap();
    assert_eq!(
        resp.headers()["sec-websocket-protocol"],
        "foxglove.sdk.v1",
        "negotiated subprotocol"
    );
    let mut seen = Seen {
        during_run: 0,
        subscribed_s: 0.0,
        stamps: vec![],
        last: None,
    };
    let mut subscribed_at: Option<Instant> = None;
    let deadline = Instant::now() + Duration::from_secs(60);
    let mut subscribed = false;
    loop {
        assert!(Instant::now() < deadline, "no end of run within 60 s");
        let running = child.try_wait().unwrap().is_none();
        if running {
            if let Some(t) = subscribed_at {
                seen.subscribed_s = t.elapsed().as_secs_f64();
            }
        }
        match ws.read() {
            Ok(Message::Text(t)) => {
                let v: serde_json::Value = serde_json::from_str(t.as_str()).unwrap();
                if v["op"] == "advertise" && !subscribed {
                    let tf = v["channels"]
                        .as_array()
                        .unwrap()
                        .iter()
                        .find(|c| c["topic"] == "/tf")
                        .expect("/tf advertised");
                    assert_eq!(tf["schemaName"], "foxglove.FrameTransforms");
                    let sub = serde_json::json!({
                        "op": "subscribe",
                        "subscriptions": [{"id": 7, "channelId": tf["id"]}],
                    });
                    ws.send(Message::Text(sub.to_string().into())).unwrap();
                    subscribed = true;
                    subscribed_at = Some(Instant::now());
                }
            }
            Ok(Message::Binary(b)) => {
                // Message data: opcode 1, subscription id (u32 LE), log time (u64 LE), payload.
                assert_eq!(b[0], 1, "message data opcode");
                assert_eq!(u32::from_le_bytes(b[1..5].try_into().unwrap()), 7);
                seen.stamps
                    .push(u64::from_le_bytes(b[5..13].try_into().unwrap()));
                seen.last = Some(FrameTransforms::decode(&b[13..]).unwrap());
                if running {
                    seen.during_run += 1;
                }
            }
            Ok(_) => {}
            Err(tungstenite::Error::Io(e))
                if matches!(
                    e.kind(),
                    std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut
                ) =>
            {
                if !running {
                    break;
                }
            }
            // The run ended and its server closed the connection.
            Err(_) => break,
        }
    }
    let status = child.wait().unwrap();
    assert!(status.success(), "uam failed: {status}");
    drain.join().unwrap();
    let after = now_ns();
    for &t in &seen.stamps {
        assert!(
            t >= before && t <= after,
            "log time {t} is the run's wall-clock start + sim time"
        );
    }
    assert!(
        seen.stamps.windows(2).all(|w| w[0] < w[1]),
        "stamps increase"
    );
    eprintln!(
        "{}: {} /tf messages, {} in the {:.2} s subscribed while the run went",
        args[0],
        seen.stamps.len(),
        seen.during_run,
        seen.subscribed_s
    );
    seen
}

fn tmp(name: &str) -> crate::support::Scratch {
    crate::support::out_dir(&format!("live-{name}"))
}

#[test]
fn a_live_client_receives_tf_while_uam_sim_runs() {
    let d = tmp("sim");
    // 2 s paced to real time: the newest row at 40 a second while subscribed.
    let seen = watch(&["sim", "--duration", "2", "--pace", "1"], &d);
    seen.assert_streamed();
    let tf = seen.last.unwrap();
    assert_eq!(tf.transforms.len(), 9);
    assert!(tf.transforms.iter().any(|t| t.child_frame_id == "beam"));
    // --no-plot skips the figures only: the MCAP log is written.
    assert!(d.join("run.mcap").is_file(), "--no-plot dropped run.mcap");
    let pngs = std::fs::read_dir(&d)
        .unwrap()
        .filter(|e| {
            e.as_ref()
                .unwrap()
                .path()
                .extension()
                .is_some_and(|x| x == "png")
        })
        .count();
    assert_eq!(pngs, 0, "--no-plot wrote figures");
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn a_live_client_receives_tf_while_uam_run_runs() {
    let d = tmp("run");
    let instance = format!("live_test_{}", std::process::id());
    let seen = watch(
        &[
            "run",
            "--duration",
            "2",
            "--pace",
            "1",
            "--instance",
            &instance,
        ],
        &d,
    );
    seen.assert_streamed();
    let _ = std::fs::remove_dir_all(&d);
}
