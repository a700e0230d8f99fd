//! Real-time support: the monotonic clock, absolute-deadline pacing with phase
//! offsets and overrun skipping, the real-time knobs, and the per-process latency statistics
//! that each process hands to the launcher at the end of a run.
//!
//! Everything called once per cycle ([`Pacer::wait`], [`Pacer::wait_event`], the `record_*`
//! methods of [`LatencyStats`]) allocates nothing and blocks at most until a deadline the caller
//! chose. Definitions of every reported number: `docs/ARCHITECTURE.md`, "Deadline report".

// Numeric kernels index several fixed-size arrays with one joint or axis index; iterator
// chains there hide which index is which.
#![allow(clippy::needless_range_loop)]

pub mod alloc_count;
mod clock;
mod divergence;
mod knobs;
mod pacer;
mod report;
mod stats;
mod window;
mod witness;

pub use clock::*;
pub use divergence::*;
pub use knobs::*;
pub use pacer::*;
pub use report::*;
pub use stats::*;
pub use window::*;
pub use witness::*;

#[cfg(test)]
mod tests {
    use super::*;
    #[allow(unused_imports)]
    use crate::{clock::*, knobs::*, pacer::*, report::*, stats::*, witness::*};

    const P: u64 = 1_000_000;

    #[test]
    fn strategy_round_trips_and_rejects_garbage() {
        for s in ["sleep", "spin", "spin:2000", "event"] {
            let w: WaitStrategy = s.parse().unwrap();
            assert_eq!(w.to_string(), s);
        }
        assert_eq!(
            "spin".parse::<WaitStrategy>().unwrap(),
            WaitStrategy::SpinThenSleep {
                spin_ns: DEFAULT_SPIN_NS
            }
        );
        assert!("spin:x".parse::<WaitStrategy>().is_err());
        assert!("busy".parse::<WaitStrategy>().is_err());
    }

    #[test]
    fn pacer_rejects_bad_timing() {
        assert!(Pacer::new(FakeClock::new(0), 0, 0, 0, WaitStrategy::Sleep).is_err());
        assert!(Pacer::new(FakeClock::new(0), P, P, 0, WaitStrategy::Sleep).is_err());
    }

    #[test]
    fn fake_clock_lateness_arithmetic() {
        // Epoch 10 ms, offset 200 us: deadlines at 10.2, 11.2, 12.2 ms ...
        let mut p = Pacer::new(
            FakeClock::new(10 * P),
            P,
            200_000,
            10 * P,
            WaitStrategy::Sleep,
        )
        .unwrap();
        p.clock().push_wake_delay(0);
        p.clock().push_wake_delay(37_000);
        let t0 = p.wait();
        assert_eq!(
            (t0.cycle, t0.deadline_ns, t0.woke_ns, t0.lateness_ns),
            (0, 10_200_000, 10_200_000, 0)
        );
        p.clock().advance(300_000); // compute
        let t1 = p.wait();
        assert_eq!(
            (
                t1.cycle,
                t1.deadline_ns,
                t1.lateness_ns,
                t1.overrun,
                t1.skipped
            ),
            (1, 11_200_000, 37_000, false, 0)
        );
        assert_eq!(t1.woke_ns, 11_237_000);
    }

    #[test]
    fn pacer_starts_at_first_future_deadline() {
        let p = Pacer::new(FakeClock::new(5 * P + 1), P, 0, 0, WaitStrategy::Sleep).unwrap();
        assert_eq!(p.next_deadline_ns(), 6 * P);
    }

