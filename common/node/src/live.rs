//! The stats service of a process, `uam/<instance>/<process>/stats`: a few times a second the
//! loop publishes its live figures ([`StatsV1`]) from the counters it keeps anyway. Between two
//! publications the loop pays one clock comparison per tick; a publication is a sweep of the
//! fixed live windows and one shared-memory sample (no allocation, no wait). A monitor is
//! optional: a service that cannot be opened is a warning, a failed send is counted and
//! ignored, and the run goes on either way.

use uam_msg::{live_flags, stats_flags, Process, StatsV1, UamLiveV1, WindowV1};
use uam_rt::{LatencyStats, WindowSummary};

use crate::stats_file::IoCounters;
use crate::transport::{Ipc, Tx};
use crate::wait::Mode;

/// Publications per second; the live window spans `SLOTS` of them (about one second).
pub const RATE_HZ: u64 = 5;
const EVERY_NS: u64 = 1_000_000_000 / RATE_HZ;

/// `uam/<instance>/<process>/stats`.
pub fn stats_service_name(instance: &str, p: Process) -> String {
    format!("uam/{instance}/{}/stats", p.name())
}

/// The publishing side, owned by a loop.
pub struct Live {
    tx: Option<Tx<StatsV1>>,
    msg: StatsV1,
    next_ns: u64,
    /// Rotation stamps of the window's slots: the span the figures cover.
    slot_start: [u64; uam_rt::SLOTS],
    slot: usize,
    /// `saturated_periods` at the previous publication, per UAM.
    prev_saturated: [u64; 2],
    /// Sends that failed (ignored).
    pub send_errors: u64,
}

fn window(w: WindowSummary) -> WindowV1 {
    WindowV1 {
        n: w.n,
        p50_ns: w.p50_ns,
        p99_ns: w.p99_ns,
        max_ns: w.max_ns,
    }
}

impl Live {
    /// Opens the service; on failure warns on stderr (prefixed `who`) and publishes nothing.
    pub fn new(
        node: &iceoryx2::node::Node<Ipc>,
        instance: &str,
        p: Process,
        mode: Mode,
        period_ns: u64,
        n_joints: usize,
        who: &str,
    ) -> Live {
        let tx = match Tx::new(node, &stats_service_name(instance, p), false) {
            Ok(tx) => Some(tx),
            Err(e) => {
                errln!("{who}: warning: no live stats ({e})");
                None
            }
        };
        let now = uam_rt::now_ns();
        Live {
            tx,
            msg: StatsV1 {
                process: p as u32,
                pid: std::process::id(),
                flags: if mode == Mode::Lockstep {
                    stats_flags::LOCKSTEP
                } else {
                    0
                },
                period_ns,
                n_joints: n_joints as u32,
                start_ns: now,
                ..StatsV1::ZERO
            },
            next_ns: now + EVERY_NS,
            slot_start: [now; uam_rt::SLOTS],
            slot: 0,
            prev_saturated: [0; 2],
            send_errors: 0,
        }
    }

    /// Whether a publication is due at `now_ns` (one comparison: call it every tick).
    #[inline]
    pub fn due(&self, now_ns: u64) -> bool {
        now_ns >= self.next_ns && self.tx.is_some()
    }

    /// The message being built: the loop writes its per-UAM figures here before
    /// [`Live::publish`] (a copy of the newest states' pose fields, at most per publication).
    pub fn uam(&mut self, i: usize) -> &mut UamLiveV1 {
        &mut self.msg.uam[i]
    }

    /// Publishes the loop's figures at `now_ns` and starts a new slot of its live window.
    /// `ticks`: loop ticks (plant) or states answered (controller); `ended`: the last one.
    pub fn publish(
        &mut self,
        now_ns: u64,
        ticks: u64,
        sim_time_ns: u64,
        stats: &mut LatencyStats,
        io: &IoCounters,
        ended: bool,
    ) {
        let Some(tx) = &self.tx else { return };
        let live = stats.live_summary();
        let c = stats.counters();
        let m = &mut self.msg;
        m.seq += 1;
        m.ticks = ticks;
        m.sim_time_ns = sim_time_ns;
        m.window_ns = now_ns.saturating_sub(self.slot_start[(self.slot + 1) % uam_rt::SLOTS]);
        m.lateness = window(live.lateness);
        m.compute = window(live.compute);
        m.late_wakes = live.late_wakes;
        m.long_computes = live.long_computes;
        m.cycles = c.cycles;
        m.overruns = c.overruns;
        m.skipped_cycles = c.skipped_cycles;
        m.event_timeouts = c.event_timeouts;
        m.deadline_checks = c.deadline_checks;
        m.deadline_misses = c.deadline_misses;
        m.sent = io.sent;
        m.received = io.received;
        let r = &io.rejected;
        m.rejected = [
            r.rejected_non_finite,
            r.rejected_magnitude,
            r.rejected_sequence,
            r.rejected_header,
        ];
        for (u, prev) in m.uam.iter_mut().zip(self.prev_saturated.iter_mut()) {
            u.saturated_window = u.saturated_periods.saturating_sub(*prev);
            *prev = u.saturated_periods;
        }
        if ended {
            m.flags |= stats_flags::ENDED;
        }
        m.stamp_pub_ns = uam_rt::now_ns();
        if tx.send(m).is_err() {
            self.send_errors += 1;
        }
        stats.rotate_live();
        self.slot = (self.slot + 1) % uam_rt::SLOTS;
        self.slot_start[self.slot] = now_ns;
        self.next_ns = now_ns + EVERY_NS;
    }
}

/// Copies a state's pose fields into a [`UamLiveV1`] (marks it valid).
pub fn note_state(u: &mut UamLiveV1, s: &uam_msg::StateV2) {
    u.flags |= live_flags::VALID;
    u.position = s.position;
    u.quaternion = s.quaternion;
    u.wrench = s.wrench;
    u.q = s.q;
}
