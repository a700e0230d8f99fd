//! The MAVLink bridge as a plant backend: per UAM one autopilot link, one arm adapter socket
//! and one wrist sensor socket, each served by its own thread; the plant loop's thread only
//! copies small `Copy` structs in and out of latest-value slots (`Mutex::try_lock`, never a
//! blocking lock, never an allocation) in `begin_tick` / `end_tick`.
//!
//! Threads per UAM: `mavlink-rx` (HEARTBEAT, ATTITUDE_QUATERNION, LOCAL_POSITION_NED,
//! COMMAND_ACK into slots), `tx` (our HEARTBEAT, the SET_ACTUATOR_CONTROL_TARGET stream and the
//! joint torque frames at `setpoint_hz`, the failsafe action, the loop watchdog), `arm-rx`
//! (joint state frames), `wrench-rx` (wrench frames).

use std::net::{SocketAddr, UdpSocket};
use std::path::Path;
use std::sync::atomic::{AtomicBool, AtomicU32, AtomicU64, Ordering};
use std::sync::{Arc, Mutex, MutexGuard};
use std::thread::JoinHandle;
use std::time::Duration;

use mavlink::dialects::common::{
    MavAutopilot, MavCmd, MavMessage, MavModeFlag, MavResult, MavState, MavType, COMMAND_LONG_DATA,
    HEARTBEAT_DATA, SET_ACTUATOR_CONTROL_TARGET_DATA,
};
use nalgebra::{Matrix3, UnitQuaternion, Vector3};
use serde::Serialize;

use uam_model::params::Params;
use uam_model::{kinematics, UamData, UamModel};
use uam_msg::{state_flags, CommandV1, RejectCounts, Role, StateV1, MAX_JOINTS};
use uam_node::PortStats;
use uam_rt::now_ns;

use crate::config::{Autopilot, BridgeConfig, Endpoint, FailsafeAction, UamConfig};
use crate::frames;
use crate::link::{Link, Received};
use crate::wire::{self, Header, JointFrame, TorqueFrame, WrenchFrame};

#[derive(Debug, thiserror::Error)]
pub enum BridgeError {
    #[error("{what}: {source}")]
    Io {
        what: String,
        source: std::io::Error,
    },
    #[error("{0}")]
    Config(String),
    #[error("{0}")]
    Bringup(String),
}

fn io_err(what: impl Into<String>) -> impl FnOnce(std::io::Error) -> BridgeError {
    let what = what.into();
    move |source| BridgeError::Io { what, source }
}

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
struct Ack {
    command: u32,
    result: u8,
    recv_ns: u64,
}

#[derive(Debug, Default)]
struct AckLog {
    entries: [Ack; 16],
    next: usize,
}

impl AckLog {
    fn push(&mut self, a: Ack) {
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
    pub mavlink_malformed: AtomicU64,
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

fn inc(c: &AtomicU64) {
    c.fetch_add(1, Ordering::Relaxed);
}

/// Everything one UAM's threads and the loop share.
#[derive(Default)]
pub struct Shared {
    telem: Mutex<Telem>,
    setpoint: Mutex<Setpoint>,
    joints: Mutex<Joints>,
    wrench: Mutex<Wrench>,
    acks: Mutex<AckLog>,
    /// `Reason as u32`, 0: not in failsafe. Latched: only a restart clears it.
    failsafe: AtomicU32,
    failsafe_ns: AtomicU64,
    /// The failsafe action's command was acknowledged (ACCEPTED).
    action_done: AtomicBool,
    /// The bring-up asked for OFFBOARD or arming: the action at finish matters.
    engaged: AtomicBool,
    pub counters: LinkCounters,
}

fn lock<T>(m: &Mutex<T>) -> MutexGuard<'_, T> {
    m.lock().unwrap_or_else(|p| p.into_inner())
}

impl Shared {
    /// Enters failsafe for `reason` unless already in it; true if this call entered it.
    fn trigger(&self, reason: Reason) -> bool {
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
    fn ack_since(&self, command: MavCmd, since: u64) -> Option<Ack> {
        lock(&self.acks).find(command as u32, since)
    }
}

/// PX4 custom mode: main mode in bits 16..24, sub mode in bits 24..32.
pub fn px4_custom_mode(main: u8, sub: u8) -> u32 {
    ((main as u32) << 16) | ((sub as u32) << 24)
}

/// `(param2, param3)` of MAV_CMD_DO_SET_MODE and the HEARTBEAT custom_mode that confirms it.
#[derive(Debug, Clone, Copy)]
pub struct ModeNumbers {
    pub param2: f32,
    pub param3: f32,
    pub custom_mode: u32,
}

pub fn offboard_mode(a: Autopilot) -> ModeNumbers {
    match a {
        // PX4_CUSTOM_MAIN_MODE_OFFBOARD = 6.
        Autopilot::Px4 => ModeNumbers {
            param2: 6.0,
            param3: 0.0,
            custom_mode: px4_custom_mode(6, 0),
        },
        // ArduCopter GUIDED = 4.
        Autopilot::Ardupilot => ModeNumbers {
            param2: 4.0,
            param3: 0.0,
            custom_mode: 4,
        },
    }
}

pub fn hold_mode(a: Autopilot) -> ModeNumbers {
    match a {
        // PX4 AUTO (4) . LOITER (3).
        Autopilot::Px4 => ModeNumbers {
            param2: 4.0,
            param3: 3.0,
            custom_mode: px4_custom_mode(4, 3),
        },
        // ArduCopter LOITER = 5.
        Autopilot::Ardupilot => ModeNumbers {
            param2: 5.0,
            param3: 0.0,
            custom_mode: 5,
        },
    }
}

pub fn command_long(target: (u8, u8), command: MavCmd, p: [f32; 7]) -> MavMessage {
    MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
        param1: p[0],
        param2: p[1],
        param3: p[2],
        param4: p[3],
        param5: p[4],
        param6: p[5],
        param7: p[6],
        command,
        target_system: target.0,
        target_component: target.1,
        confirmation: 0,
    })
}

