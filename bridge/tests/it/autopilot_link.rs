//! What a real autopilot link asks of the bridge, against the PX4-like fake on loopback (the
//! rig is in `support/`): HEARTBEAT at 1 Hz with one lost, arming right before the loop, the
//! mode at the end from the HEARTBEAT after NAV_LAND, an acknowledged arming the HEARTBEAT
//! never confirms, and corrupted MAVLink frames counted.

use std::net::UdpSocket;
use std::sync::atomic::Ordering;
use std::time::{Duration, Instant};

use mavlink::dialects::common::{MavMessage, LOCAL_POSITION_NED_DATA};
use mavlink::MavHeader;

use uam_bridge_mavlink::fake::Event;
use uam_bridge_mavlink::mavframe::{encode, MAX_FRAME};
use uam_bridge_mavlink::Reason;
use uam_msg::{state_flags, Role};

use crate::support;
use support::*;

const MS: u64 = 1_000_000;

#[test]
fn bring_up_against_a_1hz_autopilot_completes_with_one_heartbeat_lost() {
    // PX4 sends HEARTBEAT at 1 Hz. Each fake loses its second one, the one due right after the
    // OFFBOARD and arming acknowledgements (the bring-up acknowledges them after ~300 ms).
    let mut r = rig(Opts {
        heartbeat_hz: 1.0,
        drop_heartbeat: 2,
        // The default: two periods of PX4's 1 Hz and a half.
        heartbeat_timeout_ms: 2500,
        failsafe: "action = \"land\"\n",
        ..Opts::default()
    });
    let t0 = Instant::now();
    r.bridge.bring_up(10_000_000_000).expect("bring-up");
    let bringup = t0.elapsed();
    println!(
        "bring-up against 1 Hz HEARTBEATs: {:.0} ms",
        bringup.as_secs_f64() * 1e3
    );
    // The first HEARTBEAT came at once; the rest is the 300 ms setpoint stream and the acks.
    assert!(bringup < Duration::from_millis(1500), "{bringup:?}");
    let mut seq = 0;
    run_loop(
        &mut r,
        Duration::from_millis(2300),
        &mut seq,
        |_| true,
        |_| {},
    );
    for role in Role::ALL {
        assert_eq!(r.bridge.shared(role).failsafe(), None, "{}", role.name());
    }
    let t_end = uam_rt::now_ns();
    for (i, ap) in r.ap.iter().enumerate() {
        let rec = ap.record();
        let t_arm = rec
            .events
            .iter()
            .find(|(_, e)| {
                matches!(
                    e,
                    Event::Arm {
                        arm: true,
                        accepted: true
                    }
                )
            })
            .map(|(t, _)| *t)
            .expect("armed");
        // The lost HEARTBEAT was the first one after arming: the next one confirmed.
        assert_eq!(rec.heartbeats_dropped.len(), 1);
        let (t_lost, n) = rec.heartbeats_dropped[0];
        assert_eq!(n, 2);
        assert!(t_lost > t_arm, "the lost HEARTBEAT was due after arming");
        // Armed at zero throttle only until the loop's first command (the commands here have
        // throttle 0.5-0.6): not while the other vehicle was brought up.
        let first_thrust = rec
            .setpoints
            .iter()
            .find(|s| s.recv_ns > t_arm && s.controls[3] > 0.0)
            .map(|s| s.recv_ns)
            .expect("thrust after arming");
        let idle_ms = (first_thrust - t_arm) as f64 * 1e-6;
        println!(
            "{}: armed at zero throttle for {idle_ms:.1} ms",
            Role::ALL[i].name()
        );
        assert!(idle_ms < 300.0, "{idle_ms} ms");
        assert!(t_end > t_lost);
    }
    // Both vehicles were armed one right after the other.
    let arm_of = |i: usize| {
        r.ap[i]
            .record()
            .events
            .iter()
            .find(|(_, e)| matches!(e, Event::Arm { arm: true, .. }))
            .map(|(t, _)| *t)
            .unwrap()
    };
    let gap_ms = arm_of(1).abs_diff(arm_of(0)) as f64 * 1e-6;
    assert!(
        gap_ms < 200.0,
        "leader and follower armed {gap_ms} ms apart"
    );
    let tmp = tempfile::Builder::new()
        .prefix("uam-bridge-1hz-")
        .tempdir()
        .unwrap();
    let dir = tmp.path();
    r.bridge.do_finish(dir, None).expect("finish");
    let j: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap();
    for role in ["leader", "follower"] {
        let u = &j[role];
        // Confirmed by the third HEARTBEAT, ~1.7 s after the acknowledgement.
        let c = u["heartbeat_confirmed_ms"].as_u64().expect("confirmed");
        assert!((1000..2500).contains(&c), "{role}: confirmed after {c} ms");
        assert_eq!(u["failsafe"], "finish");
        assert_eq!(u["failsafe_action_acked"], true);
        // The mode at the end is the HEARTBEAT's after NAV_LAND: PX4 AUTO.LAND (4, 6).
        assert_eq!(u["custom_mode_at_end"], (4 << 16) | (6 << 24), "{role}");
        assert_eq!(u["mode_at_end_after_action"], true);
    }
}

