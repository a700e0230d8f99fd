//! PX4's offboard rule on both link directions (the rig is in `support/`): the fakes answer
//! OFFBOARD TEMPORARILY_REJECTED unless at least two setpoints arrived within the last 500 ms,
//! send HEARTBEAT at 1 Hz, and may be heard first ~1 s after the bridge started. On a `udpin`
//! link nothing reaches the vehicle before its first frame, so the bridge's freshness window
//! must count from there. Each case prints its bring-up time (docs/BRIDGE.md quotes them).

use std::time::{Duration, Instant};

use uam_bridge_mavlink::fake::Event;
use uam_msg::Role;

use crate::support;
use support::*;

const MS: u64 = 1_000_000;
/// The bridge's freshness window in these tests (`stream_before_offboard_ms`).
const WINDOW_MS: u64 = 500;

fn px4(o: Opts) -> Opts {
    Opts {
        heartbeat_hz: 1.0,
        heartbeat_timeout_ms: 2500,
        min_setpoints: 2,
        offboard_window_ms: 500,
        bringup: "heartbeat_wait_ms = 3000\ntelemetry_wait_ms = 2000\nack_timeout_ms = 300\n\
                  retries = 3\nretry_backoff_ms = 100\nstream_before_offboard_ms = 500",
        failsafe: "action = \"land\"\n",
        ..o
    }
}

/// Brings `r` up, printing and returning how long it took.
fn bring_up(r: &mut Rig, case: &str) -> Duration {
    let t0 = Instant::now();
    let res = r.bridge.bring_up(10_000_000_000);
    let dt = t0.elapsed();
    println!("{case}: bring-up {:.0} ms", dt.as_secs_f64() * 1e3);
    res.unwrap_or_else(|e| panic!("{case}: {e}\n{:#?}", r.bridge.log()));
    dt
}

/// The answers the fake of UAM `i` gave to OFFBOARD, in order (`u8::MAX`: none).
fn offboard_answers(r: &Rig, i: usize) -> Vec<(u64, u8)> {
    r.ap[i]
        .record()
        .events
        .iter()
        .filter_map(|(t, e)| match e {
            Event::SetMode {
                main: 6, result, ..
            } => Some((*t, *result)),
            _ => None,
        })
        .collect()
}

/// What PX4's rule promises, per vehicle: OFFBOARD accepted after the stream had reached the
/// vehicle for the window, then armed; the bridge's log says how long it streamed.
fn check_came_up(r: &Rig, case: &str) {
    for (i, role) in Role::ALL.iter().enumerate() {
        let (t_ok, _) = *offboard_answers(r, i)
            .iter()
            .find(|(_, a)| *a == 0)
            .unwrap_or_else(|| panic!("{case}: {}: OFFBOARD never accepted", role.name()));
        let first = r.ap[i].record().setpoints[0].recv_ns;
        let streamed = (t_ok - first) / MS;
        println!(
            "{case}: {}: OFFBOARD accepted after {streamed} ms of setpoints at the autopilot",
            role.name()
        );
        // The bridge counts from its first send; the fake's own clock of it, less a margin
        // for a receive delayed by a busy machine.
        assert!(streamed >= WINDOW_MS * 4 / 5, "{case}: {streamed} ms");
        let prefix = format!("{}: setpoints streamed to the autopilot for ", role.name());
        let line = r
            .bridge
            .log()
            .iter()
            .find(|l| l.starts_with(&prefix))
            .unwrap_or_else(|| panic!("{case}: no stream line"));
        let ms: u64 = line[prefix.len()..]
            .split(' ')
            .next()
            .and_then(|n| n.parse().ok())
            .expect("ms");
        assert!(ms >= WINDOW_MS, "{case}: {line}");
        assert_eq!(r.ap[i].mode(), (6, 0, true), "{case}: {}", role.name());
    }
}

