//! The witness: a thread per CPU that only measures its own lateness (cyclictest's idea).

use crate::clock::MonotonicClock;
use crate::knobs::{apply, KnobResult, RtKnobs};
use crate::pacer::{Pacer, WaitStrategy};
use crate::stats::{LatencyStats, WITNESS_PREFIX};

/// A probe that tells the machine's stalls from ours (cyclictest's idea): a thread pinned to
/// `cpu` at SCHED_FIFO `priority`, above every loop of ours, that wakes every `period_ns` and
/// records its own lateness until `stop`. Nothing of ours can delay it, so a miss during which
/// a witness was late too was caused by the kernel, an interrupt or the hypervisor (steal).
/// Its record is named `witness-cpu<N>` and is kept apart in the report.
pub fn run_witness(
    cpu: usize,
    period_ns: u64,
    priority: i32,
    late_threshold_ns: u64,
    stop: &std::sync::atomic::AtomicBool,
) -> (LatencyStats, Vec<KnobResult>) {
    let knobs = apply(&RtKnobs {
        fifo_priority: Some(priority),
        mlockall: false,
        cpu: Some(cpu),
        timer_slack_ns: Some(1),
    });
    let mut stats = LatencyStats::new(&format!("{WITNESS_PREFIX}-cpu{cpu}"), period_ns)
        .with_late_threshold(late_threshold_ns)
        .on_cpu(Some(cpu));
    if let Ok(mut pacer) = Pacer::new(MonotonicClock, period_ns, 0, 0, WaitStrategy::Sleep) {
        while !stop.load(std::sync::atomic::Ordering::Relaxed) {
            let t = pacer.wait();
            stats.record_tick(&t);
        }
    }
    (stats, knobs)
}
