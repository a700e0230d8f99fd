//! Flies an estimator through a generated stream: every period one IMU sample, then the poses
//! due by then; the estimate is compared with the truth at the same instant.

use uam_estimator::{Estimate, Estimator};

use crate::sim::Stream;

/// Errors against the truth from `settle_s` on.
#[derive(Debug, Clone, Copy)]
pub struct Errors {
    pub pos_rms: f64,
    pub vel_rms: f64,
    pub att_rms_deg: f64,
    /// Largest bias errors from `settle_s` on (norm).
    pub gyro_bias_max: f64,
    pub accel_bias_max: f64,
}

/// Hands the stream to `est`, calling `each(tick index, estimate)` after every period.
pub fn drive(est: &mut Estimator, s: &Stream, mut each: impl FnMut(usize, &Estimate)) {
    let mut next = 0;
    for (k, tick) in s.ticks.iter().enumerate() {
        est.predict(&tick.imu).expect("a valid IMU sample");
        while next < s.mocap.len() && s.mocap[next].0 <= tick.imu.t_ns {
            est.fuse_mocap(&s.mocap[next].1)
                .expect("a pose within the horizon");
            next += 1;
        }
        each(k, &est.estimate());
    }
}

pub fn errors(est: &mut Estimator, s: &Stream, dt: f64, settle_s: f64) -> Errors {
    let (mut n, mut sp, mut sv, mut sa) = (0.0, 0.0, 0.0, 0.0);
    let (mut bgmax, mut bamax) = (0.0f64, 0.0f64);
    drive(est, s, |k, e| {
        if ((k + 1) as f64) * dt < settle_s {
            return;
        }
        let t = &s.ticks[k];
        let ep = (e.position - t.truth.p).norm();
        sp += ep * ep;
        sv += (e.velocity - t.truth.v).norm_squared();
        sa += (e.attitude.inverse() * t.truth.q)
            .angle()
            .to_degrees()
            .powi(2);
        n += 1.0;
        bgmax = bgmax.max((e.gyro_bias - t.gyro_bias).norm());
        bamax = bamax.max((e.accel_bias - t.accel_bias).norm());
    });
    Errors {
        pos_rms: (sp / n).sqrt(),
        vel_rms: (sv / n).sqrt(),
        att_rms_deg: (sa / n).sqrt(),
        gyro_bias_max: bgmax,
        accel_bias_max: bamax,
    }
}
/// Every number of an estimate, as bits: equal only if bit-identical.
pub fn bits(e: &Estimate) -> Vec<u64> {
    let q = e.attitude.quaternion().coords;
    let mut v: Vec<u64> = [
        e.position,
        e.velocity,
        e.body_rate,
        e.gyro_bias,
        e.accel_bias,
    ]
    .iter()
    .flat_map(|x| x.iter().map(|f| f.to_bits()).collect::<Vec<_>>())
    .collect();
    v.extend(q.iter().map(|f| f.to_bits()));
    v.extend(e.variance.iter().map(|f| f.to_bits()));
    v.push(e.t_ns);
    v
}
