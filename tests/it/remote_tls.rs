//! `uam run --remote follower` over Zenoh's TLS link with mutual authentication, and access
//! control on the plant's gateway: the test makes a CA and certificates with `openssl`, the
//! loop completes, and a peer whose certificate the CA did not sign is refused: it reads no
//! state and its commands never reach the plant. A peer with a valid certificate, reading the
//! state the same way, shows that the refusal is the certificate's.

use crate::support;

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use support::{check, instance, json, out_dir, pid_of, uam_exe};
use uam_msg::{CommandV1, Role};
use uam_node::{node, service_name, Topic, Tx};

/// Beside `uam` (the launcher builds it there for the run).
fn gateway() -> PathBuf {
    Path::new(uam_exe()).with_file_name("uam-gateway")
}

fn openssl(dir: &Path, args: &[&str]) {
    let o = Command::new("openssl")
        .current_dir(dir)
        .args(args)
        .output()
        .expect("openssl runs");
    assert!(
        o.status.success(),
        "openssl {}: {}",
        args.join(" "),
        String::from_utf8_lossy(&o.stderr)
    );
}

/// A P-256 key and certificate for `cn`, signed by `ca` (`<ca>.pem`, `<ca>.key`).
fn leaf(dir: &Path, name: &str, cn: &str, ca: &str, ips: &[&str]) {
    let san: Vec<String> = ips.iter().map(|i| format!("IP:{i}")).collect();
    std::fs::write(
        dir.join(format!("{name}.ext")),
        format!(
            "subjectAltName={}\nbasicConstraints=CA:FALSE\nkeyUsage=digitalSignature\nextendedKeyUsage=serverAuth,clientAuth\n",
            san.join(",")
        ),
    )
    .unwrap();
    let (key, csr, pem, ext) = (
        format!("{name}.key"),
        format!("{name}.csr"),
        format!("{name}.pem"),
        format!("{name}.ext"),
    );
    openssl(
        dir,
        &[
            "req",
            "-newkey",
            "ec",
            "-pkeyopt",
            "ec_paramgen_curve:prime256v1",
            "-nodes",
            "-keyout",
            &key,
            "-out",
            &csr,
            "-subj",
            &format!("/CN={cn}"),
        ],
    );
    openssl(
        dir,
        &[
            "x509",
            "-req",
            "-in",
            &csr,
            "-CA",
            &format!("{ca}.pem"),
            "-CAkey",
            &format!("{ca}.key"),
            "-CAcreateserial",
            "-out",
            &pem,
            "-days",
            "2",
            "-extfile",
            &ext,
        ],
    );
}

fn ca(dir: &Path, name: &str) {
    openssl(
        dir,
        &[
            "req",
            "-x509",
            "-newkey",
            "ec",
            "-pkeyopt",
            "ec_paramgen_curve:prime256v1",
            "-nodes",
            "-keyout",
            &format!("{name}.key"),
            "-out",
            &format!("{name}.pem"),
            "-days",
            "2",
            "-subj",
            &format!("/CN={name}"),
            "-addext",
            "basicConstraints=critical,CA:TRUE",
            "-addext",
            "keyUsage=critical,keyCertSign,cRLSign",
        ],
    );
}

/// A gateway's Zenoh config: TLS with mutual authentication, with `me`'s key and certificate
/// for both listening and connecting, trusting `ca`.
fn tls_config(dir: &Path, me: &str, ca: &str, acl: &str) -> PathBuf {
    let p = |f: String| dir.join(f).display().to_string();
    let text = format!(
        r#"{{
  transport: {{ link: {{ tls: {{
    root_ca_certificate: "{ca}",
    enable_mtls: true,
    listen_private_key: "{key}", listen_certificate: "{pem}",
    connect_private_key: "{key}", connect_certificate: "{pem}",
  }} }} }},
  {acl}
}}"#,
        ca = p(format!("{ca}.pem")),
        key = p(format!("{me}.key")),
        pem = p(format!("{me}.pem")),
    );
    let f = dir.join(format!("{me}.json5"));
    std::fs::write(&f, text).unwrap();
    f
}

