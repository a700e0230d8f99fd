//! How the fake autopilot answers what it receives: heartbeats and setpoints recorded,
//! commands acted on and acknowledged as PX4 would (message intervals, modes under PX4's
//! offboard rule, arming, landing).

use mavlink::dialects::common::{
    MavCmd, MavMessage, MavResult, COMMAND_ACK_DATA, COMMAND_LONG_DATA,
};
use uam_rt::now_ns;

use super::{lock, Event, FakeConfig, FakeShared, SetpointRx};
use crate::link::Link;

fn ack(link: &Link, command: MavCmd, result: MavResult) {
    let _ = link.send(&MavMessage::COMMAND_ACK(COMMAND_ACK_DATA {
        command,
        result,
    }));
}

pub(super) fn handle(
    link: &Link,
    cfg: &FakeConfig,
    sh: &FakeShared,
    h: mavlink::MavHeader,
    m: &MavMessage,
) {
    let now = now_ns();
    let silent = sh.quiet(now);
    match m {
        MavMessage::HEARTBEAT(d) => lock(&sh.record).events.push((
            now,
            Event::HeartbeatRx {
                mavtype: d.mavtype as u8,
                system: h.system_id,
                component: h.component_id,
            },
        )),
        MavMessage::SET_ACTUATOR_CONTROL_TARGET(d) => {
            lock(&sh.record).setpoints.push(SetpointRx {
                recv_ns: now,
                controls: d.controls,
                group: d.group_mlx,
                target_system: d.target_system,
                target_component: d.target_component,
            });
        }
        MavMessage::COMMAND_LONG(d) if d.target_system == cfg.system_id => {
            handle_command(link, cfg, sh, d, now, silent)
        }
        _ => {}
    }
}

/// A COMMAND_LONG addressed to this autopilot: recorded, acted on, answered (unless quiet).
fn handle_command(
    link: &Link,
    cfg: &FakeConfig,
    sh: &FakeShared,
    d: &COMMAND_LONG_DATA,
    now: u64,
    silent: bool,
) {
    let ev;
    let ok;
    // Some(None): leave it unanswered.
    let mut result: Option<Option<MavResult>> = None;
    match d.command {
        MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL => {
            ok = set_interval(sh, d.param1 as u32, d.param2);
            ev = Event::Interval {
                message_id: d.param1 as u32,
                interval_us: d.param2,
            };
        }
        MavCmd::MAV_CMD_DO_SET_MODE => {
            let (main, sub) = (d.param2 as u8, d.param3 as u8);
            let r = set_mode_result(cfg, sh, main, now);
            ok = r == Some(MavResult::MAV_RESULT_ACCEPTED);
            if ok {
                let mut s = lock(&sh.state);
                s.main = main;
                s.sub = sub;
            }
            ev = Event::SetMode {
                main,
                sub,
                accepted: ok,
                result: r.map_or(u8::MAX, |r| r as u8),
            };
            result = Some(r);
        }
        MavCmd::MAV_CMD_COMPONENT_ARM_DISARM => {
            let arm = d.param1 > 0.5;
            let mut s = lock(&sh.state);
            ok = !arm || s.main == 6;
            if ok && !cfg.ack_arm_only {
                s.armed = arm;
            }
            ev = Event::Arm { arm, accepted: ok };
        }
        MavCmd::MAV_CMD_NAV_LAND => {
            let mut s = lock(&sh.state);
            s.main = 4;
            s.sub = 6;
            ok = true;
            ev = Event::Land;
        }
        _ => return,
    }
    lock(&sh.record).events.push((now, ev));
    let answer = result.unwrap_or(Some(if ok {
        MavResult::MAV_RESULT_ACCEPTED
    } else {
        MavResult::MAV_RESULT_DENIED
    }));
    if let (false, Some(r)) = (silent, answer) {
        ack(link, d.command, r);
    }
}

/// MAV_CMD_SET_MESSAGE_INTERVAL of message `id` to `interval_us` (<= 0: off); false for a
/// message the fake does not stream.
fn set_interval(sh: &FakeShared, id: u32, interval_us: f32) -> bool {
    let iv = if interval_us > 0.0 {
        (interval_us as f64 * 1e3) as u64
    } else {
        u64::MAX / 4
    };
    let mut s = lock(&sh.state);
    match id {
        31 => s.att_interval_ns = iv,
        32 => s.pos_interval_ns = iv,
        _ => return false,
    }
    true
}

/// The answer to MAV_CMD_DO_SET_MODE to PX4 main mode `main` (none: leave it unanswered):
/// OFFBOARD (6) as PX4's commander gives it (TEMPORARILY_REJECTED unless the offboard signal is
/// fresh), any other mode accepted.
fn set_mode_result(cfg: &FakeConfig, sh: &FakeShared, main: u8, now: u64) -> Option<MavResult> {
    if main != 6 {
        return Some(MavResult::MAV_RESULT_ACCEPTED);
    }
    let asked = {
        let mut s = lock(&sh.state);
        s.offboard_asked += 1;
        s.offboard_asked
    };
    if asked <= cfg.unanswered_offboard {
        return None;
    }
    if cfg.deny_offboard {
        return Some(MavResult::MAV_RESULT_DENIED);
    }
    let window = cfg.offboard_window_ms * 1_000_000;
    let fresh = lock(&sh.record)
        .setpoints
        .iter()
        .rev()
        .take_while(|s| now.saturating_sub(s.recv_ns) < window)
        .count()
        >= cfg.min_setpoints;
    Some(
        if asked <= cfg.unanswered_offboard + cfg.reject_offboard || !fresh {
            MavResult::MAV_RESULT_TEMPORARILY_REJECTED
        } else {
            MavResult::MAV_RESULT_ACCEPTED
        },
    )
}