#[test]
fn an_acknowledged_arming_the_heartbeat_never_confirms_fails_safe() {
    let mut r = rig(Opts {
        ack_arm_only: true,
        bringup: "heartbeat_wait_ms = 2000\ntelemetry_wait_ms = 2000\nack_timeout_ms = 300\n\
                  retries = 3\nstream_before_offboard_ms = 300\nconfirm_ms = 400",
        failsafe: "action = \"land\"\n",
        ..Opts::default()
    });
    r.bridge
        .bring_up(10_000_000_000)
        .expect("bring-up goes on the acknowledgement");
    let t0 = uam_rt::now_ns();
    let mut seq = 0;
    let mut t_flag = None;
    run_loop(
        &mut r,
        Duration::from_millis(800),
        &mut seq,
        |_| true,
        |s| {
            if t_flag.is_none() && s[0].flags & state_flags::FAILSAFE != 0 {
                t_flag = Some(uam_rt::now_ns());
            }
        },
    );
    let dt = (t_flag.expect("failsafe") - t0) / MS;
    println!("not confirmed: FAILSAFE {dt} ms after the bring-up (confirm_ms 400)");
    assert!((250..700).contains(&dt), "{dt} ms");
    for role in Role::ALL {
        assert_eq!(r.bridge.shared(role).failsafe(), Some(Reason::NotConfirmed));
    }
}

#[test]
fn corrupted_mavlink_frames_are_counted_and_change_nothing() {
    let mut r = rig(Opts::default());
    r.bridge.bring_up(10_000_000_000).expect("bring-up");
    // The leader's autopilot goes quiet, so that only the injected frames reach the bridge.
    r.ap[0].set_silent(true);
    std::thread::sleep(Duration::from_millis(50));
    let sh = r.bridge.shared(Role::Leader);
    let c = &sh.counters;
    let (crc0, pos0) = (
        c.mavlink_bad_crc.load(Ordering::Relaxed),
        c.position_rx.load(Ordering::Relaxed),
    );
    let before = sh.telem().pos_ned;
    // A position 1 km away, from the leader's autopilot (system 1, component 1).
    let far = MavMessage::LOCAL_POSITION_NED(LOCAL_POSITION_NED_DATA {
        x: 1000.0,
        y: -1000.0,
        z: -500.0,
        ..Default::default()
    });
    let h = MavHeader {
        system_id: 1,
        component_id: 1,
        sequence: 0,
    };
    let mut buf = [0u8; MAX_FRAME];
    let n = encode(h, &far, None, &mut buf);
    let to = r.bridge.local_addrs(Role::Leader).mavlink;
    let s = UdpSocket::bind("127.0.0.1:0").unwrap();
    // Five corrupted copies: a payload bit, a CRC bit, the length byte, the message id, a
    // header byte.
    for k in [14usize, n - 1, 1, 7, 5] {
        let mut f = buf[..n].to_vec();
        f[k] ^= 0x04;
        s.send_to(&f, to).unwrap();
    }
    std::thread::sleep(Duration::from_millis(100));
    let bad = c.mavlink_bad_crc.load(Ordering::Relaxed) - crc0;
    let malformed = c.mavlink_malformed.load(Ordering::Relaxed);
    println!("5 corrupted frames: {bad} bad CRC, {malformed} malformed in all");
    // The length-byte flip may make the frame look cut short (malformed) instead.
    assert!(bad >= 4, "{bad} bad CRC of 5");
    assert_eq!(c.position_rx.load(Ordering::Relaxed), pos0);
    assert_eq!(
        sh.telem().pos_ned,
        before,
        "no corrupted position reached the state"
    );
    // The same frame intact is accepted: the injection path itself works.
    s.send_to(&buf[..n], to).unwrap();
    std::thread::sleep(Duration::from_millis(50));
    assert_eq!(c.position_rx.load(Ordering::Relaxed), pos0 + 1);
    assert_eq!(sh.telem().pos_ned, [1000.0, -1000.0, -500.0]);
    let txt = r.bridge.summary(None).human();
    assert!(
        txt.contains(&format!("bad: mavlink crc {}", crc0 + bad)),
        "{txt}"
    );
}
