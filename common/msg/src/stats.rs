//! Live figures of one process, for monitors (`uam top`) and third-party clients: service
//! `uam/<instance>/<process>/stats` (`plant`, `leader`, `follower`), a few times a second.
//! Published from the counters the loop keeps anyway; nothing reads it back into the run.

#[cfg(feature = "iceoryx2")]
use iceoryx2::prelude::ZeroCopySend;

use crate::{limits, Reject, Role, MAX_JOINTS};

/// Which process a [`StatsV1`] comes from (its `process` field).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u32)]
pub enum Process {
    Plant = 0,
    Leader = 1,
    Follower = 2,
}

impl Process {
    pub const ALL: [Process; 3] = [Process::Plant, Process::Leader, Process::Follower];
    /// The `<process>` part of the service name.
    pub fn name(self) -> &'static str {
        match self {
            Process::Plant => "plant",
            Process::Leader => "leader",
            Process::Follower => "follower",
        }
    }
    pub fn of_role(r: Role) -> Process {
        match r {
            Role::Leader => Process::Leader,
            Role::Follower => Process::Follower,
        }
    }
}

/// Bits of [`UamLiveV1::flags`].
pub mod live_flags {
    /// The plant holds this UAM in failsafe now (plant), or the controller sends HOLD
    /// commands now (its input is stale).
    pub const FAILSAFE: u32 = 1;
    /// The figures below are filled (the plant fills both UAMs, a controller its own).
    pub const VALID: u32 = 2;
}

/// One UAM as the publishing process sees it.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "iceoryx2", derive(ZeroCopySend))]
#[repr(C)]
pub struct UamLiveV1 {
    pub flags: u32,
    pub _pad: u32,
    /// Times entered failsafe (plant) / stale-input entries (controller), and periods in it.
    pub failsafe_entries: u64,
    pub failsafe_periods: u64,
    /// Periods the mixer limited the command (plant), total and in the last window.
    pub saturated_periods: u64,
    pub saturated_window: u64,
    /// Periods with no fresh command (plant).
    pub missing: u64,
    /// The newest state: UAV position (world, m), attitude (w, x, y, z), gripper wrench
    /// [force (N); torque (N m)], joint angles (rad).
    pub position: [f64; 3],
    pub quaternion: [f64; 4],
    pub wrench: [f64; 6],
    pub q: [f64; MAX_JOINTS],
}

/// p50, p99 and max of a metric over the last window, ns (all 0 when `n` is 0).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
#[cfg_attr(feature = "iceoryx2", derive(ZeroCopySend))]
#[repr(C)]
pub struct WindowV1 {
    pub n: u64,
    pub p50_ns: u64,
    pub p99_ns: u64,
    pub max_ns: u64,
}

/// Bits of [`StatsV1::flags`].
pub mod stats_flags {
    /// The process runs lockstep (else realtime).
    pub const LOCKSTEP: u32 = 1;
    /// The process's loop has ended (the last message of the run).
    pub const ENDED: u32 = 2;
}

/// Live figures of one process: service `uam/<instance>/<process>/stats`.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "iceoryx2", derive(ZeroCopySend), type_name("uam_stats_v1"))]
#[repr(C)]
pub struct StatsV1 {
    /// Message counter of this publisher, strictly increasing.
    pub seq: u64,
    /// CLOCK_MONOTONIC when published.
    pub stamp_pub_ns: u64,
    /// CLOCK_MONOTONIC when the loop started.
    pub start_ns: u64,
    /// Simulated time of the newest state (plant) or state answered (controller), ns.
    pub sim_time_ns: u64,
    pub period_ns: u64,
    /// Span the window figures cover, ns (about one second).
    pub window_ns: u64,
    /// [`Process`] as u32.
    pub process: u32,
    pub pid: u32,
    pub flags: u32,
    pub n_joints: u32,
    /// Loop ticks done (plant) / states answered (controller).
    pub ticks: u64,
    /// Wake-up lateness and compute of the loop over the window.
    pub lateness: WindowV1,
    pub compute: WindowV1,
    /// Whole-run counters of the loop (see `uam_rt::LatencyCounters`).
    pub cycles: u64,
    pub overruns: u64,
    pub skipped_cycles: u64,
    pub event_timeouts: u64,
    /// Plant: commands due at a tick, and those missing (deadline misses).
    pub deadline_checks: u64,
    pub deadline_misses: u64,
    /// Lateness or compute past the late threshold (candidates of "our" misses).
    pub late_wakes: u64,
    pub long_computes: u64,
    /// Messages sent and accepted.
    pub sent: u64,
    pub received: u64,
    /// Received messages rejected by validation: non-finite, magnitude, sequence, header.
    pub rejected: [u64; 4],
    /// Indexed by [`Role`]: the plant fills both, a controller its own.
    pub uam: [UamLiveV1; 2],
}

