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
