//! The subscribing side of the stats services: one iceoryx2 node (`uam-top`) with a subscriber
//! per process; each poll keeps the newest message that validates.

use anyhow::{Context, Result};
use uam_msg::{stats_flags, Process, StatsV1};
use uam_node::{node, stats_service_name, Ipc, Rx};

/// The newest valid message of one process, and when it arrived.
#[derive(Debug, Clone, Copy)]
pub struct Seen {
    pub msg: StatsV1,
    /// CLOCK_MONOTONIC at receipt.
    pub at_ns: u64,
}

pub struct Feed {
    pub instance: String,
    _node: iceoryx2::node::Node<Ipc>,
    rx: [Rx<StatsV1>; 3],
    /// Indexed by [`Process`].
    pub seen: [Option<Seen>; 3],
    /// Messages that failed validation (a rogue writer, a foreign build).
    pub rejected: u64,
    /// The run's processes beside the loops (uam-ros2, gateways): name and pid, from the
    /// launcher's entry (they publish no stats).
    pub beside: Vec<(String, u32)>,
}

/// A process silent this long is shown as stale.
pub const STALE_NS: u64 = 1_500_000_000;

impl Feed {
    pub fn open(instance: &str) -> Result<Feed> {
        let (n, _) = node(instance, "uam-top").context("opening an iceoryx2 node")?;
        let rx = |p: Process| {
            Rx::<StatsV1>::new(&n, &stats_service_name(instance, p), false)
                .with_context(|| format!("subscribing to the {} stats", p.name()))
        };
        Ok(Feed {
            instance: instance.to_string(),
            rx: [
                rx(Process::Plant)?,
                rx(Process::Leader)?,
                rx(Process::Follower)?,
            ],
            _node: n,
            seen: [None; 3],
            rejected: 0,
            beside: Vec::new(),
        })
    }

    /// Takes whatever arrived (non-blocking). Returns whether anything new came.
    pub fn poll(&mut self) -> Result<bool> {
        let now = uam_rt::now_ns();
        let mut fresh = false;
        for (i, p) in Process::ALL.into_iter().enumerate() {
            let seen = &mut self.seen[i];
            let rejected = &mut self.rejected;
            self.rx[i].drain(|m| {
                match m.validate(
                    p,
                    seen.map(|s| s.msg.seq).filter(|_| m.pid == seen_pid(seen)),
                ) {
                    Ok(()) => {
                        *seen = Some(Seen {
                            msg: *m,
                            at_ns: now,
                        });
                        fresh = true;
                    }
                    Err(_) => *rejected += 1,
                }
            })?;
        }
        Ok(fresh)
    }

    /// Whether every process that was seen has ended or gone silent (the run is over).
    pub fn ended(&self, now_ns: u64) -> bool {
        self.seen.iter().any(Option::is_some)
            && self.seen.iter().flatten().all(|s| {
                s.msg.flags & stats_flags::ENDED != 0 || now_ns.saturating_sub(s.at_ns) > STALE_NS
            })
    }
}

/// The pid of the process seen so far (a restarted process starts its `seq` over).
fn seen_pid(seen: &Option<Seen>) -> u32 {
    seen.map_or(0, |s| s.msg.pid)
}