pub fn set_mode_msg(target: (u8, u8), m: ModeNumbers) -> MavMessage {
    let custom = MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED.bits() as f32;
    command_long(
        target,
        MavCmd::MAV_CMD_DO_SET_MODE,
        [custom, m.param2, m.param3, 0.0, 0.0, 0.0, 0.0],
    )
}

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

/// The loop's private copy of the last values read from the slots.
#[derive(Debug, Clone, Copy, Default)]
struct Cache {
    telem: Telem,
    joints: Joints,
    wrench: Wrench,
}

struct Uam {
    cfg: UamConfig,
    endpoint: String,
    link: Arc<Link>,
    arm: Arc<UdpSocket>,
    arm_dest: SocketAddr,
    wrench: Arc<UdpSocket>,
    sh: Arc<Shared>,
    cache: Cache,
    sensor_rot: Matrix3<f64>,
    /// Ticks since the last valid command.
    stale: u64,
    failsafe_tick: Option<u64>,
    data: Box<UamData>,
}

/// Addresses the backend bound (for tests and logs).
#[derive(Debug, Clone, Copy)]
pub struct LocalAddrs {
    pub mavlink: SocketAddr,
    pub arm: SocketAddr,
    pub wrench: SocketAddr,
}

pub struct MavlinkBackend {
    cfg: BridgeConfig,
    period_ns: u64,
    n_joints: usize,
    arm_length: f64,
    stale_periods: u64,
    model: UamModel,
    uam: [Uam; 2],
    stop: Arc<AtomicBool>,
    threads: Vec<JoinHandle<()>>,
    stats: [PortStats; 2],
    tick: u64,
    t0_ns: u64,
    started: bool,
    /// CLOCK_MONOTONIC of the last end_tick.
    last_tick_ns: u64,
    log: Vec<String>,
}

const READ_TIMEOUT: Duration = Duration::from_millis(20);

impl MavlinkBackend {
    /// Binds every socket and starts the I/O threads (our HEARTBEAT and the zero setpoint
    /// stream begin at once); `start` then does the bring-up.
    pub fn new(cfg: BridgeConfig, params: &Params) -> Result<MavlinkBackend, BridgeError> {
        cfg.validate().map_err(BridgeError::Config)?;
        let n_joints = params.n_joints();
        if n_joints > MAX_JOINTS {
            return Err(BridgeError::Config(format!(
                "{n_joints} joints (at most {MAX_JOINTS})"
            )));
        }
        let model = UamModel::new(params);
        let stop = Arc::new(AtomicBool::new(false));
        let roles = cfg.by_role();
        let mut uams = Vec::with_capacity(2);
        for (i, c) in roles.iter().enumerate() {
            let r = Role::ALL[i].name();
            let ep = Endpoint::parse(&c.mavlink).map_err(BridgeError::Config)?;
            let link = Link::open(
                ep,
                c.own_system_id.unwrap_or(c.system_id),
                c.own_component_id,
            )
            .map_err(io_err(format!("{r}: {}", c.mavlink)))?;
            let bind = |a: &str| -> Result<UdpSocket, BridgeError> {
                let addr = crate::config::resolve(a).map_err(BridgeError::Config)?;
                let s = UdpSocket::bind(addr).map_err(io_err(format!("{r}: bind {a}")))?;
                s.set_read_timeout(Some(READ_TIMEOUT))
                    .map_err(io_err(format!("{r}: {a}")))?;
                Ok(s)
            };
            let arm = bind(&c.arm.listen)?;
            let wrench = bind(&c.wrench.listen)?;
            let arm_dest = crate::config::resolve(&c.arm.send_to).map_err(BridgeError::Config)?;
            let d = c.wrench.sensor_rpy_deg;
            let sensor_rot = UnitQuaternion::from_euler_angles(
                d[0].to_radians(),
                d[1].to_radians(),
                d[2].to_radians(),
            )
            .to_rotation_matrix()
            .into_inner();
            uams.push(Uam {
                cfg: (*c).clone(),
                endpoint: c.mavlink.clone(),
                link: Arc::new(link),
                arm: Arc::new(arm),
                arm_dest,
                wrench: Arc::new(wrench),
                sh: Arc::new(Shared::default()),
                cache: Cache::default(),
                sensor_rot,
                stale: 0,
                failsafe_tick: None,
                data: Box::new(UamData::new(&model)),
            });
        }
        let follower = uams.pop().expect("two");
        let leader = uams.pop().expect("two");
        let mut b = MavlinkBackend {
            period_ns: params.control_period_ns(),
            n_joints,
            arm_length: params.uav.arm_length,
            stale_periods: cfg
                .stale_periods
                .unwrap_or(params.timing.stale_periods)
                .max(1) as u64,
            model,
            uam: [leader, follower],
            stop,
            threads: Vec::new(),
            stats: [PortStats::default(); 2],
            tick: 0,
            t0_ns: now_ns(),
            started: false,
            last_tick_ns: 0,
            log: Vec::new(),
            cfg,
        };
        b.spawn()?;
        Ok(b)
    }

    pub fn local_addrs(&self, role: Role) -> LocalAddrs {
        let u = &self.uam[role.index()];
        let any: SocketAddr = "0.0.0.0:0".parse().expect("literal");
        LocalAddrs {
            mavlink: u.link.local_addr().unwrap_or(any),
            arm: u.arm.local_addr().unwrap_or(any),
            wrench: u.wrench.local_addr().unwrap_or(any),
        }
    }

