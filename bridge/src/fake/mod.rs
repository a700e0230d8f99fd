//! A fake autopilot and a fake arm/wrench adapter on UDP loopback, for tests and for running
//! the bridge without hardware (`uam-fake-autopilot`). They speak the same MAVLink crate and
//! the same UDP frames as the bridge.
//!
//! The autopilot (PX4-like): HEARTBEAT at `heartbeat_hz` (custom mode and armed flag as PX4
//! encodes them; [`FakeConfig::px4`]: 1 Hz as PX4; `drop_heartbeat` loses one of them); answers
//! MAV_CMD_SET_MESSAGE_INTERVAL, MAV_CMD_DO_SET_MODE, MAV_CMD_COMPONENT_ARM_DISARM and
//! MAV_CMD_NAV_LAND with COMMAND_ACK. PX4's offboard rule: OFFBOARD only while its offboard
//! signal is fresh, at least `min_setpoints` SET_ACTUATOR_CONTROL_TARGET within the last
//! `offboard_window_ms`, else MAV_RESULT_TEMPORARILY_REJECTED (as PX4's commander answers);
//! `unanswered_offboard` leaves the first requests unanswered, `reject_offboard` answers the
//! next ones TEMPORARILY_REJECTED anyway, `deny_offboard` answers DENIED.
//! Arming only in OFFBOARD. Streams ATTITUDE_QUATERNION and LOCAL_POSITION_NED of a settable
//! NED pose at the requested intervals; records every setpoint (receive time, controls) and
//! every event in order; can be told to go silent, or to send its first frame late
//! (`first_frame_ms`: an autopilot that meets a listening `udpin` bridge some time after it
//! started).

use std::net::SocketAddr;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex, MutexGuard};
use std::thread::JoinHandle;
use std::time::Duration;

use mavlink::dialects::common::{
    MavAutopilot, MavMessage, MavModeFlag, MavState, MavType, ATTITUDE_QUATERNION_DATA,
    HEARTBEAT_DATA, LOCAL_POSITION_NED_DATA,
};

use uam_rt::now_ns;

use crate::link::Link;
use crate::mavframe::Parsed;
use crate::modes::px4_custom_mode;
use crate::signing::Signing;

mod adapter;
mod commands;

pub use adapter::{AdapterShared, AdapterState, FakeAdapter};
use commands::handle;

fn lock<T>(m: &Mutex<T>) -> MutexGuard<'_, T> {
    m.lock().unwrap_or_else(|p| p.into_inner())
}

/// Pose the fake reports, autopilot frames: NED position/velocity, FRD-to-NED attitude, FRD
/// body rates.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PoseNed {
    pub position: [f64; 3],
    pub velocity: [f64; 3],
    pub q: [f64; 4],
    pub rates: [f64; 3],
}

