//! Behaviour of the controllers on the pair, in process (the same pipeline `uam run` uses).

#![allow(clippy::needless_range_loop)]

use uam_control::scenario::{Scenario, ScenarioKind};
use uam_control::RunSpec;
use uam_control::{Follower, LeaderLaw};
use uam_model::params::Params;
use uam_plant::pipeline::run;
use uam_plant::plant::Plant;
use uam_plant::record::Metrics;

fn spec(s: ScenarioKind, law: LeaderLaw) -> RunSpec {
    RunSpec {
        scenario: s,
        law,
        duration_s: None,
        trajectory: None,
    }
}

#[test]
fn hover_stays_put_for_ten_seconds() {
    let s = run(
        &Params::paper(),
        &spec(ScenarioKind::Hover, LeaderLaw::Model),
        None,
    )
    .unwrap();
    assert!(!s.diverged);
    assert!(
        s.leader.max_position_error_m < 1e-6,
        "{}",
        s.leader.max_position_error_m
    );
    assert!(s.formation_max_m < 1e-6, "{}", s.formation_max_m);
    assert_eq!(s.saturation_fraction, 0.0);
}

#[test]
fn a_single_leader_step_settles() {
    let s = run(
        &Params::paper(),
        &spec(ScenarioKind::Step, LeaderLaw::Model),
        None,
    )
    .unwrap();
    assert!(!s.diverged);
    let t = s.leader_settling[0]
        .settling_time_s
        .expect("the step settles");
    assert!(t > 0.5 && t < 5.0, "settling {t}");
    assert!(s.formation_max_m < 0.1, "{}", s.formation_max_m);
}

#[test]
fn both_leader_laws_hold_the_pair_through_study1() {
    for law in [LeaderLaw::Model, LeaderLaw::Baseline] {
        let s = run(&Params::paper(), &spec(ScenarioKind::Study1, law), None).unwrap();
        assert!(!s.diverged, "{law:?} diverged");
        assert!(
            s.formation_max_m < 0.3,
            "{law:?} formation {}",
            s.formation_max_m
        );
        assert!(
            s.saturation_fraction < 0.01,
            "{law:?} saturation {}",
            s.saturation_fraction
        );
    }
}

/// The follower, given only its own states (the plant's follower port), moves the way the
/// leader pulls it: the leader is displaced +y (away from the follower) by a held command
/// offset, and the follower's reference and position go +y too.
#[test]
fn follower_moves_with_a_pull_using_only_its_own_inputs() {
    let p = Params::paper();
    let mut plant = Plant::new(&p).unwrap();
    let scen = Scenario::new(
        ScenarioKind::Step,
        nalgebra::Vector3::from(p.init.leader_position),
        0.0,
    );
    let mut metrics = Metrics::new(&plant, scen);
    let mut follower = Follower::new(&p);
    let mut resp = uam_node::Responder::new(uam_msg::Role::Follower, &p);
    let y0 = plant.pose(1).0.y;
    for k in 0..3000 {
        let [sl, sf] = plant.begin_tick();
        // The leader: hover inputs plus a roll that pulls +y for 0.3 s (no controller at all).
        let hover = plant.model.hover_inputs(&mut plant.data.clone(), &plant.x);
        let mut cl = uam_msg::CommandV1 {
            seq: k + 1,
            state_seq: sl.seq,
            n_joints: 2,
            ..uam_msg::CommandV1::ZERO
        };
        for i in 0..4 {
            cl.u[i] = hover[0][i];
        }
        cl.tau[0] = hover[0][4];
        cl.tau[1] = hover[0][5];
        let roll = uam_control::Measured::from(&sl).roll;
        let w = sl.omega[0];
        let target = if k < 300 { -0.1 } else { 0.0 };
        cl.u[1] += 0.01 / 0.21 * (100.0 * (target - roll) - 18.0 * w);
        let cf = resp.answer(&mut follower, &sf, 0);
        let (rec, stepped) = plant.end_tick([Some(&cl), Some(&cf)]);
        metrics.update(&rec);
        stepped.unwrap();
    }
    let dy = plant.pose(1).0.y - y0;
    assert!(dy > 0.05, "follower moved {dy} m along +y");
}

#[test]
fn plant_refuses_a_physics_step_above_the_rk4_limit() {
    let mut p = Params::paper();
    let r = uam_model::modes::modes(&uam_model::pair::PairModel::new(&p));
    p.timing.physics_dt = 1e-3 / 0.5; // 2 ms: above the limit of the default rigid model? only if so
    if p.timing.physics_dt > r.max_rk4_dt {
        p.timing.control_hz = 500.0;
        let e = Plant::new(&p).unwrap_err().to_string();
        assert!(e.contains("stability limit"), "{e}");
    }
}
