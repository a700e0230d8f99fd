//! Accuracy against a simulated rigid body: hover, a 1 m step with 10° of pitch, a constant
//! yaw rate; motion capture at 240 Hz with 4 ms latency and at 100 Hz with 10 ms.

use uam_estimator::{Estimator, EstimatorConfig, Health};

use crate::run::{errors, Errors};
use crate::sim::{generate, Case, Sensors};

const SECONDS: f64 = 10.0;
/// Errors count from here: the first pose starts the filter at rest with zero biases.
const SETTLE_S: f64 = 1.0;

fn fly(case: Case, hz: f64, latency_s: f64, seed: u64) -> Errors {
    let cfg = EstimatorConfig::default();
    let s = generate(case, &Sensors::mocap(hz, latency_s), &cfg, SECONDS, seed);
    let mut est = Estimator::new(&cfg).unwrap();
    let e = errors(&mut est, &s, cfg.period_s, SETTLE_S);
    println!("{case:?} {hz} Hz {latency_s} s seed {seed}: {e:.5?}");
    assert_eq!(est.estimate().health, Health::Tracking);
    let c = est.counters();
    assert_eq!(
        c.mocap_fused as usize,
        s.mocap
            .iter()
            .filter(|m| m.0 <= s.ticks.last().unwrap().imu.t_ns)
            .count()
    );
    e
}

fn check(e: &Errors) {
    assert!(e.pos_rms <= 2e-3, "position RMS {} m", e.pos_rms);
    assert!(e.vel_rms <= 1e-2, "velocity RMS {} m/s", e.vel_rms);
    assert!(e.att_rms_deg <= 0.2, "attitude RMS {} deg", e.att_rms_deg);
}

#[test]
fn hover_240hz_4ms() {
    for seed in 0..3 {
        check(&fly(Case::Hover, 240.0, 0.004, seed));
    }
}

#[test]
fn step_240hz_4ms() {
    for seed in 0..3 {
        check(&fly(Case::Step, 240.0, 0.004, seed));
    }
}

#[test]
fn step_100hz_10ms() {
    for seed in 0..3 {
        check(&fly(Case::Step, 100.0, 0.010, seed));
    }
}

#[test]
fn yaw_240hz_4ms() {
    for seed in 0..3 {
        check(&fly(Case::Yaw, 240.0, 0.004, seed));
    }
}

#[test]
fn yaw_100hz_10ms() {
    for seed in 0..3 {
        check(&fly(Case::Yaw, 100.0, 0.010, seed));
    }
}

/// The biases start 0.027 rad/s and 0.27 m/s² from the truth (the filter starts them at
/// zero); from 3 s on they stay within 4% (gyro) and 11% (accelerometer) of that. The
/// accelerometer bias walks fast (6e-3 m/s³/√Hz): its steady tracking error is ~5e-3 m/s² per axis.
#[test]
fn biases_converge_within_three_seconds() {
    let cfg = EstimatorConfig::default();
    for (case, hz, latency_s) in [
        (Case::Hover, 240.0, 0.004),
        (Case::Step, 240.0, 0.004),
        (Case::Yaw, 100.0, 0.010),
    ] {
        for seed in 0..3 {
            let sensors = Sensors::mocap(hz, latency_s);
            let s = generate(case, &sensors, &cfg, SECONDS, seed);
            let mut est = Estimator::new(&cfg).unwrap();
            let e = errors(&mut est, &s, cfg.period_s, 3.0);
            println!(
                "{case:?} {hz} Hz seed {seed}: from 3 s, gyro bias error <= {:.2e} rad/s, \
                 accel bias error <= {:.2e} m/s²",
                e.gyro_bias_max, e.accel_bias_max
            );
            assert!(e.gyro_bias_max < 1e-3, "{case:?} seed {seed}: {e:?}");
            assert!(e.accel_bias_max < 0.03, "{case:?} seed {seed}: {e:?}");
        }
    }
}
