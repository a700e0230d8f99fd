//! Without poses the estimate is IMU integration: an uncorrected bias drifts it exactly as
//! integration predicts, the covariance grows every period and the health turns stale.

use nalgebra::Vector3;
use uam_estimator::{Estimator, EstimatorConfig, Health, N_ERR};

use crate::run::drive;
use crate::sim::{generate, Case, Sensors};

#[test]
fn without_poses_a_bias_drifts_the_estimate_as_integration_predicts() {
    let cfg = EstimatorConfig::default();
    let (bg, ba) = (0.002, 0.05);
    let sensors = Sensors {
        mocap_hz: 250.0,
        latency_s: 0.0,
        noisy: false,
        gyro_bias: Vector3::new(0.0, 0.0, bg),
        accel_bias: Vector3::new(0.0, 0.0, ba),
    };
    let mut s = generate(Case::Level, &sensors, &cfg, 2.0, 0);
    // One exact pose, on the IMU grid at 4 ms, starts the filter; no other.
    s.mocap.truncate(1);
    let t0 = s.mocap[0].1.t_ns;
    assert_eq!(t0, 4_000_000);
    let mut est = Estimator::new(&cfg).unwrap();
    let mut prev = [0.0; N_ERR];
    let mut grew = 0;
    let mut worst = 0.0f64;
    drive(&mut est, &s, |k, e| {
        let tick = &s.ticks[k];
        if tick.imu.t_ns < t0 {
            return;
        }
        let t = (tick.imu.t_ns - t0) as f64 * 1e-9;
        // Body z is world z: the accelerometer bias is a vertical acceleration, the gyro's
        // a yaw rate that leaves the specific force unchanged.
        let dp = e.position - tick.truth.p;
        let dv = e.velocity - tick.truth.v;
        let yaw = (tick.truth.q.inverse() * e.attitude).scaled_axis();
        let expected = [
            (dp, Vector3::new(0.0, 0.0, 0.5 * ba * t * t)),
            (dv, Vector3::new(0.0, 0.0, ba * t)),
            (yaw, Vector3::new(0.0, 0.0, bg * t)),
        ];
        for (got, want) in expected {
            worst = worst.max((got - want).norm());
        }
        if t > 0.0 {
            // Position, velocity and attitude variances (the biases' stay put to rounding).
            grew += usize::from((0..9).all(|i| e.variance[i] > prev[i]));
        }
        prev.copy_from_slice(e.variance.as_slice());
        let want = if t <= cfg.mocap_timeout_s + 1e-9 {
            Health::Tracking
        } else {
            Health::Stale
        };
        assert_eq!(e.health, want, "at {t} s");
        // The reported uncertainty covers the drift.
        assert!(dp.z.abs() < 3.0 * e.variance[2].sqrt());
    });
    let periods = s.ticks.len() - 4;
    assert_eq!(
        grew, periods,
        "variance grew in {grew} of {periods} periods"
    );
    assert!(worst < 1e-9, "drift differs from integration by {worst}");
    let e = est.estimate();
    // At 2 s the drift is large, and it is the bias's.
    assert!((e.position.z - 1.0 - 0.5 * ba * 1.996 * 1.996).abs() < 1e-9);
    assert!(e.velocity.z > 0.09);
}

/// A second without poses in the middle of the step: the estimate goes stale, drifts
/// within its covariance (the first pose back is not gated) and tracks again within a second.
#[test]
fn after_an_outage_the_first_pose_is_fused_and_tracking_resumes() {
    let cfg = EstimatorConfig::default();
    let mut s = generate(Case::Step, &Sensors::mocap(240.0, 0.004), &cfg, 6.0, 2);
    let (from, to) = (2_000_000_000, 3_000_000_000);
    s.mocap.retain(|(_, z)| z.t_ns < from || z.t_ns >= to);
    let mut est = Estimator::new(&cfg).unwrap();
    let (mut stale, mut worst_during, mut worst_after) = (0, 0.0f64, 0.0f64);
    // `drive` expects every pose to be fused: none is gated.
    drive(&mut est, &s, |k, e| {
        let t = s.ticks[k].imu.t_ns;
        let err = (e.position - s.ticks[k].truth.p).norm();
        stale += usize::from(e.health == Health::Stale);
        if (from..to).contains(&t) {
            worst_during = worst_during.max(err);
        } else if t >= to + 1_000_000_000 {
            worst_after = worst_after.max(err);
        }
    });
    println!("outage: drift up to {worst_during:.4} m, from 1 s after it {worst_after:.5} m");
    // Stale from 100 ms into the outage until the first pose back arrives (4 ms late).
    assert!((895..=915).contains(&stale), "{stale} stale periods");
    assert!(worst_during > 4e-3, "the outage did drift: {worst_during}");
    assert!(worst_after < 2e-3, "{worst_after}");
}
