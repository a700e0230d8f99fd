//! Watching the children, and the realtime run's witnesses.

use std::sync::mpsc::Receiver;
use std::time::{Duration, Instant};

use uam_node::{self as ipc, Mode};
use uam_rt::{KnobResult, LatencyStats};

use super::args::RunArgs;
use super::children::{describe, last_line, poll_exits, tear_down, Event, Proc};

/// The realtime run's witnesses (`uam_rt::run_witness`), one thread per CPU.
pub(super) struct Witnesses {
    pub(super) stop: std::sync::Arc<std::sync::atomic::AtomicBool>,
    pub(super) threads: Vec<std::thread::JoinHandle<(LatencyStats, Vec<KnobResult>)>>,
}

impl Witnesses {
    pub(super) fn start(a: &RunArgs, ncpu: usize, control_period_ns: u64) -> Witnesses {
        let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
        let mut threads = Vec::new();
        if a.mode == Mode::Realtime && !a.no_rt && a.witness_us > 0 {
            for cpu in 0..ncpu {
                let stop = std::sync::Arc::clone(&stop);
                let period = a.witness_us * 1000;
                // Late means what it means for our loops (a quarter of the control period):
                // the CPU was taken away for as long as it takes to make one of ours late.
                let late = control_period_ns / 4;
                threads.push(std::thread::spawn(move || {
                    uam_rt::run_witness(cpu, period, 90, late, &stop)
                }));
            }
        }
        Witnesses { stop, threads }
    }

    pub(super) fn stop(self) -> Vec<(LatencyStats, Vec<KnobResult>)> {
        self.stop.store(true, std::sync::atomic::Ordering::Relaxed);
        self.threads
            .into_iter()
            .filter_map(|t| t.join().ok())
            .collect()
    }
}

/// What the launcher has seen of its children so far.
struct Watch {
    ready_by: Instant,
    stall: Duration,
    last_beat: Instant,
    all_ready_at: Option<Instant>,
    plant_done_at: Option<Instant>,
}

/// Watches the children until all have exited; returns the reason of a failed run.
pub(super) fn supervise(
    procs: &mut [Proc],
    events: &Receiver<Event>,
    a: &RunArgs,
    t0: Instant,
    mut progress: Option<&mut crate::progress::Progress>,
) -> Option<String> {
    let mut w = Watch {
        ready_by: t0 + Duration::from_secs_f64(a.ready_timeout.max(0.1)),
        stall: Duration::from_secs_f64(a.stall_timeout.max(0.5)),
        last_beat: Instant::now(),
        all_ready_at: None,
        plant_done_at: None,
    };
    loop {
        while let Ok(ev) = events.try_recv() {
            match ev {
                Event::Ready(i) => procs[i].ready = true,
                Event::Progress(ticks) => {
                    w.last_beat = Instant::now();
                    if let Some(p) = progress.as_deref_mut() {
                        p.update(ticks);
                    }
                }
            }
        }
        if w.all_ready_at.is_none() && procs.iter().all(|p| p.ready) {
            w.all_ready_at = Some(Instant::now());
            w.last_beat = Instant::now();
        }
        for i in poll_exits(procs, t0) {
            if let Some(why) = failed(procs, i, t0) {
                return Some(why);
            }
            if i == 0 {
                w.plant_done_at = Some(Instant::now());
            }
        }
        if w.plant_done_at.is_some() {
            stop_gateways(procs);
        }
        if procs.iter().all(|p| p.exit.is_some()) {
            return None;
        }
        if let Some(why) = w.overdue(procs, a, t0) {
            tear_down(procs, t0, Duration::from_secs(1));
            return Some(why);
        }
        std::thread::sleep(Duration::from_millis(10));
    }
}

/// A child `i` that just exited: if it failed, the survivors are given their moment and
/// stopped, and the run's failure is its exit.
fn failed(procs: &mut [Proc], i: usize, t0: Instant) -> Option<String> {
    let (st, at) = procs[i].exit.expect("just reaped");
    if st.success() {
        return None;
    }
    // Failing before `ready` is usually a binary from another revision.
    let last = last_line(&procs[i].log);
    let hint = if procs[i].ready
        || !(last.contains("mismatch") || last.contains("unexpected argument"))
    {
        ""
    } else {
        " (before it was ready: if the process binaries are older than uam, rebuild them with `cargo build --release --workspace`)"
    };
    let why = format!(
        "{} failed at {at:.2} s ({}): {}{hint}",
        procs[i].name,
        describe(&st),
        last
    );
    // The survivors' duty first: they detect the silence within `stale_periods` and hold
    // (plant failsafe, controller hold). Give them 100 ms (100 periods at 1 kHz, enough on a
    // loaded machine) to do and record it, then stop them.
    let grace = Instant::now() + Duration::from_millis(100);
    while Instant::now() < grace && procs.iter().any(|p| p.exit.is_none()) {
        poll_exits(procs, t0);
        std::thread::sleep(Duration::from_millis(5));
    }
    tear_down(procs, t0, Duration::from_secs(1));
    Some(why)
}

/// Gateways (`--remote`) forward until the plant and every controller have finished; then
/// each is told once to stop.
fn stop_gateways(procs: &mut [Proc]) {
    if !procs
        .iter()
        .all(|p| p.role == "gateway" || p.exit.is_some())
    {
        return;
    }
    for p in procs
        .iter_mut()
        .filter(|p| p.role == "gateway" && p.exit.is_none() && !p.ready_to_stop)
    {
        // SAFETY: plain kill(2) on a child we started and have not reaped.
        unsafe { libc::kill(p.child.id() as libc::pid_t, libc::SIGTERM) };
        p.ready_to_stop = true;
    }
}

impl Watch {
    /// Why the run must stop now, if it must: a signal, controllers that outlive the plant,
    /// processes not ready in time, or a plant that stopped answering.
    fn overdue(&self, procs: &[Proc], a: &RunArgs, t0: Instant) -> Option<String> {
        let names = |f: &dyn Fn(&Proc) -> bool| -> String {
            let v: Vec<&str> = procs
                .iter()
                .filter(|p| f(p))
                .map(|p| p.name.as_str())
                .collect();
            v.join(" and ")
        };
        if ipc::stop_requested() {
            return Some(format!(
                "stopped by signal {} at {:.2} s",
                ipc::stop_signal().unwrap_or(0),
                t0.elapsed().as_secs_f64()
            ));
        }
        if let Some(t) = self.plant_done_at {
            // The plant finished; controllers stop after its last state. Give them a moment.
            return (t.elapsed() > Duration::from_secs(2)).then(|| {
                format!(
                    "{} did not stop within 2 s of the plant's end",
                    names(&|p| p.exit.is_none())
                )
            });
        }
        if self.all_ready_at.is_none() && Instant::now() > self.ready_by {
            return Some(format!(
                "{} not ready within {:.0} s",
                names(&|p| !p.ready),
                a.ready_timeout
            ));
        }
        (self.all_ready_at.is_some() && self.last_beat.elapsed() > self.stall).then(|| {
            format!(
                "{} stopped answering (no progress for {:.1} s) at {:.2} s",
                procs[0].name,
                self.stall.as_secs_f64(),
                t0.elapsed().as_secs_f64()
            )
        })
    }
}