    #[test]
    fn overrun_runs_late_once_then_skips_whole_periods() {
        let mut p = Pacer::new(FakeClock::new(0), P, 0, 0, WaitStrategy::Sleep).unwrap();
        assert_eq!(p.wait().cycle, 0);
        // Compute overruns by 0.4 period: cycle 1 runs at once, late, nothing skipped.
        p.clock().advance(P + 400_000);
        let t = p.wait();
        assert_eq!(
            (t.cycle, t.lateness_ns, t.overrun, t.skipped),
            (1, 400_000, true, 0)
        );
        // A 3.5-period stall: cycles 2, 3, 4 are gone; cycle 5 runs late by 0.5 period.
        p.clock().set(5 * P + 500_000);
        let t = p.wait();
        assert_eq!(
            (t.cycle, t.lateness_ns, t.overrun, t.skipped),
            (5, 500_000, true, 3)
        );
        // Back on the grid, no burst: the next cycle waits for its own deadline.
        let t = p.wait();
        assert_eq!(
            (t.cycle, t.deadline_ns, t.lateness_ns, t.overrun),
            (6, 6 * P, 0, false)
        );
        assert_eq!((p.cycles(), p.overruns(), p.skipped()), (4, 2, 3));
    }

    #[test]
    fn spin_strategy_sleeps_then_spins_to_the_deadline() {
        let mut p = Pacer::new(
            FakeClock::new(0),
            P,
            0,
            0,
            WaitStrategy::SpinThenSleep { spin_ns: 100_000 },
        )
        .unwrap();
        p.wait();
        // The sleep (to 1.9 ms) wakes 80 us late; the spin still ends exactly on the deadline.
        p.clock().push_wake_delay(80_000);
        let t = p.wait();
        assert_eq!(t.lateness_ns, 0);
        // A wake-up later than the spin window shows up as lateness.
        p.clock().push_wake_delay(130_000);
        assert_eq!(p.wait().lateness_ns, 30_000);
    }

    #[test]
    fn event_wait_gets_deadline_and_bound() {
        let mut p = Pacer::new(FakeClock::new(0), P, 0, 0, WaitStrategy::Event).unwrap();
        let mut seen = (0, 0);
        let t = p.wait_event(|d, b| {
            seen = (d, b);
            false
        });
        assert_eq!(seen, (0, P / 2));
        assert_eq!(t.event, Some(false));
    }

    #[test]
    fn event_wait_that_overshoots_is_booked_to_its_own_cycle() {
        // Offset 0: the plant's state (and its event) arrives 300 us after each tick.
        let clock = FakeClock::new(0);
        let mut p = Pacer::new(&clock, P, 0, 0, WaitStrategy::Event).unwrap();
        let t0 = p.wait_event(|d, _| {
            clock.set(d + 300_000);
            true
        });
        assert_eq!((t0.cycle, t0.lateness_ns, t0.overrun), (0, 300_000, false));
        clock.advance(20_000); // compute
                               // The wait for cycle 1 should end at its bound (1.5 ms), but the timeout overshoots and
                               // the event of cycle 2 ends it at 2.3 ms: booked to cycle 2, one cycle skipped.
        let t1 = p.wait_event(|d, b| {
            assert_eq!((d, b), (P, P + P / 2));
            clock.set(2 * P + 300_000);
            true
        });
        assert_eq!((t1.cycle, t1.lateness_ns, t1.skipped), (2, 300_000, 1));
        // Back in phase: the next wait is for cycle 3, which has not begun.
        clock.advance(20_000);
        let t2 = p.wait_event(|d, _| {
            assert_eq!(d, 3 * P);
            clock.set(d + 300_000);
            true
        });
        assert_eq!(
            (t2.cycle, t2.lateness_ns, t2.overrun, t2.skipped),
            (3, 300_000, false, 0)
        );
        // A timeout that ends inside its own cycle stays there, marked as no event.
        clock.advance(20_000);
        let t3 = p.wait_event(|_, b| {
            clock.set(b);
            false
        });
        assert_eq!(
            (t3.cycle, t3.lateness_ns, t3.event),
            (4, (P / 2) as i64, Some(false))
        );
        let t4 = p.wait_event(|d, _| {
            assert_eq!(d, 5 * P);
            clock.set(d + 300_000);
            true
        });
        assert_eq!((t4.cycle, t4.lateness_ns), (5, 300_000));
        // A second, stale event makes the wait for cycle 6 return at once: it belongs to cycle
        // 5 (booked there again), so the next wait is for cycle 6 itself, not one ahead.
        clock.advance(20_000);
        let t5 = p.wait_event(|d, _| {
            assert_eq!(d, 6 * P);
            true
        });
        assert_eq!((t5.cycle, t5.lateness_ns, t5.skipped), (5, 320_000, 0));
        let t6 = p.wait_event(|d, _| {
            assert_eq!(d, 6 * P);
            clock.set(d + 300_000);
            true
        });
        assert_eq!((t6.cycle, t6.lateness_ns), (6, 300_000));
    }