/// The plant's gateway allows the remote gateway (by its certificate's common name) only what
/// the follower's link needs: states out, commands in, the follower's liveliness token.
fn plant_acl(inst: &str) -> String {
    format!(
        r#"access_control: {{
    enabled: true,
    default_permission: "deny",
    rules: [
      {{ id: "state_out", permission: "allow", flows: ["egress"], messages: ["put"],
        key_exprs: ["uam/{inst}/follower/state"] }},
      {{ id: "state_sub", permission: "allow", flows: ["ingress"], messages: ["declare_subscriber"],
        key_exprs: ["uam/{inst}/follower/state"] }},
      {{ id: "command_in", permission: "allow", flows: ["ingress"], messages: ["put"],
        key_exprs: ["uam/{inst}/follower/command"] }},
      {{ id: "command_sub", permission: "allow", flows: ["egress"], messages: ["declare_subscriber"],
        key_exprs: ["uam/{inst}/follower/command"] }},
      {{ id: "token", permission: "allow", flows: ["ingress", "egress"],
        messages: ["liveliness_token", "declare_liveliness_subscriber", "liveliness_query", "reply"],
        key_exprs: ["uam/{inst}/follower/connected"] }},
    ],
    subjects: [ {{ id: "remote_gateway", cert_common_names: ["uam-remote-gateway"] }} ],
    policies: [ {{ id: "follower_link", rules: ["state_out", "state_sub", "command_in", "command_sub", "token"],
                   subjects: ["remote_gateway"] }} ],
  }},"#
    )
}

fn wait_for(path: &Path) {
    let t = Instant::now();
    while !path.is_file() {
        assert!(t.elapsed() < Duration::from_secs(30), "{}", path.display());
        std::thread::sleep(Duration::from_millis(10));
    }
}

/// A gateway that reads the follower's state and writes its command from an instance of its
/// own, over `endpoint`, with `config`.
fn peer(
    name: &str,
    inst: &str,
    key_inst: &str,
    params: &Path,
    endpoint: &str,
    config: &Path,
    stats: &Path,
) -> std::process::Child {
    Command::new(gateway())
        .args([
            "--name",
            name,
            "--instance",
            inst,
            "--key-instance",
            key_inst,
            "--params",
        ])
        .arg(params)
        .args([
            "--import",
            "follower/state",
            "--export",
            "follower/command",
            "--no-wait",
        ])
        .args(["--connect", endpoint, "--zenoh-config"])
        .arg(config)
        .arg("--stats")
        .arg(stats)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap()
}

fn import_forwarded(stats: &Path) -> u64 {
    let v = json(stats);
    v["gateway"]["services"]
        .as_array()
        .unwrap()
        .iter()
        .find(|s| s["direction"] == "import")
        .unwrap()["forwarded"]
        .as_u64()
        .unwrap()
}

#[test]
fn remote_loop_over_mutual_tls_refuses_a_peer_without_a_valid_certificate() {
    let _rt = support::realtime_alone();
    if Command::new("openssl").arg("version").output().is_err() {
        eprintln!("skipped: no openssl to make the test's CA and certificates");
        return;
    }
    let out = out_dir("tls");
    let certs = out_dir("tls-certs");
    std::fs::create_dir_all(&certs).unwrap();
    let inst = instance("tls");
    let net = format!("10.77.{}.{}", std::process::id() % 250, 4 * 20);
    let host: std::net::Ipv4Addr = net.parse().unwrap();
    let host = std::net::Ipv4Addr::from(u32::from(host) + 1).to_string();
    let remote =
        std::net::Ipv4Addr::from(u32::from(host.parse::<std::net::Ipv4Addr>().unwrap()) + 1)
            .to_string();
    make_certificates(&certs, &host, &remote);
    let plant_cfg = tls_config(&certs, "plant", "ca", &plant_acl(&inst));
    let remote_cfg = tls_config(&certs, "remote", "ca", "");
    // The rogue trusts the real CA (it can check the plant's gateway); nobody trusts its CA.
    let rogue_cfg = tls_config(&certs, "rogue", "ca", "");

    let child = start_tls_run(&out, &inst, &net, &plant_cfg, &remote_cfg);
    wait_for(&out.join("remote.json"));
    let endpoint = json(&out.join("remote.json"))["endpoint"]
        .as_str()
        .unwrap()
        .to_string();
    assert!(endpoint.starts_with("tls/"), "{endpoint}");
    pid_of(&out, "uam-plant");
    let params = out.join("params.toml");
    let rogue_inst = format!("{inst}-rogue");
    let rogue_stats = certs.join("rogue.stats.json");
    let mut rogue = peer(
        "rogue",
        &rogue_inst,
        &inst,
        &params,
        &endpoint,
        &rogue_cfg,
        &rogue_stats,
    );
    // The control: a peer with a certificate the CA signed reads the state the same way.
    // It starts beside the rogue, so its TLS session has the rogue's whole attempt (1.5 s and
    // more) to come up even on a loaded machine; the run lasts long enough for both.
    let observer_stats = certs.join("observer.stats.json");
    let observer_cfg = tls_config(&certs, "remote", "ca", "");
    let mut observer = start_observer(&inst, &params, &endpoint, &observer_cfg, &observer_stats);
    let rogue_port = inject_commands(&rogue_inst);
    std::thread::sleep(Duration::from_millis(700));
    for c in [&mut rogue, &mut observer] {
        // SAFETY: kill(2) on our own children.
        unsafe { libc::kill(c.id() as libc::pid_t, libc::SIGTERM) };
        assert!(c.wait().unwrap().success());
    }
    let o = child.wait_with_output().unwrap();
    check(&o, "uam run --remote follower over mutual TLS");

    assert_eq!(import_forwarded(&rogue_stats), 0, "the rogue read states");
    assert!(
        import_forwarded(&observer_stats) > 0,
        "a peer with a valid certificate read no state: the test proves nothing"
    );
    no_rogue_command_reached_the_plant(&out);
    // Leave nothing of the peers' instances in /dev/shm.
    drop(rogue_port);
    for i in [rogue_inst, format!("{inst}-obs")] {
        uam_node::release_instance(&i).unwrap();
    }
}