impl UamLiveV1 {
    pub const ZERO: UamLiveV1 = UamLiveV1 {
        flags: 0,
        _pad: 0,
        failsafe_entries: 0,
        failsafe_periods: 0,
        saturated_periods: 0,
        saturated_window: 0,
        missing: 0,
        position: [0.0; 3],
        quaternion: [1.0, 0.0, 0.0, 0.0],
        wrench: [0.0; 6],
        q: [0.0; MAX_JOINTS],
    };
}

impl StatsV1 {
    pub const ZERO: StatsV1 = StatsV1 {
        seq: 0,
        stamp_pub_ns: 0,
        start_ns: 0,
        sim_time_ns: 0,
        period_ns: 0,
        window_ns: 0,
        process: 0,
        pid: 0,
        flags: 0,
        n_joints: 0,
        ticks: 0,
        lateness: WindowV1 {
            n: 0,
            p50_ns: 0,
            p99_ns: 0,
            max_ns: 0,
        },
        compute: WindowV1 {
            n: 0,
            p50_ns: 0,
            p99_ns: 0,
            max_ns: 0,
        },
        cycles: 0,
        overruns: 0,
        skipped_cycles: 0,
        event_timeouts: 0,
        deadline_checks: 0,
        deadline_misses: 0,
        late_wakes: 0,
        long_computes: 0,
        sent: 0,
        received: 0,
        rejected: [0; 4],
        uam: [UamLiveV1::ZERO; 2],
    };

    pub fn process(&self) -> Option<Process> {
        Process::ALL.into_iter().find(|p| *p as u32 == self.process)
    }

    /// Checks a received stats message: from `process`, a known joint count, ordered window
    /// figures, finite and sane poses, and a `seq` above `last_seq`. A monitor shows only
    /// messages that pass, so a rogue writer cannot make it print garbage.
    pub fn validate(&self, process: Process, last_seq: Option<u64>) -> Result<(), Reject> {
        if self.process != process as u32 || self.n_joints as usize > MAX_JOINTS {
            return Err(Reject::Header);
        }
        if let Some(last) = last_seq {
            if self.seq <= last {
                return Err(Reject::Sequence);
            }
        }
        for w in [&self.lateness, &self.compute] {
            if !(w.p50_ns <= w.p99_ns && w.p99_ns <= w.max_ns) {
                return Err(Reject::Magnitude);
            }
        }
        for u in &self.uam {
            crate::all_below(&u.position, limits::POSITION_M)?;
            crate::all_below(&u.quaternion, 1.0 + 1e-6)?;
            crate::all_below(&u.wrench, limits::WRENCH)?;
            crate::all_below(&u.q, limits::JOINT_RAD)?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn stats_reject_wrong_process_disordered_window_and_nan_pose() {
        // The size docs/BRIDGE.md gives third-party clients.
        assert_eq!(std::mem::size_of::<StatsV1>(), 648);
        let mut s = StatsV1 {
            seq: 3,
            process: Process::Plant as u32,
            n_joints: 2,
            ..StatsV1::ZERO
        };
        assert!(s.validate(Process::Plant, Some(2)).is_ok());
        assert_eq!(s.validate(Process::Leader, None), Err(Reject::Header));
        assert_eq!(s.validate(Process::Plant, Some(3)), Err(Reject::Sequence));
        s.compute = WindowV1 {
            n: 5,
            p50_ns: 10,
            p99_ns: 5,
            max_ns: 20,
        };
        assert_eq!(s.validate(Process::Plant, None), Err(Reject::Magnitude));
        s.compute.p99_ns = 15;
        assert!(s.validate(Process::Plant, None).is_ok());
        s.uam[1].position[2] = f64::NAN;
        assert_eq!(s.validate(Process::Plant, None), Err(Reject::NonFinite));
    }
}