    pub fn shared(&self, role: Role) -> &Shared {
        &self.uam[role.index()].sh
    }

    /// Bring-up log lines (also printed to stderr).
    pub fn log(&self) -> &[String] {
        &self.log
    }

    fn spawn(&mut self) -> Result<(), BridgeError> {
        for i in 0..2 {
            let r = Role::ALL[i].name();
            let u = &self.uam[i];
            let spawn = |name: String, f: Box<dyn FnOnce() + Send>| {
                std::thread::Builder::new()
                    .name(name.clone())
                    .spawn(f)
                    .map_err(io_err(format!("spawn {name}")))
            };
            // mavlink rx
            let mut reader = u
                .link
                .reader(READ_TIMEOUT)
                .map_err(io_err(format!("{r}: {}", u.endpoint)))?;
            let (sh, stop) = (u.sh.clone(), self.stop.clone());
            let ids = (u.cfg.system_id, u.cfg.component_id);
            self.threads.push(spawn(
                format!("{r}-mav-rx"),
                Box::new(move || {
                    while !stop.load(Ordering::Relaxed) {
                        match reader.recv() {
                            Received::Message(h, m) => handle_mavlink(&sh, ids, h, &m),
                            Received::Timeout => {}
                            Received::Malformed => inc(&sh.counters.mavlink_malformed),
                        }
                    }
                }),
            )?);
            // arm rx
            let (sock, sh, stop, n) = (
                u.arm.clone(),
                u.sh.clone(),
                self.stop.clone(),
                self.n_joints,
            );
            self.threads.push(spawn(
                format!("{r}-arm-rx"),
                Box::new(move || arm_rx(&sock, &sh, &stop, n)),
            )?);
            // wrench rx
            let (sock, sh, stop) = (u.wrench.clone(), u.sh.clone(), self.stop.clone());
            self.threads.push(spawn(
                format!("{r}-wrench-rx"),
                Box::new(move || wrench_rx(&sock, &sh, &stop)),
            )?);
            // tx
            let tx = Sender {
                link: u.link.clone(),
                arm: u.arm.clone(),
                arm_dest: u.arm_dest,
                sh: u.sh.clone(),
                stop: self.stop.clone(),
                target: (u.cfg.system_id, u.cfg.component_id),
                n_joints: self.n_joints as u16,
                setpoint_ns: (1e9 / self.cfg.setpoint_hz) as u64,
                heartbeat_ns: (1e9 / self.cfg.heartbeat_hz) as u64,
                watchdog_ns: self.cfg.timeouts.watchdog_ms * 1_000_000,
                retry_ns: self.cfg.bringup.ack_timeout_ms * 1_000_000,
                failsafe: self.cfg.failsafe.clone(),
                autopilot: self.cfg.autopilot,
            };
            self.threads
                .push(spawn(format!("{r}-tx"), Box::new(move || tx.run()))?);
        }
        Ok(())
    }

    fn note(&mut self, line: String) {
        eprintln!("uam-bridge-mavlink: {line}");
        self.log.push(line);
    }

    fn bringup_error(&self, line: String) -> BridgeError {
        BridgeError::Bringup(line)
    }

    /// Sends a COMMAND_LONG and waits for its COMMAND_ACK (bounded retries).
    fn command_acked(
        &self,
        i: usize,
        what: &str,
        msg: &MavMessage,
        command: MavCmd,
        until: u64,
    ) -> Result<u64, BridgeError> {
        let u = &self.uam[i];
        let r = Role::ALL[i].name();
        let t_start = now_ns();
        let per = self.cfg.bringup.ack_timeout_ms * 1_000_000;
        for _ in 0..self.cfg.bringup.retries {
            let sent = now_ns();
            match u.link.send(msg) {
                Ok(_) => inc(&u.sh.counters.commands_tx),
                Err(e) => {
                    return Err(self.bringup_error(format!("{r}: {what}: send: {e}")));
                }
            }
            let wait_until = (sent + per).min(until);
            while now_ns() < wait_until {
                if let Some(a) = u.sh.ack_since(command, sent) {
                    if a.result == MavResult::MAV_RESULT_ACCEPTED as u8 {
                        return Ok(now_ns() - t_start);
                    }
                    return Err(self.bringup_error(format!(
                        "{r}: {what}: refused by the autopilot ({})",
                        result_name(a.result)
                    )));
                }
                std::thread::sleep(Duration::from_millis(1));
            }
            if now_ns() >= until {
                break;
            }
        }
        Err(self.bringup_error(format!(
            "{r}: {what}: no COMMAND_ACK from system {} within {} x {} ms",
            u.cfg.system_id, self.cfg.bringup.retries, self.cfg.bringup.ack_timeout_ms
        )))
    }

    /// Waits until `ok(telem)` holds for UAM `i`, bounded.
    fn wait_telem(&self, i: usize, until: u64, ok: impl Fn(&Telem) -> bool) -> bool {
        loop {
            if ok(&self.uam[i].sh.telem()) {
                return true;
            }
            if now_ns() >= until {
                return false;
            }
            std::thread::sleep(Duration::from_millis(1));
        }
    }

