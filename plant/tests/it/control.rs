//! Behaviour of the controllers on the pair, in process (the same pipeline `uam run` uses).

#![allow(clippy::needless_range_loop)]

use crate::run;
use uam_control::scenario::{Scenario, ScenarioKind};
use uam_control::RunSpec;
use uam_control::{Follower, LeaderLaw};
use uam_model::params::{ActuatorParams, ObjectModel, Params, PhysicsDt, SensorParams};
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

/// The position loop is overdamped (kp 2, kd 4: its slow pole at 0.59 rad/s), so a 1 m step
/// enters the 5 cm band in ~5.7 s.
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
    assert!(t > 0.5 && t < 7.0, "settling {t}");
    assert!(s.formation_max_m < 0.1, "{}", s.formation_max_m);
}

/// examples/tuning/quick_leader.toml (the reference shaper, quicker loops): every Study I
/// step on `paper` + rigid is inside the 5 cm band within 3 s (2.6 / 1.9 / 2.5 s), where
/// the defaults take longer than the 5 s between steps; the pair holds formation.
#[test]
fn the_quick_leader_settles_every_study1_step_within_3_s() {
    let file = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../examples/tuning/quick_leader.toml"
    );
    let quick = Params::load("paper", Some(std::path::Path::new(file))).unwrap();
    let study1 = spec(ScenarioKind::Study1, LeaderLaw::Model);
    let s = run(&quick, &study1, None).unwrap();
    assert!(!s.diverged);
    for (k, step) in s.leader_settling.iter().enumerate() {
        let t = step.settling_time_s.expect("settles");
        assert!(t < 3.0, "step {k}: {t} s");
    }
    assert!(s.formation_rms_m < 0.015, "{}", s.formation_rms_m);
    assert!(s.saturation_fraction < 0.02, "{}", s.saturation_fraction);
    let slow = run(&Params::paper(), &study1, None).unwrap();
    assert!(slow
        .leader_settling
        .iter()
        .any(|x| x.settling_time_s.is_none_or(|t| t >= 3.0)));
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

/// Study II on the rigid beam: the leader feeds forward the force the follower's admittance
/// and the beam take along the beam (`leader_load_feedforward`), so it no longer lags the
/// sinusoid by that force over its position gain (~0.1 m along the beam without it).
#[test]
fn the_load_feedforward_takes_the_lag_out_of_study2() {
    let rms = |share: f64| {
        let mut p = Params::paper();
        p.control.leader_load_feedforward = share;
        let s = run(&p, &spec(ScenarioKind::Study2, LeaderLaw::Model), None).unwrap();
        assert!(!s.diverged && s.saturation_fraction == 0.0);
        s.leader.rms_position_error_m
    };
    let (with, without) = (rms(1.0), rms(0.0));
    assert!(with < 0.03, "with the feedforward {with}");
    assert!(without > 2.5 * with, "without {without}, with {with}");
}

