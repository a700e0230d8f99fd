//! The bridge backend against a fake autopilot and a fake arm/wrench adapter on UDP loopback
//! (ephemeral ports: the tests run in parallel; the rig is in `support/`). The backend is driven
//! directly (bring_up / begin_tick / end_tick / finish), without iceoryx2.

use std::sync::atomic::Ordering::Relaxed;
use std::time::{Duration, Instant};

use nalgebra::{Rotation3, Vector3};

use uam_bridge_mavlink::fake::{Event, PoseNed};
use uam_bridge_mavlink::tx::normalise;
use uam_bridge_mavlink::Reason;
use uam_msg::{state_flags, Role};
use uam_rt::now_ns;

use crate::support;
use support::*;

#[test]
fn setpoints_arrive_at_the_configured_rate_with_the_converted_values() {
    let mut r = rig(Opts::default());
    r.bridge.bring_up(10_000_000_000).expect("bring-up");
    let mut seq = 0;
    let t_start = now_ns();
    run_loop(
        &mut r,
        Duration::from_millis(1700),
        &mut seq,
        |_| true,
        |_| {},
    );
    // Count over one second, well inside the run.
    let (a, b) = (t_start + 400_000_000, t_start + 1_400_000_000);
    let la = r.params.uav.arm_length;
    for (i, u) in [U_LEADER, U_FOLLOWER].iter().enumerate() {
        let rec = r.ap[i].record();
        let window: Vec<_> = rec
            .setpoints
            .iter()
            .filter(|s| s.recv_ns >= a && s.recv_ns < b)
            .collect();
        let n = window.len() as f64;
        println!(
            "{}: {} setpoints in 1.000 s (configured 200 Hz)",
            Role::ALL[i].name(),
            n
        );
        // A sender starved by a loaded machine skips periods rather than bursting, and counts
        // each one: what arrived plus what was skipped is the configured rate.
        let skipped = r
            .bridge
            .shared(Role::ALL[i])
            .counters
            .tx_skipped
            .load(Relaxed) as f64;
        assert!(n <= 220.0, "{n} setpoints/s: a burst");
        assert!(
            n + skipped >= 180.0,
            "{n} setpoints/s and {skipped} periods skipped"
        );
        // Exactly the commanded values, FLU torques turned FRD, normalised by the maxima.
        let want = [
            (la * u[1] / 2.0) as f32,
            (-(la * u[2]) / 1.5) as f32,
            (-u[3] / 0.5) as f32,
            (u[0] / 40.0) as f32,
            0.0,
            0.0,
            0.0,
            0.0,
        ];
        assert!(
            window.iter().all(|s| s.controls == want),
            "{:?} vs {want:?}",
            window[0].controls
        );
        let (c, clipped) = normalise(u, la, r.cfg.by_role()[i]);
        assert_eq!(c, want);
        assert!(!clipped);
    }
    // Leader: roll 0.21, pitch 0.14, yaw -0.2, throttle 0.5 in numbers.
    let c = r.ap[0].record().setpoints.last().unwrap().controls;
    assert!(
        (c[0] - 0.21).abs() < 1e-6
            && (c[1] - 0.14).abs() < 1e-6
            && (c[2] + 0.2).abs() < 1e-6
            && (c[3] - 0.5).abs() < 1e-6,
        "{c:?}"
    );
    // The arm adapter got the joint torques at the same rate.
    let tq = r.adapter[0].torques();
    let window: Vec<_> = tq.iter().filter(|(t, _)| *t >= a && *t < b).collect();
    let n = window.len() as f64;
    let skipped = r
        .bridge
        .shared(Role::Leader)
        .counters
        .tx_skipped
        .load(Relaxed) as f64;
    assert!(n <= 220.0, "{n} torque frames/s: a burst");
    assert!(
        n + skipped >= 180.0,
        "{n} torque frames/s and {skipped} periods skipped"
    );
    let last = tq.last().unwrap().1;
    assert_eq!(last.header.n_joints, 2);
    assert_eq!(last.header.flags, 0);
    assert_eq!(&last.tau[..2], &TAU_LEADER);
    let st = r.bridge.port_stats()[0];
    assert!(st.accepted > 1000 && st.failsafe_entries == 0, "{st:?}");
}

