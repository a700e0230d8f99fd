//! `uam-plant`: the simulated pair as its own process. Publishes each UAM's state on
//! `uam/<instance>/<role>/state`, applies the commands from `<role>/command`, integrates, and
//! writes `trajectory.csv` (through a logger thread) and `summary.json`.
//!
//! lockstep: the plant is the clock; every tick waits (bounded) for both answers, so the run is
//! bit-identical to `uam sim`. realtime: an absolute-deadline loop at the control rate that
//! takes whatever command arrived (latest value) and lets the plant's failsafe handle silence.

use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::mpsc::{sync_channel, Receiver, SyncSender, TrySendError};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use anyhow::{bail, Context, Result};
use clap::Parser;

use uam_common::control::LeaderLaw;
use uam_common::ipc::{self, End, IoCounters, Mode, Poller, ProcessStats, Rx, Topic, Tx};
use uam_common::msg::{state_flags, CommandV1, Role, StateV1};
use uam_common::plant::Plant;
use uam_common::record::{write_header, Metrics, Row};
use uam_common::rt::{self, now_ns, LatencyStats, Metric, MonotonicClock, Pacer, WaitStrategy};
use uam_common::scenario::ScenarioKind;
use uam_common::sim::RunSpec;

#[derive(Parser, Debug)]
#[command(
    name = "uam-plant",
    about = "Plant process: the simulated pair (started by `uam run`)"
)]
struct Args {
    /// Run instance: services under uam/<instance>/, iceoryx2 prefix uam_<instance>_.
    #[arg(long)]
    instance: String,
    /// Resolved parameters (TOML written by the launcher).
    #[arg(long)]
    params: PathBuf,
    /// lockstep | realtime
    #[arg(long, default_value = "lockstep")]
    mode: Mode,
    /// study1 | study2 | study3 | hover | step (for the summary's metrics and duration).
    #[arg(long, default_value = "study1")]
    scenario: ScenarioKind,
    /// model | baseline (named in the summary).
    #[arg(long, default_value = "model")]
    controller: LeaderLaw,
    /// Override the scenario's duration, s.
    #[arg(long)]
    duration: Option<f64>,
    /// Where trajectory.csv and summary.json go.
    #[arg(long)]
    out: PathBuf,
    /// Stats file written at exit.
    #[arg(long)]
    stats: Option<PathBuf>,
    /// Also write the iceoryx2 listing of this instance's services and their nodes here, once
    /// every port is connected.
    #[arg(long)]
    services: Option<PathBuf>,
    /// Realtime wait: sleep | spin | spin:NS | event (event: lockstep waits block on events).
    #[arg(long, default_value = "sleep")]
    strategy: WaitStrategy,
    /// Pin to this CPU.
    #[arg(long)]
    cpu: Option<usize>,
    /// SCHED_FIFO priority in realtime.
    #[arg(long, default_value_t = 80)]
    fifo_priority: i32,
    /// Do not ask for SCHED_FIFO/mlockall in realtime.
    #[arg(long)]
    no_rt: bool,
    /// Wait this long for both controllers to connect, ms.
    #[arg(long, default_value_t = 20_000)]
    startup_timeout_ms: u64,
    /// Lockstep: longest wait for one answer before the tick goes on without it, ms.
    #[arg(long, default_value_t = 200)]
    answer_timeout_ms: u64,
    /// A controller silent for this long ends the run with an error, ms.
    #[arg(long, default_value_t = 2_000)]
    peer_timeout_ms: u64,
    /// Lockstep: yield-poll this long before sleeping, us.
    #[arg(long, default_value_t = ipc::LOCKSTEP_SPIN_NS / 1000)]
    spin_us: u64,
    /// Trajectory rows the logger queue holds (preallocated).
    #[arg(long, default_value_t = 8192)]
    log_queue: usize,
}