    /// The bring-up: autopilot heartbeats, message intervals, first telemetry and arm/sensor
    /// frames, setpoint streaming, OFFBOARD, arming; every step bounded, errors one line.
    pub fn bring_up(&mut self, timeout_ns: u64) -> Result<(), BridgeError> {
        let t_begin = now_ns();
        let overall = t_begin.saturating_add(timeout_ns);
        let b = self.cfg.bringup.clone();
        let ms = 1_000_000u64;
        // 1. Heartbeats of both autopilots.
        let until = (t_begin + b.heartbeat_wait_ms * ms).min(overall);
        for i in 0..2 {
            if !self.wait_telem(i, until, |t| t.hb_ns != 0) {
                let u = &self.uam[i];
                return Err(self.bringup_error(format!(
                    "{}: no HEARTBEAT from system {} component {} via {} within {:.1} s",
                    Role::ALL[i].name(),
                    u.cfg.system_id,
                    u.cfg.component_id,
                    u.endpoint,
                    (until - t_begin) as f64 * 1e-9
                )));
            }
            let t = self.uam[i].sh.telem();
            self.note(format!(
                "{}: HEARTBEAT from system {} (autopilot {}, custom mode 0x{:x}, {}) after {} ms",
                Role::ALL[i].name(),
                self.uam[i].cfg.system_id,
                t.autopilot,
                t.custom_mode,
                if t.armed() { "armed" } else { "disarmed" },
                (now_ns() - t_begin) / ms
            ));
        }
        // 2. Telemetry rates.
        let interval_us = 1e6 / self.cfg.telemetry_hz;
        for i in 0..2 {
            let target = (self.uam[i].cfg.system_id, self.uam[i].cfg.component_id);
            for (id, name) in [(31u32, "ATTITUDE_QUATERNION"), (32, "LOCAL_POSITION_NED")] {
                let msg = command_long(
                    target,
                    MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL,
                    [id as f32, interval_us as f32, 0.0, 0.0, 0.0, 0.0, 0.0],
                );
                let what = format!("MAV_CMD_SET_MESSAGE_INTERVAL({name}, {interval_us:.0} us)");
                let dt = self.command_acked(
                    i,
                    &what,
                    &msg,
                    MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL,
                    overall,
                )?;
                self.note(format!(
                    "{}: {what} accepted ({} ms)",
                    Role::ALL[i].name(),
                    dt / ms
                ));
            }
        }
        // 3. First telemetry, joint states and wrench.
        let t3 = now_ns();
        let until = (t3 + b.telemetry_wait_ms * ms).min(overall);
        for i in 0..2 {
            loop {
                let u = &self.uam[i];
                let t = u.sh.telem();
                let j = *lock(&u.sh.joints);
                let w = *lock(&u.sh.wrench);
                let mut missing = Vec::new();
                if t.att_ns == 0 {
                    missing.push("ATTITUDE_QUATERNION".to_string());
                }
                if t.pos_ns == 0 {
                    missing.push("LOCAL_POSITION_NED".to_string());
                }
                if j.recv_ns == 0 {
                    missing.push(format!("joint state frame (UAMJ on {})", u.cfg.arm.listen));
                }
                if w.recv_ns == 0 {
                    missing.push(format!("wrench frame (UAMW on {})", u.cfg.wrench.listen));
                }
                if missing.is_empty() {
                    break;
                }
                if now_ns() >= until {
                    return Err(self.bringup_error(format!(
                        "{}: no {} within {:.1} s",
                        Role::ALL[i].name(),
                        missing.join(", "),
                        (until - t3) as f64 * 1e-9
                    )));
                }
                std::thread::sleep(Duration::from_millis(1));
            }
        }
        self.note(format!(
            "telemetry, joint states and wrench of both UAMs after {} ms",
            (now_ns() - t_begin) / ms
        ));
        // 4. Setpoints have streamed since `new` (zero torque, zero throttle); make sure for
        //    long enough.
        let streamed_since = self.t0_ns;
        let need = streamed_since + b.stream_before_offboard_ms * ms;
        while now_ns() < need.min(overall) {
            std::thread::sleep(Duration::from_millis(1));
        }
        for i in 0..2 {
            let n = self.uam[i].sh.counters.setpoints_tx.load(Ordering::Relaxed);
            if n == 0 {
                return Err(self.bringup_error(format!(
                    "{}: no setpoint could be sent to {} before OFFBOARD",
                    Role::ALL[i].name(),
                    self.uam[i].endpoint
                )));
            }
        }
        // 5. OFFBOARD, 6. arm.
        let ap = self.cfg.autopilot;
        let mode_name = match ap {
            Autopilot::Px4 => "OFFBOARD",
            Autopilot::Ardupilot => "GUIDED",
        };
        for i in 0..2 {
            let r = Role::ALL[i].name();
            let target = (self.uam[i].cfg.system_id, self.uam[i].cfg.component_id);
            let confirm_until = |s: &Self| {
                (now_ns() + s.cfg.bringup.ack_timeout_ms * ms * s.cfg.bringup.retries as u64)
                    .min(overall)
            };
            if b.set_offboard {
                self.uam[i].sh.engaged.store(true, Ordering::Release);
                let m = offboard_mode(ap);
                let what = format!("MAV_CMD_DO_SET_MODE({mode_name})");
                let dt = self.command_acked(
                    i,
                    &what,
                    &set_mode_msg(target, m),
                    MavCmd::MAV_CMD_DO_SET_MODE,
                    overall,
                )?;
                let until = confirm_until(self);
                if !self.wait_telem(i, until, |t| t.custom_mode == m.custom_mode) {
                    let t = self.uam[i].sh.telem();
                    return Err(self.bringup_error(format!(
                        "{r}: {mode_name} accepted but the HEARTBEAT shows custom mode 0x{:x}, not 0x{:x}",
                        t.custom_mode, m.custom_mode
                    )));
                }
                self.note(format!("{r}: {mode_name} ({} ms)", dt / ms));
            }
            if b.arm {
                self.uam[i].sh.engaged.store(true, Ordering::Release);
                let msg = command_long(
                    target,
                    MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
                    [1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
                );
                let dt = self.command_acked(
                    i,
                    "MAV_CMD_COMPONENT_ARM_DISARM(arm)",
                    &msg,
                    MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
                    overall,
                )?;
                let until = confirm_until(self);
                if !self.wait_telem(i, until, |t| t.armed()) {
                    return Err(self.bringup_error(format!(
                        "{r}: arming accepted but the HEARTBEAT does not show armed"
                    )));
                }
                self.note(format!("{r}: armed ({} ms)", dt / ms));
            }
        }
        self.note(format!(
            "bring-up complete in {} ms",
            (now_ns() - t_begin) / ms
        ));
        self.started = true;
        self.t0_ns = now_ns();
        self.tick = 0;
        Ok(())
    }

    /// Refreshes the cache from the slots (never blocks) and checks link health.
    fn refresh(&mut self, i: usize, now: u64) {
        let to = &self.cfg.timeouts;
        let ms = 1_000_000u64;
        let u = &mut self.uam[i];
        let c = &u.sh.counters;
        match u.sh.telem.try_lock() {
            Ok(g) => u.cache.telem = *g,
            Err(_) => inc(&c.slot_busy),
        }
        match u.sh.joints.try_lock() {
            Ok(g) => u.cache.joints = *g,
            Err(_) => inc(&c.slot_busy),
        }
        match u.sh.wrench.try_lock() {
            Ok(g) => u.cache.wrench = *g,
            Err(_) => inc(&c.slot_busy),
        }
        if !self.started {
            return;
        }
        let age = |t: u64| now.saturating_sub(t);
        let k = &u.cache;
        let reason = if age(k.telem.hb_ns) > to.heartbeat_ms * ms {
            Some(Reason::HeartbeatLost)
        } else if age(k.telem.att_ns) > to.telemetry_ms * ms
            || age(k.telem.pos_ns) > to.telemetry_ms * ms
        {
            Some(Reason::TelemetryLost)
        } else if age(k.joints.recv_ns) > to.joints_ms * ms {
            Some(Reason::JointsLost)
        } else if age(k.wrench.recv_ns) > to.wrench_ms * ms {
            Some(Reason::WrenchLost)
        } else if k.wrench.fault {
            Some(Reason::WrenchFault)
        } else {
            None
        };
        if let Some(r) = reason {
            u.sh.trigger(r);
        }
    }

    /// The state of UAM `i` from the cache (world z up, FLU rates, world wrench).
    fn state(&mut self, i: usize, now: u64) -> StateV1 {
        let n = self.n_joints;
        let u = &mut self.uam[i];
        let k = u.cache;
        let mut s = StateV1 {
            seq: self.tick + 1,
            sim_time_ns: now.saturating_sub(self.t0_ns),
            role: i as u32,
            n_joints: n as u32,
            flags: state_flags::HARDWARE,
            ..StateV1::ZERO
        };
        if u.sh.failsafe.load(Ordering::Acquire) != 0 {
            s.flags |= state_flags::FAILSAFE;
        }
        let p = frames::ned_to_enu(k.telem.pos_ned);
        let o = u.cfg.origin_enu_m;
        s.position = [p[0] + o[0], p[1] + o[1], p[2] + o[2]];
        s.velocity = frames::ned_to_enu(k.telem.vel_ned);
        s.omega = frames::frd_to_flu(k.telem.rates_frd);
        s.quaternion = if k.telem.att_ns == 0 {
            [1.0, 0.0, 0.0, 0.0]
        } else {
            frames::q_ned_frd_to_enu_flu(k.telem.q_ned_frd)
        };
        s.q[..n].copy_from_slice(&k.joints.q[..n]);
        s.qd[..n].copy_from_slice(&k.joints.qd[..n]);
        // Wrench: sensor frame -> gripper frame (mounting) -> world (attitude and arm).
        let q = s.quaternion;
        let att =
            UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(q[0], q[1], q[2], q[3]));
        kinematics(
            &self.model,
            &mut u.data,
            &Vector3::from(s.position),
            &att,
            &s.q,
        );
        let r_ws = u.data.tool_rotation * u.sensor_rot;
        let sign = if u.cfg.wrench.negate { -1.0 } else { 1.0 };
        let w = k.wrench.wrench;
        let f = r_ws * Vector3::new(w[0], w[1], w[2]) * sign;
        let m = r_ws * Vector3::new(w[3], w[4], w[5]) * sign;
        s.wrench = [f.x, f.y, f.z, m.x, m.y, m.z];
        s
    }

