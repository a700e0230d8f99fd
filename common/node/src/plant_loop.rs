//! The plant side of the message contract, written once: iceoryx2 ports, stamping, command
//! validation, lockstep and realtime pacing, deadline checks, stale-peer detection, stats.
//! What produces the states and consumes the commands is a [`Backend`]: the simulated pair
//! and a recorded run (the `uam-plant` crate), or a hardware bridge (the `uam-bridge-mavlink`
//! crate). docs/BRIDGE.md is the contract a backend honours.

use std::io::Write;
use std::sync::atomic::Ordering;
use std::sync::Arc;

use anyhow::{bail, Context, Result};

use crate::exit::chain;
use crate::heartbeat::{self, Heartbeat};
use crate::plant_ports::{handshake, open_ports, Ports};

mod realtime;

use crate::args::LoopArgs;
use crate::live::{note_state, Live};
use crate::{self as ipc, End, IoCounters, Mode, Poller, ProcessStats};
use uam_msg::{live_flags, state_flags, CommandV1, Process, RejectCounts, Role, StateV2};
use uam_rt::{self as rt, now_ns, Divergence, DivergenceReason, LatencyStats, Metric, RoleName};
use uam_tick::{Backend, TickOutcome};

/// Why the loop ended.
enum Outcome {
    Completed,
    Signal,
    Error(anyhow::Error),
}

struct Loop<'a> {
    a: &'a LoopArgs,
    backend: &'a mut dyn Backend,
    ports: Ports,
    stats: LatencyStats,
    io: IoCounters,
    ticks: Option<u64>,
    n: usize,
    /// `seq` of the newest command accepted per role: every received command is screened
    /// against it, so an invalid one (a rogue writer's NaN, a replayed seq) is counted in the
    /// summary and can never displace the real command of a tick.
    accepted: [Option<u64>; 2],
    beat: Arc<Heartbeat>,
    /// The stats service, and the newest states published (their poses go into it).
    live: Live,
    newest: [StateV2; 2],
}