/// The logger thread: the only place the plant does file I/O during a run. It also prints a
/// progress line now and then, which the launcher uses as a heartbeat.
fn spawn_logger(
    path: PathBuf,
    n_joints: usize,
    rx: Receiver<Row>,
) -> JoinHandle<Result<u64, String>> {
    std::thread::spawn(move || {
        let io = |e: std::io::Error| format!("{}: {e}", path.display());
        let mut w = BufWriter::new(File::create(&path).map_err(io)?);
        write_header(&mut w, n_joints).map_err(io)?;
        let mut rows = 0u64;
        let mut beat = Instant::now();
        for row in rx {
            row.write_csv(&mut w).map_err(io)?;
            rows += 1;
            if beat.elapsed() > Duration::from_millis(500) {
                beat = Instant::now();
                println!("progress {rows}");
                let _ = std::io::stdout().flush();
            }
        }
        w.flush().map_err(io)?;
        Ok(rows)
    })
}

/// Hands a row to the logger. Realtime never blocks: a full queue drops the row (counted).
/// Lockstep must not lose rows, so it waits, bounded.
fn log_row(tx: &SyncSender<Row>, row: Row, mode: Mode, io: &mut IoCounters) -> Result<()> {
    match tx.try_send(row) {
        Ok(()) => Ok(()),
        Err(TrySendError::Disconnected(_)) => bail!("trajectory logger stopped"),
        Err(TrySendError::Full(row)) if mode == Mode::Lockstep => {
            let until = now_ns() + 10_000_000_000;
            let mut row = row;
            loop {
                std::thread::sleep(Duration::from_micros(200));
                match tx.try_send(row) {
                    Ok(()) => return Ok(()),
                    Err(TrySendError::Full(r)) if now_ns() < until => row = r,
                    Err(TrySendError::Full(_)) => bail!("trajectory logger stalled for 10 s"),
                    Err(TrySendError::Disconnected(_)) => bail!("trajectory logger stopped"),
                }
            }
        }
        Err(TrySendError::Full(_)) => {
            io.rows_dropped += 1;
            Ok(())
        }
    }
}

struct Ports {
    state: [Tx<StateV1>; 2],
    command: [Rx<CommandV1>; 2],
}

/// Why the loop stopped early (outputs are still finished).
enum Stop {
    Completed,
    Signal,
    Diverged(f64),
    Error(anyhow::Error),
}

struct Run<'a> {
    a: &'a Args,
    plant: Plant,
    metrics: Metrics,
    ports: Ports,
    stats: LatencyStats,
    io: IoCounters,
    rows: SyncSender<Row>,
    ticks: u64,
    /// `seq` of the newest command accepted per role: every received command is screened
    /// against it, so an invalid one (a rogue writer's NaN, a replayed seq) is counted in the
    /// summary and can never displace the real command of a tick.
    accepted: [Option<u64>; 2],
}

fn count_reject(st: &mut uam_common::plant::PortStats, r: uam_common::msg::Reject) {
    use uam_common::msg::Reject;
    match r {
        Reject::NonFinite => st.rejected_non_finite += 1,
        Reject::Magnitude => st.rejected_magnitude += 1,
        Reject::Sequence => st.rejected_sequence += 1,
        Reject::Header => st.rejected_header += 1,
    }
}