    /// Writes a setpoint into the slot: short bounded retry, never a blocking lock.
    fn write_setpoint(&self, i: usize, sp: &Setpoint) {
        let sh = &self.uam[i].sh;
        for _ in 0..64 {
            if let Ok(mut g) = sh.setpoint.try_lock() {
                *g = *sp;
                return;
            }
            std::hint::spin_loop();
        }
        inc(&sh.counters.slot_busy);
    }

    pub fn do_begin_tick(&mut self) -> [StateV1; 2] {
        let now = now_ns();
        self.refresh(0, now);
        self.refresh(1, now);
        [self.state(0, now), self.state(1, now)]
    }

    pub fn do_end_tick(&mut self, cmds: [Option<&CommandV1>; 2]) {
        for (i, cmd) in cmds.into_iter().enumerate() {
            let in_failsafe = self.uam[i].sh.failsafe.load(Ordering::Acquire) != 0;
            match cmd {
                Some(c) => {
                    self.stats[i].accepted += 1;
                    self.uam[i].stale = 0;
                    if !in_failsafe {
                        let (controls, clipped) =
                            normalise(&c.u, self.arm_length, &self.uam[i].cfg);
                        if clipped {
                            self.stats[i].saturated_periods += 1;
                        }
                        let sp = Setpoint {
                            controls,
                            tau: c.tau,
                            write_ns: now_ns(),
                        };
                        self.write_setpoint(i, &sp);
                    }
                }
                None => {
                    self.stats[i].missing += 1;
                    self.uam[i].stale += 1;
                    if self.started && self.uam[i].stale >= self.stale_periods {
                        self.uam[i].sh.trigger(Reason::StaleCommand);
                    }
                }
            }
            if self.uam[i].sh.failsafe.load(Ordering::Acquire) != 0 {
                if self.uam[i].failsafe_tick.is_none() {
                    self.uam[i].failsafe_tick = Some(self.tick);
                    self.stats[i].failsafe_entries += 1;
                }
                self.stats[i].failsafe_periods += 1;
            }
        }
        self.tick += 1;
        self.last_tick_ns = now_ns();
    }

