//! Refused samples: NaN or infinite values, a non-unit quaternion, poses out of order, older
//! than the horizon or ahead of the IMU, IMU samples out of order. Each is counted and leaves
//! the estimate's bytes as they were; the filter goes on as if it had never seen them.

use nalgebra::{Quaternion, UnitQuaternion, Vector3};
use uam_estimator::{
    Counters, Estimator, EstimatorConfig, Health, ImuSample, MocapSample, Rejected,
};

use crate::run::{bits, drive};
use crate::sim::{generate, Case, Sensors};

fn tracking() -> (Estimator, MocapSample, ImuSample) {
    tracking_with(&EstimatorConfig::default())
}

/// An estimator tracking a hover for 1 s then 30 ms without poses, the last pose it fused,
/// its latest IMU sample.
fn tracking_with(cfg: &EstimatorConfig) -> (Estimator, MocapSample, ImuSample) {
    let s = generate(Case::Hover, &Sensors::mocap(240.0, 0.004), cfg, 1.0, 5);
    let mut est = Estimator::new(cfg).unwrap();
    drive(&mut est, &s, |_, _| {});
    assert_eq!(est.estimate().health, Health::Tracking);
    let last_fused = s
        .mocap
        .iter()
        .rev()
        .find(|m| m.0 <= 1_000_000_000)
        .unwrap()
        .1;
    // 30 ms more IMU and no pose: a pose can be newer than the last one yet too old.
    let mut imu = s.ticks.last().unwrap().imu;
    for _ in 0..30 {
        imu.t_ns += 1_000_000;
        est.predict(&imu).unwrap();
    }
    (est, last_fused, imu)
}

#[test]
fn bad_samples_are_refused_counted_and_change_nothing() {
    let (mut est, fused, imu) = tracking();
    let before = bits(&est.estimate());
    let c0 = est.counters();
    let now = imu.t_ns;
    let good = MocapSample {
        t_ns: now - 2_000_000,
        ..fused
    };
    let nan = f64::NAN;
    let mocap_cases = [
        (
            MocapSample {
                position: Vector3::new(nan, 0.0, 1.0),
                ..good
            },
            Rejected::NotFinite,
        ),
        (
            MocapSample {
                position: Vector3::new(0.0, f64::INFINITY, 1.0),
                ..good
            },
            Rejected::NotFinite,
        ),
        (
            MocapSample {
                attitude: UnitQuaternion::new_unchecked(Quaternion::new(nan, 0.0, 0.0, 0.0)),
                ..good
            },
            Rejected::NotFinite,
        ),
        (
            MocapSample {
                attitude: UnitQuaternion::new_unchecked(Quaternion::new(1.0, 1.0, 0.0, 0.0)),
                ..good
            },
            Rejected::NotFinite,
        ),
        (
            MocapSample {
                t_ns: fused.t_ns,
                ..good
            },
            Rejected::OutOfOrder,
        ),
        (
            MocapSample {
                t_ns: now - 21_000_000,
                ..good
            },
            Rejected::TooOld,
        ),
        (
            MocapSample {
                t_ns: now + 1_000_001,
                ..good
            },
            Rejected::Future,
        ),
    ];
    for (z, why) in mocap_cases {
        assert_eq!(est.fuse_mocap(&z), Err(why), "{z:?}");
        assert_eq!(
            bits(&est.estimate()),
            before,
            "{why:?} changed the estimate"
        );
    }
    let imu_cases = [
        (
            ImuSample {
                t_ns: now + 1_000_000,
                gyro: Vector3::new(nan, 0.0, 0.0),
                ..imu
            },
            Rejected::NotFinite,
        ),
        (
            ImuSample {
                t_ns: now + 1_000_000,
                accel: Vector3::new(0.0, 0.0, f64::NEG_INFINITY),
                ..imu
            },
            Rejected::NotFinite,
        ),
        (ImuSample { t_ns: now, ..imu }, Rejected::OutOfOrder),
    ];
    for (s, why) in imu_cases {
        assert_eq!(est.predict(&s), Err(why), "{s:?}");
        assert_eq!(
            bits(&est.estimate()),
            before,
            "{why:?} changed the estimate"
        );
    }
    let c = est.counters();
    let want = Counters {
        mocap_not_finite: c0.mocap_not_finite + 4,
        mocap_out_of_order: c0.mocap_out_of_order + 1,
        mocap_too_old: c0.mocap_too_old + 1,
        mocap_future: c0.mocap_future + 1,
        imu_not_finite: c0.imu_not_finite + 2,
        imu_out_of_order: c0.imu_out_of_order + 1,
        ..c0
    };
    assert_eq!(c, want);
    // A good pose and IMU sample are still taken.
    assert_eq!(est.fuse_mocap(&good), Ok(()));
    assert_ne!(bits(&est.estimate()), before);
    assert_eq!(
        est.predict(&ImuSample {
            t_ns: now + 1_000_000,
            ..imu
        }),
        Ok(())
    );
    assert_eq!(est.counters().mocap_fused, c0.mocap_fused + 1);
}

