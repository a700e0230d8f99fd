//! The controller loop of `uam-leader` and `uam-follower`, beside the plant-side loop
//! (`plant_loop`): answer each fresh state through the [`Responder`](uam_tick::Responder);
//! in realtime, a stale input gets the harness's HOLD command.

use uam_model::params::Params;
use uam_msg::Role;

use crate::args::ControllerArgs;
use crate::live::{note_state, Live};
use crate::stats_file::{write_stats, End, IoCounters, ProcessStats};
use crate::stop::{install_signal_handlers, stop_requested};
use crate::transport::{node, service_name, IpcError, Rx, Topic, Tx};
use crate::wait::{Mode, Poller, LOCKSTEP_SLEEP_NS};
use uam_msg::state_flags;
use uam_rt::{now_ns, Metric, MonotonicClock, Pacer, WaitStrategy};
use uam_tick::Responder;

/// Options of a controller process's loop.
#[derive(Debug, Clone, Copy)]
pub struct ControllerOpts {
    pub role: Role,
    pub mode: Mode,
    pub strategy: uam_rt::WaitStrategy,
    pub period_ns: u64,
    /// Realtime: phase after the plant's tick.
    pub offset_ns: u64,
    pub stale_periods: u64,
    pub n_joints: usize,
    /// No first state within this: error (the plant never came up).
    pub startup_timeout_ns: u64,
    /// No state for this long after having had some: error (the plant died or hangs).
    pub peer_timeout_ns: u64,
    /// Lockstep: how long a waiter yields before it sleeps ([`LOCKSTEP_SPIN_NS`]).
    pub spin_ns: u64,
}

impl ControllerOpts {
    /// The options both controller binaries build from their command line. The phase offset
    /// defaults to half a period after the plant's tick, or none when the plant's event wakes
    /// the controller (the expected time is then the tick itself).
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        role: Role,
        p: &uam_model::params::Params,
        mode: Mode,
        strategy: uam_rt::WaitStrategy,
        offset_us: Option<u64>,
        startup_timeout_ms: u64,
        peer_timeout_ms: u64,
        spin_us: u64,
    ) -> ControllerOpts {
        let period_ns = p.control_period_ns();
        let default_offset = if strategy == uam_rt::WaitStrategy::Event {
            0
        } else {
            period_ns / 2
        };
        ControllerOpts {
            role,
            mode,
            strategy,
            period_ns,
            offset_ns: offset_us
                .map(|u| u * 1000)
                .unwrap_or(default_offset)
                .min(period_ns - 1),
            stale_periods: p.timing.stale_periods as u64,
            n_joints: p.n_joints(),
            startup_timeout_ns: startup_timeout_ms * 1_000_000,
            peer_timeout_ns: peer_timeout_ms * 1_000_000,
            spin_ns: spin_us * 1000,
        }
    }
}

