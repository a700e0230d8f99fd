//! The hot paths allocate nothing: a counting global allocator around the pair derivative,
//! an RK4 step and a controller step, and around whole ticks of the in-process pipeline
//! (plant, screening, metrics, the trajectory row handed to the logger's queue).

#![allow(clippy::needless_range_loop)]

use uam_control::scenario::{Scenario, ScenarioKind};
use uam_control::{make_pair, Controller, LeaderLaw, Measured};
use uam_model::integrate::rk4_step;
use uam_model::pair::{PairData, PairModel};
use uam_model::params::Params;
use uam_plant::batch_pool::BatchSender;
use uam_plant::record::Metrics;
use uam_plant::stepper::{Controllers, Stepper};
use uam_rt::alloc_count::allocations;

#[test]
fn derivative_step_and_controllers_do_not_allocate() {
    let p = Params::paper();
    let model = PairModel::new(&p);
    let mut data = PairData::new(&model);
    let mut x = model.initial;
    let u = model.hover_inputs(&mut data, &x);
    let mut plant = crate::plant_of(&p);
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
    let ((), n) = allocations(|| {
        for _ in 0..100 {
            let d = model.derivative(&mut data, &x, &u).unwrap();
            std::hint::black_box(d);
            rk4_step(&model, &mut data, &mut x, &u, 0.25e-3).unwrap();
            std::hint::black_box(leader.step(&Measured::from(&sl)));
            std::hint::black_box(follower.step(&Measured::from(&sf)));
        }
    });
    assert_eq!(n, 0, "allocations in the hot path");
    // The counter works: a Vec allocates.
    let (_, n) = allocations(|| std::hint::black_box(Vec::<u8>::with_capacity(16)));
    assert!(n > 0);
}

#[test]
fn pipeline_ticks_do_not_allocate() {
    let p = Params::paper();
    let plant = crate::plant_of(&p);
    let scen = Scenario::new(
        ScenarioKind::Study1,
        nalgebra::Vector3::from(p.init.leader_position),
        0.0,
    );
    let mut metrics = Metrics::new(&plant.facts(), scen);
    let mut stepper = Stepper::new(plant, Controllers::new(&p, scen, LeaderLaw::Model));
    // The logger's queue and its batches, preallocated; nobody drains it while counting.
    // Rows go in batches, as the pipeline sends them.
    let (mut rows, rx) = BatchSender::new(16, Some(std::time::Duration::ZERO));
    let mut tick = |stepper: &mut Stepper<Controllers>, metrics: &mut Metrics| {
        let (rec, stepped) = stepper.tick();
        metrics.update(&rec);
        stepped.unwrap();
        rows.push_record(&rec).unwrap();
    };
    for _ in 0..10 {
        tick(&mut stepper, &mut metrics);
    }
    let ((), n) = allocations(|| {
        for _ in 0..250 {
            tick(&mut stepper, &mut metrics);
        }
    });
    assert_eq!(n, 0, "allocations in the pipeline's tick");
    let sent: usize = rx.try_iter().map(|b| b.len).sum();
    assert_eq!(sent, 256, "whole batches of 32 rows reached the queue");
    // The ticks did run: the plant's clock moved.
    assert_eq!(stepper.plant.tick, 260);
}
