//! The per-period path allocates nothing: a counting global allocator (installed in
//! `main.rs`) counts this thread's allocations while a run is driven; the harness's own
//! threads are never counted.

use nalgebra::Vector3;
use uam_estimator::{Estimator, EstimatorConfig, ImuSample, MocapSample, WrenchFilter};
use uam_rt::alloc_count::allocations;

use crate::sim::{generate, Case, Sensors};

#[test]
fn predict_fuse_and_the_wrench_filter_never_allocate() {
    let cfg = EstimatorConfig::default();
    let s = generate(Case::Step, &Sensors::mocap(240.0, 0.012), &cfg, 3.0, 1);
    let mut est = Estimator::new(&cfg).unwrap();
    let mut wrench = WrenchFilter::new(&cfg.wrench, cfg.period_s).unwrap();
    let (fused, n) = allocations(|| {
        let mut next = 0;
        for tick in &s.ticks {
            est.predict(&tick.imu).unwrap();
            // Refusals take the same path up to their check.
            let bad = ImuSample {
                gyro: Vector3::repeat(f64::NAN),
                ..tick.imu
            };
            assert!(est.predict(&bad).is_err());
            while next < s.mocap.len() && s.mocap[next].0 <= tick.imu.t_ns {
                let z = s.mocap[next].1;
                est.fuse_mocap(&z).unwrap();
                let old = MocapSample {
                    t_ns: z.t_ns.saturating_sub(50_000_000),
                    ..z
                };
                assert!(est.fuse_mocap(&old).is_err());
                next += 1;
            }
            let w = [
                tick.truth.a.x,
                tick.truth.a.y,
                tick.truth.a.z,
                0.0,
                0.0,
                f64::NAN,
            ];
            assert!(wrench.update(&w).is_err());
            wrench.update(&[w[0], w[1], w[2], 0.0, 0.0, 1.0]).unwrap();
            std::hint::black_box(est.estimate());
        }
        est.counters().mocap_fused
    });
    assert_eq!(n, 0, "the per-period path allocated {n} times");
    // The work above really happened (12 ms late poses, replayed through 12+ periods).
    assert!(fused > 700, "{fused} poses fused");
    // And the counter does see allocations: the check above can fail.
    let (v, n) = allocations(|| std::hint::black_box(vec![1u8; 64]));
    assert!(n > 0, "{}", v.len());
}