#[test]
fn udpin_links_come_up_against_px4s_offboard_rule_when_the_autopilot_is_heard_late() {
    // Both vehicles udpin: the bridge listens, each autopilot sends its first frame 0.9 s
    // after it started (after the bridge): until then no setpoint can reach it.
    let mut r = rig(px4(Opts {
        udpin: [true, true],
        first_frame_ms: 900,
        ..Opts::default()
    }));
    bring_up(&mut r, "udpin, first frame after 0.9 s");
    check_came_up(&r, "udpin");
    let s = serde_json::to_value(r.bridge.summary(None)).unwrap();
    for (i, role) in ["leader", "follower"].iter().enumerate() {
        // The first setpoint went out only once the autopilot had been heard.
        let first = s[role]["first_setpoint_ms"].as_i64().expect("sent");
        assert!(
            first >= 500,
            "{role}: first setpoint {first} ms into the bring-up"
        );
        // Asked only once the stream was fresh: accepted at the first attempt.
        assert_eq!(offboard_answers(&r, i).len(), 1);
    }
}

#[test]
fn udpout_links_come_up_against_px4s_offboard_rule_when_the_autopilot_is_heard_late() {
    let mut r = rig(px4(Opts {
        first_frame_ms: 900,
        ..Opts::default()
    }));
    bring_up(&mut r, "udpout, first frame after 0.9 s");
    check_came_up(&r, "udpout");
    let s = serde_json::to_value(r.bridge.summary(None)).unwrap();
    for (i, role) in ["leader", "follower"].iter().enumerate() {
        // udpout streams from the start, not from the autopilot's first frame (0.9 s): by its
        // first HEARTBEAT the stream is fresh already.
        let first = s[role]["first_setpoint_ms"].as_i64().expect("sent");
        assert!(
            first < 300,
            "{role}: first setpoint {first} ms into the bring-up"
        );
        assert_eq!(offboard_answers(&r, i).len(), 1);
    }
}

#[test]
fn both_link_directions_come_up_with_the_first_heartbeat_lost() {
    // The leader udpout, the follower udpin; each autopilot loses its first HEARTBEAT (its
    // telemetry flows, so the udpin link learns the address at once).
    let mut r = rig(px4(Opts {
        udpin: [false, true],
        drop_heartbeat: 1,
        ..Opts::default()
    }));
    let dt = bring_up(&mut r, "first HEARTBEAT lost");
    // The second HEARTBEAT is due 1 s after the fake started.
    assert!(dt >= Duration::from_millis(500), "{dt:?}");
    check_came_up(&r, "first HEARTBEAT lost");
    for ap in &r.ap {
        assert_eq!(ap.record().heartbeats_dropped.len(), 1);
        assert_eq!(ap.record().heartbeats_dropped[0].1, 1);
    }
}

#[test]
fn a_first_offboard_answered_temporarily_rejected_is_tried_again() {
    let mut r = rig(px4(Opts {
        udpin: [false, true],
        reject_offboard: 1,
        ..Opts::default()
    }));
    bring_up(&mut r, "first OFFBOARD TEMPORARILY_REJECTED");
    check_came_up(&r, "first OFFBOARD TEMPORARILY_REJECTED");
    let s = serde_json::to_value(r.bridge.summary(None)).unwrap();
    for (i, role) in Role::ALL.iter().enumerate() {
        let a = offboard_answers(&r, i);
        assert_eq!(
            a.iter().map(|x| x.1).collect::<Vec<_>>(),
            [1, 0],
            "{}",
            role.name()
        );
        // The second attempt came after the pause (100 ms), not at once.
        assert!(a[1].0 - a[0].0 >= 100 * MS);
        let name = role.name();
        for (n, answer) in [
            (1, "MAV_RESULT_TEMPORARILY_REJECTED"),
            (2, "MAV_RESULT_ACCEPTED"),
        ] {
            let line = format!("{name}: MAV_CMD_DO_SET_MODE(OFFBOARD): attempt {n}: {answer}");
            assert!(
                r.bridge.log().iter().any(|l| l.starts_with(&line)),
                "{line}"
            );
        }
        let cmds = s[name]["bringup_commands"].as_array().unwrap();
        let off = cmds
            .iter()
            .find(|c| c["command"] == "MAV_CMD_DO_SET_MODE(OFFBOARD)")
            .expect("OFFBOARD in the summary");
        assert_eq!(off["accepted"], true);
        let answers: Vec<&str> = off["attempts"]
            .as_array()
            .unwrap()
            .iter()
            .map(|a| a["answer"].as_str().unwrap())
            .collect();
        assert_eq!(
            answers,
            ["MAV_RESULT_TEMPORARILY_REJECTED", "MAV_RESULT_ACCEPTED"]
        );
    }
    let txt = r.bridge.summary(None).human();
    assert!(
        txt.contains("MAV_CMD_DO_SET_MODE(OFFBOARD) TEMPORARILY_REJECTED, ACCEPTED"),
        "{txt}"
    );
}

