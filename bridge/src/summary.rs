//! What a bridge run reports: per UAM the commands applied, missing and rejected, the
//! failsafe, the vehicle's state at the end and every link counter; written as summary.json
//! (machine-readable) and summary.txt (one paragraph per UAM).

use std::path::Path;
use std::sync::atomic::{AtomicU64, Ordering};

use serde::Serialize;
use uam_msg::{RejectCounts, Role};
use uam_node::SummaryCore;

use crate::backend::MavlinkBackend;
use crate::command::CommandLog;
use crate::error::{io_err, BridgeError};
use crate::slots::Reason;

impl MavlinkBackend {
    pub fn summary(&self, failed: Option<&str>) -> BridgeSummary {
        let per = |i: usize| {
            let u = self.uam[i].as_ref()?;
            let c = &u.sh.counters;
            let l = |a: &AtomicU64| a.load(Ordering::Relaxed);
            let st = &self.stats[i];
            let t = u.sh.telem();
            Some(BridgeUamSummary {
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
                mode_at_end_after_action: u.sh.action_done.load(Ordering::Acquire)
                    && u.sh.heartbeat_after_action(),
                heartbeat_confirmed_ms: u
                    .confirm
                    .confirmed_ns
                    .map(|t| t.saturating_sub(u.confirm.since_ns) / 1_000_000),
                mavlink_rx: l(&c.mavlink_rx),
                mavlink_malformed: l(&c.mavlink_malformed),
                mavlink_bad_crc: l(&c.mavlink_bad_crc),
                mavlink_unsigned: l(&c.mavlink_unsigned),
                mavlink_bad_signature: l(&c.mavlink_bad_signature),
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
                first_setpoint_ms: match (
                    u.sh.first_setpoint_ns.load(Ordering::Acquire),
                    self.t_bringup_ns,
                ) {
                    (0, _) | (_, 0) => None,
                    (t, b) => Some((t as i64 - b as i64) / 1_000_000),
                },
                bringup_commands: self.commands[i].clone(),
            })
        };
        BridgeSummary {
            backend: "mavlink",
            failed: failed.map(str::to_string),
            periods: self.tick,
            period_ns: self.period_ns,
            core: SummaryCore {
                duration_s: self.tick as f64 * self.period_ns as f64 * 1e-9,
                wall_s: self.last_tick_ns.saturating_sub(self.t0_ns) as f64 * 1e-9,
                diverged: false,
            },
            bringup_complete: self.started,
            bringup_ms: self.bringup_ms,
            signing: self.cfg.signing.is_some(),
            bringup: self.log.clone(),
            vehicle: self.cfg.vehicle.clone(),
            leader: per(0),
            follower: per(1),
        }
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
    /// The HEARTBEAT's custom mode and armed flag at the end.
    pub custom_mode_at_end: u32,
    /// `custom_mode_at_end` / `armed_at_end` come from a HEARTBEAT received after the failsafe
    /// action's acknowledgement (false: none came within `confirm_ms`, or no action was acked).
    pub mode_at_end_after_action: bool,
    /// How long after the bring-up's last acknowledgement the HEARTBEAT confirmed OFFBOARD and
    /// armed, ms (none: not confirmed, or nothing to confirm).
    pub heartbeat_confirmed_ms: Option<u64>,
    pub mavlink_rx: u64,
    pub mavlink_malformed: u64,
    pub mavlink_bad_crc: u64,
    pub mavlink_unsigned: u64,
    pub mavlink_bad_signature: u64,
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
    /// When the first setpoint went out to the autopilot, ms after the bring-up began (negative:
    /// before it; none: never, e.g. a `udpin` link whose autopilot never sent a frame).
    pub first_setpoint_ms: Option<i64>,
    /// Every command of the bring-up: each attempt, when it was sent and its answer.
    pub bringup_commands: Vec<CommandLog>,
}

#[derive(Debug, Clone, Serialize)]
pub struct BridgeSummary {
    pub backend: &'static str,
    pub failed: Option<String>,
    pub periods: u64,
    pub period_ns: u64,
    /// duration_s: periods run times the period, s; wall_s: the loop's wall time, end of
    /// bring-up to the last tick, s; diverged: always false (hardware does not diverge).
    #[serde(flatten)]
    pub core: SummaryCore,
    pub bringup_complete: bool,
    /// How long the bring-up took, ms (none: it did not complete).
    pub bringup_ms: Option<u64>,
    /// MAVLink 2 signing was on (each UAM's `mavlink_unsigned`, `mavlink_bad_signature` count
    /// what it dropped).
    pub signing: bool,
    pub bringup: Vec<String>,
    /// The one vehicle this bridge served (`--vehicle`); none: both.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub vehicle: Option<String>,
    /// Absent for a vehicle not served.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub leader: Option<BridgeUamSummary>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub follower: Option<BridgeUamSummary>,
}

impl BridgeSummary {
    /// Writes summary.json and summary.txt (the human summary) into `out`.
    pub fn write(&self, out: &Path) -> Result<(), BridgeError> {
        std::fs::create_dir_all(out).map_err(io_err(out.display().to_string()))?;
        let json = serde_json::to_string_pretty(self)
            .map_err(|e| BridgeError::Config(format!("summary: {e}")))?;
        let p = out.join("summary.json");
        std::fs::write(&p, json + "\n").map_err(io_err(p.display().to_string()))?;
        let p = out.join("summary.txt");
        std::fs::write(&p, self.human()).map_err(io_err(p.display().to_string()))?;
        Ok(())
    }

    pub fn human(&self) -> String {
        let mut s = format!(
            "mavlink bridge: {}{} periods ({:.1} s in {:.1} s of loop){}\n",
            match self.bringup_ms {
                Some(ms) => format!("bring-up {ms} ms, "),
                None => "bring-up not complete, ".to_string(),
            },
            self.periods,
            self.core.duration_s,
            self.core.wall_s,
            match &self.failed {
                Some(f) => format!(", failed: {f}"),
                None => String::new(),
            }
        );
        for u in [&self.leader, &self.follower].into_iter().flatten() {
            s += &format!(
                "  {:8} {}: commands {} applied, {} missing, {} rejected; setpoints sent {}, \
                 torque frames {}; rx hb {} att {} pos {} joints {} wrench {} (bad: mavlink crc {}, \
                 malformed {}, unsigned {}, bad signature {}; telemetry {}, joints {}, wrench {}); \
                 saturated {} periods\n",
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
                u.mavlink_bad_crc,
                u.mavlink_malformed,
                u.mavlink_unsigned,
                u.mavlink_bad_signature,
                u.telemetry_rejected,
                u.joints_rejected,
                u.wrench_rejected,
                u.saturated_periods
            );
            if !u.bringup_commands.is_empty() {
                s += &format!(
                    "  {:8} bring-up: {}\n",
                    u.role,
                    commands_line(&u.bringup_commands)
                );
            }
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

/// `MAV_CMD_DO_SET_MODE(OFFBOARD) TEMPORARILY_REJECTED, ACCEPTED; ...`: each command with the
/// answer to each attempt.
fn commands_line(cmds: &[CommandLog]) -> String {
    let each: Vec<String> = cmds
        .iter()
        .map(|c| {
            let answers: Vec<&str> = c
                .attempts
                .iter()
                .map(|a| a.answer.trim_start_matches("MAV_RESULT_"))
                .collect();
            format!("{} {}", c.command, answers.join(", "))
        })
        .collect();
    each.join("; ")
}