impl Run<'_> {
    fn publish(&mut self, states: &mut [StateV1; 2], last: bool) -> Result<()> {
        let stamp = now_ns();
        for (i, s) in states.iter_mut().enumerate() {
            if last {
                s.flags |= state_flags::LAST;
            }
            s.stamp_pub_ns = stamp;
            self.ports.state[i].send(s)?;
            self.io.sent += 1;
        }
        Ok(())
    }

    fn apply(&mut self, cmds: [Option<CommandV1>; 2]) -> Result<Option<f64>> {
        let t = now_ns();
        for c in cmds.iter().flatten() {
            self.stats
                .record_span(Metric::IpcCommand, c.stamp_pub_ns, t);
            self.stats
                .record_span(Metric::SensorToActuation, c.stamp_state_pub_ns, t);
        }
        match self
            .plant
            .end_tick([cmds[0].as_ref(), cmds[1].as_ref()], &mut self.metrics)
        {
            Ok(row) => {
                log_row(&self.rows, row, self.a.mode, &mut self.io)?;
                Ok(None)
            }
            Err(_) => Ok(Some(self.plant.time_s())),
        }
    }

    fn lockstep(&mut self) -> Stop {
        match self.lockstep_inner() {
            Ok(s) => s,
            Err(e) => Stop::Error(e),
        }
    }

    fn lockstep_inner(&mut self) -> Result<Stop> {
        let answer_ns = self.a.answer_timeout_ms * 1_000_000;
        let peer_ns = self.a.peer_timeout_ms * 1_000_000;
        let mut poll = Poller::new(self.a.spin_us * 1000, ipc::LOCKSTEP_SLEEP_NS);
        let n = self.plant.n_joints();
        let mut last_answer = [now_ns(); 2];
        for k in 0..self.ticks {
            if ipc::stop_requested() {
                return Ok(Stop::Signal);
            }
            let t0 = now_ns();
            let mut states = self.plant.begin_tick();
            let seq = states[0].seq;
            self.publish(&mut states, k + 1 == self.ticks)?;
            let deadline = now_ns() + answer_ns;
            let mut got: [Option<CommandV1>; 2] = [None; 2];
            poll.reset();
            loop {
                for (i, g) in got.iter_mut().enumerate() {
                    if g.is_none() {
                        let late = &mut self.io.late_answers;
                        let st = &mut self.plant.stats[i];
                        let acc = &mut self.accepted[i];
                        self.ports.command[i].drain(|c| {
                            match c.validate(Role::ALL[i], n, *acc) {
                                Err(r) => count_reject(st, r),
                                Ok(()) if c.state_seq == seq => {
                                    *g = Some(*c);
                                    *acc = Some(c.seq);
                                }
                                Ok(()) => *late += 1,
                            }
                        })?;
                    }
                }
                if got.iter().all(Option::is_some) || now_ns() >= deadline || ipc::stop_requested()
                {
                    break;
                }
                let waiting = if got[0].is_none() {
                    &self.ports.command[0]
                } else {
                    &self.ports.command[1]
                };
                poll.idle(Some(waiting), deadline);
            }
            let t_ans = now_ns();
            for (i, g) in got.iter().enumerate() {
                if g.is_some() {
                    last_answer[i] = t_ans;
                } else if t_ans - last_answer[i] > peer_ns {
                    bail!(
                        "{} has not answered for {:.1} s (no command for state {seq}, t = {:.3} s)",
                        Role::ALL[i].name(),
                        (t_ans - last_answer[i]) as f64 * 1e-9,
                        self.plant.time_s()
                    );
                }
            }
            if let Some(t) = self.apply(got)? {
                return Ok(Stop::Diverged(t));
            }
            self.stats.record_compute(t0, now_ns());
        }
        Ok(Stop::Completed)
    }

    fn realtime(&mut self) -> Stop {
        match self.realtime_inner() {
            Ok(s) => s,
            Err(e) => Stop::Error(e),
        }
    }

    fn realtime_inner(&mut self) -> Result<Stop> {
        let period = self.plant.period_ns();
        let peer_ns = self.a.peer_timeout_ms * 1_000_000;
        // Plant at phase 0 of the shared CLOCK_MONOTONIC grid; controllers run at an offset.
        let mut pacer = Pacer::new(MonotonicClock, period, 0, 0, self.a.strategy)?;
        let n = self.plant.n_joints();
        let mut answered: [Option<u64>; 2] = [None; 2];
        let mut last_answer = [now_ns(); 2];
        let mut due: Option<u64> = None;
        let mut k = 0u64;
        loop {
            if ipc::stop_requested() {
                return Ok(Stop::Signal);
            }
            let tick = pacer.wait();
            self.stats.record_tick(&tick);
            let t0 = now_ns();
            if let Some(due_seq) = due {
                let mut cmds: [Option<CommandV1>; 2] = [None; 2];
                for (i, role) in Role::ALL.into_iter().enumerate() {
                    let ans = &mut answered[i];
                    let c = &mut cmds[i];
                    let st = &mut self.plant.stats[i];
                    let acc = self.accepted[i];
                    self.ports.command[i].drain(|m| match m.validate(role, n, acc) {
                        Err(r) => count_reject(st, r),
                        Ok(()) => {
                            *ans = Some(ans.map_or(m.state_seq, |a| a.max(m.state_seq)));
                            *c = Some(*m);
                        }
                    })?;
                    if let Some(m) = &cmds[i] {
                        self.accepted[i] = Some(m.seq);
                    }
                    self.stats.check_deadline(due_seq, answered[i], t0);
                    if cmds[i].is_some() {
                        last_answer[i] = t0;
                    } else if t0 - last_answer[i] > peer_ns {
                        bail!(
                            "{} has sent no command for {:.1} s (t = {:.3} s)",
                            role.name(),
                            (t0 - last_answer[i]) as f64 * 1e-9,
                            self.plant.time_s()
                        );
                    }
                }
                if let Some(t) = self.apply(cmds)? {
                    return Ok(Stop::Diverged(t));
                }
                k += 1;
                if k == self.ticks {
                    self.stats.record_compute(t0, now_ns());
                    return Ok(Stop::Completed);
                }
            }
            let mut states = self.plant.begin_tick();
            due = Some(states[0].seq);
            self.publish(&mut states, k + 1 == self.ticks)?;
            self.stats.record_compute(t0, now_ns());
        }
    }
}

