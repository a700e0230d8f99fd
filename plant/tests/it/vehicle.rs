//! The controllers on a real vehicle's physics (realistic sensors and rotor lag): the estimate
//! they fly on stays within its error budget, and in a hover their rotor commands hold steady
//! (the filters between the sensors and the rotors keep the noise out).

use std::path::PathBuf;

use crate::run;
use uam_control::scenario::ScenarioKind;
use uam_control::{LeaderLaw, RunSpec};
use uam_model::params::{ActuatorParams, ObjectModel, Params, SensorParams};
use uam_plant::trajectory::Trajectory;

fn realistic(mut p: Params, object: ObjectModel) -> Params {
    p.sensors = SensorParams::realistic();
    p.actuators = ActuatorParams::realistic();
    p.object.model = object;
    p
}

fn spec(scenario: ScenarioKind, duration_s: f64) -> RunSpec {
    RunSpec {
        scenario,
        law: LeaderLaw::Model,
        duration_s: Some(duration_s),
        trajectory: None,
    }
}

fn out(name: &str) -> PathBuf {
    let d = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join(format!("vehicle-{name}"));
    let _ = std::fs::remove_dir_all(&d);
    d
}

#[test]
fn the_estimate_the_controllers_fly_on_is_within_its_budget() {
    let dir = out("estimate");
    let p = realistic(Params::paper(), ObjectModel::Rigid);
    let s = run(&p, &spec(ScenarioKind::Study1, 8.0), Some(&dir)).unwrap();
    assert!(!s.diverged);
    let e = s.estimator_rms.expect("raw samples are estimated");
    for (who, r) in [("leader", e.leader), ("follower", e.follower)] {
        assert!(r.position_m < 2e-3, "{who}: {r:?}");
        assert!(r.velocity_m_s < 1e-2, "{who}: {r:?}");
        assert!(r.attitude_deg < 0.2, "{who}: {r:?}");
        // The witness ran: a noisy pose leaves an error, however small.
        assert!(r.position_m > 1e-5 && r.attitude_deg > 1e-4, "{who}: {r:?}");
    }
    let tr = Trajectory::read(&dir.join("trajectory.csv")).unwrap();
    let col = tr.col("f_est_pos").unwrap();
    assert!(col.iter().all(|v| v.is_finite() && *v < 0.01));
    // With the truth in the messages there is no estimate and no column.
    let dir = out("truth");
    let s = run(
        &Params::paper(),
        &spec(ScenarioKind::Study1, 1.0),
        Some(&dir),
    )
    .unwrap();
    assert!(s.estimator_rms.is_none());
    assert!(!Trajectory::read(&dir.join("trajectory.csv"))
        .unwrap()
        .has("l_est_pos"));
}

/// The first row of the last `window_s` of the run.
fn window_start(tr: &Trajectory, window_s: f64) -> usize {
    let t = tr.col("t").unwrap();
    t.iter()
        .position(|x| *x >= t[t.len() - 1] - window_s)
        .unwrap()
}

/// Largest peak-to-peak of one rotor's command over the last `window_s`, as a share of its
/// mean, over both UAVs' rotors.
fn rotor_jitter(tr: &Trajectory, window_s: f64) -> f64 {
    let from = window_start(tr, window_s);
    let mut worst: f64 = 0.0;
    for p in ["l_", "f_"] {
        for k in 1..=4 {
            let c = &tr.col(&format!("{p}rotor{k}")).unwrap()[from..];
            let (lo, hi) = c
                .iter()
                .fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), v| {
                    (l.min(*v), h.max(*v))
                });
            let mean = c.iter().sum::<f64>() / c.len() as f64;
            worst = worst.max((hi - lo) / mean);
        }
    }
    worst
}

/// Without the filters the rotor commands of these hovers jitter by 8-35 % of their mean
/// peak to peak (the gyro's noise through the yaw row, whose authority is the rotors' drag;
/// the F/T noise through the leader's compensation; the encoders' through the arm). Without
/// the leader's compensation filters (`leader_roll_reaction_lpf_hz`,
/// `leader_yaw_compensation_lpf_hz`) `paper` rigid's leader was above 2 %.
#[test]
fn a_realistic_hover_holds_its_rotor_commands_steady() {
    for (name, preset, object) in [
        ("paper-rigid", Params::paper(), ObjectModel::Rigid),
        ("paper-spring", Params::paper(), ObjectModel::Spring),
        ("rod-rigid", Params::rod(), ObjectModel::Rigid),
    ] {
        let dir = out(&format!("hover-{name}"));
        let p = realistic(preset, object);
        let s = run(&p, &spec(ScenarioKind::Hover, 12.0), Some(&dir)).unwrap();
        assert!(!s.diverged && s.saturation_fraction == 0.0, "{name}");
        let tr = Trajectory::read(&dir.join("trajectory.csv")).unwrap();
        let j = rotor_jitter(&tr, 5.0);
        assert!(
            j < 0.02,
            "{name}: rotor commands {:.1} % peak to peak",
            100.0 * j
        );
    }
}

