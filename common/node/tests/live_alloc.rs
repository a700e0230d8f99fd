//! Publishing the live stats (`uam/<instance>/<process>/stats`) from a loop allocates nothing
//! of its own: a counting global allocator shows at most iceoryx2's one allocation per loaned
//! sample over many publications on a real service, and a subscriber receives what was sent.

use uam_msg::{Process, StatsV1};
use uam_node::{node, release_instance, stats_service_name, IoCounters, Live, Mode, Rx};
use uam_rt::alloc_count::{allocations, CountingAlloc};
use uam_rt::LatencyStats;

#[global_allocator]
static GLOBAL: CountingAlloc = CountingAlloc;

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
        let ((), n) = allocations(|| {
            for k in 1..=2_000u64 {
                stats.record_compute(0, 1_000 + k);
                io.sent = k;
                let now = uam_rt::now_ns();
                std::hint::black_box(live.due(now));
                live.uam(1).saturated_periods = k;
                live.publish(now, k, k * 1_000_000, &mut stats, &io, false);
            }
        });
        // iceoryx2 0.10's `Publisher::loan_uninit` boxes one `Rc` per loaned sample (every
        // state and command send pays it too); nothing else may allocate.
        assert!(
            n <= 2_000,
            "publishing allocated {n} times in 2000 publications"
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