    fn command_miss_at(stats: &mut LatencyStats, tick: u64) {
        assert!(!stats.check_deadline(tick - 1, Some(tick - 2), tick * P));
    }

    #[test]
    fn late_command_is_a_miss() {
        let mut plant = LatencyStats::new("plant", P);
        // PacerTick 1: the answer to state 0 arrived.
        assert!(plant.check_deadline(0, Some(0), P));
        // PacerTick 2: the newest command still answers state 0 -- the answer to state 1 is late.
        assert!(!plant.check_deadline(1, Some(0), 2 * P));
        // PacerTick 3: nothing ever arrived for another role is a miss too.
        assert!(!plant.check_deadline(2, None, 3 * P));
        assert_eq!(plant.counters().deadline_checks, 3);
        assert_eq!(plant.counters().deadline_misses, 2);
        let r = plant.report();
        assert_eq!(r.misses.misses, 2);
        assert_eq!(r.misses.ours(), 2);
        assert!((r.misses.per_million - 2e6 / 3.0).abs() < 1e-6);
    }

    fn tick_late(s: &mut LatencyStats, cycle: u64, late: u64) {
        s.record_tick(&PacerTick {
            cycle,
            deadline_ns: cycle * P,
            woke_ns: cycle * P + late,
            lateness_ns: late as i64,
            skipped: 0,
            overrun: false,
            event: None,
        });
    }

    #[test]
    fn misses_are_classified_against_every_loop() {
        let (mut plant, mut leader, mut follower) = (
            LatencyStats::new("plant", P),
            LatencyStats::new("leader", P),
            LatencyStats::new("follower", P),
        );
        for k in 1..100 {
            for s in [&mut plant, &mut leader, &mut follower] {
                tick_late(s, k, 10_000);
            }
        }
        // PacerTick 10: every loop woke 3 ms late -> machine stall.
        for s in [&mut plant, &mut leader, &mut follower] {
            tick_late(s, 10, 3 * P);
        }
        command_miss_at(&mut plant, 13);
        // PacerTick 30: only the leader was late -> ours, late.
        tick_late(&mut leader, 29, 600_000);
        command_miss_at(&mut plant, 30);
        // PacerTick 50: nobody late -> ours, other.
        command_miss_at(&mut plant, 50);
        let r = Report::from_parts(&[plant, leader, follower]);
        assert_eq!(r.misses.misses, 3);
        assert_eq!(
            (
                r.misses.machine_stall,
                r.misses.ours_late,
                r.misses.ours_other
            ),
            (1, 1, 1)
        );
        assert_eq!(r.processes.len(), 3);
    }

    #[test]
    fn a_late_witness_makes_a_miss_the_machines() {
        let (mut plant, mut leader, mut follower) = (
            LatencyStats::new("plant", P),
            LatencyStats::new("leader", P),
            LatencyStats::new("follower", P),
        );
        let mut witness = LatencyStats::new("witness-cpu1", P / 5).with_late_threshold(P / 4);
        for k in 1..100 {
            for s in [&mut plant, &mut leader, &mut follower] {
                tick_late(s, k, 10_000);
            }
        }
        // PacerTick 20: the leader alone woke 0.6 ms late, and so did the witness on its CPU.
        tick_late(&mut leader, 19, 600_000);
        tick_late(&mut witness, 19, 600_000);
        command_miss_at(&mut plant, 20);
        // PacerTick 40: the leader alone, the witness on time (late 0.1 ms: below its threshold).
        tick_late(&mut leader, 39, 600_000);
        tick_late(&mut witness, 39, 100_000);
        command_miss_at(&mut plant, 40);
        let r = Report::from_parts(&[plant, leader, follower, witness]);
        let m = r.misses;
        assert_eq!(
            (m.misses, m.machine_stall, m.witnessed, m.ours_late),
            (2, 1, 1, 1)
        );
        // The witness is reported, but its wake-ups are not counted as our loops' lateness.
        assert_eq!(r.processes.len(), 4);
        assert_eq!(r.lateness.count, 3 * 99 + 2);
    }

