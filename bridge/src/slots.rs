//! The latest-value slots one UAM's I/O threads and the plant loop share (`Shared`): the
//! autopilot telemetry, the setpoint, joint and wrench frames, the COMMAND_ACK log, the link
//! counters, and the latched failsafe `Reason`. Every slot holds a small `Copy` struct; the
//! loop's side only ever `try_lock`s.

use std::sync::atomic::{AtomicBool, AtomicU32, AtomicU64, Ordering};
use std::sync::{Mutex, MutexGuard};

use mavlink::dialects::common::{MavCmd, MavModeFlag};
use serde::Serialize;
use uam_msg::MAX_JOINTS;
use uam_rt::now_ns;

/// Why a UAM is in failsafe (`Shared::failsafe`, 0 = not).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
#[repr(u32)]
pub enum Reason {
    HeartbeatLost = 1,
    TelemetryLost = 2,
    JointsLost = 3,
    WrenchLost = 4,
    WrenchFault = 5,
    StaleCommand = 6,
    LoopStalled = 7,
    Finish = 8,
    NotConfirmed = 9,
}

impl Reason {
    fn from_u32(v: u32) -> Option<Reason> {
        use Reason::*;
        Some(match v {
            1 => HeartbeatLost,
            2 => TelemetryLost,
            3 => JointsLost,
            4 => WrenchLost,
            5 => WrenchFault,
            6 => StaleCommand,
            7 => LoopStalled,
            8 => Finish,
            9 => NotConfirmed,
            _ => return None,
        })
    }
    pub fn text(self) -> &'static str {
        match self {
            Reason::HeartbeatLost => "no autopilot HEARTBEAT",
            Reason::TelemetryLost => "no ATTITUDE_QUATERNION / LOCAL_POSITION_NED",
            Reason::JointsLost => "no joint state frame",
            Reason::WrenchLost => "no wrench frame",
            Reason::WrenchFault => "wrench sensor fault flag",
            Reason::StaleCommand => "no valid command for stale_periods",
            Reason::LoopStalled => "the loop stopped updating setpoints (watchdog)",
            Reason::Finish => "end of run",
            Reason::NotConfirmed => {
                "the HEARTBEAT did not confirm the acknowledged OFFBOARD / arming within confirm_ms"
            }
        }
    }
}

/// Latest autopilot telemetry (rx thread writes, loop copies).
#[derive(Debug, Clone, Copy, Default)]
pub struct Telem {
    /// CLOCK_MONOTONIC of the last HEARTBEAT / ATTITUDE_QUATERNION / LOCAL_POSITION_NED; 0 never.
    pub hb_ns: u64,
    pub att_ns: u64,
    pub pos_ns: u64,
    pub custom_mode: u32,
    pub base_mode: u8,
    pub autopilot: u8,
    /// FRD body to NED, (w, x, y, z).
    pub q_ned_frd: [f64; 4],
    /// Body rates FRD, rad/s.
    pub rates_frd: [f64; 3],
    pub pos_ned: [f64; 3],
    pub vel_ned: [f64; 3],
}

impl Telem {
    pub fn armed(&self) -> bool {
        self.base_mode & MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED.bits() != 0
    }
}

/// What the HEARTBEAT must still confirm after the bring-up's acknowledged commands (the
/// loop's copy; `until_ns` 0: nothing pending).
#[derive(Debug, Clone, Copy, Default)]
pub struct Confirm {
    /// The custom mode the HEARTBEAT must show (OFFBOARD / GUIDED), if it was set.
    pub mode: Option<u32>,
    /// Whether it must show armed.
    pub armed: bool,
    /// The last acknowledgement: only a HEARTBEAT received after it confirms.
    pub since_ns: u64,
    pub until_ns: u64,
    /// Receive time of the confirming HEARTBEAT.
    pub confirmed_ns: Option<u64>,
}

/// What the loop last asked for (loop writes, tx thread copies).
#[derive(Debug, Clone, Copy, Default)]
pub struct Setpoint {
    /// SET_ACTUATOR_CONTROL_TARGET group 0: roll, pitch, yaw (-1..1), throttle (0..1).
    pub controls: [f32; 8],
    pub tau: [f64; MAX_JOINTS],
    /// CLOCK_MONOTONIC of the write; 0 before the loop's first command.
    pub write_ns: u64,
}

#[derive(Debug, Clone, Copy, Default)]
pub struct Joints {
    pub recv_ns: u64,
    pub q: [f64; MAX_JOINTS],
    pub qd: [f64; MAX_JOINTS],
}

#[derive(Debug, Clone, Copy, Default)]
pub struct Wrench {
    pub recv_ns: u64,
    /// Sensor frame, as received.
    pub wrench: [f64; 6],
    pub fault: bool,
}

#[derive(Debug, Clone, Copy, Default)]
pub(crate) struct Ack {
    pub(crate) command: u32,
    pub(crate) result: u8,
    pub(crate) recv_ns: u64,
}

