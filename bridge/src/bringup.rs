//! The bring-up of both vehicles, one step per function, each bounded by its own wait and by
//! the overall timeout, each failure a one-line error naming the UAM and what was missing:
//! (1) both autopilots' HEARTBEAT, (2) the telemetry rates (MAV_CMD_SET_MESSAGE_INTERVAL),
//! (3) the first telemetry, joint state and wrench frames, (4) setpoints reaching each vehicle
//! for the autopilot's freshness window, (5) OFFBOARD (GUIDED), (6) arming, both vehicles right
//! before the loop. Each command is retried on TEMPORARILY_REJECTED or a missing answer
//! ([`crate::command`]). Steps 5 and 6 go on their COMMAND_ACK; the HEARTBEAT confirms them
//! afterwards, within `confirm_ms` (checked by the loop,
//! [`MavlinkBackend::check_confirmation`]), so a 1 Hz HEARTBEAT with one lost neither slows
//! nor fails the bring-up.

use std::sync::atomic::Ordering;
use std::time::Duration;

use mavlink::dialects::common::{MavCmd, MavMessage};
use uam_msg::Role;
use uam_rt::now_ns;

use crate::backend::MavlinkBackend;
use crate::command::{self, Answer, Policy};
use crate::config::Autopilot;
use crate::error::BridgeError;
use crate::modes::{command_long, offboard_mode, set_mode_msg};
use crate::slots::{lock, Confirm, Reason, Telem};

const MS: u64 = 1_000_000;

/// The two telemetry messages whose rate the bridge sets: (MAVLink message id, name).
const TELEMETRY: [(u32, &str); 2] = [(31, "ATTITUDE_QUATERNION"), (32, "LOCAL_POSITION_NED")];

impl MavlinkBackend {
    /// The bring-up: autopilot heartbeats, message intervals, first telemetry and arm/sensor
    /// frames, setpoint streaming, OFFBOARD, arming; every step bounded, errors one line.
    pub fn bring_up(&mut self, timeout_ns: u64) -> Result<(), BridgeError> {
        let t_begin = now_ns();
        self.t_bringup_ns = t_begin;
        let overall = t_begin.saturating_add(timeout_ns);
        self.wait_heartbeats(t_begin, overall)?;
        self.set_telemetry_rates(overall)?;
        self.wait_first_frames(t_begin, overall)?;
        self.wait_streaming(overall)?;
        // OFFBOARD, then arming, on the COMMAND_ACK: the autopilot's answer to the command is
        // the primary signal. The HEARTBEAT (1 Hz on PX4, and one may be lost) confirms later:
        // the loop checks it within `confirm_ms` (`MavlinkBackend::check_confirmation`).
        // Arming comes last, one vehicle right after the other, so that no vehicle idles armed
        // at zero throttle while the other is being brought up.
        let mut want_mode = [None; 2];
        // When the last acknowledgement of each UAM came: the confirming HEARTBEAT is a later one.
        let mut acked_at = [0u64; 2];
        if self.cfg.bringup.set_offboard {
            for i in self.served_vec() {
                want_mode[i] = Some(self.set_offboard(i, overall)?);
                acked_at[i] = now_ns();
            }
        }
        let mut armed_at = [0u64; 2];
        if self.cfg.bringup.arm {
            for i in self.served_vec() {
                self.arm(i, overall)?;
                armed_at[i] = now_ns();
                acked_at[i] = armed_at[i];
            }
        }
        let confirm_ns = self.cfg.bringup.confirm_ms * MS;
        for i in self.served_vec() {
            if acked_at[i] != 0 {
                self.uam[i].as_mut().expect("served").confirm = Confirm {
                    mode: want_mode[i],
                    armed: armed_at[i] != 0,
                    since_ns: acked_at[i],
                    until_ns: acked_at[i] + confirm_ns,
                    confirmed_ns: None,
                };
            }
        }
        let t_loop = now_ns();
        for (i, t) in armed_at.iter().enumerate() {
            if *t != 0 {
                self.note(format!(
                    "{}: armed {} ms before the loop starts",
                    Role::ALL[i].name(),
                    (t_loop - t) / MS
                ));
            }
        }
        let took_ms = (now_ns() - t_begin) / MS;
        self.bringup_ms = Some(took_ms);
        self.note(format!("bring-up complete in {took_ms} ms"));
        self.started = true;
        self.t0_ns = now_ns();
        self.tick = 0;
        Ok(())
    }