    #[test]
    fn both_loops_of_one_cpu_late_is_a_stalled_cpu_unless_one_computed_long() {
        let mk = |n: &str, cpu| LatencyStats::new(n, P).on_cpu(Some(cpu));
        let (mut plant, mut leader, mut follower) =
            (mk("plant", 0), mk("leader", 1), mk("follower", 1));
        for k in 1..100 {
            for s in [&mut plant, &mut leader, &mut follower] {
                tick_late(s, k, 10_000);
            }
        }
        // PacerTick 20: both loops of CPU 1 woke 0.6 ms late, the plant on time: CPU 1 stalled.
        tick_late(&mut leader, 19, 600_000);
        tick_late(&mut follower, 19, 600_000);
        command_miss_at(&mut plant, 20);
        // PacerTick 40: the same, but the leader computed 0.7 ms first: ours.
        leader.record_compute(38 * P + 500_000, 39 * P + 200_000);
        tick_late(&mut leader, 39, 600_000);
        tick_late(&mut follower, 39, 600_000);
        command_miss_at(&mut plant, 40);
        let r = Report::from_parts(&[plant, leader, follower]);
        let m = r.misses;
        assert_eq!(
            (m.misses, m.machine_stall, m.cpu_stall, m.ours_late),
            (2, 1, 1, 1)
        );
    }

    #[test]
    fn touching_late_intervals_coalesce() {
        let mut s = LatencyStats::new("leader", P);
        // Late 0.9 ms at tick 1 ([1 ms, 1.9 ms]) and 0.5 ms at tick 2 ([2 ms, 2.5 ms]): apart.
        tick_late(&mut s, 1, 900_000);
        tick_late(&mut s, 2, 500_000);
        assert_eq!(s.events().len(), 2);
        // A compute of 0.8 ms ending at 3.3 ms is another kind: kept on its own.
        s.record_compute(2_500_000, 3_300_000);
        // Late 1.4 ms at tick 3 ([3 ms, 4.4 ms]) ...
        tick_late(&mut s, 3, 1_400_000);
        // ... and late 0.6 ms at tick 4 ([4 ms, 4.6 ms]) overlaps it: one interval [3, 4.6] ms.
        tick_late(&mut s, 4, 600_000);
        assert_eq!(s.events().len(), 4);
        let last = s.events()[3];
        assert_eq!(
            (last.kind, last.t_ns, last.value_ns),
            (EventKind::LateWake, 4_600_000, 1_600_000)
        );
    }

