//! `/diagnostics`: one `DiagnosticStatus` per loop of the run, from its stats service
//! (`uam/<instance>/<process>/stats`, 5 Hz), and one for the bridge's setpoints. A loop that
//! missed a deadline or overran is WARN; one whose stats stopped arriving is STALE.

use uam_msg::{stats_flags, Process, StatsV1};

use crate::msgs::{DiagnosticStatus, KeyValue};
use crate::screen::Counts;

pub const OK: u8 = 0;
pub const WARN: u8 = 1;
pub const STALE: u8 = 3;

/// Stats older than this (CLOCK_MONOTONIC), ns, are stale.
const STALE_NS: u64 = 2_000_000_000;

fn kv(key: &str, value: impl ToString) -> KeyValue {
    KeyValue {
        key: key.into(),
        value: value.to_string(),
    }
}

/// The status of one loop; `None` before its first stats message.
pub fn loop_status(
    p: Process,
    s: Option<&StatsV1>,
    now_ns: u64,
    hardware_id: &str,
) -> DiagnosticStatus {
    let name = format!("uam/{} loop", p.name());
    let Some(s) = s else {
        return DiagnosticStatus {
            level: STALE,
            name,
            message: "no stats yet".into(),
            hardware_id: hardware_id.into(),
            values: vec![],
        };
    };
    let ended = s.flags & stats_flags::ENDED != 0;
    let misses = s.deadline_misses + s.overruns + s.skipped_cycles;
    let (level, message) = if ended {
        (STALE, "loop ended".to_string())
    } else if now_ns.saturating_sub(s.stamp_pub_ns) > STALE_NS {
        (STALE, "stats stopped arriving".to_string())
    } else if misses > 0 {
        (
            WARN,
            format!("{misses} deadline misses, overruns or skipped cycles"),
        )
    } else {
        (OK, "every deadline met".to_string())
    };
    DiagnosticStatus {
        level,
        name,
        message,
        hardware_id: hardware_id.into(),
        values: vec![
            kv("period_ns", s.period_ns),
            kv("ticks", s.ticks),
            kv("lateness_p99_ns", s.lateness.p99_ns),
            kv("lateness_max_ns", s.lateness.max_ns),
            kv("compute_p99_ns", s.compute.p99_ns),
            kv("compute_max_ns", s.compute.max_ns),
            kv("deadline_checks", s.deadline_checks),
            kv("deadline_misses", s.deadline_misses),
            kv("overruns", s.overruns),
            kv("skipped_cycles", s.skipped_cycles),
            kv("rejected", s.rejected.iter().sum::<u64>()),
        ],
    }
}

/// The bridge's own status: the setpoints it took and refused.
pub fn setpoint_status(c: &Counts, hardware_id: &str) -> DiagnosticStatus {
    counts_status("uam/ros2 setpoints", c, hardware_id)
}

/// The timed paths accepted and refused, by reason.
pub fn path_status(c: &Counts, hardware_id: &str) -> DiagnosticStatus {
    counts_status("uam/ros2 paths", c, hardware_id)
}

fn counts_status(name: &str, c: &Counts, hardware_id: &str) -> DiagnosticStatus {
    let refused = c.refused();
    DiagnosticStatus {
        level: if refused > 0 { WARN } else { OK },
        name: name.into(),
        message: format!("{} accepted, {refused} refused", c.accepted),
        hardware_id: hardware_id.into(),
        values: vec![
            kv("accepted", c.accepted),
            kv("refused", refused),
            kv("refused_frame", c.refused_frame),
            kv("refused_non_finite", c.refused_non_finite),
            kv("refused_quaternion", c.refused_quaternion),
            kv("refused_stale", c.refused_stale),
            kv("refused_jump", c.refused_jump),
            kv("refused_shape", c.refused_shape),
            kv("refused_path", c.refused_path),
        ],
    }
}