#[test]
fn telemetry_becomes_state_in_uam_frames() {
    let mut r = rig(Opts::default());
    let h = 45f64.to_radians();
    for ap in &r.ap {
        ap.set_pose(PoseNed {
            position: [1.0, 2.0, -3.0],
            velocity: [0.5, -0.25, 0.125],
            q: [h.cos(), 0.0, 0.0, h.sin()], // yaw +90 deg NED: nose east
            rates: [0.1, 0.2, 0.3],
        });
    }
    for a in &r.adapter {
        a.set(|s| {
            s.q[..2].copy_from_slice(&[1.2, -0.3]);
            s.qd[..2].copy_from_slice(&[0.05, -0.5]);
            s.wrench = [1.0, 2.0, 3.0, 0.1, 0.2, 0.3];
        });
    }
    r.bridge.bring_up(10_000_000_000).expect("bring-up");
    std::thread::sleep(Duration::from_millis(100));
    let s = r.bridge.do_begin_tick();
    for (i, st) in s.iter().enumerate() {
        let tol = 1e-6;
        let close = |a: &[f64], b: &[f64]| a.iter().zip(b).all(|(x, y)| (x - y).abs() < tol);
        assert_eq!(st.seq, 1);
        assert_eq!(st.role, i as u32);
        assert_eq!(st.flags, state_flags::HARDWARE);
        // NED (1, 2, -3) is ENU (2, 1, 3); plus the configured origin (10 m east for the follower).
        assert!(
            close(&st.position, &[2.0 + 10.0 * i as f64, 1.0, 3.0]),
            "{:?}",
            st.position
        );
        assert!(
            close(&st.velocity, &[-0.25, 0.5, -0.125]),
            "{:?}",
            st.velocity
        );
        // Yaw +90 deg NED (east) is yaw 0 ENU: the identity.
        assert!(
            close(&st.quaternion, &[1.0, 0.0, 0.0, 0.0]),
            "{:?}",
            st.quaternion
        );
        // FRD rates (p, q, r) are FLU (p, -q, -r).
        assert!(close(&st.omega, &[0.1, -0.2, -0.3]), "{:?}", st.omega);
        assert!(close(&st.q[..2], &[1.2, -0.3]) && close(&st.qd[..2], &[0.05, -0.5]));
        // Wrench: attitude identity, both joints about body x: gripper frame = Rx(q1 + q2);
        // the follower's sensor is mounted turned 90 deg about the gripper's z.
        let mount = Rotation3::from_euler_angles(0.0, 0.0, (90.0 * i as f64).to_radians());
        let rot = Rotation3::from_axis_angle(&Vector3::x_axis(), 0.9) * mount;
        let f = rot * Vector3::new(1.0, 2.0, 3.0);
        let m = rot * Vector3::new(0.1, 0.2, 0.3);
        assert!(
            close(&st.wrench, &[f.x, f.y, f.z, m.x, m.y, m.z]),
            "{:?}",
            st.wrench
        );
        assert!(st.validate(Role::ALL[i], 2, None).is_ok());
    }
    // Leader numbers: Rx(0.9) (1, 2, 3) = (1, 2 cos 0.9 - 3 sin 0.9, 2 sin 0.9 + 3 cos 0.9).
    let w = s[0].wrench;
    assert!(
        (w[1] - (-1.1067)).abs() < 1e-3 && (w[2] - 3.4315).abs() < 1e-3,
        "{w:?}"
    );
}

