//! The bring-up against the fake autopilot over loopback: heartbeats, OFFBOARD, arming in
//! order; an OFFBOARD never fresh enough and a missing autopilot end in bounded one-line errors.

use std::time::{Duration, Instant};

use uam_bridge_mavlink::fake::Event;
use uam_msg::Role;

use crate::support;
use support::*;

#[test]
fn heartbeats_both_ways_then_offboard_then_arm_in_order() {
    let mut r = rig(Opts::default());
    r.bridge.bring_up(10_000_000_000).expect("bring-up");
    // OFFBOARD and arming go on their COMMAND_ACK; the HEARTBEAT (5 Hz here) shows them a
    // little later.
    for role in Role::ALL {
        assert!(wait_armed_offboard(&r, role, Duration::from_secs(1)));
    }
    for (i, ap) in r.ap.iter().enumerate() {
        let rec = ap.record();
        // Our HEARTBEAT: onboard controller (18), the vehicle's system id, component 191.
        let hb: Vec<_> = rec
            .events
            .iter()
            .filter_map(|(t, e)| match e {
                Event::HeartbeatRx {
                    mavtype,
                    system,
                    component,
                } => Some((*t, *mavtype, *system, *component)),
                _ => None,
            })
            .collect();
        assert!(!hb.is_empty());
        assert!(
            hb.iter()
                .all(|h| h.1 == 18 && h.2 == i as u32 + 1 && h.3 == 191),
            "{hb:?}"
        );
        // The autopilot's heartbeats reached the bridge.
        let t = r.bridge.shared(Role::ALL[i]).telem();
        assert!(t.hb_ns != 0 && t.armed());
        assert_eq!(t.custom_mode, 6 << 16, "PX4 OFFBOARD in the heartbeat");
        // Order: intervals, then OFFBOARD (after >= 10 setpoints and the 300 ms stream), then arm.
        let when =
            |f: &dyn Fn(&Event) -> bool| rec.events.iter().find(|(_, e)| f(e)).map(|(t, _)| *t);
        let t_att = when(&|e| matches!(e, Event::Interval { message_id: 31, interval_us } if (*interval_us - 10_000.0).abs() < 1.0)).expect("interval 31");
        let t_pos =
            when(&|e| matches!(e, Event::Interval { message_id: 32, .. })).expect("interval 32");
        let t_mode = when(&|e| {
            matches!(
                e,
                Event::SetMode {
                    main: 6,
                    sub: 0,
                    accepted: true,
                    ..
                }
            )
        })
        .expect("offboard");
        let t_arm = when(&|e| {
            matches!(
                e,
                Event::Arm {
                    arm: true,
                    accepted: true
                }
            )
        })
        .expect("arm");
        assert!(t_att < t_mode && t_pos < t_mode && t_mode < t_arm);
        let before: Vec<_> = rec
            .setpoints
            .iter()
            .filter(|s| s.recv_ns < t_mode)
            .collect();
        assert!(
            before.len() >= 10,
            "{} setpoints before OFFBOARD",
            before.len()
        );
        assert!(
            t_mode - before[0].recv_ns >= 250_000_000,
            "streamed before OFFBOARD"
        );
        // Before the loop: zero torque, zero throttle, group 0, addressed to the autopilot.
        assert!(before.iter().all(|s| s.controls == [0.0; 8]
            && s.group == 0
            && s.target_system == i as u8 + 1
            && s.target_component == 1));
        assert!(!rec.events.iter().any(|(_, e)| matches!(
            e,
            Event::SetMode {
                accepted: false,
                ..
            }
        )));
        assert_eq!(ap.mode(), (6, 0, true));
    }
    assert!(r
        .bridge
        .log()
        .iter()
        .any(|l| l.contains("bring-up complete")));
}

#[test]
fn offboard_never_fresh_enough_is_retried_then_a_bounded_one_line_error() {
    // An autopilot that never finds the stream fresh answers TEMPORARILY_REJECTED each time:
    // the bring-up tries `retries` times, pausing 100 then 200 ms, and gives up.
    let mut r = rig(Opts {
        min_setpoints: 1_000_000,
        ..Opts::default()
    });
    let t0 = Instant::now();
    let e = r.bridge.bring_up(10_000_000_000).unwrap_err().to_string();
    let dt = t0.elapsed();
    assert!(
        e.starts_with("leader: MAV_CMD_DO_SET_MODE(OFFBOARD): not accepted in 3 attempts over "),
        "{e}"
    );
    assert!(
        e.ends_with("(last: MAV_RESULT_TEMPORARILY_REJECTED)"),
        "{e}"
    );
    assert!(!e.contains('\n'), "{e}");
    assert!(dt < Duration::from_secs(5), "{dt:?}");
    let rec = r.ap[0].record();
    let asked: Vec<u64> = rec
        .events
        .iter()
        .filter_map(|(t, e)| match e {
            Event::SetMode {
                main: 6, result: 1, ..
            } => Some(*t),
            _ => None,
        })
        .collect();
    assert_eq!(asked.len(), 3, "{:?}", rec.events);
    // The pauses between the attempts: 100, then 200 ms (at least; the answer came first).
    assert!(asked[1] - asked[0] >= 100_000_000 && asked[2] - asked[1] >= 200_000_000);
    drop(rec);
    assert_eq!(r.ap[0].mode(), (0, 0, false));
    for n in 1..=3 {
        let line = format!(
            "leader: MAV_CMD_DO_SET_MODE(OFFBOARD): attempt {n}: MAV_RESULT_TEMPORARILY_REJECTED"
        );
        assert!(
            r.bridge.log().iter().any(|l| l.starts_with(&line)),
            "{line}"
        );
    }
}

#[test]
fn no_autopilot_is_a_bounded_one_line_error() {
    let mut r = rig(Opts {
        leader_silent: true,
        ..Opts::default()
    });
    let t0 = Instant::now();
    let e = r.bridge.bring_up(10_000_000_000).unwrap_err().to_string();
    let dt = t0.elapsed();
    assert!(
        e.starts_with("leader: no HEARTBEAT from system 1 component 1 via udpout:127.0.0.1:"),
        "{e}"
    );
    assert!(e.ends_with("within 2.0 s"), "{e}");
    assert!(dt < Duration::from_millis(2600), "{dt:?}");
}
