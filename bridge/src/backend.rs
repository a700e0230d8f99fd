//! The MAVLink bridge as a plant backend: per UAM one autopilot link, one arm adapter socket
//! and one wrist sensor socket, each served by its own thread; the plant loop's thread only
//! copies small `Copy` structs in and out of latest-value slots (`Mutex::try_lock`, never a
//! blocking lock, never an allocation) in `begin_tick` / `end_tick`.
//!
//! Threads per UAM: `mavlink-rx` (HEARTBEAT, ATTITUDE_QUATERNION, LOCAL_POSITION_NED,
//! COMMAND_ACK into slots), `tx` (our HEARTBEAT, the SET_ACTUATOR_CONTROL_TARGET stream and the
//! joint torque frames at `setpoint_hz`, the failsafe action, the loop watchdog), `arm-rx`
//! (joint state frames), `wrench-rx` (wrench frames).
//!
//! This file: the backend's state and the per-tick work (slots to `StateV2`, `CommandV1` to
//! setpoint, failsafe bookkeeping). Its sockets and threads are opened in [`crate::setup`], the
//! bring-up is in [`crate::bringup`], the slots in [`crate::slots`], the threads in [`crate::rx`] and
//! [`crate::tx`], the summary in [`crate::summary`].

use std::net::{SocketAddr, UdpSocket};
use std::path::Path;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::Duration;

use nalgebra::{Matrix3, Quaternion, UnitQuaternion, Vector3};

use uam_model::{kinematics, UamData, UamModel};
use uam_msg::{state_flags, state_source, CommandV1, Role, StateV2};
use uam_node::{Backend, PortStats, TickOutcome};
use uam_rt::now_ns;

use crate::command::CommandLog;
use crate::config::{BridgeConfig, FailsafeAction, UamConfig};
use crate::error::BridgeError;
use crate::frames;
use crate::link::Link;
use crate::slots::{inc, Confirm, Joints, Reason, Setpoint, Shared, Telem, Wrench};
use crate::tx::normalise;

/// The loop's private copy of the last values read from the slots.
#[derive(Debug, Clone, Copy, Default)]
pub(crate) struct Cache {
    pub(crate) telem: Telem,
    pub(crate) joints: Joints,
    pub(crate) wrench: Wrench,
}

pub(crate) struct Uam {
    pub(crate) cfg: UamConfig,
    pub(crate) endpoint: String,
    pub(crate) link: Arc<Link>,
    pub(crate) arm: Arc<UdpSocket>,
    pub(crate) arm_dest: SocketAddr,
    pub(crate) wrench: Arc<UdpSocket>,
    pub(crate) sh: Arc<Shared>,
    pub(crate) cache: Cache,
    pub(crate) sensor_rot: Matrix3<f64>,
    /// Ticks since the last valid command.
    pub(crate) stale: u64,
    pub(crate) failsafe_tick: Option<u64>,
    pub(crate) data: Box<UamData>,
    /// What the HEARTBEAT must still confirm after the bring-up.
    pub(crate) confirm: Confirm,
}

/// Addresses the backend bound (for tests and logs).
#[derive(Debug, Clone, Copy)]
pub struct LocalAddrs {
    pub mavlink: SocketAddr,
    pub arm: SocketAddr,
    pub wrench: SocketAddr,
}

pub struct MavlinkBackend {
    pub(crate) cfg: BridgeConfig,
    pub(crate) period_ns: u64,
    pub(crate) n_joints: usize,
    pub(crate) arm_length: f64,
    pub(crate) stale_periods: u64,
    pub(crate) model: UamModel,
    /// Per role (leader, follower); `None` for a vehicle this bridge does not serve.
    pub(crate) uam: [Option<Uam>; 2],
    pub(crate) stop: Arc<AtomicBool>,
    pub(crate) threads: Vec<JoinHandle<()>>,
    pub(crate) stats: [PortStats; 2],
    pub(crate) tick: u64,
    pub(crate) t0_ns: u64,
    pub(crate) started: bool,
    /// CLOCK_MONOTONIC of the last end_tick.
    pub(crate) last_tick_ns: u64,
    pub(crate) log: Vec<String>,
    /// When the bring-up began, and how long it took (none: not complete).
    pub(crate) t_bringup_ns: u64,
    pub(crate) bringup_ms: Option<u64>,
    /// Per role, every command of the bring-up with each attempt and its answer.
    pub(crate) commands: [Vec<CommandLog>; 2],
}

pub(crate) const READ_TIMEOUT: Duration = Duration::from_millis(20);

impl MavlinkBackend {
    /// The UAM of role index `i`; only for a role this bridge serves.
    pub(crate) fn u(&self, i: usize) -> &Uam {
        self.uam[i].as_ref().expect("a served role")
    }

