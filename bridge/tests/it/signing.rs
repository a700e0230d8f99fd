//! MAVLink 2 signing on the autopilot link, against the fake autopilot signing with the same
//! key (the rig is in `support/`): the bridge flies it; frames injected unsigned, signed with
//! another key or replayed, each carrying a state that would show if accepted (a position 1 km
//! away, a HEARTBEAT saying disarmed in AUTO.LAND), are counted and change nothing; a link
//! where only one side has the key does not come up.

use std::net::UdpSocket;
use std::sync::atomic::Ordering;
use std::time::Duration;

use mavlink::dialects::common::{
    MavAutopilot, MavMessage, MavModeFlag, MavState, MavType, HEARTBEAT_DATA,
    LOCAL_POSITION_NED_DATA,
};
use mavlink::MavHeader;

use uam_bridge_mavlink::mavframe::{encode, MAX_FRAME};
use uam_bridge_mavlink::signing::{parse_key, Signing};
use uam_msg::{state_flags, Role};

use crate::support;
use support::*;

const KEY_HEX: &str = "4f1e2d3c4b5a69788796a5b4c3d2e1f0f0e1d2c3b4a5968778695a4b3c2d1e0f";
const SIGNING: &str = "[signing]\nkey = \"4f1e2d3c4b5a69788796a5b4c3d2e1f0f0e1d2c3b4a5968778695a4b3c2d1e0f\"\nlink_id = 3\n";

fn key() -> [u8; 32] {
    parse_key(KEY_HEX).unwrap()
}

/// One frame from the leader's autopilot (system 1, component 1), signed by `s` or not.
fn frame(m: &MavMessage, s: Option<&Signing>) -> Vec<u8> {
    let h = MavHeader {
        system_id: 1,
        component_id: 1,
        sequence: 0,
    };
    let mut b = [0u8; MAX_FRAME];
    let n = encode(h, m, s, &mut b);
    b[..n].to_vec()
}

fn position(x: f32) -> MavMessage {
    MavMessage::LOCAL_POSITION_NED(LOCAL_POSITION_NED_DATA {
        x,
        y: -x,
        z: -500.0,
        ..Default::default()
    })
}

