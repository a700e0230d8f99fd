//! Publishing the live stats (`uam/<instance>/<process>/stats`) from a loop allocates nothing
//! of its own: a counting global allocator shows at most iceoryx2's one allocation per loaned
//! sample over many publications on a real service, and a subscriber receives what was sent.

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::sync::atomic::{AtomicU64, Ordering};

use uam_msg::{Process, StatsV1};
use uam_node::{node, release_instance, stats_service_name, IoCounters, Live, Mode, Rx};
use uam_rt::LatencyStats;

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
fn publishing_live_stats_never_allocates() {
    let inst = format!("livealloc{}", std::process::id());
    {
        let (n, _) = node(&inst, "uam-plant").unwrap();
        let mut live = Live::new(
            &n,
            &inst,
            Process::Plant,
            Mode::Realtime,
            1_000_000,
            2,
            "test",
        );
        let rx = Rx::<StatsV1>::new(&n, &stats_service_name(&inst, Process::Plant), false).unwrap();
        let mut stats = LatencyStats::new("plant", 1_000_000);
        let mut io = IoCounters::default();
        // Warm-up: the first loan may touch lazily created pages.
        live.publish(uam_rt::now_ns(), 0, 0, &mut stats, &io, false);
        let _ = rx.latest().unwrap();
        COUNTING.with(|c| c.set(true));
        let before = ALLOCS.load(Ordering::Relaxed);
        for k in 1..=2_000u64 {
            stats.record_compute(0, 1_000 + k);
            io.sent = k;
            let now = uam_rt::now_ns();
            std::hint::black_box(live.due(now));
            live.uam(1).saturated_periods = k;
            live.publish(now, k, k * 1_000_000, &mut stats, &io, false);
        }
        let after = ALLOCS.load(Ordering::Relaxed);
        COUNTING.with(|c| c.set(false));
        // iceoryx2 0.10's `Publisher::loan_uninit` boxes one `Rc` per loaned sample (every
        // state and command send pays it too); nothing else may allocate.
        assert!(
            after - before <= 2_000,
            "publishing allocated {} times in 2000 publications",
            after - before
        );
        assert_eq!(live.send_errors, 0);
        let m = rx
            .latest()
            .unwrap()
            .expect("the subscriber got the newest stats");
        assert!(m.validate(Process::Plant, None).is_ok());
        assert_eq!((m.ticks, m.sent, m.pid), (2_000, 2_000, std::process::id()));
        assert_eq!(
            m.compute.max_ns, 3_000,
            "the window holds the newest slot: {m:?}"
        );
        assert_eq!(
            m.uam[1].saturated_window, 1,
            "one more saturated period since the last"
        );
    }
    let _ = release_instance(&inst);
}