/// Waits, bounded, until both controllers' ports are connected, so state 1 is not lost
/// (history 0: a subscriber that connects later never sees earlier samples).
fn handshake(ports: &Ports, timeout_ms: u64) -> Result<bool> {
    let until = now_ns() + timeout_ms * 1_000_000;
    loop {
        if ipc::stop_requested() {
            return Ok(false);
        }
        let missing: Vec<&str> = Role::ALL
            .iter()
            .enumerate()
            .filter(|(i, _)| {
                ports.state[*i].subscribers() < 1 || ports.command[*i].publishers() < 1
            })
            .map(|(_, r)| r.name())
            .collect();
        if missing.is_empty() {
            return Ok(true);
        }
        if now_ns() > until {
            bail!(
                "{} did not connect within {:.1} s",
                missing.join(" and "),
                timeout_ms as f64 / 1e3
            );
        }
        std::thread::sleep(Duration::from_millis(1));
    }
}

fn run(a: &Args) -> Result<End> {
    ipc::install_signal_handlers();
    let p = ipc::read_params(&a.params)
        .map_err(anyhow::Error::msg)
        .context("parameters")?;
    std::fs::create_dir_all(&a.out).with_context(|| format!("{}", a.out.display()))?;
    let spec = RunSpec {
        scenario: a.scenario,
        law: a.controller,
        duration_s: a.duration,
    };
    let scenario = spec.scenario(&p);
    let plant = Plant::new(&p)?;
    let metrics = Metrics::new(&plant, scenario);
    let ticks = plant.ticks_for(scenario.duration_s);

    let (node, cleaned) = ipc::node(&a.instance, "uam-plant")?;
    if cleaned > 0 {
        eprintln!(
            "uam-plant: removed {cleaned} dead iceoryx2 node(s) of instance {}",
            a.instance
        );
    }
    let event = a.strategy == WaitStrategy::Event;
    let name = |r: Role, t: Topic| ipc::service_name(&a.instance, r, t);
    let ports = Ports {
        state: [
            Tx::new(&node, &name(Role::Leader, Topic::State), event)?,
            Tx::new(&node, &name(Role::Follower, Topic::State), event)?,
        ],
        command: [
            Rx::new(&node, &name(Role::Leader, Topic::Command), event)?,
            Rx::new(&node, &name(Role::Follower, Topic::Command), event)?,
        ],
    };

    // The logger thread first, so it keeps normal scheduling when the loop thread goes FIFO.
    let (rows, rows_rx) = sync_channel::<Row>(a.log_queue.max(1));
    let logger = spawn_logger(a.out.join("trajectory.csv"), p.n_joints(), rows_rx);
    let applied = rt::apply(&ipc::knobs_for(a.mode, !a.no_rt, a.fifo_priority, a.cpu));
    for k in applied.iter().filter(|k| !k.applied) {
        eprintln!("uam-plant: warning: {k}");
    }
    println!("ready uam-plant {}", std::process::id());
    let _ = std::io::stdout().flush();

    let mut run = Run {
        a,
        plant,
        metrics,
        ports,
        stats: LatencyStats::new("plant", p.control_period_ns()),
        io: IoCounters::default(),
        rows,
        ticks,
        accepted: [None; 2],
    };
    let connected = match handshake(&run.ports, a.startup_timeout_ms) {
        Ok(c) => c,
        Err(e) => {
            drop(run);
            let _ = logger.join();
            return Err(e);
        }
    };
    if let Some(path) = &a.services {
        let list = ipc::list_services(&a.instance)?;
        ipc::write_json(path, &list).map_err(anyhow::Error::msg)?;
    }
    let start = Instant::now();
    let stop = if !connected {
        Stop::Signal
    } else {
        match a.mode {
            Mode::Lockstep => run.lockstep(),
            Mode::Realtime => run.realtime(),
        }
    };
    let wall = start.elapsed().as_secs_f64();

    // Finish the outputs whatever happened: the CSV is complete lines, the summary is written.
    let Run {
        plant,
        metrics,
        stats,
        mut io,
        rows,
        ..
    } = run;
    drop(rows);
    let logged = logger
        .join()
        .map_err(|_| anyhow::anyhow!("trajectory logger panicked"))?;
    let diverged = match stop {
        Stop::Diverged(t) => Some(t),
        _ => None,
    };
    let mut summary = metrics.summary(
        &plant,
        a.controller.name(),
        p.control.beta,
        a.mode.name(),
        diverged,
        wall,
    );
    if summary.periods == 0 {
        summary.realtime_factor = 0.0;
    }
    ipc::write_json(&a.out.join("summary.json"), &summary).map_err(anyhow::Error::msg)?;
    let human = a.out.join("summary.txt");
    std::fs::write(&human, summary.human() + "\n")
        .with_context(|| format!("{}", human.display()))?;
    let end = match (&stop, &logged) {
        (_, Err(e)) => End::Failed(e.clone()),
        (Stop::Error(e), _) => End::Failed(chain(e)),
        (Stop::Signal, _) => End::Stopped,
        (Stop::Completed, _) | (Stop::Diverged(_), _) => End::Completed,
    };
    if let Ok(n) = &logged {
        // Rows the logger wrote vs. periods run: a gap means rows were dropped.
        io.rows_dropped = io.rows_dropped.max(summary.periods.saturating_sub(*n));
    }
    if let Some(path) = &a.stats {
        let ps = ProcessStats {
            process: "plant",
            mode: a.mode,
            end: end.clone(),
            counters: io,
            knobs: &applied,
            latency: Default::default(),
        };
        if let Err(e) = ipc::write_stats(path, &ps, &stats) {
            eprintln!("uam-plant: writing stats: {e}");
        }
    }
    if let End::Failed(e) = &end {
        bail!("{e}");
    }
    if let Some(t) = diverged {
        eprintln!("uam-plant: the integration diverged at t = {t:.3} s");
    }
    Ok(end)
}

fn chain(e: &anyhow::Error) -> String {
    e.chain()
        .map(|c| c.to_string())
        .collect::<Vec<_>>()
        .join(": ")
}

fn main() -> ExitCode {
    let a = Args::parse();
    match run(&a) {
        Ok(_) => ExitCode::SUCCESS,
        Err(e) => {
            // One line, the whole chain; never a backtrace.
            eprintln!("error: {}", chain(&e));
            ExitCode::FAILURE
        }
    }
}