#[derive(Debug, thiserror::Error)]
pub enum LoopError {
    #[error(transparent)]
    Ipc(#[from] IpcError),
    #[error(transparent)]
    Rt(#[from] uam_rt::RtError),
    #[error("no state from the plant within {0:.1} s of start")]
    NoFirstState(f64),
    #[error("no state from the plant for {0:.1} s (last state seq {1})")]
    PlantSilent(f64, u64),
    #[error("--role {given}: this process is the {ours}")]
    WrongRole { given: String, ours: &'static str },
}

/// Validates every waiting state; the newest valid one is returned (older ones it supersedes
/// are dropped: latest value).
fn fresh_state(
    rx: &Rx<uam_msg::StateV2>,
    o: &ControllerOpts,
    last_seq: &mut Option<u64>,
    io: &mut IoCounters,
) -> Result<Option<uam_msg::StateV2>, IpcError> {
    let mut fresh = None;
    rx.drain(|s| match s.validate(o.role, o.n_joints, *last_seq) {
        Ok(()) => {
            *last_seq = Some(s.seq);
            io.received += 1;
            fresh = Some(*s);
        }
        Err(r) => io.rejected.count(r),
    })?;
    Ok(fresh)
}

/// The controller loop of `uam-leader` and `uam-follower`: answer each fresh state; in
/// realtime, a state older than `stale_periods` gets the harness's HOLD instead. Returns
/// when the plant's last state has been answered, on a stop request, or with an error.
#[allow(clippy::too_many_arguments)]
pub fn run_controller(
    ctrl: &mut dyn uam_control::Controller,
    resp: &mut Responder,
    o: &ControllerOpts,
    rx: &Rx<uam_msg::StateV2>,
    tx: &Tx<uam_msg::CommandV1>,
    stats: &mut uam_rt::LatencyStats,
    io: &mut IoCounters,
    live: &mut Live,
) -> Result<End, LoopError> {
    let start = now_ns();
    let mut l = Loop {
        ctrl,
        resp,
        o,
        rx,
        tx,
        stats,
        io,
        live,
        start,
        last_seq: None,
        last: None,
        last_fresh_ns: start,
        stale: false,
    };
    match o.mode {
        Mode::Lockstep => l.lockstep(),
        Mode::Realtime => l.realtime(),
    }
}

/// The loop's ports, law and counters, and what it knows of the plant's states.
struct Loop<'a> {
    ctrl: &'a mut dyn uam_control::Controller,
    resp: &'a mut Responder,
    o: &'a ControllerOpts,
    rx: &'a Rx<uam_msg::StateV2>,
    tx: &'a Tx<uam_msg::CommandV1>,
    stats: &'a mut uam_rt::LatencyStats,
    io: &'a mut IoCounters,
    live: &'a mut Live,
    start: u64,
    last_seq: Option<u64>,
    /// The newest valid state, and when it came.
    last: Option<uam_msg::StateV2>,
    last_fresh_ns: u64,
    /// Realtime: the input is stale and the HOLD is being sent.
    stale: bool,
}

impl Loop<'_> {
    /// Lockstep: wait (yield, then sleep; bounded) for each state and answer it.
    fn lockstep(&mut self) -> Result<End, LoopError> {
        let mut poll = Poller::new(self.o.spin_ns, LOCKSTEP_SLEEP_NS);
        loop {
            if stop_requested() {
                return Ok(End::Stopped);
            }
            let t0 = now_ns();
            if let Some(s) = fresh_state(self.rx, self.o, &mut self.last_seq, self.io)? {
                poll.reset();
                if let Some(end) = self.answer(&s, t0)? {
                    return Ok(end);
                }
                continue;
            }
            self.show(false);
            self.silent(t0)?;
            // Bounded: at most until the next stop/timeout check.
            poll.idle(Some(self.rx), t0 + 10_000_000);
        }
    }

    /// Realtime: wake on the shared grid (or the plant's event), answer a fresh state, or
    /// hold a stale one.
    fn realtime(&mut self) -> Result<End, LoopError> {
        let o = self.o;
        let mut pacer = Pacer::new(MonotonicClock, o.period_ns, o.offset_ns, 0, o.strategy)?;
        loop {
            if stop_requested() {
                return Ok(End::Stopped);
            }
            let rx = self.rx;
            let tick = if o.strategy == WaitStrategy::Event && rx.has_listener() {
                pacer.wait_event(|_deadline, bound| {
                    let now = now_ns();
                    if bound > now {
                        rx.wait_event(std::time::Duration::from_nanos(bound - now))
                    } else {
                        false
                    }
                })
            } else {
                pacer.wait()
            };
            self.stats.record_tick(&tick);
            let t0 = now_ns();
            if let Some(s) = fresh_state(rx, o, &mut self.last_seq, self.io)? {
                self.stale = false;
                if let Some(end) = self.answer(&s, t0)? {
                    return Ok(end);
                }
                continue;
            }
            self.hold_if_stale(t0)?;
            self.show(false);
            self.silent(t0)?;
        }
    }

    /// Answers a fresh state received at `recv`; `Some` once the plant's last state is answered.
    fn answer(&mut self, s: &uam_msg::StateV2, recv: u64) -> Result<Option<End>, LoopError> {
        self.stats
            .record_span(Metric::IpcState, s.stamp_pub_ns, recv);
        let mut c = self.resp.answer(self.ctrl, s, recv);
        c.stamp_pub_ns = now_ns();
        self.tx.send(&c)?;
        self.io.sent += 1;
        self.stats.record_compute(recv, now_ns());
        self.last = Some(*s);
        self.last_fresh_ns = recv;
        let ended = s.flags & state_flags::LAST != 0;
        self.show(ended);
        Ok(ended.then_some(End::Completed))
    }

    /// Stale input: the safe hold, every period, until states return.
    fn hold_if_stale(&mut self, t0: u64) -> Result<(), IpcError> {
        let Some(s) = self.last else { return Ok(()) };
        let o = self.o;
        if t0.saturating_sub(self.last_fresh_ns) <= o.stale_periods * o.period_ns {
            return Ok(());
        }
        if !self.stale {
            self.io.stale_entries += 1;
            self.stale = true;
        }
        self.io.stale_periods += 1;
        let mut c = self.resp.hold(&s, self.last_fresh_ns);
        c.stamp_pub_ns = now_ns();
        self.tx.send(&c)?;
        self.io.sent += 1;
        self.io.holds += 1;
        self.stats.record_compute(t0, now_ns());
        Ok(())
    }

    /// No first state within the start-up timeout, or none for the peer timeout: an error.
    fn silent(&self, now: u64) -> Result<(), LoopError> {
        let o = self.o;
        match &self.last {
            None if now - self.start > o.startup_timeout_ns => {
                Err(LoopError::NoFirstState((now - self.start) as f64 * 1e-9))
            }
            Some(s) if now - self.last_fresh_ns > o.peer_timeout_ns => Err(LoopError::PlantSilent(
                (now - self.last_fresh_ns) as f64 * 1e-9,
                s.seq,
            )),
            _ => Ok(()),
        }
    }

    /// The stats service, a few times a second (one comparison per cycle otherwise).
    fn show(&mut self, ended: bool) {
        let now = now_ns();
        if !(ended || self.live.due(now)) {
            return;
        }
        let u = self.live.uam(self.o.role.index());
        if let Some(s) = &self.last {
            note_state(u, s);
        }
        u.flags = (u.flags & !uam_msg::live_flags::FAILSAFE)
            | if self.stale {
                uam_msg::live_flags::FAILSAFE
            } else {
                0
            };
        u.failsafe_entries = self.io.stale_entries;
        u.failsafe_periods = self.io.stale_periods;
        let sim = self.last.map_or(0, |s| s.sim_time_ns);
        self.live
            .publish(now, self.io.sent, sim, self.stats, self.io, ended);
    }
}

/// Everything a controller process does around its law: signals, node (after stale-node
/// cleanup), its two ports (only `<role>/*`), RT knobs, the `ready` line on stdout, the loop,
/// and the stats file at exit (also after an error). The law is a trait object so that this
/// loop, and the iceoryx2 code under it, is compiled once here rather than in every controller
/// binary (one virtual call a period).
pub fn serve_controller(
    a: &ControllerArgs,
    role: Role,
    p: &Params,
    ctrl: &mut dyn uam_control::Controller,
) -> Result<End, LoopError> {
    use std::io::Write;
    use uam_msg::{CommandV1, StateV2};
    if let Some(given) = a.role.as_deref().filter(|r| *r != role.name()) {
        return Err(LoopError::WrongRole {
            given: given.to_string(),
            ours: role.name(),
        });
    }
    let pa = &a.p;
    let o = ControllerOpts::new(
        role,
        p,
        pa.mode,
        pa.strategy,
        a.offset_us,
        pa.startup_timeout_ms,
        pa.peer_timeout_ms,
        pa.spin_us,
    );
    let knobs = pa.knobs(70);
    let instance = pa.instance.as_str();
    install_signal_handlers();
    let name = role.name();
    let (node, cleaned) = node(instance, &format!("uam-{name}"))?;
    if cleaned > 0 {
        errln!("uam-{name}: removed {cleaned} dead iceoryx2 node(s) of instance {instance}");
    }
    let event = o.strategy == uam_rt::WaitStrategy::Event;
    let rx = Rx::<StateV2>::new(&node, &service_name(instance, role, Topic::State), event)?;
    let tx = Tx::<CommandV1>::new(&node, &service_name(instance, role, Topic::Command), event)?;
    // Opened before the loop turns SCHED_FIFO, like the data ports: creating a service can
    // wait on a peer creating it, which a FIFO spinner on a shared CPU would starve.
    let mut live = Live::new(
        &node,
        instance,
        uam_msg::Process::of_role(role),
        o.mode,
        o.period_ns,
        o.n_joints,
        &format!("uam-{name}"),
    );
    let applied = uam_rt::apply(&knobs);
    for k in applied.iter().filter(|k| !k.applied) {
        errln!("uam-{name}: warning: {k}");
    }
    let mut stats =
        uam_rt::LatencyStats::new(name, o.period_ns).on_cpu(uam_rt::pinned_cpu(&knobs, &applied));
    let mut io = IoCounters::default();
    let mut resp = Responder::new(role, p);
    outln!("ready uam-{name} {}", std::process::id());
    let _ = std::io::stdout().flush();
    let result = run_controller(
        ctrl, &mut resp, &o, &rx, &tx, &mut stats, &mut io, &mut live,
    );
    if let Some(path) = &pa.stats {
        let end = match &result {
            Ok(e) => e.clone(),
            Err(e) => End::Failed(e.to_string()),
        };
        let ps = ProcessStats {
            process: name,
            mode: o.mode,
            end,
            counters: io,
            knobs: &applied,
            latency: serde_json::Value::Null,
        };
        if let Err(e) = write_stats(path, &ps, &stats) {
            errln!("uam-{name}: writing stats: {e}");
        }
    }
    result
}
