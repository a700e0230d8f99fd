//! The covariance is honest: the errors against the truth are as large as the filter says.
//! The mean normalised squared error of a 3-axis block is 3 for an honest filter; errors
//! are correlated in time, so a 9 s mean scatters (2.6 to 4.7 measured): the bounds catch a
//! standard deviation misreported by a factor of 1.5 or more.

use uam_estimator::{Estimator, EstimatorConfig};

use crate::run::drive;
use crate::sim::{generate, Case, Sensors};

#[test]
fn errors_match_the_reported_covariance() {
    let cfg = EstimatorConfig::default();
    for (case, hz, latency_s) in [(Case::Step, 240.0, 0.004), (Case::Yaw, 100.0, 0.010)] {
        for seed in 0..3 {
            let s = generate(case, &Sensors::mocap(hz, latency_s), &cfg, 10.0, seed);
            let mut est = Estimator::new(&cfg).unwrap();
            // Normalised squared errors per block (p, v, θ, b_g, b_a), summed over axes.
            let mut nees = [0.0; 5];
            let mut n = 0.0;
            drive(&mut est, &s, |k, e| {
                if k < 1000 {
                    return;
                }
                let t = &s.ticks[k];
                let th = (e.attitude.inverse() * t.truth.q).scaled_axis();
                let errs = [
                    e.position - t.truth.p,
                    e.velocity - t.truth.v,
                    th,
                    e.gyro_bias - t.gyro_bias,
                    e.accel_bias - t.accel_bias,
                ];
                for (b, err) in errs.iter().enumerate() {
                    for i in 0..3 {
                        nees[b] += err[i] * err[i] / e.variance[3 * b + i];
                    }
                }
                n += 1.0;
            });
            let mean = nees.map(|x| x / n);
            println!("{case:?} {hz} Hz seed {seed}: mean NEES per block (3 if honest) {mean:.2?}");
            for (b, m) in [
                "position",
                "velocity",
                "attitude",
                "gyro bias",
                "accel bias",
            ]
            .iter()
            .zip(mean)
            {
                assert!(
                    (1.3..=6.75).contains(&m),
                    "{case:?} seed {seed}: {b} NEES {m}"
                );
            }
        }
    }
}
