//! The example parses; every bad value is a one-line error; the signing key is never shown.

use super::*;

pub(crate) const EXAMPLE: &str = r#"
setpoint_hz = 200.0
[timeouts]
heartbeat_ms = 2500
telemetry_ms = 500
joints_ms = 500
wrench_ms = 500
watchdog_ms = 200
[[uam]]
role = "leader"
mavlink = "udpout:127.0.0.1:14540"
system_id = 1
max_thrust_n = 40.0
max_roll_torque_nm = 2.0
max_pitch_torque_nm = 2.0
max_yaw_torque_nm = 0.5
arm = { listen = "127.0.0.1:15600", send_to = "127.0.0.1:15601" }
wrench = { listen = "127.0.0.1:15602" }
[[uam]]
role = "follower"
mavlink = "udpin:127.0.0.1:14541"
system_id = 2
max_thrust_n = 40.0
max_roll_torque_nm = 2.0
max_pitch_torque_nm = 2.0
max_yaw_torque_nm = 0.5
arm = { listen = "127.0.0.1:15610", send_to = "127.0.0.1:15611" }
wrench = { listen = "127.0.0.1:15612", sensor_rpy_deg = [0.0, 0.0, 90.0] }
"#;

#[test]
fn example_parses() {
    let c = BridgeConfig::from_toml(EXAMPLE, "x.toml").unwrap();
    assert_eq!(c.setpoint_hz, 200.0);
    assert_eq!(c.by_role()[1].system_id, 2);
    assert_eq!(c.failsafe.action, FailsafeAction::HoverThenLand);
    assert_eq!(
        Endpoint::parse(&c.uam[1].mavlink).unwrap(),
        Endpoint::In("127.0.0.1:14541".parse().unwrap())
    );
}

#[test]
fn errors_are_one_line() {
    let bad = EXAMPLE.replace("setpoint_hz = 200.0", "setpoint_hz = 200.0\nbogus = 1");
    let e = BridgeConfig::from_toml(&bad, "x.toml")
        .unwrap_err()
        .to_string();
    assert!(e.contains("x.toml: line 3") && e.contains("bogus"), "{e}");
    assert!(!e.contains('\n'), "{e}");
    let bad = EXAMPLE.replace("udpin:127.0.0.1:14541", "tcp:1.2.3.4:5");
    let e = BridgeConfig::from_toml(&bad, "x.toml")
        .unwrap_err()
        .to_string();
    assert!(e.contains("follower: mavlink"), "{e}");
    let bad = EXAMPLE.replace("role = \"follower\"", "role = \"leader\"");
    let e = BridgeConfig::from_toml(&bad, "x.toml")
        .unwrap_err()
        .to_string();
    assert!(e.contains("two [[uam]] tables with role leader"), "{e}");
    let bad = EXAMPLE.replace(
        "max_yaw_torque_nm = 0.5\narm",
        "max_yaw_torque_nm = -1.0\narm",
    );
    let e = BridgeConfig::from_toml(&bad, "x.toml")
        .unwrap_err()
        .to_string();
    assert!(e.contains("max_yaw_torque_nm must be a positive"), "{e}");
    let bad = EXAMPLE.replace("watchdog_ms = 200", "watchdog_ms = 5");
    let e = BridgeConfig::from_toml(&bad, "x.toml")
        .unwrap_err()
        .to_string();
    assert!(e.contains("watchdog_ms"), "{e}");
    let with_bringup =
        |t: &str| EXAMPLE.replace("[timeouts]", &format!("[bringup]\n{t}\n[timeouts]"));
    let e = BridgeConfig::from_toml(
        &with_bringup("retry_backoff_ms = 500\nretry_backoff_max_ms = 100"),
        "x.toml",
    )
    .unwrap_err()
    .to_string();
    assert_eq!(
        e,
        "x.toml: bringup.retry_backoff_max_ms (100) must be at least retry_backoff_ms (500)"
    );
    let e = BridgeConfig::from_toml(&with_bringup("retry_backoff_ms = 0"), "x.toml")
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("bringup.retry_backoff_ms must be 1 .. 600000 ms"),
        "{e}"
    );
    let c = BridgeConfig::from_toml(&with_bringup("stream_before_offboard_ms = 600"), "x.toml")
        .unwrap();
    assert_eq!(c.bringup.stream_before_offboard_ms, 600);
    assert_eq!(c.bringup.retries, 5);
}

#[test]
fn signing_key_from_text_or_file_never_shown() {
    let hex = "00112233445566778899aabbccddeeff00112233445566778899aabbccddeeff";
    let with = |t: &str| EXAMPLE.replace("[timeouts]", &format!("{t}\n[timeouts]"));
    let c =
        BridgeConfig::from_toml(&with(&format!("[signing]\nkey = \"{hex}\"")), "x.toml").unwrap();
    let s = c.signing.as_ref().unwrap();
    assert_eq!(s.load_key().unwrap()[1], 0x11);
    assert_eq!(s.link_id, 1);
    assert!(!s.accept_unsigned);
    // Neither Debug nor serialising shows it.
    assert!(!format!("{c:?}").contains("aabbcc"), "{c:?}");
    assert!(!serde_json::to_string(&c).unwrap().contains("aabbcc"));
    // From a file.
    let f = std::env::temp_dir().join(format!("uam-key-{}", std::process::id()));
    std::fs::write(&f, format!("{hex}\n")).unwrap();
    let t = with(&format!(
        "[signing]\nkey_file = \"{}\"\nlink_id = 9",
        f.display()
    ));
    let c = BridgeConfig::from_toml(&t, "x.toml").unwrap();
    assert_eq!(c.signing.as_ref().unwrap().load_key().unwrap()[31], 0xff);
    assert_eq!(c.signing.as_ref().unwrap().link_id, 9);
    // Relative to the config file's folder.
    let dir = std::env::temp_dir().join(format!("uam-keydir-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::write(dir.join("mav.key"), hex).unwrap();
    let cf = dir.join("bridge.toml");
    std::fs::write(&cf, with("[signing]\nkey_file = \"mav.key\"")).unwrap();
    let c = BridgeConfig::load(&cf).unwrap();
    assert_eq!(c.signing.unwrap().key_file.unwrap(), dir.join("mav.key"));
    let _ = std::fs::remove_dir_all(&dir);
    let _ = std::fs::remove_file(&f);
    // A bad key is a one-line error that does not repeat it; both or neither is an error.
    let e = BridgeConfig::from_toml(&with("[signing]\nkey = \"hunter2hunter2\""), "x.toml")
        .unwrap_err()
        .to_string();
    assert!(
        e.starts_with("x.toml: signing.key: expected 32 bytes"),
        "{e}"
    );
    assert!(!e.contains("hunter2"), "{e}");
    let e = BridgeConfig::from_toml(
        &with(&format!("[signing]\nkey = \"{hex}\"\nkey_file = \"/k\"")),
        "x.toml",
    )
    .unwrap_err()
    .to_string();
    assert!(e.contains("exactly one of key and key_file"), "{e}");
}
