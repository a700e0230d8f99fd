//! The sensor model in the pipeline: a seed reproduces a run byte for byte, another seed
//! changes it, and the ideal sensors leave the true states untouched.

use std::path::PathBuf;

use crate::run;
use uam_control::scenario::ScenarioKind;
use uam_control::{LeaderLaw, RunSpec};
use uam_model::params::{Params, SensorParams};
use uam_rt::alloc_count::allocations;

fn study1(duration_s: f64) -> RunSpec {
    RunSpec {
        scenario: ScenarioKind::Study1,
        law: LeaderLaw::Model,
        duration_s: Some(duration_s),
        trajectory: None,
    }
}

fn trajectory(p: &Params, name: &str) -> Vec<u8> {
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join(format!("sensors-{name}"));
    let _ = std::fs::remove_dir_all(&dir);
    let s = run(p, &study1(3.0), Some(&dir)).unwrap();
    assert!(!s.diverged, "{name} diverged");
    std::fs::read(dir.join("trajectory.csv")).unwrap()
}

#[test]
fn same_seed_same_bytes_other_seed_other_bytes() {
    let mut p = Params::paper();
    p.sensors = SensorParams::realistic();
    p.sensors.seed = 11;
    let a = trajectory(&p, "a");
    let b = trajectory(&p, "b");
    assert!(a == b, "the same seed gave two different trajectories");
    p.sensors.seed = 12;
    let c = trajectory(&p, "c");
    assert!(a != c, "another seed gave the same trajectory");
    let ideal = trajectory(&Params::paper(), "ideal");
    assert!(a != ideal, "realistic sensors changed nothing");
}

#[test]
fn ideal_sensors_with_any_seed_are_the_truth() {
    let mut p = Params::paper();
    p.sensors.seed = 99;
    assert!(trajectory(&p, "seed99") == trajectory(&Params::paper(), "seed0"));
}

#[test]
fn realistic_sensors_allocate_nothing_per_tick() {
    let mut p = Params::rod();
    p.sensors = SensorParams::realistic();
    p.sensors.wrench.lpf_hz = 100.0;
    let mut plant = crate::plant_of(&p);
    let mut last = plant.begin_tick();
    let (_, r) = plant.end_tick([None, None]);
    r.unwrap();
    let ((), n) = allocations(|| {
        // 300 ticks: the 240 Hz pose samples, the delay lines wrap many times.
        for _ in 0..300 {
            last = plant.begin_tick();
            let (_, r) = plant.end_tick([None, None]);
            r.unwrap();
        }
    });
    assert_eq!(n, 0, "the sensor model allocated");
    // The counter works, and the ticks measured something.
    let (_, n) = allocations(|| std::hint::black_box(Vec::<u8>::with_capacity(8)));
    assert!(n > 0);
    assert!(last[0].wrench != [0.0; 6] && plant.tick == 301);
}
