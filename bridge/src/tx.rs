//! What the bridge sends for one UAM: the group-0 actuator controls a command normalises to,
//! and the sender thread (our HEARTBEAT, the SET_ACTUATOR_CONTROL_TARGET stream and joint
//! torque frames at `setpoint_hz`, the loop watchdog, and the failsafe action once latched).

use std::net::{SocketAddr, UdpSocket};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::Arc;
use std::time::Duration;

use mavlink::dialects::common::{
    MavAutopilot, MavCmd, MavMessage, MavModeFlag, MavResult, MavState, MavType, HEARTBEAT_DATA,
    SET_ACTUATOR_CONTROL_TARGET_DATA,
};
use uam_msg::MAX_JOINTS;
use uam_rt::now_ns;

use crate::config::{Autopilot, Failsafe, FailsafeAction, UamConfig};
use crate::frames;
use crate::link::Link;
use crate::modes::{command_long, hold_mode, set_mode_msg};
use crate::slots::{inc, Reason, Shared};
use crate::wire::{self, Header, TorqueFrame};

/// Group-0 actuator controls from a command: roll = l_a U2 / max_roll, pitch =
/// -l_a U3 / max_pitch, yaw = -U4 / max_yaw (FLU torques to FRD), throttle = U1 / max_thrust;
/// clipped to -1..1 (throttle 0..1). Returns the controls and whether anything was clipped.
pub fn normalise(u: &[f64; 4], arm_length: f64, c: &UamConfig) -> ([f32; 8], bool) {
    let torque_flu = [arm_length * u[1], arm_length * u[2], u[3]];
    let t = frames::flu_to_frd(torque_flu);
    let raw = [
        t[0] / c.max_roll_torque_nm,
        t[1] / c.max_pitch_torque_nm,
        t[2] / c.max_yaw_torque_nm,
        u[0] / c.max_thrust_n,
    ];
    let mut out = [0.0f32; 8];
    let mut clipped = false;
    for k in 0..4 {
        let (lo, hi) = if k == 3 { (0.0, 1.0) } else { (-1.0, 1.0) };
        let v = raw[k].clamp(lo, hi);
        clipped |= v != raw[k];
        out[k] = v as f32;
    }
    (out, clipped)
}

/// The sender thread of one UAM.
pub(crate) struct Sender {
    pub(crate) link: Arc<Link>,
    pub(crate) arm: Arc<UdpSocket>,
    pub(crate) arm_dest: SocketAddr,
    pub(crate) sh: Arc<Shared>,
    pub(crate) stop: Arc<AtomicBool>,
    pub(crate) target: (u8, u8),
    pub(crate) n_joints: u16,
    pub(crate) setpoint_ns: u64,
    pub(crate) heartbeat_ns: u64,
    pub(crate) watchdog_ns: u64,
    pub(crate) retry_ns: u64,
    pub(crate) failsafe: Failsafe,
    pub(crate) autopilot: Autopilot,
}

impl Sender {
    /// Sends `m`; true if it went out (a `udpin` link without a peer yet sends nothing).
    fn send(&self, m: &MavMessage, counter: &AtomicU64) -> bool {
        match self.link.send(m) {
            Ok(true) => {
                inc(counter);
                true
            }
            Ok(false) => false,
            Err(_) => {
                inc(&self.sh.counters.send_errors);
                false
            }
        }
    }

    fn actuator(&self, controls: [f32; 8]) -> MavMessage {
        MavMessage::SET_ACTUATOR_CONTROL_TARGET(SET_ACTUATOR_CONTROL_TARGET_DATA {
            time_usec: now_ns() / 1000,
            controls,
            group_mlx: 0,
            target_system: self.target.0,
            target_component: self.target.1,
        })
    }

    fn torque(&self, seq: &mut u32, tau: [f64; MAX_JOINTS], hold: bool) {
        let f = TorqueFrame {
            header: Header {
                n_joints: self.n_joints,
                seq: *seq,
                flags: if hold { wire::TORQUE_FLAG_HOLD } else { 0 },
                stamp_ns: now_ns(),
            },
            tau: if hold { [0.0; MAX_JOINTS] } else { tau },
        };
        *seq = seq.wrapping_add(1);
        let mut b = [0u8; wire::TORQUE_LEN];
        f.encode(&mut b);
        match self.arm.send_to(&b, self.arm_dest) {
            Ok(_) => inc(&self.sh.counters.torque_tx),
            Err(_) => inc(&self.sh.counters.send_errors),
        }
    }

