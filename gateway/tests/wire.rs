//! A gateway on loopback: what it forwards each way, and what it refuses. A message of the
//! wrong type, the wrong size, or one that fails validation is published on a key; none
//! reaches iceoryx2 and each is counted in the gateway's stats file.

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use uam_msg::{CommandV1, Role, StateV2};
use uam_node::{node, service_name, Rx, Topic, Tx};
use zenoh::Wait;

const GATEWAY: &str = env!("CARGO_BIN_EXE_uam-gateway");

fn bytes<T: Copy>(v: &T) -> Vec<u8> {
    // SAFETY: the messages are #[repr(C)] plain numbers with explicit padding.
    unsafe { std::slice::from_raw_parts((v as *const T).cast::<u8>(), std::mem::size_of::<T>()) }
        .to_vec()
}

fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

fn wait_ready(child: &mut Child) {
    use std::io::BufRead;
    let out = child.stdout.take().unwrap();
    let mut line = String::new();
    std::io::BufReader::new(out).read_line(&mut line).unwrap();
    assert!(line.starts_with("ready "), "gateway said {line:?}");
}

fn until(what: &str, mut f: impl FnMut() -> bool) {
    let t = Instant::now();
    while !f() {
        assert!(t.elapsed() < Duration::from_secs(10), "timed out: {what}");
        std::thread::sleep(Duration::from_millis(5));
    }
}

fn params(dir: &Path) -> PathBuf {
    let p = uam_model::params::Params::paper();
    let f = dir.join("params.toml");
    std::fs::write(&f, p.to_toml()).unwrap();
    f
}

#[test]
fn wrong_type_size_and_invalid_payloads_are_rejected_and_counted() {
    let tmp = tempfile::Builder::new()
        .prefix("uam-gw-wire-")
        .tempdir()
        .unwrap();
    let dir = tmp.path();
    let inst = format!("gw{}", std::process::id());
    let n = uam_model::params::Params::paper().n_joints();
    let port = free_port();
    let stats = dir.join("gateway.json");
    let mut gw = Command::new(GATEWAY)
        .args(["--instance", &inst, "--params"])
        .arg(params(dir))
        .args([
            "--import",
            "follower/state",
            "--export",
            "leader/state",
            "--no-wait",
        ])
        .args(["--listen", &format!("tcp/127.0.0.1:{port}"), "--stats"])
        .arg(&stats)
        .stdout(Stdio::piped())
        .spawn()
        .unwrap();
    wait_ready(&mut gw);

    // This test's own iceoryx2 ports on the gateway's services.
    let (nd, _) = node(&inst, "gw-test").unwrap();
    let rx = Rx::<StateV2>::new(
        &nd,
        &service_name(&inst, Role::Follower, Topic::State),
        false,
    )
    .unwrap();
    let tx =
        Tx::<StateV2>::new(&nd, &service_name(&inst, Role::Leader, Topic::State), false).unwrap();

    // A Zenoh peer of its own, connected to the gateway over loopback.
    let mut c = zenoh::Config::default();
    c.insert_json5("mode", "\"peer\"").unwrap();
    c.insert_json5("connect/endpoints", &format!("[\"tcp/127.0.0.1:{port}\"]"))
        .unwrap();
    c.insert_json5("scouting/multicast/enabled", "false")
        .unwrap();
    let s = zenoh::open(c).wait().unwrap();
    let key = format!("uam/{inst}/follower/state");
    let publ = s.declare_publisher(key.clone()).wait().unwrap();
    until("the gateway subscribes", || {
        publ.matching_status().wait().unwrap().matching()
    });
    let sub = s
        .declare_subscriber(format!("uam/{inst}/leader/state"))
        .wait()
        .unwrap();

    let good = |seq| StateV2 {
        seq,
        stamp_pub_ns: uam_rt::now_ns(),
        role: Role::Follower as u32,
        n_joints: n as u32,
        ..StateV2::ZERO
    };
    let put = |payload: Vec<u8>, att: &str| {
        publ.put(payload).attachment(att).wait().unwrap();
        // One at a time: the gateway keeps only the newest (latest value).
        std::thread::sleep(Duration::from_millis(100));
    };
    put(bytes(&good(1)), "uam_state_v2");
    let cmd = CommandV1 {
        role: Role::Follower as u32,
        n_joints: n as u32,
        ..CommandV1::ZERO
    };
    put(bytes(&cmd), "uam_command_v1"); // wrong type
    put(bytes(&good(2))[..200].to_vec(), "uam_state_v2"); // wrong size
    put(bytes(&cmd), "uam_state_v2"); // right name, a command's size
    let mut nan = good(3);
    nan.velocity[0] = f64::NAN;
    put(bytes(&nan), "uam_state_v2"); // fails validation
    put(bytes(&good(1)), "uam_state_v2"); // replayed seq
    put(bytes(&good(4)), "uam_state_v2");
    let mut seen = Vec::new();
    rx.drain(|m| seen.push(m.seq)).unwrap();
    // Latest value: only the newest survives in iceoryx2's one-place buffer.
    assert_eq!(seen, [4], "only valid states reach iceoryx2");

    // The other way: a state on iceoryx2 comes out on the key with its type as attachment.
    until("the gateway's export subscribes", || tx.subscribers() >= 1);
    let mut leader = good(9);
    leader.role = Role::Leader as u32;
    tx.send(&leader).unwrap();
    let sample = sub.recv_timeout(Duration::from_secs(5)).unwrap().unwrap();
    assert_eq!(sample.payload().to_bytes().as_ref(), &bytes(&leader)[..]);
    assert_eq!(
        sample.attachment().unwrap().to_bytes().as_ref(),
        b"uam_state_v2"
    );

    // SAFETY: kill(2) on our own child.
    unsafe { libc::kill(gw.id() as libc::pid_t, libc::SIGTERM) };
    assert!(gw.wait().unwrap().success());
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&stats).unwrap()).unwrap();
    let svc = v["gateway"]["services"].as_array().unwrap();
    let imp = svc.iter().find(|s| s["direction"] == "import").unwrap();
    assert_eq!(imp["service"], "follower/state");
    assert_eq!(imp["forwarded"], 2, "{imp}");
    assert_eq!(imp["rejected_type"], 1, "{imp}");
    assert_eq!(imp["rejected_size"], 2, "{imp}");
    assert_eq!(imp["rejected_non_finite"], 1, "{imp}");
    assert_eq!(imp["rejected_sequence"], 1, "{imp}");
    assert_eq!(imp["hop_ns"]["count"], 2, "{imp}");
    let exp = svc.iter().find(|s| s["direction"] == "export").unwrap();
    assert_eq!(exp["forwarded"], 1, "{exp}");
    assert_eq!(v["end"], "stopped");
    // Leave nothing of the instance in /dev/shm.
    drop((rx, tx, nd));
    uam_node::release_instance(&inst).unwrap();
}