#[test]
fn peer_silence_triggers_failsafe_within_the_timeout_and_the_action() {
    let mut r = rig(Opts::default());
    r.bridge.bring_up(10_000_000_000).expect("bring-up");
    let mut seq = 0;
    run_loop(
        &mut r,
        Duration::from_millis(300),
        &mut seq,
        |_| true,
        |s| {
            assert_eq!(s[0].flags & state_flags::FAILSAFE, 0);
        },
    );
    let t_silent = now_ns();
    r.ap[0].set_silent(true);
    let mut t_flag: Option<u64> = None;
    let mut follower_ok = true;
    run_loop(
        &mut r,
        Duration::from_millis(1200),
        &mut seq,
        |_| true,
        |s| {
            if t_flag.is_none() && s[0].flags & state_flags::FAILSAFE != 0 {
                t_flag = Some(now_ns());
            }
            follower_ok &= s[1].flags & state_flags::FAILSAFE == 0;
        },
    );
    let dt_ms = (t_flag.expect("FAILSAFE flag") - t_silent) as f64 * 1e-6;
    println!("FAILSAFE flag {dt_ms:.1} ms after the autopilot went silent (timeout 300 ms)");
    assert!((250.0..=400.0).contains(&dt_ms), "{dt_ms} ms");
    assert!(follower_ok, "the follower's link was fine");
    assert_eq!(
        r.bridge.shared(Role::Leader).failsafe(),
        Some(Reason::TelemetryLost)
    );
    let rec = r.ap[0].record();
    // After the flag: no controller setpoint, only the level hover-thrust hold, then LAND.
    let t_f = t_flag.unwrap() + 10_000_000;
    let after: Vec<_> = rec.setpoints.iter().filter(|s| s.recv_ns > t_f).collect();
    assert!(!after.is_empty());
    assert!(
        after
            .iter()
            .all(|s| s.controls == [0.0, 0.0, 0.0, 0.45, 0.0, 0.0, 0.0, 0.0]),
        "{:?}",
        after[0]
    );
    let t_land = rec
        .events
        .iter()
        .find(|(_, e)| *e == Event::Land)
        .map(|(t, _)| *t)
        .expect("NAV_LAND sent");
    let hold_ms = (t_land - t_flag.unwrap()) as f64 * 1e-6;
    println!("NAV_LAND {hold_ms:.0} ms after the flag (hover hold 200 ms)");
    assert!((150.0..400.0).contains(&hold_ms), "{hold_ms}");
    // The arm adapter was told to hold.
    let tq = r.adapter[0].torques();
    assert_ne!(tq.last().unwrap().1.header.flags & 1, 0);
    assert_eq!(r.bridge.port_stats()[0].failsafe_entries, 1);
    assert_eq!(r.bridge.port_stats()[1].failsafe_entries, 0);
}

#[test]
fn stale_commands_trigger_failsafe_after_stale_periods() {
    let mut r = rig(Opts {
        extra: "stale_periods = 5",
        failsafe: "action = \"land\"\n",
        ..Opts::default()
    });
    r.bridge.bring_up(10_000_000_000).expect("bring-up");
    let mut seq = 0;
    run_loop(
        &mut r,
        Duration::from_millis(100),
        &mut seq,
        |_| true,
        |_| {},
    );
    // Four missing commands: not yet.
    let mut flags = Vec::new();
    for k in 0..6 {
        let s = r.bridge.do_begin_tick();
        flags.push(s[0].flags & state_flags::FAILSAFE != 0);
        seq += 1;
        let f = command(Role::Follower, seq, U_FOLLOWER, [0.0, 0.0]);
        r.bridge.do_end_tick([None, Some(&f)]);
        let _ = k;
    }
    assert_eq!(flags, [false, false, false, false, false, true]);
    assert_eq!(
        r.bridge.shared(Role::Leader).failsafe(),
        Some(Reason::StaleCommand)
    );
    // Latched: a fresh command does not resume forwarding.
    run_loop(
        &mut r,
        Duration::from_millis(600),
        &mut seq,
        |_| true,
        |s| {
            assert_ne!(s[0].flags & state_flags::FAILSAFE, 0);
        },
    );
    let rec = r.ap[0].record();
    assert!(rec.events.iter().any(|(_, e)| *e == Event::Land));
    assert_eq!(r.ap[0].mode(), (4, 6, true), "PX4 AUTO.LAND");
    assert!(r.bridge.shared(Role::Leader).telem().custom_mode == (4 << 16 | 6 << 24));
}

