//! Where a realtime run stops reproducing lockstep.
//!
//! In simulated time the realtime plant applies, at each tick, the command answering the state
//! it published one period before, exactly as lockstep does after waiting for it. So the two
//! runs are the same run until the first tick whose command was not that answer: missed
//! (nothing arrived), stale (only an answer to an older state arrived) or rejected (only
//! invalid commands arrived). That tick is recorded once, by the plant-side loop.

use serde::{Deserialize, Serialize};

/// Why the command applied at a tick was not the answer to the tick's state.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum DivergenceReason {
    /// No command arrived since the last tick.
    Missed,
    /// Commands arrived, but the newest answered an older state.
    Stale,
    /// Only invalid commands arrived (counted as rejected).
    Rejected,
}

impl DivergenceReason {
    pub fn name(self) -> &'static str {
        match self {
            DivergenceReason::Missed => "missed",
            DivergenceReason::Stale => "stale",
            DivergenceReason::Rejected => "rejected",
        }
    }

    /// The reason for a tick whose newest valid command (if any) answered `answered`, when the
    /// state due was `due_seq`; `None` when it was the answer.
    pub fn of(due_seq: u64, answered: Option<u64>, rejected: bool) -> Option<DivergenceReason> {
        match answered {
            Some(a) if a == due_seq => None,
            Some(_) => Some(DivergenceReason::Stale),
            None if rejected => Some(DivergenceReason::Rejected),
            None => Some(DivergenceReason::Missed),
        }
    }
}

/// The first tick whose command was not the answer to the tick's state.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct Divergence {
    /// Tick index (0-based; the trajectory row of the same index is the first that may
    /// differ from lockstep).
    pub tick: u64,
    /// Simulated time of that tick's state, ns.
    pub sim_time_ns: u64,
    /// `leader` or `follower`.
    pub role: RoleName,
    pub reason: DivergenceReason,
    /// CLOCK_MONOTONIC when the plant found it (for the miss classification).
    pub t_ns: u64,
}

/// A role as the reports spell it (rt does not depend on the message crate).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum RoleName {
    Leader,
    Follower,
}

impl RoleName {
    pub const ALL: [RoleName; 2] = [RoleName::Leader, RoleName::Follower];
    pub fn name(self) -> &'static str {
        match self {
            RoleName::Leader => "leader",
            RoleName::Follower => "follower",
        }
    }
}

/// The first divergence as the launcher reports it: with the simulated time in seconds and
/// the miss class of the deadline report.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FirstDivergence {
    pub tick: u64,
    pub t_s: f64,
    pub role: RoleName,
    pub reason: DivergenceReason,
    /// `machine_stall`, `ours_late` or `ours_other` (see the deadline report).
    pub class: String,
}

impl std::fmt::Display for FirstDivergence {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "first divergence from lockstep at tick {} (t = {:.3} s): the {}'s command {} ({})",
            self.tick,
            self.t_s,
            self.role.name(),
            match self.reason {
                DivergenceReason::Missed => "was missing",
                DivergenceReason::Stale => "answered an older state",
                DivergenceReason::Rejected => "was rejected",
            },
            self.class.replace('_', " ")
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn only_the_answer_to_the_due_state_keeps_the_run_on_lockstep() {
        assert_eq!(DivergenceReason::of(7, Some(7), false), None);
        assert_eq!(DivergenceReason::of(7, Some(7), true), None);
        assert_eq!(
            DivergenceReason::of(7, Some(6), false),
            Some(DivergenceReason::Stale)
        );
        assert_eq!(
            DivergenceReason::of(7, None, false),
            Some(DivergenceReason::Missed)
        );
        assert_eq!(
            DivergenceReason::of(7, None, true),
            Some(DivergenceReason::Rejected)
        );
    }
}