impl Loop<'_> {
    fn last(&self, k: u64) -> bool {
        self.ticks.is_some_and(|t| k + 1 == t)
    }

    fn done(&self, k: u64) -> bool {
        self.ticks.is_some_and(|t| k >= t)
    }

    fn publish(&mut self, states: &mut [StateV2; 2], last: bool) -> Result<()> {
        let stamp = now_ns();
        for (i, s) in states.iter_mut().enumerate() {
            let Some(tx) = &self.ports.state[i] else {
                continue;
            };
            if last {
                s.flags |= state_flags::LAST;
            }
            s.stamp_pub_ns = stamp;
            tx.send(s)?;
            self.io.sent += 1;
        }
        self.newest = *states;
        Ok(())
    }

    /// Publishes the live figures when due (every tick: one comparison) or at the end.
    fn show(&mut self, ended: bool) {
        let now = now_ns();
        if !(ended || self.live.due(now)) {
            return;
        }
        let mut io = self.io;
        let mut rejected = RejectCounts::default();
        let st = *self.backend.stats();
        for (i, p) in st.iter().enumerate() {
            rejected.rejected_non_finite += p.rejected.rejected_non_finite;
            rejected.rejected_magnitude += p.rejected.rejected_magnitude;
            rejected.rejected_sequence += p.rejected.rejected_sequence;
            rejected.rejected_header += p.rejected.rejected_header;
            let u = self.live.uam(i);
            note_state(u, &self.newest[i]);
            u.flags = (u.flags & !live_flags::FAILSAFE)
                | if self.newest[i].flags & state_flags::FAILSAFE != 0 {
                    live_flags::FAILSAFE
                } else {
                    0
                };
            u.failsafe_entries = p.failsafe_entries;
            u.failsafe_periods = p.failsafe_periods;
            u.saturated_periods = p.saturated_periods;
            u.missing = p.missing;
        }
        io.rejected = rejected;
        let ticks = self.beat.ticks.load(Ordering::Relaxed);
        let sim = self.newest[self.ports.first()].sim_time_ns;
        self.live
            .publish(now, ticks, sim, &mut self.stats, &io, ended);
    }

    /// Applies one tick's commands; `timed`: their latencies go into the report (not those of
    /// the first answers, which the realtime loop waits for before its clock starts).
    fn apply(&mut self, cmds: [Option<CommandV1>; 2], timed: bool) -> Result<TickOutcome> {
        let t = now_ns();
        for c in cmds.iter().flatten().filter(|_| timed) {
            self.stats
                .record_span(Metric::IpcCommand, c.stamp_pub_ns, t);
            self.stats
                .record_span(Metric::SensorToActuation, c.stamp_state_pub_ns, t);
        }
        self.beat.ticks.fetch_add(1, Ordering::Relaxed);
        self.backend.end_tick([cmds[0].as_ref(), cmds[1].as_ref()])
    }

    fn run(&mut self) -> Outcome {
        let r = match self.a.p.mode {
            Mode::Lockstep => self.lockstep(),
            Mode::Realtime => self.realtime(),
        };
        r.unwrap_or_else(Outcome::Error)
    }

    /// The plant is the clock: publish, wait (bounded) for both answers to this very state,
    /// apply, repeat. Deterministic: the run is bit-identical to `uam sim`.
    fn lockstep(&mut self) -> Result<Outcome> {
        let answer_ns = self.a.answer_timeout_ms * 1_000_000;
        let peer_ns = self.a.p.peer_timeout_ms * 1_000_000;
        let mut poll = Poller::new(self.a.p.spin_us * 1000, ipc::LOCKSTEP_SLEEP_NS);
        let mut last_answer = [now_ns(); 2];
        let mut k = 0u64;
        while !self.done(k) {
            if ipc::stop_requested() {
                return Ok(Outcome::Signal);
            }
            let t0 = now_ns();
            let mut states = self.backend.begin_tick()?;
            let seq = states[self.ports.first()].seq;
            self.publish(&mut states, self.last(k))?;
            let got = self.wait_answers(seq, now_ns() + answer_ns, &mut poll)?;
            let t_ans = now_ns();
            for (i, g) in got.iter().enumerate() {
                if !self.ports.serves(i) {
                    continue;
                }
                if g.is_none() {
                    // Applied without its answer: from here on the run is not deterministic.
                    self.stats.note_divergence(Divergence {
                        tick: k,
                        sim_time_ns: states[0].sim_time_ns,
                        role: RoleName::ALL[i],
                        reason: DivergenceReason::Missed,
                        t_ns: t_ans,
                    });
                }
                if g.is_some() {
                    last_answer[i] = t_ans;
                } else if t_ans - last_answer[i] > peer_ns {
                    bail!(
                        "{} has not answered for {:.1} s (no command for state {seq}, t = {:.3} s)",
                        Role::ALL[i].name(),
                        (t_ans - last_answer[i]) as f64 * 1e-9,
                        states[0].sim_time_ns as f64 * 1e-9
                    );
                }
            }
            let tick = self.apply(got, true)?;
            self.stats.record_compute(t0, now_ns());
            self.show(false);
            if tick == TickOutcome::Ended {
                break;
            }
            k += 1;
        }
        Ok(Outcome::Completed)
    }

    /// Drains role `i`'s commands (each screened) until the one answering state `seq`.
    fn take_answer(&mut self, i: usize, seq: u64, got: &mut Option<CommandV1>) -> Result<()> {
        let (Some(port), None) = (&self.ports.command[i], &got) else {
            return Ok(());
        };
        let n = self.n;
        let late = &mut self.io.late_answers;
        let received = &mut self.io.received;
        let st = &mut self.backend.stats()[i];
        let acc = &mut self.accepted[i];
        port.drain(|c| match c.validate(Role::ALL[i], n, *acc) {
            Err(r) => st.rejected.count(r),
            Ok(()) if c.state_seq == seq => {
                *received += 1;
                *got = Some(*c);
                *acc = Some(c.seq);
            }
            Ok(()) => *late += 1,
        })?;
        Ok(())
    }

    /// Every served role's answer to state `seq`, waiting (yield, then sleep) until each has
    /// answered, `deadline` or a stop request; a role that has not answered is `None`.
    fn wait_answers(
        &mut self,
        seq: u64,
        deadline: u64,
        poll: &mut Poller,
    ) -> Result<[Option<CommandV1>; 2]> {
        let mut got: [Option<CommandV1>; 2] = [None; 2];
        poll.reset();
        loop {
            for (i, g) in got.iter_mut().enumerate() {
                self.take_answer(i, seq, g)?;
            }
            let pending = (0..2).find(|&i| got[i].is_none() && self.ports.serves(i));
            let Some(waiting) = pending.and_then(|i| self.ports.command[i].as_ref()) else {
                return Ok(got);
            };
            if now_ns() >= deadline || ipc::stop_requested() {
                return Ok(got);
            }
            poll.idle(Some(waiting), deadline);
        }
    }
}

