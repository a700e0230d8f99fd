//! The per-cycle paths of `rt` must not allocate: a counting global allocator proves it.
//! Only allocations of the measuring thread count: the test harness's own thread prints (and
//! allocates) concurrently.

use uam_rt::alloc_count::{allocations, CountingAlloc};
use uam_rt::{Clock, FakeClock, LatencyStats, Metric, Pacer, WaitStrategy};

#[global_allocator]
static GLOBAL: CountingAlloc = CountingAlloc;

#[test]
fn recording_and_pacing_never_allocate() {
    let period = 1_000_000;
    let mut stats = LatencyStats::new("plant", period);
    let mut pacer = Pacer::new(FakeClock::new(0), period, 0, 0, WaitStrategy::Sleep).unwrap();
    let ((), n) = allocations(|| {
        // Enough cycles with a miss in each to overflow the event buffer.
        for k in 0..300_000u64 {
            let tick = pacer.wait();
            stats.record_tick(&tick);
            // Every 7th cycle overruns, so late events and skips are exercised too.
            pacer
                .clock()
                .advance(if k % 7 == 0 { 2_600_000 } else { 10_000 });
            let now = pacer.clock().now_ns();
            stats.record_compute(tick.woke_ns, now);
            for m in Metric::ALL {
                stats.record(m, k * 997 % 20_000_000_000);
            }
            stats.record_span(Metric::IpcState, now, now + 1_500);
            stats.check_deadline(k + 1, Some(k), now);
            // The live window of the stats service, summarised and rotated as `uam top` sees it.
            if k % 200 == 0 {
                std::hint::black_box(stats.live_summary());
                stats.rotate_live();
            }
        }
    });
    assert_eq!(n, 0, "the per-cycle path allocated {n} times");
    // The work above really happened (and filled the event buffer, which then counts drops).
    assert_eq!(stats.counters().cycles, 300_000);
    assert_eq!(stats.counters().deadline_misses, 300_000);
    assert!(stats.counters().events_dropped > 0);
    assert!(stats.counters().skipped_cycles > 0);
    let live = stats.live_summary();
    assert!(
        live.compute.n > 0 && live.compute.max_ns >= 2_600_000,
        "{live:?}"
    );
    // And the counter does see allocations: the check above can fail.
    let (v, n) = allocations(|| std::hint::black_box(vec![1u8; 64]));
    assert!(n > 0, "{}", v.len());
}