    /// Step 1: a HEARTBEAT from each autopilot within `heartbeat_wait_ms`.
    fn wait_heartbeats(&mut self, t_begin: u64, overall: u64) -> Result<(), BridgeError> {
        let until = (t_begin + self.cfg.bringup.heartbeat_wait_ms * MS).min(overall);
        for i in self.served_vec() {
            if !self.wait_telem(i, until, |t| t.hb_ns != 0) {
                let u = self.u(i);
                return Err(BridgeError::Bringup(format!(
                    "{}: no HEARTBEAT from system {} component {} via {} within {:.1} s",
                    Role::ALL[i].name(),
                    u.cfg.system_id,
                    u.cfg.component_id,
                    u.endpoint,
                    (until - t_begin) as f64 * 1e-9
                )));
            }
            let t = self.u(i).sh.telem();
            self.note(format!(
                "{}: HEARTBEAT from system {} (autopilot {}, custom mode 0x{:x}, {}) after {} ms",
                Role::ALL[i].name(),
                self.u(i).cfg.system_id,
                t.autopilot,
                t.custom_mode,
                if t.armed() { "armed" } else { "disarmed" },
                (now_ns() - t_begin) / MS
            ));
        }
        Ok(())
    }

    /// Step 2: ask each autopilot for its attitude and position at `telemetry_hz`.
    fn set_telemetry_rates(&mut self, overall: u64) -> Result<(), BridgeError> {
        let interval_us = 1e6 / self.cfg.telemetry_hz;
        for i in self.served_vec() {
            let target = self.target(i);
            for (id, name) in TELEMETRY {
                let msg = command_long(
                    target,
                    MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL,
                    [id as f32, interval_us as f32, 0.0, 0.0, 0.0, 0.0, 0.0],
                );
                let what = format!("MAV_CMD_SET_MESSAGE_INTERVAL({name}, {interval_us:.0} us)");
                self.command_acked(
                    i,
                    &what,
                    &msg,
                    MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL,
                    overall,
                )?;
            }
        }
        Ok(())
    }