    pub(crate) fn run(self) {
        let hb = MavMessage::HEARTBEAT(HEARTBEAT_DATA {
            custom_mode: 0,
            mavtype: MavType::MAV_TYPE_ONBOARD_CONTROLLER,
            autopilot: MavAutopilot::MAV_AUTOPILOT_INVALID,
            base_mode: MavModeFlag::empty(),
            system_status: MavState::MAV_STATE_ACTIVE,
            mavlink_version: 3,
        });
        let c = &self.sh.counters;
        let mut next = now_ns();
        let mut next_hb = next;
        let mut torque_seq = 0u32;
        // Failsafe action progress: when the action command was last sent, how often.
        let mut action_sent: Option<u64> = None;
        let mut action_tries = 0u32;
        while !self.stop.load(Ordering::Relaxed) {
            let now = now_ns();
            if now >= next_hb {
                self.send(&hb, &c.heartbeats_tx);
                next_hb = (next_hb + self.heartbeat_ns).max(now);
            }
            let sp = self.sh.setpoint();
            if sp.write_ns != 0 && now.saturating_sub(sp.write_ns) > self.watchdog_ns {
                self.sh.trigger(Reason::LoopStalled);
            }
            if self.sh.failsafe.load(Ordering::Acquire) == 0 {
                if self.send(&self.actuator(sp.controls), &c.setpoints_tx) {
                    // The stream reaches the vehicle from now on (only the first store wins).
                    let _ = self.sh.first_setpoint_ns.compare_exchange(
                        0,
                        now,
                        Ordering::AcqRel,
                        Ordering::Acquire,
                    );
                }
                self.torque(&mut torque_seq, sp.tau, false);
            } else {
                self.torque(&mut torque_seq, sp.tau, true);
                self.failsafe_step(now, &mut action_sent, &mut action_tries);
            }
            next += self.setpoint_ns;
            let now = now_ns();
            if next <= now {
                // Behind by a period or more: skip, do not burst; every period missed counts.
                let missed = (now - next) / self.setpoint_ns + 1;
                c.tx_skipped.fetch_add(missed, Ordering::Relaxed);
                next = now + self.setpoint_ns;
            }
            std::thread::sleep(Duration::from_nanos(next - now));
        }
    }

    fn failsafe_step(&self, now: u64, sent: &mut Option<u64>, tries: &mut u32) {
        let c = &self.sh.counters;
        let f = &self.failsafe;
        let since = now.saturating_sub(self.sh.failsafe_ns.load(Ordering::Acquire));
        let done = self.sh.action_done.load(Ordering::Acquire);
        let (cmd, msg) = match f.action {
            FailsafeAction::HoldMode => (
                MavCmd::MAV_CMD_DO_SET_MODE,
                set_mode_msg(self.target, hold_mode(self.autopilot)),
            ),
            _ => (
                MavCmd::MAV_CMD_NAV_LAND,
                // Land here: NaN latitude/longitude/altitude and yaw = the current ones.
                command_long(
                    self.target,
                    MavCmd::MAV_CMD_NAV_LAND,
                    [0.0, 0.0, 0.0, f32::NAN, f32::NAN, f32::NAN, f32::NAN],
                ),
            ),
        };
        let hold_ns = match f.action {
            FailsafeAction::HoverThenLand => (f.hover_hold_s * 1e9) as u64,
            _ => 0,
        };
        if !done && f.action == FailsafeAction::HoverThenLand {
            // Level, zero body torque, hover throttle: what keeps a quadrotor up while the
            // autopilot is still in OFFBOARD.
            let mut controls = [0.0f32; 8];
            controls[3] = f.hover_thrust as f32;
            self.send(&self.actuator(controls), &c.hold_setpoints_tx);
        }
        if done || since < hold_ns {
            return;
        }
        if let Some(a) = sent.and_then(|t| self.sh.ack_since(cmd, t)) {
            if a.result == MavResult::MAV_RESULT_ACCEPTED as u8 {
                self.sh.action_ack_ns.store(a.recv_ns, Ordering::Release);
                self.sh.action_done.store(true, Ordering::Release);
                return;
            }
        }
        // Retry every ack timeout at first, then once a second: never give up.
        let gap = if *tries < 3 {
            self.retry_ns
        } else {
            1_000_000_000
        };
        if sent.is_none_or(|t| now.saturating_sub(t) >= gap) {
            self.send(&msg, &c.commands_tx);
            *sent = Some(now);
            *tries += 1;
        }
    }
}