/// A refused sample leaves no trace: the run with it gives the bytes of the run without.
#[test]
fn a_run_with_refused_samples_is_the_run_without_them() {
    let cfg = EstimatorConfig::default();
    let s = generate(Case::Step, &Sensors::mocap(100.0, 0.010), &cfg, 3.0, 9);
    let mut clean = Estimator::new(&cfg).unwrap();
    let mut want = Vec::new();
    drive(&mut clean, &s, |_, e| want.push(bits(e)));
    let mut dirty = Estimator::new(&cfg).unwrap();
    let mut next = 0;
    for (k, tick) in s.ticks.iter().enumerate() {
        let bad = ImuSample {
            gyro: Vector3::repeat(f64::NAN),
            ..tick.imu
        };
        assert_eq!(dirty.predict(&bad), Err(Rejected::NotFinite));
        dirty.predict(&tick.imu).unwrap();
        while next < s.mocap.len() && s.mocap[next].0 <= tick.imu.t_ns {
            let z = s.mocap[next].1;
            let nan = MocapSample {
                position: Vector3::repeat(f64::NAN),
                ..z
            };
            assert!(dirty.fuse_mocap(&nan).is_err());
            dirty.fuse_mocap(&z).unwrap();
            // The same pose again: out of order.
            assert_eq!(dirty.fuse_mocap(&z), Err(Rejected::OutOfOrder));
            next += 1;
        }
        assert_eq!(bits(&dirty.estimate()), want[k], "period {k}");
    }
}

#[test]
fn a_pose_before_any_imu_sample_is_refused() {
    let mut est = Estimator::new(&EstimatorConfig::default()).unwrap();
    let z = MocapSample {
        t_ns: 1_000_000,
        position: Vector3::zeros(),
        attitude: UnitQuaternion::identity(),
    };
    assert_eq!(est.fuse_mocap(&z), Err(Rejected::NoImu));
    assert_eq!(est.counters().mocap_no_imu, 1);
    assert_eq!(est.estimate().health, Health::Initialising);
}

/// After a restart the next pose starts the filter again, wherever it is (a jump the
/// filter would otherwise fuse as a huge innovation).
#[test]
fn a_restart_takes_the_next_pose_as_the_start() {
    let (mut est, fused, imu) = tracking();
    est.restart();
    assert_eq!(est.estimate().health, Health::Initialising);
    let moved = MocapSample {
        t_ns: imu.t_ns,
        position: fused.position + Vector3::new(0.5, 0.0, 0.0),
        ..fused
    };
    est.fuse_mocap(&moved).unwrap();
    let e = est.estimate();
    assert_eq!(e.health, Health::Tracking);
    assert_eq!(e.position, moved.position);
    assert_eq!(e.velocity, Vector3::zeros());
    assert_eq!(e.gyro_bias, Vector3::zeros());
}

/// A pose far outside its covariance (a marker swap) is refused by the innovation gate and
/// changes nothing; without the gate it would be fused.
#[test]
fn an_outlier_pose_is_gated() {
    let (mut est, fused, imu) = tracking();
    let before = bits(&est.estimate());
    let good = MocapSample {
        t_ns: imu.t_ns - 2_000_000,
        ..fused
    };
    let shifted = MocapSample {
        position: good.position + Vector3::new(0.0, 0.02, 0.0),
        ..good
    };
    let turned = MocapSample {
        attitude: good.attitude * UnitQuaternion::from_euler_angles(0.0, 0.0, 0.05),
        ..good
    };
    for z in [shifted, turned] {
        assert_eq!(est.fuse_mocap(&z), Err(Rejected::Gated));
        assert_eq!(bits(&est.estimate()), before);
    }
    assert_eq!(est.counters().mocap_gated, 2);
    let no_gate = EstimatorConfig {
        innovation_gate: 0.0,
        ..EstimatorConfig::default()
    };
    let (mut open, _, _) = tracking_with(&no_gate);
    let y = open.estimate().position.y;
    assert_eq!(open.fuse_mocap(&shifted), Ok(()));
    assert!(
        open.estimate().position.y - y > 1e-3,
        "the outlier moved the estimate"
    );
}