#[test]
fn a_signed_link_flies_and_unsigned_or_wrongly_signed_frames_are_counted_and_ignored() {
    let mut r = rig(Opts {
        extra: SIGNING,
        fake_signing: Some((key(), 0)),
        ..Opts::default()
    });
    // The fake drops every unsigned or wrongly signed frame: the bring-up's commands were
    // signed with the key, and the fake's answers verified.
    r.bridge
        .bring_up(10_000_000_000)
        .expect("bring-up over the signed link");
    let mut seq = 0;
    run_loop(
        &mut r,
        Duration::from_millis(400),
        &mut seq,
        |_| true,
        |s| {
            assert_eq!(s[0].flags & state_flags::FAILSAFE, 0);
        },
    );
    // The fake received (and accepted) the controllers' setpoints.
    let thrust = (U_LEADER[0] / 40.0) as f32;
    assert!(r.ap[0]
        .record()
        .setpoints
        .iter()
        .any(|s| s.controls[3] == thrust));
    assert_eq!(r.ap[0].mode(), (6, 0, true), "OFFBOARD, armed");
    let sh = r.bridge.shared(Role::Leader);
    let c = &sh.counters;
    let l = |a: &std::sync::atomic::AtomicU64| a.load(Ordering::Relaxed);
    assert_eq!(
        (l(&c.mavlink_unsigned), l(&c.mavlink_bad_signature)),
        (0, 0)
    );
    assert!(l(&c.position_rx) > 10);
    // The leader's autopilot goes quiet; only the injected frames arrive from now on.
    r.ap[0].set_silent(true);
    std::thread::sleep(Duration::from_millis(50));
    let before = sh.telem();
    let (pos0, hb0) = (l(&c.position_rx), l(&c.heartbeats_rx));
    let to = r.bridge.local_addrs(Role::Leader).mavlink;
    let sock = UdpSocket::bind("127.0.0.1:0").unwrap();
    let landed_disarmed = MavMessage::HEARTBEAT(HEARTBEAT_DATA {
        custom_mode: (4 << 16) | (6 << 24),
        mavtype: MavType::MAV_TYPE_QUADROTOR,
        autopilot: MavAutopilot::MAV_AUTOPILOT_PX4,
        base_mode: MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
        system_status: MavState::MAV_STATE_ACTIVE,
        mavlink_version: 3,
    });
    let wrong = Signing::new([0x5a; 32], 3, false);
    for m in [position(1000.0), landed_disarmed] {
        for _ in 0..3 {
            sock.send_to(&frame(&m, None), to).unwrap();
            sock.send_to(&frame(&m, Some(&wrong)), to).unwrap();
        }
    }
    std::thread::sleep(Duration::from_millis(100));
    assert_eq!(l(&c.mavlink_unsigned), 6, "unsigned");
    assert_eq!(l(&c.mavlink_bad_signature), 6, "another key");
    assert_eq!((l(&c.position_rx), l(&c.heartbeats_rx)), (pos0, hb0));
    let now = sh.telem();
    assert_eq!(
        now.pos_ned, before.pos_ned,
        "no injected position reached the state"
    );
    assert_eq!(now.custom_mode, 6 << 16, "still OFFBOARD");
    assert!(now.armed(), "still armed");
    // Nor the state the controller gets.
    let s = r.bridge.do_begin_tick();
    assert!(
        s[0].position.iter().all(|x| x.abs() < 100.0),
        "{:?}",
        s[0].position
    );
    let sh = r.bridge.shared(Role::Leader);
    let c = &sh.counters;
    // The same position signed with the key is accepted: the path works. Replayed, it is not.
    let right = Signing::new(key(), 5, false);
    let good = frame(&position(1000.0), Some(&right));
    sock.send_to(&good, to).unwrap();
    std::thread::sleep(Duration::from_millis(50));
    assert_eq!(sh.telem().pos_ned, [1000.0, -1000.0, -500.0]);
    sock.send_to(&frame(&position(2000.0), Some(&right)), to)
        .unwrap();
    std::thread::sleep(Duration::from_millis(50));
    assert_eq!(sh.telem().pos_ned[0], 2000.0);
    sock.send_to(&good, to).unwrap();
    std::thread::sleep(Duration::from_millis(50));
    assert_eq!(l(&c.mavlink_bad_signature), 7, "the replay");
    assert_eq!(sh.telem().pos_ned[0], 2000.0, "the replay changed nothing");
    let tmp = tempfile::Builder::new()
        .prefix("uam-bridge-signing-")
        .tempdir()
        .unwrap();
    let dir = tmp.path();
    r.bridge.do_finish(dir, None).expect("finish");
    let j: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap();
    assert_eq!(j["signing"], true);
    assert_eq!(j["leader"]["mavlink_unsigned"], 6);
    assert_eq!(j["leader"]["mavlink_bad_signature"], 7);
    assert_eq!(j["follower"]["mavlink_unsigned"], 0);
    let text = std::fs::read_to_string(dir.join("summary.json")).unwrap();
    assert!(
        !text.contains(KEY_HEX) && !text.contains("4f1e2d"),
        "the key is not written"
    );
}

#[test]
fn a_link_where_only_one_side_has_the_key_does_not_come_up() {
    // The autopilot signs and wants signatures; the bridge has no key: the autopilot drops
    // everything the bridge sends (so it never even learns where to answer).
    let quick =
        "heartbeat_wait_ms = 500\ntelemetry_wait_ms = 2000\nack_timeout_ms = 300\nretries = 3\n\
                 stream_before_offboard_ms = 300";
    let mut r = rig(Opts {
        fake_signing: Some((key(), 0)),
        bringup: quick,
        ..Opts::default()
    });
    let e = r.bridge.bring_up(10_000_000_000).unwrap_err().to_string();
    assert!(e.starts_with("leader: no HEARTBEAT"), "{e}");
    assert!(
        r.ap[0].record().setpoints.is_empty(),
        "no unsigned setpoint was taken"
    );
    // The bridge has the key; the autopilot does not sign: its HEARTBEAT is rejected.
    let mut r = rig(Opts {
        extra: SIGNING,
        bringup: quick,
        ..Opts::default()
    });
    let e = r.bridge.bring_up(10_000_000_000).unwrap_err().to_string();
    assert!(e.starts_with("leader: no HEARTBEAT"), "{e}");
    assert!(
        r.bridge
            .shared(Role::Leader)
            .counters
            .mavlink_unsigned
            .load(Ordering::Relaxed)
            > 0
    );
}