#[test]
fn a_missing_answer_then_temporarily_rejected_is_tried_again() {
    let mut r = rig(px4(Opts {
        udpin: [false, true],
        unanswered_offboard: 1,
        reject_offboard: 1,
        ..Opts::default()
    }));
    bring_up(
        &mut r,
        "first OFFBOARD unanswered, second TEMPORARILY_REJECTED",
    );
    check_came_up(&r, "unanswered, then TEMPORARILY_REJECTED");
    for (i, role) in Role::ALL.iter().enumerate() {
        let a: Vec<u8> = offboard_answers(&r, i).iter().map(|x| x.1).collect();
        assert_eq!(a, [u8::MAX, 1, 0], "{}", role.name());
        let line = format!(
            "{}: MAV_CMD_DO_SET_MODE(OFFBOARD): attempt 1: no COMMAND_ACK within 300 ms",
            role.name()
        );
        assert!(
            r.bridge.log().iter().any(|l| l.starts_with(&line)),
            "{line}"
        );
    }
}

#[test]
fn a_denied_offboard_ends_the_bring_up_in_one_line_naming_the_vehicle_left_disarmed() {
    let mut r = rig(px4(Opts {
        udpin: [false, true],
        deny_offboard: [false, true],
        ..Opts::default()
    }));
    let e = r.bridge.bring_up(10_000_000_000).unwrap_err().to_string();
    assert_eq!(
        e,
        "follower: MAV_CMD_DO_SET_MODE(OFFBOARD): refused by the autopilot (MAV_RESULT_DENIED)"
    );
    // DENIED is final: asked once.
    assert_eq!(
        offboard_answers(&r, 1)
            .iter()
            .map(|x| x.1)
            .collect::<Vec<_>>(),
        [2]
    );
    // Neither vehicle was armed (arming comes after both OFFBOARDs).
    for ap in &r.ap {
        assert!(!ap.mode().2);
        assert!(!ap
            .record()
            .events
            .iter()
            .any(|(_, e)| matches!(e, Event::Arm { arm: true, .. })));
    }
    let dir = std::env::temp_dir().join(format!("uam-bridge-denied-{}", std::process::id()));
    r.bridge.do_finish(&dir, Some(&e)).expect("finish");
    let j: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap();
    assert_eq!(j["failed"], e.as_str());
    assert_eq!(j["bringup_complete"], false);
    assert_eq!(j["follower"]["armed_at_end"], false);
    let last = j["follower"]["bringup_commands"]
        .as_array()
        .unwrap()
        .last()
        .unwrap()
        .clone();
    assert_eq!(last["command"], "MAV_CMD_DO_SET_MODE(OFFBOARD)");
    assert_eq!(last["accepted"], false);
    assert_eq!(last["attempts"].as_array().unwrap().len(), 1);
    assert_eq!(last["attempts"][0]["answer"], "MAV_RESULT_DENIED");
    let _ = std::fs::remove_dir_all(&dir);
}
