//! What the plant loop drives: a source of both UAMs' states and a sink for their commands.
//! The simulated pair, a recorded run and a hardware bridge are each one [`Backend`]; the loop
//! (IPC, stamping, validation, pacing, deadline checks) is written once, in `uam_node::serve`.

use std::path::Path;

use uam_msg::{CommandV1, StateV2};

use crate::PortStats;

/// The core every backend's `summary.json` carries (`Backend::finish` writes it), the part the
/// launcher reads: how much was run, in how long, and whether it diverged. Each backend adds
/// its own fields beside these.
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default)]
pub struct SummaryCore {
    /// Simulated (or flown) time, s.
    pub duration_s: f64,
    /// Wall time of the loop, s.
    pub wall_s: f64,
    pub diverged: bool,
}

/// What a tick's `end_tick` tells the loop.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TickOutcome {
    /// Go on with the next period.
    Continue,
    /// The backend has nothing more to give (a diverged simulation, an exhausted recording):
    /// the loop stops and finishes normally.
    Ended,
}

pub trait Backend {
    /// `sim`, `replay`, `mavlink`: named in logs and the summary.
    fn name(&self) -> &'static str;
    /// The control period the loop runs at, ns.
    fn period_ns(&self) -> u64;
    fn n_joints(&self) -> usize;
    /// Periods to run; `None` runs until stopped (hardware).
    fn ticks(&self) -> Option<u64>;
    /// Whether the backend can be the clock of a lockstep run (hardware cannot wait).
    fn lockstep_ok(&self) -> bool {
        true
    }
    /// Which UAMs (leader, follower) this process serves. A hardware bridge on one vehicle's
    /// own computer serves one: the loop then opens, waits for and publishes only that role's
    /// services, and ignores the other entry of `begin_tick`'s states.
    fn roles(&self) -> [bool; 2] {
        [true, true]
    }
    /// Bring-up before the loop (connect, handshake, arm), bounded by `timeout_ns`.
    fn start(&mut self, timeout_ns: u64) -> anyhow::Result<()> {
        let _ = timeout_ns;
        Ok(())
    }
    /// Both UAMs' states of this tick (`seq`, `sim_time_ns`, `role`, `n_joints`, `flags`, pose,
    /// joints, wrench); the loop sets `stamp_pub_ns` and the `LAST` flag. Must not block
    /// without a bound nor allocate.
    fn begin_tick(&mut self) -> anyhow::Result<[StateV2; 2]>;
    /// Commands the loop has already validated (`None`: no fresh valid command this tick; the
    /// backend applies its failsafe after `timing.stale_periods` of them, as the sim does).
    fn end_tick(&mut self, cmds: [Option<&CommandV1>; 2]) -> anyhow::Result<TickOutcome>;
    /// Per-UAM counters; the loop adds its rejects here.
    fn stats(&mut self) -> &mut [PortStats; 2];
    /// Log rows the backend dropped rather than block the loop (reported by the launcher).
    fn rows_dropped(&self) -> u64 {
        0
    }
    /// Once at the end, whatever happened: make hardware safe, flush logs, write at least
    /// `summary.json` and `summary.txt` into `out` (the launcher prints the latter).
    fn finish(&mut self, out: &Path, failed: Option<&str>) -> anyhow::Result<()>;
}