    /// The role indices this bridge serves (both, or the one of `vehicle`).
    pub fn served(&self) -> impl Iterator<Item = usize> + '_ {
        (0..2).filter(|&i| self.uam[i].is_some())
    }

    /// Panics for a role this bridge does not serve (tests and the bring-up only).
    pub fn local_addrs(&self, role: Role) -> LocalAddrs {
        let u = self.u(role.index());
        let any: SocketAddr = "0.0.0.0:0".parse().expect("literal");
        LocalAddrs {
            mavlink: u.link.local_addr().unwrap_or(any),
            arm: u.arm.local_addr().unwrap_or(any),
            wrench: u.wrench.local_addr().unwrap_or(any),
        }
    }

    /// Panics for a role this bridge does not serve.
    pub fn shared(&self, role: Role) -> &Shared {
        &self.u(role.index()).sh
    }

    /// Bring-up log lines (also printed to stderr).
    pub fn log(&self) -> &[String] {
        &self.log
    }

    /// Refreshes the cache from the slots (never blocks) and checks link health.
    fn refresh(&mut self, i: usize, now: u64) {
        let to = &self.cfg.timeouts;
        let ms = 1_000_000u64;
        let Some(u) = self.uam[i].as_mut() else {
            return;
        };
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
        self.check_confirmation(i, now);
    }

    /// The state of UAM `i` from the cache (world z up, FLU rates, world wrench).
    fn state(&mut self, i: usize, now: u64) -> StateV2 {
        let n = self.n_joints;
        let mut s = StateV2 {
            seq: self.tick + 1,
            sim_time_ns: now.saturating_sub(self.t0_ns),
            role: i as u32,
            n_joints: n as u32,
            flags: state_flags::HARDWARE,
            // The autopilot's own estimate (its EKF), used as it is: no estimator on the
            // controller's side. `accel` stays zero (the telemetry streamed has no IMU).
            source: state_source::VEHICLE_ESTIMATE,
            ..StateV2::ZERO
        };
        s.pose_time_ns = s.sim_time_ns;
        s.pose_seq = s.seq;
        // A role not served: a placeholder the loop never publishes.
        let Some(u) = self.uam[i].as_mut() else {
            return s;
        };
        let k = u.cache;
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
        let att = UnitQuaternion::from_quaternion(Quaternion::new(q[0], q[1], q[2], q[3]));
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
        let sh = &self.u(i).sh;
        for _ in 0..64 {
            if let Ok(mut g) = sh.setpoint.try_lock() {
                *g = *sp;
                return;
            }
            std::hint::spin_loop();
        }
        inc(&sh.counters.slot_busy);
    }

    pub fn do_begin_tick(&mut self) -> [StateV2; 2] {
        let now = now_ns();
        self.refresh(0, now);
        self.refresh(1, now);
        [self.state(0, now), self.state(1, now)]
    }

    pub fn do_end_tick(&mut self, cmds: [Option<&CommandV1>; 2]) {
        for (i, cmd) in cmds.into_iter().enumerate() {
            if self.uam[i].is_none() {
                continue;
            }
            let in_failsafe = self.u(i).sh.failsafe.load(Ordering::Acquire) != 0;
            match cmd {
                Some(c) => {
                    self.stats[i].accepted += 1;
                    if let Some(u) = self.uam[i].as_mut() {
                        u.stale = 0;
                    }
                    if !in_failsafe {
                        let (controls, clipped) = normalise(&c.u, self.arm_length, &self.u(i).cfg);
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
                    let (started, limit) = (self.started, self.stale_periods);
                    if let Some(u) = self.uam[i].as_mut() {
                        u.stale += 1;
                        if started && u.stale >= limit {
                            u.sh.trigger(Reason::StaleCommand);
                        }
                    }
                }
            }
            let tick = self.tick;
            let Some(u) = self.uam[i].as_mut() else {
                continue;
            };
            if u.sh.failsafe.load(Ordering::Acquire) != 0 {
                if u.failsafe_tick.is_none() {
                    u.failsafe_tick = Some(tick);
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
            for u in self.uam.iter().flatten() {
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
            // The mode at the end is the HEARTBEAT's after the action's acknowledgement (PX4:
            // up to a second later at 1 Hz, more if one is lost): wait for it, bounded.
            let until = now_ns() + self.cfg.bringup.confirm_ms * 1_000_000;
            while now_ns() < until && !waited_for.iter().all(|s| s.heartbeat_after_action()) {
                std::thread::sleep(Duration::from_millis(2));
            }
        }
        self.shutdown();
        self.summary(failed).write(out)
    }

    fn shutdown(&mut self) {
        self.stop.store(true, Ordering::Release);
        for t in self.threads.drain(..) {
            let _ = t.join();
        }
    }
}

/// The plant loop's view (`uam_node::serve` drives it). Realtime only: hardware cannot wait.
impl Backend for MavlinkBackend {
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
    fn roles(&self) -> [bool; 2] {
        [self.uam[0].is_some(), self.uam[1].is_some()]
    }
    fn start(&mut self, timeout_ns: u64) -> anyhow::Result<()> {
        Ok(self.bring_up(timeout_ns)?)
    }
    fn begin_tick(&mut self) -> anyhow::Result<[StateV2; 2]> {
        Ok(self.do_begin_tick())
    }
    fn end_tick(&mut self, cmds: [Option<&CommandV1>; 2]) -> anyhow::Result<TickOutcome> {
        self.do_end_tick(cmds);
        Ok(TickOutcome::Continue)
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