#[derive(Debug, Default)]
pub(crate) struct AckLog {
    entries: [Ack; 16],
    next: usize,
}

impl AckLog {
    pub(crate) fn push(&mut self, a: Ack) {
        self.entries[self.next % 16] = a;
        self.next += 1;
    }
    /// The newest ack of `command` received after `since`.
    fn find(&self, command: u32, since: u64) -> Option<Ack> {
        self.entries
            .iter()
            .filter(|a| a.command == command && a.recv_ns > since)
            .max_by_key(|a| a.recv_ns)
            .copied()
    }
}

/// LinkCounters of one UAM's I/O (atomics, written by the threads).
#[derive(Debug, Default)]
pub struct LinkCounters {
    pub mavlink_rx: AtomicU64,
    /// Frames cut short, with unknown flags or message id, or an unparsable payload.
    pub mavlink_malformed: AtomicU64,
    /// Frames whose CRC did not match.
    pub mavlink_bad_crc: AtomicU64,
    /// Signing on: frames without a signature (or MAVLink 1), dropped.
    pub mavlink_unsigned: AtomicU64,
    /// Signing on: frames with a wrong signature (another key) or a replayed timestamp.
    pub mavlink_bad_signature: AtomicU64,
    pub mavlink_foreign: AtomicU64,
    pub heartbeats_rx: AtomicU64,
    pub attitude_rx: AtomicU64,
    pub position_rx: AtomicU64,
    pub telemetry_rejected: AtomicU64,
    pub acks_rx: AtomicU64,
    pub heartbeats_tx: AtomicU64,
    pub setpoints_tx: AtomicU64,
    pub hold_setpoints_tx: AtomicU64,
    pub commands_tx: AtomicU64,
    pub torque_tx: AtomicU64,
    pub send_errors: AtomicU64,
    pub joints_rx: AtomicU64,
    pub joints_rejected: AtomicU64,
    pub wrench_rx: AtomicU64,
    pub wrench_rejected: AtomicU64,
    pub slot_busy: AtomicU64,
    /// Sender periods skipped because the thread woke a whole period late (no bursts).
    pub tx_skipped: AtomicU64,
}

pub(crate) fn inc(c: &AtomicU64) {
    c.fetch_add(1, Ordering::Relaxed);
}

/// Everything one UAM's threads and the loop share.
#[derive(Default)]
pub struct Shared {
    pub(crate) telem: Mutex<Telem>,
    pub(crate) setpoint: Mutex<Setpoint>,
    pub(crate) joints: Mutex<Joints>,
    pub(crate) wrench: Mutex<Wrench>,
    pub(crate) acks: Mutex<AckLog>,
    /// `Reason as u32`, 0: not in failsafe. Latched: only a restart clears it.
    pub(crate) failsafe: AtomicU32,
    pub(crate) failsafe_ns: AtomicU64,
    /// The failsafe action's command was acknowledged (ACCEPTED), and when (CLOCK_MONOTONIC).
    pub(crate) action_done: AtomicBool,
    pub(crate) action_ack_ns: AtomicU64,
    /// The bring-up asked for OFFBOARD or arming: the action at finish matters.
    pub(crate) engaged: AtomicBool,
    /// When the first setpoint went out to the autopilot (0: none yet; a `udpin` link sends
    /// nothing before it has learnt the autopilot's address): the freshness window's start.
    pub(crate) first_setpoint_ns: AtomicU64,
    pub counters: LinkCounters,
}

pub(crate) fn lock<T>(m: &Mutex<T>) -> MutexGuard<'_, T> {
    m.lock().unwrap_or_else(|p| p.into_inner())
}

impl Shared {
    /// Enters failsafe for `reason` unless already in it; true if this call entered it.
    pub(crate) fn trigger(&self, reason: Reason) -> bool {
        let entered = self
            .failsafe
            .compare_exchange(0, reason as u32, Ordering::AcqRel, Ordering::Acquire)
            .is_ok();
        if entered {
            self.failsafe_ns.store(now_ns(), Ordering::Release);
        }
        entered
    }
    pub fn failsafe(&self) -> Option<Reason> {
        Reason::from_u32(self.failsafe.load(Ordering::Acquire))
    }
    pub fn telem(&self) -> Telem {
        *lock(&self.telem)
    }
    pub fn setpoint(&self) -> Setpoint {
        *lock(&self.setpoint)
    }
    /// A HEARTBEAT arrived after the failsafe action was acknowledged (so the mode it shows is
    /// the one after it); true as well if no action was acknowledged (nothing to wait for).
    pub fn heartbeat_after_action(&self) -> bool {
        !self.action_done.load(Ordering::Acquire)
            || self.telem().hb_ns > self.action_ack_ns.load(Ordering::Acquire)
    }
    pub(crate) fn ack_since(&self, command: MavCmd, since: u64) -> Option<Ack> {
        lock(&self.acks).find(command as u32, since)
    }
}