    /// Step 3: the first attitude, position, joint state and wrench of both UAMs within
    /// `telemetry_wait_ms`.
    fn wait_first_frames(&mut self, t_begin: u64, overall: u64) -> Result<(), BridgeError> {
        let t3 = now_ns();
        let until = (t3 + self.cfg.bringup.telemetry_wait_ms * MS).min(overall);
        for i in self.served_vec() {
            loop {
                let missing = self.missing_frames(i);
                if missing.is_empty() {
                    break;
                }
                if now_ns() >= until {
                    return Err(BridgeError::Bringup(format!(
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
            (now_ns() - t_begin) / MS
        ));
        Ok(())
    }

    /// What UAM `i` has not received yet (empty: everything has arrived once).
    fn missing_frames(&self, i: usize) -> Vec<String> {
        let u = self.u(i);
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
        missing
    }

    /// Step 4: the setpoint stream (zero torque, zero throttle, sent from `new` on) must have
    /// reached each autopilot for `stream_before_offboard_ms`, counted from the first setpoint
    /// that went out to it: a `udpin` link sends nothing before the autopilot's first frame
    /// told it where to, so that is when its stream starts, not when the bridge did.
    fn wait_streaming(&mut self, overall: u64) -> Result<(), BridgeError> {
        // The autopilot's address is known by now (its frames came): the first setpoint
        // follows within a setpoint period.
        let first_until = (now_ns() + self.cfg.bringup.ack_timeout_ms * MS).min(overall);
        let window = self.cfg.bringup.stream_before_offboard_ms * MS;
        for i in self.served_vec() {
            let u = self.u(i);
            let first = loop {
                let t = u.sh.first_setpoint_ns.load(Ordering::Acquire);
                if t != 0 {
                    break t;
                }
                if now_ns() >= first_until {
                    return Err(BridgeError::Bringup(format!(
                        "{}: no setpoint could be sent to {} before OFFBOARD",
                        Role::ALL[i].name(),
                        u.endpoint
                    )));
                }
                std::thread::sleep(Duration::from_millis(1));
            };
            let need = first.saturating_add(window);
            while now_ns() < need.min(overall) {
                std::thread::sleep(Duration::from_millis(1));
            }
            let streamed = now_ns().saturating_sub(first);
            if streamed < window {
                return Err(BridgeError::Bringup(format!(
                    "{}: setpoints reached {} for only {} of the {} ms before OFFBOARD \
                     when the bring-up's time ran out",
                    Role::ALL[i].name(),
                    u.endpoint,
                    streamed / MS,
                    window / MS
                )));
            }
            let n = u.sh.counters.setpoints_tx.load(Ordering::Relaxed);
            self.note(format!(
                "{}: setpoints streamed to the autopilot for {} ms ({n} sent) before OFFBOARD",
                Role::ALL[i].name(),
                streamed / MS
            ));
        }
        Ok(())
    }

    /// Step 5 for UAM `i`: OFFBOARD (PX4) or GUIDED (ArduPilot), acknowledged; returns the
    /// HEARTBEAT custom mode that will confirm it.
    fn set_offboard(&mut self, i: usize, overall: u64) -> Result<u32, BridgeError> {
        let ap = self.cfg.autopilot;
        let mode_name = match ap {
            Autopilot::Px4 => "OFFBOARD",
            Autopilot::Ardupilot => "GUIDED",
        };
        self.u(i).sh.engaged.store(true, Ordering::Release);
        let m = offboard_mode(ap);
        let what = format!("MAV_CMD_DO_SET_MODE({mode_name})");
        self.command_acked(
            i,
            &what,
            &set_mode_msg(self.target(i), m),
            MavCmd::MAV_CMD_DO_SET_MODE,
            overall,
        )?;
        Ok(m.custom_mode)
    }

    /// Step 6 for UAM `i`: arm, acknowledged.
    fn arm(&mut self, i: usize, overall: u64) -> Result<(), BridgeError> {
        self.u(i).sh.engaged.store(true, Ordering::Release);
        let msg = command_long(
            self.target(i),
            MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
            [1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        );
        self.command_acked(
            i,
            "MAV_CMD_COMPONENT_ARM_DISARM(arm)",
            &msg,
            MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
            overall,
        )?;
        Ok(())
    }

    /// The served role indices, as a list the bring-up can hold while it borrows `self`.
    fn served_vec(&self) -> Vec<usize> {
        self.served().collect()
    }

    /// (system, component) of UAM `i`'s autopilot.
    fn target(&self, i: usize) -> (u8, u8) {
        (self.u(i).cfg.system_id, self.u(i).cfg.component_id)
    }

    fn note(&mut self, line: String) {
        uam_node::errln!("uam-bridge-mavlink: {line}");
        self.log.push(line);
    }

    /// Sends a COMMAND_LONG until its COMMAND_ACK accepts it ([`command::run`]: a missing
    /// answer or TEMPORARILY_REJECTED is tried again after a growing pause, within `retries`
    /// and the deadline); every attempt goes into the log and the summary. Returns how long it
    /// took.
    fn command_acked(
        &mut self,
        i: usize,
        what: &str,
        msg: &MavMessage,
        cmd: MavCmd,
        until: u64,
    ) -> Result<u64, BridgeError> {
        let b = &self.cfg.bringup;
        let p = Policy {
            attempts: b.retries,
            ack_timeout_ns: b.ack_timeout_ms * MS,
            backoff_ns: b.retry_backoff_ms * MS,
            backoff_max_ns: b.retry_backoff_max_ms * MS,
            until_ns: until,
            t_begin_ns: self.t_bringup_ns,
        };
        let r = Role::ALL[i].name();
        let (link, sh) = (self.u(i).link.clone(), self.u(i).sh.clone());
        let t_start = now_ns();
        let mut lines = Vec::new();
        let (log, last) = command::run(&link, &sh, what, msg, cmd, &p, |l| {
            let line = format!("{r}: {l}");
            uam_node::errln!("uam-bridge-mavlink: {line}");
            lines.push(line);
        });
        self.log.extend(lines);
        let n = log.attempts.len();
        self.commands[i].push(log);
        match last {
            Answer::Accepted => Ok(now_ns() - t_start),
            Answer::Refused(_) => Err(BridgeError::Bringup(format!(
                "{r}: {what}: refused by the autopilot ({})",
                last.name()
            ))),
            _ => Err(BridgeError::Bringup(format!(
                "{r}: {what}: not accepted in {n} attempt{} over {:.1} s (last: {}{})",
                if n == 1 { "" } else { "s" },
                (now_ns() - t_start) as f64 * 1e-9,
                last.name(),
                if last == Answer::NoAck {
                    format!(
                        " from system {} within {} ms",
                        self.u(i).cfg.system_id,
                        self.cfg.bringup.ack_timeout_ms
                    )
                } else {
                    String::new()
                }
            ))),
        }
    }

    /// Waits until `ok(telem)` holds for UAM `i`, bounded.
    fn wait_telem(&self, i: usize, until: u64, ok: impl Fn(&Telem) -> bool) -> bool {
        loop {
            if ok(&self.u(i).sh.telem()) {
                return true;
            }
            if now_ns() >= until {
                return false;
            }
            std::thread::sleep(Duration::from_millis(1));
        }
    }
}

impl MavlinkBackend {
    /// Called by the loop each tick (no allocation): the HEARTBEAT must show what the bring-up
    /// had acknowledged (OFFBOARD, armed) within `confirm_ms`; otherwise the UAM fails safe
    /// (`not_confirmed`). A HEARTBEAT that does not show it yet is not an error by itself (it
    /// may have been sent before the command was handled).
    pub(crate) fn check_confirmation(&mut self, i: usize, now: u64) {
        let Some(u) = self.uam[i].as_mut() else {
            return;
        };
        let c = &mut u.confirm;
        if c.until_ns == 0 || c.confirmed_ns.is_some() {
            return;
        }
        let t = &u.cache.telem;
        if t.hb_ns > c.since_ns
            && c.mode.is_none_or(|m| t.custom_mode == m)
            && (!c.armed || t.armed())
        {
            c.confirmed_ns = Some(t.hb_ns);
        } else if now > c.until_ns {
            u.sh.trigger(Reason::NotConfirmed);
            c.until_ns = 0;
        }
    }
}