impl Default for PoseNed {
    fn default() -> Self {
        PoseNed {
            position: [0.0, 0.0, -1.0],
            velocity: [0.0; 3],
            q: [1.0, 0.0, 0.0, 0.0],
            rates: [0.0; 3],
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Event {
    /// A HEARTBEAT from the bridge (MAV_TYPE as u8, its system and component id).
    HeartbeatRx {
        mavtype: u8,
        system: u32,
        component: u8,
    },
    Interval {
        message_id: u32,
        interval_us: f32,
    },
    /// DO_SET_MODE: PX4 main and sub mode asked for, whether it was accepted and the
    /// MAV_RESULT answered (`u8::MAX`: left unanswered).
    SetMode {
        main: u8,
        sub: u8,
        accepted: bool,
        result: u8,
    },
    Arm {
        arm: bool,
        accepted: bool,
    },
    Land,
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SetpointRx {
    pub recv_ns: u64,
    pub controls: [f32; 8],
    pub group: u8,
    pub target_system: u8,
    pub target_component: u8,
}

#[derive(Debug, Default)]
pub struct Record {
    pub events: Vec<(u64, Event)>,
    pub setpoints: Vec<SetpointRx>,
    pub heartbeats_tx: u64,
    /// HEARTBEATs not sent (`drop_heartbeat`): (when it was due, its number).
    pub heartbeats_dropped: Vec<(u64, u64)>,
    pub attitude_tx: u64,
    pub position_tx: u64,
}

#[derive(Debug, Clone, Copy)]
pub struct FakeConfig {
    pub system_id: u8,
    pub component_id: u8,
    pub heartbeat_hz: f64,
    /// Telemetry rate before any SET_MESSAGE_INTERVAL.
    pub default_stream_hz: f64,
    /// PX4's offboard rule: OFFBOARD needs at least `min_setpoints` setpoints received within
    /// the last `offboard_window_ms` (else TEMPORARILY_REJECTED).
    pub min_setpoints: usize,
    pub offboard_window_ms: u64,
    /// Leave the first this many OFFBOARD requests unanswered (a lost COMMAND_ACK), then answer
    /// the next `reject_offboard` TEMPORARILY_REJECTED whatever the stream.
    pub unanswered_offboard: u32,
    pub reject_offboard: u32,
    /// Answer OFFBOARD DENIED (an autopilot that will not do it).
    pub deny_offboard: bool,
    /// Send nothing (no HEARTBEAT, telemetry or answer) for this long after starting.
    pub first_frame_ms: u64,
    /// Bind here (port 0: ephemeral).
    pub bind: SocketAddr,
    /// Send here until someone else writes (a bridge configured `udpin`).
    pub connect: Option<SocketAddr>,
    /// Start silent (as `set_silent(true)` before the first datagram).
    pub silent: bool,
    /// Do not send the Nth HEARTBEAT (1-based; 0: send all), as a lossy radio would lose it.
    pub drop_heartbeat: u64,
    /// Acknowledge arming but stay disarmed (a faulty autopilot: the HEARTBEAT never confirms).
    pub ack_arm_only: bool,
}

impl FakeConfig {
    /// PX4's own rates: HEARTBEAT at 1 Hz (the rest as the default).
    pub fn px4() -> FakeConfig {
        FakeConfig {
            heartbeat_hz: 1.0,
            ..FakeConfig::default()
        }
    }
}

impl Default for FakeConfig {
    fn default() -> Self {
        FakeConfig {
            system_id: 1,
            component_id: 1,
            heartbeat_hz: 5.0,
            default_stream_hz: 50.0,
            min_setpoints: 2,
            offboard_window_ms: 500,
            unanswered_offboard: 0,
            reject_offboard: 0,
            deny_offboard: false,
            first_frame_ms: 0,
            bind: "127.0.0.1:0".parse().expect("literal"),
            connect: None,
            silent: false,
            drop_heartbeat: 0,
            ack_arm_only: false,
        }
    }
}

struct FakeState {
    main: u8,
    sub: u8,
    armed: bool,
    att_interval_ns: u64,
    pos_interval_ns: u64,
    /// OFFBOARD requests so far.
    offboard_asked: u32,
}

pub struct FakeShared {
    stop: AtomicBool,
    silent: AtomicBool,
    /// CLOCK_MONOTONIC before which nothing is sent (`first_frame_ms`).
    speaks_from_ns: u64,
    pose: Mutex<PoseNed>,
    state: Mutex<FakeState>,
    pub record: Mutex<Record>,
}

pub struct FakeAutopilot {
    pub addr: SocketAddr,
    pub sh: Arc<FakeShared>,
    handle: Option<JoinHandle<()>>,
}

impl FakeAutopilot {
    pub fn spawn(cfg: FakeConfig) -> std::io::Result<FakeAutopilot> {
        FakeAutopilot::spawn_signed(cfg, None)
    }

    /// With `signing = Some((key, link id))` the fake signs everything it sends and accepts
    /// only frames signed with the same key, as a PX4 with MAVLink signing set up.
    pub fn spawn_signed(
        cfg: FakeConfig,
        signing: Option<([u8; 32], u8)>,
    ) -> std::io::Result<FakeAutopilot> {
        let link = match cfg.connect {
            Some(to) => Link::open_to(cfg.bind, to, cfg.system_id, cfg.component_id)?,
            None => Link::open(
                crate::config::Endpoint::In(cfg.bind),
                cfg.system_id,
                cfg.component_id,
            )?,
        };
        let link = link.with_signing(signing.map(|(k, id)| Arc::new(Signing::new(k, id, false))));
        let addr = link.local_addr()?;
        let iv = (1e9 / cfg.default_stream_hz) as u64;
        let sh = Arc::new(FakeShared {
            stop: AtomicBool::new(false),
            silent: AtomicBool::new(cfg.silent),
            speaks_from_ns: now_ns() + cfg.first_frame_ms * 1_000_000,
            pose: Mutex::new(PoseNed::default()),
            state: Mutex::new(FakeState {
                main: 0,
                sub: 0,
                armed: false,
                att_interval_ns: iv,
                pos_interval_ns: iv,
                offboard_asked: 0,
            }),
            record: Mutex::new(Record::default()),
        });
        let reader = link.reader(Duration::from_micros(500))?;
        let s = sh.clone();
        let handle = std::thread::Builder::new()
            .name("fake-autopilot".into())
            .spawn(move || run(link, reader, cfg, &s))?;
        Ok(FakeAutopilot {
            addr,
            sh,
            handle: Some(handle),
        })
    }

    pub fn set_pose(&self, p: PoseNed) {
        *lock(&self.sh.pose) = p;
    }

    /// Stops (true) or resumes (false) sending anything; received messages are still recorded.
    pub fn set_silent(&self, silent: bool) {
        self.sh.silent.store(silent, Ordering::Release);
    }

    pub fn record(&self) -> MutexGuard<'_, Record> {
        lock(&self.sh.record)
    }

    /// PX4 main mode, sub mode, armed.
    pub fn mode(&self) -> (u8, u8, bool) {
        let s = lock(&self.sh.state);
        (s.main, s.sub, s.armed)
    }
}

impl Drop for FakeAutopilot {
    fn drop(&mut self) {
        self.sh.stop.store(true, Ordering::Release);
        if let Some(h) = self.handle.take() {
            let _ = h.join();
        }
    }
}

impl FakeShared {
    /// Told to be silent, or not yet speaking (`first_frame_ms`).
    fn quiet(&self, now: u64) -> bool {
        self.silent.load(Ordering::Acquire) || now < self.speaks_from_ns
    }
}

fn run(link: Link, mut reader: crate::link::LinkReader, cfg: FakeConfig, sh: &FakeShared) {
    let t0 = now_ns();
    let hb_ns = (1e9 / cfg.heartbeat_hz) as u64;
    // The first HEARTBEAT and telemetry when it starts speaking.
    let t1 = sh.speaks_from_ns.max(t0);
    let (mut next_hb, mut next_att, mut next_pos) = (t1, t1, t1);
    let mut hb_count = 0u64;
    while !sh.stop.load(Ordering::Relaxed) {
        reader.recv(|p| {
            if let Parsed::Message(h, m) = p {
                handle(&link, &cfg, sh, h, &m);
            }
        });
        let now = now_ns();
        if sh.quiet(now) {
            continue;
        }
        let (att_iv, pos_iv, custom, base) = {
            let s = lock(&sh.state);
            let mut base = MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED;
            if s.armed {
                base |= MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED;
            }
            (
                s.att_interval_ns,
                s.pos_interval_ns,
                px4_custom_mode(s.main, s.sub),
                base,
            )
        };
        let boot_ms = ((now - t0) / 1_000_000) as u32;
        let pose = *lock(&sh.pose);
        if now >= next_hb {
            next_hb += hb_ns;
            hb_count += 1;
            if hb_count == cfg.drop_heartbeat {
                lock(&sh.record).heartbeats_dropped.push((now, hb_count));
                continue;
            }
            let _ = link.send(&MavMessage::HEARTBEAT(HEARTBEAT_DATA {
                custom_mode: custom,
                mavtype: MavType::MAV_TYPE_QUADROTOR,
                autopilot: MavAutopilot::MAV_AUTOPILOT_PX4,
                base_mode: base,
                system_status: MavState::MAV_STATE_ACTIVE,
                mavlink_version: 3,
            }));
            lock(&sh.record).heartbeats_tx += 1;
        }
        if now >= next_att {
            next_att = (next_att + att_iv).max(now.saturating_sub(att_iv));
            let _ = link.send(&MavMessage::ATTITUDE_QUATERNION(ATTITUDE_QUATERNION_DATA {
                time_boot_ms: boot_ms,
                q1: pose.q[0] as f32,
                q2: pose.q[1] as f32,
                q3: pose.q[2] as f32,
                q4: pose.q[3] as f32,
                rollspeed: pose.rates[0] as f32,
                pitchspeed: pose.rates[1] as f32,
                yawspeed: pose.rates[2] as f32,
            }));
            lock(&sh.record).attitude_tx += 1;
        }
        if now >= next_pos {
            next_pos = (next_pos + pos_iv).max(now.saturating_sub(pos_iv));
            let _ = link.send(&MavMessage::LOCAL_POSITION_NED(LOCAL_POSITION_NED_DATA {
                time_boot_ms: boot_ms,
                x: pose.position[0] as f32,
                y: pose.position[1] as f32,
                z: pose.position[2] as f32,
                vx: pose.velocity[0] as f32,
                vy: pose.velocity[1] as f32,
                vz: pose.velocity[2] as f32,
            }));
            lock(&sh.record).position_tx += 1;
        }
    }
}