#[test]
fn a_stalled_loop_is_caught_by_the_sender_watchdog() {
    let mut r = rig(Opts::default());
    r.bridge.bring_up(10_000_000_000).expect("bring-up");
    let mut seq = 0;
    run_loop(
        &mut r,
        Duration::from_millis(100),
        &mut seq,
        |_| true,
        |_| {},
    );
    let t0 = now_ns();
    // The loop stops calling end_tick (a hung plant thread): the sender thread must notice.
    while r.bridge.shared(Role::Leader).failsafe().is_none() && now_ns() - t0 < 1_000_000_000 {
        std::thread::sleep(Duration::from_millis(1));
    }
    let dt = (now_ns() - t0) as f64 * 1e-6;
    assert_eq!(
        r.bridge.shared(Role::Leader).failsafe(),
        Some(Reason::LoopStalled)
    );
    assert!(dt < 200.0, "{dt} ms (watchdog 100 ms)");
}

#[test]
fn malformed_udp_frames_are_counted_and_dropped() {
    let mut r = rig(Opts::default());
    r.bridge.bring_up(10_000_000_000).expect("bring-up");
    let addrs = r.bridge.local_addrs(Role::Leader);
    let before_j = r
        .bridge
        .shared(Role::Leader)
        .counters
        .joints_rejected
        .load(std::sync::atomic::Ordering::Relaxed);
    for len in [0usize, 1, 23, 124, 125, 600] {
        let junk = vec![0xA5u8; len];
        r.adapter[0].send_raw(&junk, addrs.arm).unwrap();
        r.adapter[0].send_raw(&junk, addrs.wrench).unwrap();
    }
    // A valid frame with a wrong joint count.
    let mut b = [0u8; uam_bridge_mavlink::wire::JOINTS_LEN];
    uam_bridge_mavlink::wire::JointFrame {
        header: uam_bridge_mavlink::wire::Header {
            n_joints: 3,
            seq: 1 << 30,
            ..Default::default()
        },
        ..Default::default()
    }
    .encode(&mut b);
    r.adapter[0].send_raw(&b, addrs.arm).unwrap();
    // Garbage on the MAVLink port as well.
    let s = std::net::UdpSocket::bind("127.0.0.1:0").unwrap();
    s.send_to(&[0xFD, 9, 0, 0, 0, 1, 1, 0, 0, 0, 1, 2], addrs.mavlink)
        .unwrap();
    std::thread::sleep(Duration::from_millis(100));
    let c = &r.bridge.shared(Role::Leader).counters;
    let l = |a: &std::sync::atomic::AtomicU64| a.load(std::sync::atomic::Ordering::Relaxed);
    assert!(
        l(&c.joints_rejected) >= before_j + 7,
        "{}",
        l(&c.joints_rejected)
    );
    assert!(l(&c.wrench_rejected) >= 6);
    // Still flying normally.
    let mut seq = 0;
    run_loop(
        &mut r,
        Duration::from_millis(100),
        &mut seq,
        |_| true,
        |s| {
            assert_eq!(s[0].flags & state_flags::FAILSAFE, 0);
        },
    );
}

#[test]
fn finish_lands_and_writes_the_summary() {
    let mut r = rig(Opts {
        failsafe: "action = \"land\"\n",
        ..Opts::default()
    });
    r.bridge.bring_up(10_000_000_000).expect("bring-up");
    let mut seq = 0;
    run_loop(
        &mut r,
        Duration::from_millis(200),
        &mut seq,
        |_| true,
        |_| {},
    );
    let tmp = tempfile::Builder::new()
        .prefix("uam-bridge-test-")
        .tempdir()
        .unwrap();
    let dir = tmp.path();
    let t0 = Instant::now();
    r.bridge.do_finish(dir, None).expect("finish");
    assert!(t0.elapsed() < Duration::from_millis(1500));
    for ap in &r.ap {
        assert!(ap.record().events.iter().any(|(_, e)| *e == Event::Land));
    }
    let j: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap();
    assert_eq!(j["backend"], "mavlink");
    assert_eq!(j["leader"]["failsafe"], "finish");
    assert_eq!(j["leader"]["failsafe_action_acked"], true);
    assert!(j["leader"]["setpoints_tx"].as_u64().unwrap() > 50);
    let txt = std::fs::read_to_string(dir.join("summary.txt")).unwrap();
    assert!(txt.starts_with("mavlink bridge: "), "{txt}");
}
