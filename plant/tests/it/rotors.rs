//! The rotors' lag (`[actuators]`): a step in the commanded speed gives the closed form
//! `c + (w0 - c) exp(-t / tau)`, with the up constant rising and the down one falling; ideal
//! actuators keep no rotor state and the old trajectory layout; the closed-loop report gains
//! the eight rotor states.

use std::path::PathBuf;

use crate::{plant_of, run};
use uam_control::scenario::ScenarioKind;
use uam_control::{LeaderLaw, RunSpec};
use uam_model::params::{ActuatorParams, Params};
use uam_msg::{CommandV1, Role};
use uam_plant::closed_loop::closed_loop_modes;
use uam_plant::plant::Plant;
use uam_plant::trajectory::{columns, columns_for, Layout};

/// A command of thrust `thrust` and no torques (every rotor at the same speed).
fn thrust_command(p: &Plant, role: Role, thrust: f64) -> CommandV1 {
    let mut c = p.last_command[role.index()];
    c.u = [thrust, 0.0, 0.0, 0.0];
    c
}

/// Ticks `periods` with one thrust command and returns each tick's rotor states.
fn step_response(p: &Params, thrust: f64, periods: usize) -> (Vec<[[f64; 4]; 2]>, f64) {
    let mut plant = plant_of(p);
    let b = p.uav.thrust_coeff;
    let target = (thrust / (4.0 * b)).sqrt();
    let mut out = Vec::new();
    for _ in 0..periods {
        plant.begin_tick();
        let l = thrust_command(&plant, Role::Leader, thrust);
        let f = thrust_command(&plant, Role::Follower, thrust);
        let (rec, stepped) = plant.end_tick([Some(&l), Some(&f)]);
        stepped.unwrap();
        out.push(rec.rotor_state.expect("lagging rotors are states"));
    }
    (out, target)
}

fn check_closed_form(p: &Params, thrust: f64, tau: f64, rising: bool) {
    let (w, c) = step_response(p, thrust, 60);
    let period = p.control_period_s();
    for (k, row) in w.iter().enumerate() {
        for i in 0..2 {
            for r in 0..4 {
                let w0 = w[0][i][r];
                assert_eq!(w0 < c, rising, "the step goes the wrong way");
                let expect = c + (w0 - c) * (-(k as f64) * period / tau).exp();
                let got = row[i][r];
                assert!(
                    (got - expect).abs() <= 1e-9 * c,
                    "tick {k} UAM {i} rotor {r}: {got} rad/s, closed form {expect}"
                );
            }
        }
    }
}

fn realistic() -> Params {
    let mut p = Params::paper();
    p.actuators = ActuatorParams::realistic();
    p
}

#[test]
fn a_speed_step_follows_the_up_and_down_time_constants() {
    let p = realistic();
    let hover = 9.81 * 2.0;
    // Well above and below every rotor's hover speed of the pair (1.5x and 0.5x of a
    // thrust above the heavier UAM's weight).
    check_closed_form(&p, 3.0 * hover, p.actuators.time_constant_up_s, true);
    check_closed_form(&p, 0.3 * hover, p.actuators.time_constant_down_s, false);
    // The same with the sub-steps of a finer physics step: the solution is exact.
    let mut q = p.clone();
    q.timing.physics_dt = uam_model::params::PhysicsDt::Seconds(2.5e-4);
    check_closed_form(&q, 3.0 * hover, q.actuators.time_constant_up_s, true);
}

#[test]
fn ideal_actuators_keep_no_state_and_the_old_columns() {
    let p = Params::paper();
    assert!(plant_of(&p).rotors.is_none());
    assert_eq!(columns_for(2, Layout::default()), columns(2));
    let dir = |name: &str| {
        let d = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join(format!("rotors-{name}"));
        let _ = std::fs::remove_dir_all(&d);
        d
    };
    let spec = RunSpec {
        scenario: ScenarioKind::Study1,
        law: LeaderLaw::Model,
        duration_s: Some(1.0),
        trajectory: None,
    };
    let (a, b) = (dir("ideal"), dir("realistic"));
    run(&p, &spec, Some(&a)).unwrap();
    let s = run(&realistic(), &spec, Some(&b)).unwrap();
    assert!(!s.diverged);
    let header = |d: &PathBuf| {
        let t = std::fs::read_to_string(d.join("trajectory.csv")).unwrap();
        t.lines().next().unwrap().to_string()
    };
    assert_eq!(header(&a), columns(2).join(","));
    assert_eq!(
        header(&b),
        columns_for(2, Layout::of(&realistic())).join(",")
    );
    assert!(header(&b).contains("l_w1") && header(&b).contains("f_w4"));
}

#[test]
fn the_closed_loop_report_has_eight_rotor_states() {
    let ideal = closed_loop_modes(&Params::paper(), LeaderLaw::Model).unwrap();
    let lag = closed_loop_modes(&realistic(), LeaderLaw::Model).unwrap();
    assert_eq!(lag.states, ideal.states + 8);
    assert!(
        lag.equilibrium_residual < 1e-9,
        "{}",
        lag.equilibrium_residual
    );
    assert!(lag.stable, "max |z| {}", lag.max_abs_z);
}

#[test]
fn lagging_rotors_allocate_nothing_per_tick() {
    let mut p = realistic();
    p.actuators.esc_rate_hz = 400.0;
    p.actuators.quantisation_steps = 1000;
    let mut plant = plant_of(&p);
    plant.begin_tick();
    plant.end_tick([None, None]).1.unwrap();
    let ((), n) = uam_rt::alloc_count::allocations(|| {
        for _ in 0..300 {
            plant.begin_tick();
            let (rec, r) = plant.end_tick([None, None]);
            r.unwrap();
            assert!(rec.rotor_state.is_some());
        }
    });
    assert_eq!(n, 0, "the rotor model allocated");
}