    pub fn ticks(&self) -> Option<u64> {
        self.cfg
            .duration_s
            .map(|d| (d * 1e9 / self.period_ns as f64).round().max(1.0) as u64)
    }

    pub fn period_ns(&self) -> u64 {
        self.period_ns
    }

    pub fn n_joints(&self) -> usize {
        self.n_joints
    }

    pub fn port_stats(&mut self) -> &mut [PortStats; 2] {
        &mut self.stats
    }

    /// Makes the vehicles safe (the failsafe action, if `on_finish` and the bring-up engaged
    /// them), stops the threads, writes summary.json and summary.txt into `out`.
    pub fn do_finish(&mut self, out: &Path, failed: Option<&str>) -> Result<(), BridgeError> {
        let fs = self.cfg.failsafe.clone();
        let mut waited_for = Vec::new();
        if fs.on_finish {
            for u in &self.uam {
                if u.sh.engaged.load(Ordering::Acquire) {
                    u.sh.trigger(Reason::Finish);
                    waited_for.push(u.sh.clone());
                }
            }
        }
        if !waited_for.is_empty() {
            let hold = match fs.action {
                FailsafeAction::HoverThenLand => (fs.hover_hold_s * 1e9) as u64,
                _ => 0,
            };
            let until = now_ns() + hold + fs.finish_wait_ms * 1_000_000;
            while now_ns() < until
                && !waited_for
                    .iter()
                    .all(|s| s.action_done.load(Ordering::Acquire))
            {
                std::thread::sleep(Duration::from_millis(2));
            }
        }
        self.shutdown();
        let summary = self.summary(failed);
        std::fs::create_dir_all(out).map_err(io_err(out.display().to_string()))?;
        let json = serde_json::to_string_pretty(&summary)
            .map_err(|e| BridgeError::Config(format!("summary: {e}")))?;
        let p = out.join("summary.json");
        std::fs::write(&p, json + "\n").map_err(io_err(p.display().to_string()))?;
        let p = out.join("summary.txt");
        std::fs::write(&p, summary.human()).map_err(io_err(p.display().to_string()))?;
        Ok(())
    }

    fn shutdown(&mut self) {
        self.stop.store(true, Ordering::Release);
        for t in self.threads.drain(..) {
            let _ = t.join();
        }
    }

    pub fn summary(&self, failed: Option<&str>) -> BridgeSummary {
        let per = |i: usize| {
            let u = &self.uam[i];
            let c = &u.sh.counters;
            let l = |a: &AtomicU64| a.load(Ordering::Relaxed);
            let st = &self.stats[i];
            let t = u.sh.telem();
            BridgeUamSummary {
                role: Role::ALL[i].name(),
                endpoint: u.endpoint.clone(),
                system_id: u.cfg.system_id,
                accepted: st.accepted,
                missing: st.missing,
                rejected: st.rejected.total(),
                reasons: st.rejected,
                saturated_periods: st.saturated_periods,
                failsafe_entries: st.failsafe_entries,
                failsafe_periods: st.failsafe_periods,
                failsafe: u.sh.failsafe(),
                failsafe_at_s: u
                    .failsafe_tick
                    .map(|k| k as f64 * self.period_ns as f64 * 1e-9),
                failsafe_action_acked: u.sh.action_done.load(Ordering::Acquire),
                armed_at_end: t.armed(),
                custom_mode_at_end: t.custom_mode,
                mavlink_rx: l(&c.mavlink_rx),
                mavlink_malformed: l(&c.mavlink_malformed),
                mavlink_foreign: l(&c.mavlink_foreign),
                heartbeats_rx: l(&c.heartbeats_rx),
                attitude_rx: l(&c.attitude_rx),
                position_rx: l(&c.position_rx),
                telemetry_rejected: l(&c.telemetry_rejected),
                acks_rx: l(&c.acks_rx),
                heartbeats_tx: l(&c.heartbeats_tx),
                setpoints_tx: l(&c.setpoints_tx),
                hold_setpoints_tx: l(&c.hold_setpoints_tx),
                commands_tx: l(&c.commands_tx),
                torque_tx: l(&c.torque_tx),
                send_errors: l(&c.send_errors),
                joints_rx: l(&c.joints_rx),
                joints_rejected: l(&c.joints_rejected),
                wrench_rx: l(&c.wrench_rx),
                wrench_rejected: l(&c.wrench_rejected),
                slot_busy: l(&c.slot_busy),
                tx_skipped: l(&c.tx_skipped),
            }
        };
        BridgeSummary {
            backend: "mavlink",
            failed: failed.map(str::to_string),
            periods: self.tick,
            period_ns: self.period_ns,
            duration_s: self.tick as f64 * self.period_ns as f64 * 1e-9,
            wall_s: self.last_tick_ns.saturating_sub(self.t0_ns) as f64 * 1e-9,
            bringup_complete: self.started,
            bringup: self.log.clone(),
            leader: per(0),
            follower: per(1),
        }
    }
}