/// The test's CA and a rogue CA; the plant's and the remote gateway's certificates from the
/// CA, and a rogue one that claims the remote gateway's name, signed by its own CA.
fn make_certificates(certs: &Path, host: &str, remote: &str) {
    ca(certs, "ca");
    ca(certs, "rogue-ca");
    leaf(
        certs,
        "plant",
        "uam-plant-gateway",
        "ca",
        &[host, "127.0.0.1"],
    );
    leaf(
        certs,
        "remote",
        "uam-remote-gateway",
        "ca",
        &[remote, "127.0.0.1"],
    );
    leaf(
        certs,
        "rogue",
        "uam-remote-gateway",
        "rogue-ca",
        &["127.0.0.1"],
    );
}

/// `uam run --remote follower` over TLS, realtime, 6 s.
fn start_tls_run(
    out: &Path,
    inst: &str,
    net: &str,
    plant_cfg: &Path,
    remote_cfg: &Path,
) -> std::process::Child {
    Command::new(uam_exe())
        .args(["run", "--no-plot", "--instance", inst, "--out"])
        .arg(out)
        .args([
            "--remote",
            "follower",
            "--remote-net",
            net,
            "--remote-proto",
            "tls",
        ])
        .arg("--plant-gateway-config")
        .arg(plant_cfg)
        .arg("--remote-gateway-config")
        .arg(remote_cfg)
        .args(["--mode", "realtime", "--duration", "6"])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap()
}

/// A gateway with a valid certificate that imports the follower's state.
fn start_observer(
    inst: &str,
    params: &Path,
    endpoint: &str,
    cfg: &Path,
    stats: &Path,
) -> std::process::Child {
    Command::new(gateway())
        .args([
            "--name",
            "observer",
            "--instance",
            &format!("{inst}-obs"),
            "--key-instance",
            inst,
        ])
        .arg("--params")
        .arg(params)
        .args([
            "--import",
            "follower/state",
            "--no-wait",
            "--connect",
            endpoint,
        ])
        .arg("--zenoh-config")
        .arg(cfg)
        .arg("--stats")
        .arg(stats)
        .stdout(Stdio::null())
        .spawn()
        .unwrap()
}

/// The rogue's controller side: 1500 commands it tries to inject, valid in every field. The
/// port and its node are returned, to live until the run is checked.
fn inject_commands(rogue_inst: &str) -> impl Sized {
    let (nd, _) = node(rogue_inst, "rogue-follower").unwrap();
    let tx = Tx::<CommandV1>::new(
        &nd,
        &service_name(rogue_inst, Role::Follower, Topic::Command),
        false,
    )
    .unwrap();
    let n = uam_model::params::Params::paper().n_joints();
    for seq in 1..=1500u64 {
        let c = CommandV1 {
            seq: 1_000_000 + seq,
            state_seq: seq,
            role: Role::Follower as u32,
            n_joints: n as u32,
            u: [30.0, 0.0, 0.0, 0.0],
            ..CommandV1::ZERO
        };
        tx.send(&c).unwrap();
        std::thread::sleep(Duration::from_millis(1));
    }
    (tx, nd)
}

/// Every command the plant's gateway passed on is the follower's own, and the plant rejected
/// none.
fn no_rogue_command_reached_the_plant(out: &Path) {
    let gw = json(&out.join("logs/uam-gateway-plant.stats.json"));
    let cmd = gw["gateway"]["services"]
        .as_array()
        .unwrap()
        .iter()
        .find(|s| s["service"] == "follower/command")
        .unwrap()
        .clone();
    let follower = json(&out.join("logs/uam-follower.stats.json"));
    let sent = follower["counters"]["sent"].as_u64().unwrap();
    assert!(
        cmd["forwarded"].as_u64().unwrap() <= sent,
        "{cmd} vs {sent}"
    );
    assert_eq!(cmd["rejected_sequence"], 0, "{cmd}");
    let s = json(&out.join("summary.json"));
    assert_eq!(s["follower"]["commands_rejected"], 0, "{s}");
    assert_eq!(s["periods"], 6000);
}
