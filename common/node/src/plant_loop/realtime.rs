//! The plant side's realtime loop: a fixed-rate loop on the shared CLOCK_MONOTONIC grid that
//! applies whatever answered the previous state (latest value, never waiting), started only
//! once every controller has answered the first state.

use anyhow::{bail, Result};

use super::{Loop, Outcome};
use crate::{self as ipc, Poller};
use uam_msg::{CommandV1, Role};
use uam_rt::{now_ns, Divergence, DivergenceReason, MonotonicClock, Pacer, RoleName};
use uam_tick::TickOutcome;

/// What the loop knows of each role's answers across ticks.
struct Answers {
    /// The newest state each role has answered (the deadline check).
    answered: [Option<u64>; 2],
    /// When each role's last valid command arrived (the peer timeout).
    last_ns: [u64; 2],
    /// Whether an invalid command arrived this tick (the divergence's reason).
    rejected: [bool; 2],
}

impl Loop<'_> {
    /// Publishes state 0 and waits for every controller's answer before the pacer starts
    /// (tick 0 applies them), then each tick applies the newest commands and publishes the
    /// next state. The controllers run on the same grid at an offset.
    pub(super) fn realtime(&mut self) -> Result<Outcome> {
        let first = self.ports.first();
        let mut states = self.backend.begin_tick()?;
        let mut due = states[first].seq;
        let mut sim_t = states[first].sim_time_ns;
        self.publish(&mut states, self.last(0))?;
        let Some(mut cmds) = self.first_answers(due)? else {
            return Ok(Outcome::Signal);
        };
        let mut ans = Answers {
            answered: cmds.map(|c| c.map(|c| c.state_seq)),
            last_ns: [now_ns(); 2],
            rejected: [false; 2],
        };
        let period = self.backend.period_ns();
        let mut pacer = Pacer::new(MonotonicClock, period, 0, 0, self.a.p.strategy)?;
        let mut k = 0u64;
        loop {
            if ipc::stop_requested() {
                return Ok(Outcome::Signal);
            }
            let tick = pacer.wait();
            self.stats.record_tick(&tick);
            let t0 = now_ns();
            if k > 0 {
                cmds = self.newest_commands(&mut ans)?;
            }
            self.judge(due, k, sim_t, t0, &cmds, &mut ans)?;
            let ended = self.apply(cmds, k > 0)? == TickOutcome::Ended;
            k += 1;
            if ended || self.done(k) {
                self.stats.record_compute(t0, now_ns());
                return Ok(Outcome::Completed);
            }
            let mut states = self.backend.begin_tick()?;
            due = states[first].seq;
            sim_t = states[first].sim_time_ns;
            self.publish(&mut states, self.last(k))?;
            self.stats.record_compute(t0, now_ns());
            self.show(false);
        }
    }

    /// Every served controller's answer to the first state, waited for (bounded by the peer
    /// timeout, as a silent peer is in the loop): a controller still starting up would
    /// otherwise miss the first ticks, and its partner would start off a held vehicle (the
    /// follower tares its force sensor on the first state it sees). `None` on a stop request.
    fn first_answers(&mut self, seq: u64) -> Result<Option<[Option<CommandV1>; 2]>> {
        let timeout_ms = self.a.p.peer_timeout_ms;
        let mut poll = Poller::new(self.a.p.spin_us * 1000, ipc::LOCKSTEP_SLEEP_NS);
        let got = self.wait_answers(seq, now_ns() + timeout_ms * 1_000_000, &mut poll)?;
        if ipc::stop_requested() {
            return Ok(None);
        }
        if let Some(i) = (0..2).find(|&i| got[i].is_none() && self.ports.serves(i)) {
            bail!(
                "{} did not answer the first state within {:.1} s",
                Role::ALL[i].name(),
                timeout_ms as f64 / 1e3
            );
        }
        Ok(Some(got))
    }

    /// The newest valid command of each role (screened; invalid ones counted), never waiting.
    fn newest_commands(&mut self, ans: &mut Answers) -> Result<[Option<CommandV1>; 2]> {
        let mut cmds: [Option<CommandV1>; 2] = [None; 2];
        let n = self.n;
        for (i, role) in Role::ALL.into_iter().enumerate() {
            ans.rejected[i] = false;
            let Some(port) = &self.ports.command[i] else {
                continue;
            };
            let a = &mut ans.answered[i];
            let c = &mut cmds[i];
            let st = &mut self.backend.stats()[i];
            let acc = self.accepted[i];
            let received = &mut self.io.received;
            let rej = &mut ans.rejected[i];
            port.drain(|m| match m.validate(role, n, acc) {
                Err(r) => {
                    st.rejected.count(r);
                    *rej = true;
                }
                Ok(()) => {
                    *received += 1;
                    *a = Some(a.map_or(m.state_seq, |a| a.max(m.state_seq)));
                    *c = Some(*m);
                }
            })?;
            if let Some(m) = &cmds[i] {
                self.accepted[i] = Some(m.seq);
            }
        }
        Ok(cmds)
    }

    /// Tick `k`'s deadline check, first divergence and peer timeout, per served role.
    fn judge(
        &mut self,
        due: u64,
        k: u64,
        sim_t: u64,
        t0: u64,
        cmds: &[Option<CommandV1>; 2],
        ans: &mut Answers,
    ) -> Result<()> {
        let peer_ns = self.a.p.peer_timeout_ms * 1_000_000;
        for (i, role) in Role::ALL.into_iter().enumerate() {
            if !self.ports.serves(i) {
                continue;
            }
            self.stats.check_deadline(due, ans.answered[i], t0);
            let answered = cmds[i].map(|c| c.state_seq);
            if let Some(reason) = DivergenceReason::of(due, answered, ans.rejected[i]) {
                self.stats.note_divergence(Divergence {
                    tick: k,
                    sim_time_ns: sim_t,
                    role: RoleName::ALL[i],
                    reason,
                    t_ns: t0,
                });
            }
            if cmds[i].is_some() {
                ans.last_ns[i] = t0;
            } else if t0 - ans.last_ns[i] > peer_ns {
                bail!(
                    "{} has sent no command for {:.1} s (t = {:.3} s)",
                    role.name(),
                    (t0 - ans.last_ns[i]) as f64 * 1e-9,
                    sim_t as f64 * 1e-9
                );
            }
        }
        Ok(())
    }
}