/// The plant loop's view (`uam_node::serve` drives it). Realtime only: hardware cannot wait.
impl uam_node::Backend for MavlinkBackend {
    fn name(&self) -> &'static str {
        "mavlink"
    }
    fn period_ns(&self) -> u64 {
        self.period_ns
    }
    fn n_joints(&self) -> usize {
        self.n_joints
    }
    fn ticks(&self) -> Option<u64> {
        MavlinkBackend::ticks(self)
    }
    fn lockstep_ok(&self) -> bool {
        false
    }
    fn start(&mut self, timeout_ns: u64) -> anyhow::Result<()> {
        Ok(self.bring_up(timeout_ns)?)
    }
    fn begin_tick(&mut self) -> anyhow::Result<[StateV1; 2]> {
        Ok(self.do_begin_tick())
    }
    fn end_tick(&mut self, cmds: [Option<&CommandV1>; 2]) -> anyhow::Result<uam_node::TickOutcome> {
        self.do_end_tick(cmds);
        Ok(uam_node::TickOutcome::Continue)
    }
    fn stats(&mut self) -> &mut [PortStats; 2] {
        &mut self.stats
    }
    fn finish(&mut self, out: &Path, failed: Option<&str>) -> anyhow::Result<()> {
        Ok(self.do_finish(out, failed)?)
    }
}

impl Drop for MavlinkBackend {
    fn drop(&mut self) {
        self.shutdown();
    }
}

#[derive(Debug, Clone, Serialize)]
pub struct BridgeUamSummary {
    pub role: &'static str,
    pub endpoint: String,
    pub system_id: u8,
    pub accepted: u64,
    pub missing: u64,
    pub rejected: u64,
    #[serde(flatten)]
    pub reasons: RejectCounts,
    pub saturated_periods: u64,
    pub failsafe_entries: u64,
    pub failsafe_periods: u64,
    pub failsafe: Option<Reason>,
    pub failsafe_at_s: Option<f64>,
    pub failsafe_action_acked: bool,
    pub armed_at_end: bool,
    pub custom_mode_at_end: u32,
    pub mavlink_rx: u64,
    pub mavlink_malformed: u64,
    pub mavlink_foreign: u64,
    pub heartbeats_rx: u64,
    pub attitude_rx: u64,
    pub position_rx: u64,
    pub telemetry_rejected: u64,
    pub acks_rx: u64,
    pub heartbeats_tx: u64,
    pub setpoints_tx: u64,
    pub hold_setpoints_tx: u64,
    pub commands_tx: u64,
    pub torque_tx: u64,
    pub send_errors: u64,
    pub joints_rx: u64,
    pub joints_rejected: u64,
    pub wrench_rx: u64,
    pub wrench_rejected: u64,
    pub slot_busy: u64,
    pub tx_skipped: u64,
}

#[derive(Debug, Clone, Serialize)]
pub struct BridgeSummary {
    pub backend: &'static str,
    pub failed: Option<String>,
    pub periods: u64,
    pub period_ns: u64,
    /// Periods run times the period, s.
    pub duration_s: f64,
    /// The loop's wall time, end of bring-up to the last tick, s.
    pub wall_s: f64,
    pub bringup_complete: bool,
    pub bringup: Vec<String>,
    pub leader: BridgeUamSummary,
    pub follower: BridgeUamSummary,
}

impl BridgeSummary {
    pub fn human(&self) -> String {
        let mut s = format!(
            "mavlink bridge: {} periods ({:.1} s in {:.1} s of loop){}\n",
            self.periods,
            self.duration_s,
            self.wall_s,
            match &self.failed {
                Some(f) => format!(", failed: {f}"),
                None => String::new(),
            }
        );
        for u in [&self.leader, &self.follower] {
            s += &format!(
                "  {:8} {}: commands {} applied, {} missing, {} rejected; setpoints sent {}, \
                 torque frames {}; rx hb {} att {} pos {} joints {} wrench {} (bad: mavlink {}, \
                 telemetry {}, joints {}, wrench {}); saturated {} periods\n",
                u.role,
                u.endpoint,
                u.accepted,
                u.missing,
                u.rejected,
                u.setpoints_tx,
                u.torque_tx,
                u.heartbeats_rx,
                u.attitude_rx,
                u.position_rx,
                u.joints_rx,
                u.wrench_rx,
                u.mavlink_malformed,
                u.telemetry_rejected,
                u.joints_rejected,
                u.wrench_rejected,
                u.saturated_periods
            );
            if let Some(r) = u.failsafe {
                s += &format!(
                    "  {:8} FAILSAFE: {}{}; action {}\n",
                    u.role,
                    r.text(),
                    u.failsafe_at_s
                        .map(|t| format!(" at {t:.3} s"))
                        .unwrap_or_default(),
                    if u.failsafe_action_acked {
                        "acknowledged"
                    } else {
                        "NOT acknowledged"
                    }
                );
            }
        }
        s
    }
}

fn result_name(r: u8) -> &'static str {
    match r {
        0 => "MAV_RESULT_ACCEPTED",
        1 => "MAV_RESULT_TEMPORARILY_REJECTED",
        2 => "MAV_RESULT_DENIED",
        3 => "MAV_RESULT_UNSUPPORTED",
        4 => "MAV_RESULT_FAILED",
        5 => "MAV_RESULT_IN_PROGRESS",
        6 => "MAV_RESULT_CANCELLED",
        _ => "MAV_RESULT_other",
    }
}

fn finite(v: &[f64]) -> bool {
    v.iter().all(|x| x.is_finite())
}