/// Largest |z - reference| of the leader over the run, m.
fn leader_height_error(tr: &Trajectory) -> f64 {
    let z = tr.col("l_z").unwrap();
    let r = tr.col("l_zr").unwrap();
    z.iter()
        .zip(r)
        .map(|(z, r)| (z - r).abs())
        .fold(0.0, f64::max)
}

/// The wrist sensors' biases (up to 0.2 N a force axis) are zeroed against the load the
/// model expects at the start: read into the thrust as load, the leader's sank the pair by
/// 2 cm within 4 s on this seed, until the slow position integral took it back.
#[test]
fn a_biased_wrist_sensor_does_not_sink_the_pair() {
    let dir = out("bias");
    let p = realistic(Params::paper(), ObjectModel::Rigid);
    let s = run(&p, &spec(ScenarioKind::Hover, 4.0), Some(&dir)).unwrap();
    assert!(!s.diverged);
    let tr = Trajectory::read(&dir.join("trajectory.csv")).unwrap();
    let e = leader_height_error(&tr);
    assert!(e < 6e-3, "the leader sank {:.1} mm", 1e3 * e);
}

/// Largest |yaw - reference| of either UAV over the last `window_s`, deg.
fn heading_error_deg(tr: &Trajectory, window_s: f64) -> f64 {
    let from = window_start(tr, window_s);
    let reference = &tr.col("l_yawr").unwrap()[from..];
    ["l_yaw", "f_yaw"]
        .iter()
        .flat_map(|c| {
            let yaw = &tr.col(c).unwrap()[from..];
            yaw.iter().zip(reference).map(|(y, r)| (y - r).abs())
        })
        .fold(0.0, f64::max)
        .to_degrees()
}

/// The follower's tare error (a few mN on the object's 1 m lever) turns the pair about the
/// leader until the leader's soft yaw loop balances it: 3 deg after 30 s on `paper` spring
/// with the printed PD (`yaw_ki` 0, the pair still turning). The yaw integral brings both
/// headings back within 0.3 deg.
#[test]
fn a_realistic_hover_holds_its_heading() {
    let p = realistic(Params::paper(), ObjectModel::Spring);
    let mut pd = p.clone();
    pd.control.yaw_ki = 0.0;
    for (name, p, within) in [("integral", p, true), ("pd", pd, false)] {
        let dir = out(&format!("heading-{name}"));
        let s = run(&p, &spec(ScenarioKind::Hover, 30.0), Some(&dir)).unwrap();
        assert!(!s.diverged, "{name}");
        let tr = Trajectory::read(&dir.join("trajectory.csv")).unwrap();
        let e = heading_error_deg(&tr, 10.0);
        assert_eq!(e < 0.3, within, "{name}: heading {e:.2} deg off");
    }
}

/// Turning the pair drags the follower's admittance around the object's lever: on a 1.45 m
/// beam Study III's turn as printed drives two of the leader's rotors to zero (the mixer
/// limited in ~4 % of the run's periods). The yaw shaper holds the turn within the yaw moment
/// the rotors' drag can give, and the mixer is never limited.
#[test]
fn a_long_beam_turns_within_the_leaders_yaw_authority() {
    let mut p = realistic(Params::paper(), ObjectModel::Rigid);
    p.object.length = 1.45;
    let mut printed = p.clone();
    printed.control.ref_max_yaw_torque = 0.0;
    for (name, p, limited) in [("shaped", p, false), ("printed", printed, true)] {
        let s = run(&p, &spec(ScenarioKind::Study3, 26.0), None).unwrap();
        assert!(!s.diverged, "{name}");
        assert_eq!(
            s.saturation_fraction > 0.01,
            limited,
            "{name}: mixer limited in {:.2} % of periods",
            100.0 * s.saturation_fraction
        );
    }
}