    #[test]
    fn merged_histograms_are_the_sum_of_their_parts() {
        let mut a = LatencyStats::new("leader", P);
        let mut b = LatencyStats::new("follower", P);
        for v in 1..=1000u64 {
            a.record(Metric::SensorToActuation, v * 100);
            b.record(Metric::SensorToActuation, v * 37);
            b.record(Metric::Compute, v);
        }
        b.record(Metric::SensorToActuation, 7_654_321);
        a.check_deadline(3, None, P);
        let mut m = a.clone();
        m.merge(&b).unwrap();
        for metric in Metric::ALL {
            assert_eq!(
                m.histogram(metric).len(),
                a.histogram(metric).len() + b.histogram(metric).len()
            );
            assert_eq!(
                m.histogram(metric).max(),
                a.histogram(metric).max().max(b.histogram(metric).max())
            );
        }
        assert_eq!(m.histogram(Metric::SensorToActuation).len(), 2001);
        assert!(m
            .histogram(Metric::SensorToActuation)
            .equivalent(m.histogram(Metric::SensorToActuation).max(), 7_654_321));
        assert_eq!(m.counters().deadline_misses, 1);
        assert_eq!(m.events().len(), 1);
        let r = Report::from_parts(&[a, b]);
        assert_eq!(r.sensor_to_actuation.count, 2001);
        assert_eq!(
            r.sensor_to_actuation.max,
            m.histogram(Metric::SensorToActuation).max()
        );
        assert_eq!(
            r.sensor_to_actuation
                .buckets
                .iter()
                .map(|b| b.1)
                .sum::<u64>(),
            2001
        );
    }

    #[test]
    fn stats_survive_serialization() {
        let mut s = LatencyStats::new("plant", P);
        for v in [0, 1, 999, 25_000, 1_000_000, 20 * NS_PER_S] {
            s.record(Metric::IpcCommand, v);
        }
        tick_late(&mut s, 4, 700_000);
        s.check_deadline(4, Some(2), 5 * P);
        let back = LatencyStats::from_bytes(&s.to_bytes().unwrap()).unwrap();
        assert_eq!(back.process(), "plant");
        assert_eq!(back.counters(), s.counters());
        assert_eq!(back.events(), s.events());
        for m in Metric::ALL {
            assert_eq!(back.histogram(m), s.histogram(m));
        }
        // Values beyond the 10 s bound saturate instead of being dropped.
        assert_eq!(back.histogram(Metric::IpcCommand).len(), 6);
        assert!(LatencyStats::from_bytes(b"{}").is_err());
        let json = serde_json::to_string(&back.report()).unwrap();
        let r: Report = serde_json::from_str(&json).unwrap();
        assert_eq!(r, back.report());
        assert!(r.text_table().contains("deadline misses 1 of 1"));
    }

    #[test]
    fn report_merges_the_processes_stats() {
        let tmp = tempfile::Builder::new()
            .prefix("uam-rt-test-")
            .tempdir()
            .unwrap();
        let dir = tmp.path();
        let mut parts = Vec::new();
        for (i, name) in ["plant", "leader", "follower"].iter().enumerate() {
            let mut s = LatencyStats::new(name, P);
            for k in 0..=(10 * i as u64) {
                s.record(Metric::SensorToActuation, 1_000 + k);
            }
            // Through the bytes a stats file carries (uam_node::stats_file).
            parts.push(LatencyStats::from_bytes(&s.to_bytes().unwrap()).unwrap());
        }
        let r = Report::from_parts(&parts);
        assert_eq!(r.sensor_to_actuation.count, 1 + 11 + 21);
        assert_eq!(r.processes.len(), 3);
        r.write_json(&dir.join("latency.json")).unwrap();
        let back: Report =
            serde_json::from_slice(&std::fs::read(dir.join("latency.json")).unwrap()).unwrap();
        assert_eq!(back, r);
    }

    #[test]
    fn real_sleep_until_past_returns_at_once() {
        let t = now_ns();
        sleep_until_ns(t.saturating_sub(1)).unwrap();
        assert!(now_ns() >= t);
    }

    #[test]
    fn knobs_report_each_request() {
        // Affinity to a CPU that cannot exist is refused with an errno text, never a panic.
        let r = apply(&RtKnobs {
            cpu: Some(100_000),
            ..Default::default()
        });
        assert_eq!(r.len(), 1);
        assert!(!r[0].applied);
        assert!(r[0].error.is_some());
        assert!(r[0].to_string().contains("refused"));
        let r = apply(&RtKnobs {
            timer_slack_ns: Some(50_000),
            ..Default::default()
        });
        assert!(r[0].applied, "{}", r[0]);
        assert!(apply(&RtKnobs::default()).is_empty());
    }
}
