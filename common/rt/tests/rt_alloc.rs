//! The per-cycle paths of `rt` must not allocate: a counting global allocator proves it.
//! Only allocations of the measuring thread count: the test harness's own thread prints (and
//! allocates) concurrently.

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::sync::atomic::{AtomicU64, Ordering};

use uam_rt::{Clock, FakeClock, LatencyStats, Metric, Pacer, WaitStrategy};

struct Counting;

static ALLOCS: AtomicU64 = AtomicU64::new(0);

thread_local! {
    // Const-initialised, no destructor: safe to read inside the allocator.
    static COUNTING: Cell<bool> = const { Cell::new(false) };
}

fn count() {
    if COUNTING.try_with(Cell::get).unwrap_or(false) {
        ALLOCS.fetch_add(1, Ordering::Relaxed);
    }
}

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, l: Layout) -> *mut u8 {
        count();
        System.alloc(l)
    }
    unsafe fn dealloc(&self, p: *mut u8, l: Layout) {
        System.dealloc(p, l)
    }
    unsafe fn realloc(&self, p: *mut u8, l: Layout, n: usize) -> *mut u8 {
        count();
        System.realloc(p, l, n)
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

#[test]
fn recording_and_pacing_never_allocate() {
    let period = 1_000_000;
    let mut stats = LatencyStats::new("plant", period);
    let mut pacer = Pacer::new(FakeClock::new(0), period, 0, 0, WaitStrategy::Sleep).unwrap();
    COUNTING.with(|c| c.set(true));
    let before = ALLOCS.load(Ordering::Relaxed);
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
    let after = ALLOCS.load(Ordering::Relaxed);
    COUNTING.with(|c| c.set(false));
    assert_eq!(
        after - before,
        0,
        "the per-cycle path allocated {} times",
        after - before
    );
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
    COUNTING.with(|c| c.set(true));
    let v = std::hint::black_box(vec![1u8; 64]);
    COUNTING.with(|c| c.set(false));
    assert!(ALLOCS.load(Ordering::Relaxed) > after, "{}", v.len());
}