/// The follower, given only its own states (the plant's follower port), moves the way the
/// leader pulls it: the leader is displaced +y (away from the follower) by a held command
/// offset, and the follower's reference and position go +y too.
#[test]
fn follower_moves_with_a_pull_using_only_its_own_inputs() {
    let p = Params::paper();
    let mut plant = crate::plant_of(&p);
    let scen = Scenario::new(
        ScenarioKind::Step,
        nalgebra::Vector3::from(p.init.leader_position),
        0.0,
    );
    let mut metrics = Metrics::new(&plant.facts(), scen);
    let mut follower = Follower::new(&p);
    let mut resp = uam_tick::Responder::new(uam_msg::Role::Follower, &p);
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

/// The closed loop linearised at hover (plant, both controllers' discrete updates, the
/// one-period hold): every mode inside the unit circle with margin, every mode below 100 Hz
/// damped. The structural modes above are the beam's and grasp's, damped by the object
/// itself; they must still be inside the circle.
fn assert_stable_at_hover(p: &Params, what: &str, min_damping: f64) {
    let r = uam_plant::closed_loop::closed_loop_modes(p, LeaderLaw::Model).unwrap();
    let worst = &r.modes[0];
    assert!(
        r.stable && r.max_abs_z < 1.0 - 1e-5,
        "{what}: max |z| {} (least damped: {:.2} Hz, damping {:.3}, {:?})",
        r.max_abs_z,
        worst.hz,
        worst.damping,
        worst.states
    );
    for m in r.modes.iter().filter(|m| m.hz < 100.0) {
        assert!(
            m.damping > min_damping,
            "{what}: mode {:.2} Hz has damping {:.4} ({:?})",
            m.hz,
            m.damping,
            m.states
        );
        // Real modes: decaying at least at 0.02 1/s (no creeping integrator).
        assert!(
            m.s_re < -0.02,
            "{what}: mode {:.2} Hz decays at {:.4} 1/s",
            m.hz,
            m.s_re
        );
    }
}

/// The follower's arm mode on the `paper` spring object is the least damped with ideal rotors
/// (33 Hz, 0.032, decaying at 6.7 1/s): the arms' joint rate gain (`arm_kd` 20) is held low for
/// the joint encoders' noise, which it passes to the rotors (30 gives 0.056 here and 2.1-2.4 %
/// rotor jitter on that case's realistic hover).
const STABILITY_MIN_DAMPING: f64 = 0.03;

fn with_object(mut p: Params, o: ObjectModel) -> Params {
    // physics_dt = "auto" picks a step the object model can take (rod + spring: 83 us).
    p.object.model = o;
    p
}

#[test]
fn the_closed_loop_is_asymptotically_stable_at_hover_on_both_presets_and_objects() {
    for (name, preset) in [("paper", Params::paper()), ("rod", Params::rod())] {
        for o in [ObjectModel::Rigid, ObjectModel::Spring] {
            assert_stable_at_hover(
                &with_object(preset.clone(), o),
                &format!("{name} {o:?}"),
                STABILITY_MIN_DAMPING,
            );
        }
    }
}

/// With the rotors lagging (`[actuators] realistic`) the loop stays asymptotically stable on
/// all four cases. The least-damped modes there are the two UAVs' yaw on the massless spring
/// (22 Hz `paper`, 38 Hz `rod`, ~0.009): their damping is the object's own, the rotors' drag
/// cannot reach them through the lag. Fed to lagging rotors unfiltered, the leader's measured
/// wrench grows a mode (leader roll against its first joint, ~+2 1/s) on the spring.
#[test]
fn with_lagging_rotors_the_closed_loop_is_stable_and_an_unfiltered_wrench_is_not() {
    for (name, preset) in [("paper", Params::paper()), ("rod", Params::rod())] {
        for o in [ObjectModel::Rigid, ObjectModel::Spring] {
            let mut p = with_object(preset.clone(), o);
            p.actuators = ActuatorParams::realistic();
            assert_stable_at_hover(&p, &format!("{name} {o:?}, lagging rotors"), 0.005);
            if o == ObjectModel::Spring {
                p.control.leader_wrench_filter = false;
                let r = uam_plant::closed_loop::closed_loop_modes(&p, LeaderLaw::Model).unwrap();
                let m = &r.modes[0];
                assert!(!r.stable && m.s_re > 1.0, "{name}: {m:?}");
                assert!(m.states.iter().any(|(n, _)| n == "leader roll"), "{m:?}");
            }
        }
    }
}

/// With raw sensor samples the closed-loop map spans one period of their schedule (240 Hz
/// motion capture against 1 kHz: 25 periods) and holds the sensing chain and both
/// estimators: per pair the IMU's velocity memory (6), the F/T delay line (12 per period of
/// delay), the held pose and its delay line (12 + 12 per period of latency); per vehicle
/// the estimator's horizon entries a late pose can still reach (one per period of latency,
/// 21 coordinates each),
/// the gyro (6) and joint-rate (2 per joint) low-passes; both laws' yaw torque filters and
/// the leader's roll reaction and yaw compensation filters (4). The realistic loop is stable
/// on the rigid beam.
#[test]
fn with_raw_samples_the_closed_loop_holds_the_estimators_and_is_stable() {
    let mut p = Params::paper();
    p.actuators = ActuatorParams::realistic();
    let ideal = uam_plant::closed_loop::closed_loop_modes(&p, LeaderLaw::Model).unwrap();
    assert_eq!((ideal.map_periods, ideal.sensing_states), (1, 0));
    p.sensors = SensorParams::realistic();
    let r = uam_plant::closed_loop::closed_loop_modes(&p, LeaderLaw::Model).unwrap();
    let (wrench, latency) = (1, 4);
    let per_vehicle = latency * 21 + 6 + 2 * p.n_joints();
    let sensing = 6 + 12 * wrench + 12 + 12 * latency + 2 * per_vehicle;
    assert_eq!(r.map_periods, 25);
    assert_eq!(r.sensing_states, sensing);
    assert_eq!(r.states, ideal.states + sensing + 4);
    assert!(r.equilibrium_residual < 1e-9, "{}", r.equilibrium_residual);
    assert!(r.covariance_settled_s.is_some_and(|s| s > 10.0));
    let low = r.modes.iter().filter(|m| m.hz < 100.0);
    let worst = low.min_by(|a, b| a.damping.total_cmp(&b.damping)).unwrap();
    assert!(r.stable && worst.damping > 0.02, "{worst:?}");
}

/// The linearised schedule-period map predicts the loop itself: from hover with a small
/// leader roll, four maps (100 ms) of the noise-free loop with raw samples and lagging
/// rotors (one time constant both ways, so the loop is differentiable there) end where
/// `matrix^4` says, on every coordinate. A state the map left out (a delay line, an
/// estimator entry) would be reset at every period of the linearisation and miss here.
#[test]
fn the_schedule_period_map_predicts_the_noise_free_loop() {
    let mut p = Params::paper();
    p.sensors = SensorParams::realistic();
    p.actuators = ActuatorParams::realistic();
    p.actuators.time_constant_down_s = p.actuators.time_constant_up_s;
    let map = uam_plant::closed_loop::ClosedLoopMap::new(&p, LeaderLaw::Model).unwrap();
    let k = map
        .labels()
        .iter()
        .position(|l| l == "leader roll")
        .unwrap();
    // Small enough for the mixer's square roots to be linear (the gap is 2e-5 of the
    // deviation here, 2e-4 at 1e-5 rad; one horizon entry left out: 1.3).
    let e = 1e-6;
    let mut predicted = nalgebra::DVector::zeros(map.matrix.nrows());
    predicted[k] = e;
    for _ in 0..4 {
        predicted = &map.matrix * predicted;
    }
    let simulated = map.simulate(k, e, 4).unwrap();
    let (gap, size) = ((&predicted - &simulated).amax(), simulated.amax());
    let worst = (&predicted - &simulated).iamax();
    assert!(size > 0.1 * e, "the perturbation died out: {size}");
    assert!(
        gap < 1e-4 * size,
        "gap {gap:.3e} of {size:.3e}, worst at {}",
        map.labels()[worst]
    );
}

/// The law before the stability work (the paper's admittance as printed, v = beta F with the
/// pitch-torque term, the leader cancelling the measured wrench): the closed loop at hover
/// has a growing ~4-5 Hz mode in the follower's pitch and integrated reference (the limit
/// cycle every Study I run fell into). Shows the stability test above can fail.
#[test]
fn the_previous_law_has_a_growing_pitch_mode_at_hover() {
    let mut p = Params::paper();
    previous_law(&mut p);
    let r = uam_plant::closed_loop::closed_loop_modes(&p, LeaderLaw::Model).unwrap();
    assert!(!r.stable, "max |z| {}", r.max_abs_z);
    let m = &r.modes[0];
    assert!(m.s_re > 1.0 && m.hz > 3.0 && m.hz < 7.0, "{m:?}");
    assert!(
        m.states.iter().any(|(n, _)| n.starts_with("follower")),
        "{m:?}"
    );
}

/// Study I: after the last step (10 s) the pair comes to rest; the residual peak-to-peaks
/// over the last 2 s are what a bounded limit cycle would show. `paper` at 30 s; `rod` at
/// 45 s: its least-decaying oscillatory mode (the pair's x translation, 0.28 Hz, damping
/// 0.096, Re s = -0.17 1/s) still shows 6 mm p2p over 28-30 s.
#[test]
fn study1_comes_to_rest_residual_oscillation() {
    for (name, preset, d) in [
        ("paper", Params::paper(), 30.0),
        ("rod", Params::rod(), 45.0),
    ] {
        let spec = RunSpec {
            scenario: ScenarioKind::Study1,
            law: LeaderLaw::Model,
            duration_s: Some(d),
            trajectory: None,
        };
        let s = run(&preset, &spec, None).unwrap();
        assert!(!s.diverged, "{name}");
        let last = s.residual_oscillation.last().expect("a hold at the end");
        assert!((last.to_s - d).abs() < 1e-9 && (last.from_s - (d - 2.0)).abs() < 1e-9);
        for (who, o) in [("leader", &last.leader), ("follower", &last.follower)] {
            assert!(
                o.position_m < 5e-3,
                "{name} {who} position p2p {}",
                o.position_m
            );
            assert!(
                o.reference_m < 5e-3,
                "{name} {who} reference p2p {}",
                o.reference_m
            );
            assert!(
                o.attitude_deg < 0.1,
                "{name} {who} attitude p2p {}",
                o.attitude_deg
            );
            assert!(
                o.rotor_pct < 1.0,
                "{name} {who} rotor p2p {} %",
                o.rotor_pct
            );
        }
    }
}

/// The control parameters as they were before the closed-loop stability work.
fn previous_law(p: &mut Params) {
    p.control = uam_model::params::ControlParams {
        pos_kp: [4.0; 3],
        pos_kd: [4.0; 3],
        pos_ki: [0.0; 3],
        pos_i_zone: 0.05,
        pos_i_max: 0.5,
        ref_max_speed: [0.0; 3],
        ref_max_acc: [0.0; 3],
        ref_max_yaw_torque: 0.0,
        ref_max_yaw_acc: 0.0,
        tilt_kp: 100.0,
        tilt_kd: 18.0,
        yaw_kp: 6.0,
        yaw_kd: 5.0,
        yaw_ki: 0.0,
        yaw_i_zone: 0.1,
        yaw_i_max: 0.5,
        max_tilt: 0.5,
        arm_kp: vec![100.0, 100.0],
        arm_kd: vec![20.0, 20.0],
        arm_joint_stiffness: vec![0.0, 0.0],
        arm_joint_damping: vec![0.0, 0.0],
        arm_roll_compensation: true,
        reaction_compensation: [true, true, false],
        reaction_compensation_spring: [true, false, false],
        leader_arm_wrench_cancel: true,
        leader_reaction_wrench: true,
        leader_wrench_filter: false,
        leader_force_lpf_hz: 20.0,
        gyro_lpf_hz: 40.0,
        yaw_torque_lpf_hz: 0.0,
        leader_roll_reaction_lpf_hz: 0.0,
        leader_yaw_compensation_lpf_hz: 0.0,
        leader_raw_wrench_lpf_hz: 0.0,
        joint_rate_lpf_hz: 0.0,
        wrench_tare_s: 0.0,
        beta: 1.0,
        follower_pitch_torque_gain: 6.0,
        follower_lpf_hz: 10.0,
        follower_lpf_order: 1,
        follower_max_yaw_rate: 0.5,
        follower_yaw_admittance_gain: 1.0,
        follower_virtual_mass: 0.0,
        follower_acc_feedforward: 0.0,
        leader_load_feedforward: 0.0,
        lee_kx: [4.0; 3],
        lee_kv: [4.0; 3],
        lee_kr: [100.0, 100.0, 16.0],
        lee_kw: [18.0, 18.0, 8.0],
    };
}

#[test]
fn plant_refuses_a_physics_step_above_the_rk4_limit() {
    // The spring object's fastest open-loop mode (575 Hz) limits RK4 to ~0.78 ms: a 1 ms step
    // is above it and must be refused, one step below it accepted.
    let mut p = with_object(Params::paper(), ObjectModel::Spring);
    let r = uam_model::modes::modes(&uam_model::pair::PairModel::new(&p));
    assert!(
        r.max_rk4_dt < 1e-3 && r.max_rk4_dt > 0.5e-3,
        "{}",
        r.max_rk4_dt
    );
    p.timing.physics_dt = PhysicsDt::Seconds(1e-3);
    let e = uam_plant::step::resolve(&p).unwrap_err().to_string();
    assert!(e.contains("stability limit"), "{e}");
    p.timing.physics_dt = PhysicsDt::Seconds(0.5e-3);
    assert!(uam_plant::step::resolve(&p).is_ok());
}

/// The spring object at a step far finer than RK4 needs (83 us, no numerical damping left):
/// the closed loop is still stable. Its ~575 Hz structural mode (seen at 424 Hz through the
/// 1 kHz sampling) is lightly damped by the object itself (0.0006) and fed by the follower's
/// admittance through its wrench filter; the second-order filter keeps it inside the circle,
/// the first-order one of the same cut-off does not (so this test can fail).
#[test]
fn the_spring_object_is_stable_at_a_fine_physics_step() {
    for (name, preset) in [("paper", Params::paper()), ("rod", Params::rod())] {
        let mut p = with_object(preset, ObjectModel::Spring);
        p.timing.physics_dt = PhysicsDt::Seconds(1e-3 / 12.0);
        let r = uam_plant::closed_loop::closed_loop_modes(&p, LeaderLaw::Model).unwrap();
        assert!(
            r.stable && r.max_abs_z < 1.0 - 1e-5,
            "{name}: max |z| {}",
            r.max_abs_z
        );
        if name == "paper" {
            p.control.follower_lpf_order = 1;
            let r = uam_plant::closed_loop::closed_loop_modes(&p, LeaderLaw::Model).unwrap();
            assert!(
                !r.stable,
                "{name}, first-order filter: max |z| {}",
                r.max_abs_z
            );
        }
    }
}

/// Study I on the spring object at that fine step flies through without diverging (the loop
/// used to survive only on RK4's numerical damping at the coarser auto step).
#[test]
fn study1_on_the_spring_object_at_a_fine_step_does_not_diverge() {
    let mut p = with_object(Params::paper(), ObjectModel::Spring);
    p.timing.physics_dt = PhysicsDt::Seconds(1e-3 / 12.0);
    let s = run(&p, &spec(ScenarioKind::Study1, LeaderLaw::Model), None).unwrap();
    assert!(!s.diverged, "diverged at {:?}", s.diverged_at_s);
    assert!(s.formation_rms_m < 0.015, "{}", s.formation_rms_m);
    assert!(s.saturation_fraction < 0.01, "{}", s.saturation_fraction);
}

/// A pair that falls is lost even while every number stays finite (nothing stops a fall in
/// the simulation): rotors that cannot reach hover speed drop it, and the summary reports it
/// diverged once a UAV tips past 90 deg or is 10 m from its reference, not "completed".
#[test]
fn a_falling_pair_is_reported_diverged() {
    let mut p = Params::paper();
    p.uav.max_rotor_speed = 150.0; // hover needs ~221 rad/s
    let spec = RunSpec {
        scenario: ScenarioKind::Hover,
        law: LeaderLaw::Model,
        duration_s: Some(3.0),
        trajectory: None,
    };
    let s = run(&p, &spec, None).unwrap();
    assert!(s.diverged, "a falling pair reported as {s:?}");
    let t = s.diverged_at_s.unwrap();
    assert!(t > 0.0 && t < 3.0, "lost at {t} s");
}

/// The leader's position error at the end of `dir`'s trajectory, m (largest axis).
fn final_leader_error(dir: &std::path::Path) -> f64 {
    let text = std::fs::read_to_string(dir.join("trajectory.csv")).unwrap();
    let mut lines = text.lines();
    let head: Vec<&str> = lines.next().unwrap().split(',').collect();
    let last: Vec<f64> = text
        .lines()
        .last()
        .unwrap()
        .split(',')
        .map(|v| v.parse().unwrap_or(f64::NAN))
        .collect();
    let col = |n: &str| last[head.iter().position(|h| *h == n).unwrap()];
    ["x", "y", "z"]
        .iter()
        .map(|a| (col(&format!("l_{a}")) - col(&format!("l_{a}r"))).abs())
        .fold(0.0, f64::max)
}

/// A gripper F/T sensor's bias (0.2 N per axis, nothing else) is zeroed against the load the
/// model expects at the start, so even the printed PD (`pos_ki` 0) holds the hover exactly;
/// read into the thrust and compensation as load, it held that PD 2-5 cm off its reference.
/// The position integral, with nothing left to hold, does not move it either.
#[test]
fn a_wrench_bias_is_zeroed_and_the_pd_leader_holds_its_hover() {
    let mut p = Params::paper();
    p.sensors.wrench.force_bias = 0.2;
    p.sensors.seed = 4;
    let mut s = spec(ScenarioKind::Hover, LeaderLaw::Model);
    s.duration_s = Some(30.0);
    let error = |p: &Params| {
        let dir = tempfile::tempdir().unwrap();
        let sum = run(p, &s, Some(dir.path())).unwrap();
        assert!(!sum.diverged);
        final_leader_error(dir.path())
    };
    let pid = error(&p);
    p.control.pos_ki = [0.0; 3];
    let pd = error(&p);
    assert!(pd < 1e-6, "the bias moved the PD leader {pd} m");
    assert!(pid < 1e-6, "with the integral the leader ends {pid} m off");
}

/// The delay line is part of the linearisation: the `rod` loop holds two periods of added
/// actuation delay and grows at three, and Study I simulated at both agrees.
#[test]
fn the_delay_margin_of_the_linearised_loop_is_what_simulation_finds() {
    let m = uam_plant::margins::delay_margin(&Params::rod(), LeaderLaw::Model).unwrap();
    assert_eq!(
        (m.stable_periods, m.unstable_periods),
        (Some(2), Some(3)),
        "{m:?}"
    );
    assert!(m.growth_per_s.unwrap() > 0.0, "{m:?}");
    assert!(m.below.as_ref().unwrap().diverged_at_s.is_none(), "{m:?}");
    assert!(m.above.as_ref().unwrap().diverged_at_s.is_some(), "{m:?}");
}

/// A gain margin is the edge of stability: the `rod` leader's position gains hold up to the
/// factor found and no further (within the search's 1 %). The stiff attitude loop leaves the
/// position loop room: about ten times its gains.
#[test]
fn a_gain_margin_is_where_the_linearised_loop_turns_unstable() {
    use uam_plant::margins::{gain_margin, GainLoop};
    let p = Params::rod();
    let g = GainLoop::LeaderPosition;
    let m = gain_margin(&p, LeaderLaw::Model, g).unwrap();
    let up =
        m.up.expect("a position loop twenty times as stiff is not stable");
    assert!(up > 1.5 && up < 20.0, "{m:?}");
    let stable = |k: f64| {
        uam_plant::closed_loop::closed_loop_modes(&g.scaled(&p, k), LeaderLaw::Model)
            .unwrap()
            .stable
    };
    assert!(stable(up) && !stable(up * 1.02), "{m:?}");
}