/// Serves `backend` on the instance's four services until the backend's run ends, a signal
/// arrives or a peer is lost; then finishes the backend's outputs and writes the stats file.
/// `process` is this binary's name (the iceoryx2 node name, and the prefix of its messages).
pub fn serve(process: &str, a: &LoopArgs, backend: &mut dyn Backend) -> Result<End> {
    ipc::install_signal_handlers();
    if a.p.mode == Mode::Lockstep && !backend.lockstep_ok() {
        bail!(
            "the {} backend runs in realtime only (it cannot wait for the controllers)",
            backend.name()
        );
    }
    std::fs::create_dir_all(&a.out).with_context(|| format!("{}", a.out.display()))?;
    let (node, cleaned) = ipc::node(&a.p.instance, process)?;
    if cleaned > 0 {
        errln!(
            "{process}: removed {cleaned} dead iceoryx2 node(s) of instance {}",
            a.p.instance
        );
    }
    let ports = open_ports(&node, a, backend)?;
    // The launcher's heartbeat: a thread (normal scheduling, started before the loop goes
    // FIFO) prints the loop's tick count twice a second; the loop only bumps an atomic.
    let beat = Arc::new(Heartbeat::default());
    let beater = heartbeat::spawn(Arc::clone(&beat));
    // Before the RT knobs, like the data ports (see the controller loop).
    let live = Live::new(
        &node,
        &a.p.instance,
        Process::Plant,
        a.p.mode,
        backend.period_ns(),
        backend.n_joints(),
        process,
    );
    let knobs = a.p.knobs(80);
    let applied = rt::apply(&knobs);
    for k in applied.iter().filter(|k| !k.applied) {
        errln!("{process}: warning: {k}");
    }
    outln!("ready {process} {}", std::process::id());
    let _ = std::io::stdout().flush();

    let mut lp = Loop {
        a,
        ticks: backend.ticks(),
        n: backend.n_joints(),
        stats: LatencyStats::new("plant", backend.period_ns())
            .on_cpu(rt::pinned_cpu(&knobs, &applied)),
        backend,
        ports,
        io: IoCounters::default(),
        accepted: [None; 2],
        beat: Arc::clone(&beat),
        live,
        newest: [StateV2::ZERO; 2],
    };
    let stop = start_and_run(&mut lp, a);
    lp.show(true);
    // Finish the outputs whatever happened: the CSV is complete lines, the summary is written.
    beat.done.store(true, Ordering::Relaxed);
    let _ = beater.join();
    let end = finish(&mut lp, &stop);
    if let Some(path) = &a.p.stats {
        let ps = ProcessStats {
            process: "plant",
            mode: a.p.mode,
            end: end.clone(),
            counters: lp.io,
            knobs: &applied,
            latency: Default::default(),
        };
        if let Err(e) = ipc::write_stats(path, &ps, &lp.stats) {
            errln!("{process}: writing stats: {e}");
        }
    }
    if let End::Failed(e) = &end {
        bail!("{e}");
    }
    Ok(end)
}

/// The controllers' handshake, the backend's bring-up, the services listing, then the loop.
fn start_and_run(lp: &mut Loop, a: &LoopArgs) -> Outcome {
    match handshake(&lp.ports, a.p.startup_timeout_ms) {
        Err(e) => Outcome::Error(e),
        Ok(false) => Outcome::Signal,
        Ok(true) => match lp.backend.start(a.p.startup_timeout_ms * 1_000_000) {
            Err(e) => Outcome::Error(e.context(format!("{} bring-up", lp.backend.name()))),
            Ok(()) => {
                let listed = match &a.services {
                    Some(path) => ipc::list_services(&a.p.instance)
                        .map_err(anyhow::Error::from)
                        .and_then(|l| ipc::write_json(path, &l).map_err(anyhow::Error::msg)),
                    None => Ok(()),
                };
                match listed {
                    Ok(()) => lp.run(),
                    Err(e) => Outcome::Error(e),
                }
            }
        },
    }
}

/// The backend's outputs, whatever stopped the loop, and how the run ended.
fn finish(lp: &mut Loop, stop: &Outcome) -> End {
    let failed = match stop {
        Outcome::Error(e) => Some(chain(e)),
        _ => None,
    };
    let finished = lp.backend.finish(&lp.a.out, failed.as_deref());
    let end = match (stop, &finished) {
        (Outcome::Error(e), _) => End::Failed(chain(e)),
        (_, Err(e)) => End::Failed(chain(e)),
        (Outcome::Signal, _) => End::Stopped,
        (Outcome::Completed, _) => End::Completed,
    };
    lp.io.rows_dropped = lp.backend.rows_dropped();
    end
}
