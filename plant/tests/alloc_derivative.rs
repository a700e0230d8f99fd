//! The hot paths allocate nothing: a counting global allocator around the pair derivative,
//! an RK4 step and a controller step, and around whole ticks of the in-process pipeline
//! (plant, screening, metrics, the trajectory row handed to the logger's queue).

#![allow(clippy::needless_range_loop)]

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Mutex;

use std::sync::mpsc::sync_channel;
use uam_control::scenario::{Scenario, ScenarioKind};
use uam_control::{make_pair, Controller, LeaderLaw, Measured};
use uam_model::integrate::rk4_step;
use uam_model::pair::{PairData, PairModel};
use uam_model::params::Params;
use uam_msg::Role;
use uam_node::{screen, Responder};
use uam_plant::plant::Plant;
use uam_plant::record::Metrics;
use uam_plant::trajectory::Row;

struct Counting;
static ALLOCS: AtomicUsize = AtomicUsize::new(0);

thread_local! {
    /// Only the test threads count (set by `counted`): the test harness's own thread allocates
    /// whenever another test finishes, and with two tests at once that landed inside a count.
    static COUNTED: Cell<bool> = const { Cell::new(false) };
}

/// Marks the calling thread as one whose allocations count.
fn counted() {
    COUNTED.with(|c| c.set(true));
}

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, l: Layout) -> *mut u8 {
        if COUNTED.try_with(Cell::get).unwrap_or(false) {
            ALLOCS.fetch_add(1, Ordering::SeqCst);
        }
        unsafe { System.alloc(l) }
    }
    unsafe fn dealloc(&self, p: *mut u8, l: Layout) {
        unsafe { System.dealloc(p, l) }
    }
}

#[global_allocator]
static A: Counting = Counting;

/// The counter is global: the tests of this file take turns.
static SERIAL: Mutex<()> = Mutex::new(());

#[test]
fn derivative_step_and_controllers_do_not_allocate() {
    let _turn = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    counted();
    let p = Params::paper();
    let model = PairModel::new(&p);
    let mut data = PairData::new(&model);
    let mut x = model.initial;
    let u = model.hover_inputs(&mut data, &x);
    let mut plant = Plant::new(&p).unwrap();
    let scen = Scenario::new(
        ScenarioKind::Study1,
        nalgebra::Vector3::from(p.init.leader_position),
        0.0,
    );
    let (mut leader, mut follower) = make_pair(&p, scen, LeaderLaw::Model);
    let [sl, sf] = plant.begin_tick();
    // Warm up (lazy statics, first-use paths), then count.
    let _ = model.derivative(&mut data, &x, &u);
    let _ = leader.step(&Measured::from(&sl));
    let _ = follower.step(&Measured::from(&sf));
    let before = ALLOCS.load(Ordering::SeqCst);
    for _ in 0..100 {
        let d = model.derivative(&mut data, &x, &u).unwrap();
        std::hint::black_box(d);
        rk4_step(&model, &mut data, &mut x, &u, 0.25e-3).unwrap();
        std::hint::black_box(leader.step(&Measured::from(&sl)));
        std::hint::black_box(follower.step(&Measured::from(&sf)));
    }
    let after = ALLOCS.load(Ordering::SeqCst);
    assert_eq!(after - before, 0, "allocations in the hot path");
    // The counter works: a Vec allocates.
    let v: Vec<u8> = Vec::with_capacity(16);
    std::hint::black_box(&v);
    assert!(ALLOCS.load(Ordering::SeqCst) > after);
}

#[test]
fn pipeline_ticks_do_not_allocate() {
    let _turn = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    counted();
    let p = Params::paper();
    let n = p.n_joints();
    let mut plant = Plant::new(&p).unwrap();
    let scen = Scenario::new(
        ScenarioKind::Study1,
        nalgebra::Vector3::from(p.init.leader_position),
        0.0,
    );
    let (mut leader, mut follower) = make_pair(&p, scen, LeaderLaw::Model);
    let mut metrics = Metrics::new(&plant, scen);
    let mut resp = Role::ALL.map(|r| Responder::new(r, &p));
    let mut accepted = [None; 2];
    // The logger's queue, preallocated; nobody drains it while counting.
    let (tx, rx) = sync_channel::<Row>(300);
    let mut tick = |plant: &mut Plant, metrics: &mut Metrics| {
        let [sl, sf] = plant.begin_tick();
        let cmds = [
            resp[0].answer(&mut leader, &sl, 0),
            resp[1].answer(&mut follower, &sf, 0),
        ];
        let [ok_l, ok_f] = [0, 1].map(|i| {
            screen(
                &cmds[i],
                Role::ALL[i],
                n,
                &mut accepted[i],
                &mut plant.stats[i],
            )
            .copied()
        });
        let (rec, stepped) = plant.end_tick([ok_l.as_ref(), ok_f.as_ref()]);
        metrics.update(&rec);
        stepped.unwrap();
        tx.try_send(Row::from_record(&rec)).unwrap();
    };
    for _ in 0..10 {
        tick(&mut plant, &mut metrics);
    }
    let before = ALLOCS.load(Ordering::SeqCst);
    for _ in 0..250 {
        tick(&mut plant, &mut metrics);
    }
    let after = ALLOCS.load(Ordering::SeqCst);
    assert_eq!(after - before, 0, "allocations in the pipeline's tick");
    assert_eq!(rx.try_iter().count(), 260);
    // The ticks did run: the plant's clock moved.
    assert_eq!(plant.tick, 260);
}