/// The mavlink-rx thread's handling of one message from the link.
fn handle_mavlink(sh: &Shared, ids: (u8, u8), h: mavlink::MavHeader, m: &MavMessage) {
    let c = &sh.counters;
    inc(&c.mavlink_rx);
    if h.system_id != ids.0 as u32 {
        inc(&c.mavlink_foreign);
        return;
    }
    let now = now_ns();
    match m {
        MavMessage::HEARTBEAT(d) => {
            if h.component_id != ids.1 {
                return;
            }
            inc(&c.heartbeats_rx);
            let mut t = lock(&sh.telem);
            t.hb_ns = now;
            t.custom_mode = d.custom_mode;
            t.base_mode = d.base_mode.bits();
            t.autopilot = d.autopilot as u8;
        }
        MavMessage::ATTITUDE_QUATERNION(d) => {
            let q = [d.q1 as f64, d.q2 as f64, d.q3 as f64, d.q4 as f64];
            let w = [d.rollspeed as f64, d.pitchspeed as f64, d.yawspeed as f64];
            let n = q.iter().map(|x| x * x).sum::<f64>().sqrt();
            if !finite(&q)
                || !finite(&w)
                || !(0.9..=1.1).contains(&n)
                || w.iter().any(|x| x.abs() > 1e3)
            {
                inc(&c.telemetry_rejected);
                return;
            }
            inc(&c.attitude_rx);
            let mut t = lock(&sh.telem);
            t.att_ns = now;
            t.q_ned_frd = [q[0] / n, q[1] / n, q[2] / n, q[3] / n];
            t.rates_frd = w;
        }
        MavMessage::LOCAL_POSITION_NED(d) => {
            let p = [d.x as f64, d.y as f64, d.z as f64];
            let v = [d.vx as f64, d.vy as f64, d.vz as f64];
            if !finite(&p)
                || !finite(&v)
                || p.iter().any(|x| x.abs() > 1e4)
                || v.iter().any(|x| x.abs() > 1e3)
            {
                inc(&c.telemetry_rejected);
                return;
            }
            inc(&c.position_rx);
            let mut t = lock(&sh.telem);
            t.pos_ns = now;
            t.pos_ned = p;
            t.vel_ned = v;
        }
        MavMessage::COMMAND_ACK(d) => {
            inc(&c.acks_rx);
            lock(&sh.acks).push(Ack {
                command: d.command as u32,
                result: d.result as u8,
                recv_ns: now,
            });
        }
        _ => {}
    }
}

fn arm_rx(sock: &UdpSocket, sh: &Shared, stop: &AtomicBool, n: usize) {
    let mut buf = [0u8; 512];
    let mut last: Option<u32> = None;
    while !stop.load(Ordering::Relaxed) {
        let Ok((len, _)) = sock.recv_from(&mut buf) else {
            continue;
        };
        match JointFrame::decode(&buf[..len]) {
            Ok(f) if f.header.n_joints as usize == n && wire::seq_after(f.header.seq, last) => {
                last = Some(f.header.seq);
                if f.q.iter().chain(&f.qd).any(|x| x.abs() > 1e3) {
                    inc(&sh.counters.joints_rejected);
                    continue;
                }
                inc(&sh.counters.joints_rx);
                let mut g = lock(&sh.joints);
                g.recv_ns = now_ns();
                g.q = f.q;
                g.qd = f.qd;
            }
            _ => inc(&sh.counters.joints_rejected),
        }
    }
}

fn wrench_rx(sock: &UdpSocket, sh: &Shared, stop: &AtomicBool) {
    let mut buf = [0u8; 512];
    let mut last: Option<u32> = None;
    while !stop.load(Ordering::Relaxed) {
        let Ok((len, _)) = sock.recv_from(&mut buf) else {
            continue;
        };
        match WrenchFrame::decode(&buf[..len]) {
            Ok(f) if wire::seq_after(f.header.seq, last) => {
                last = Some(f.header.seq);
                if f.wrench.iter().any(|x| x.abs() > 1e5) {
                    inc(&sh.counters.wrench_rejected);
                    continue;
                }
                inc(&sh.counters.wrench_rx);
                let mut g = lock(&sh.wrench);
                g.recv_ns = now_ns();
                g.wrench = f.wrench;
                g.fault = f.header.flags & wire::WRENCH_FLAG_FAULT != 0;
            }
            _ => inc(&sh.counters.wrench_rejected),
        }
    }
}

/// The sender thread of one UAM.
struct Sender {
    link: Arc<Link>,
    arm: Arc<UdpSocket>,
    arm_dest: SocketAddr,
    sh: Arc<Shared>,
    stop: Arc<AtomicBool>,
    target: (u8, u8),
    n_joints: u16,
    setpoint_ns: u64,
    heartbeat_ns: u64,
    watchdog_ns: u64,
    retry_ns: u64,
    failsafe: crate::config::Failsafe,
    autopilot: Autopilot,
}

impl Sender {
    fn send(&self, m: &MavMessage, counter: &AtomicU64) {
        match self.link.send(m) {
            Ok(true) => inc(counter),
            Ok(false) => {}
            Err(_) => inc(&self.sh.counters.send_errors),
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

    fn run(self) {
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
                self.send(&self.actuator(sp.controls), &c.setpoints_tx);
                self.torque(&mut torque_seq, sp.tau, false);
            } else {
                self.torque(&mut torque_seq, sp.tau, true);
                self.failsafe_step(now, &mut action_sent, &mut action_tries);
            }
            next += self.setpoint_ns;
            let now = now_ns();
            if next <= now {
                // Behind by a period or more: skip, do not burst.
                inc(&c.tx_skipped);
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
