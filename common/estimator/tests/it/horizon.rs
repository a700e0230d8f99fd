//! The fusion horizon is exact: a pose fused late, at its own time, with the IMU replayed,
//! gives the bytes the same pose fused on time gives; and the latency it removes matters.

use uam_estimator::{Estimator, EstimatorConfig, MocapSample};

use crate::run::{bits, drive, errors};
use crate::sim::{generate, Case, Sensors, Stream};

/// Poses handed over as soon as the latest IMU sample is within one period before them.
fn on_time(s: &Stream, dt_ns: u64) -> Stream {
    let mocap = s
        .mocap
        .iter()
        .map(|(_, z)| (z.t_ns.saturating_sub(dt_ns - 1), *z))
        .collect();
    Stream {
        ticks: s.ticks.clone(),
        mocap,
    }
}

#[test]
fn a_late_pose_gives_the_bytes_of_an_on_time_one() {
    // A deep horizon: the 45 ms case replays 45 periods.
    let cfg = EstimatorConfig {
        max_latency_s: 0.05,
        ..EstimatorConfig::default()
    };
    let dt_ns = (cfg.period_s * 1e9) as u64;
    for (hz, latency_s) in [
        (240.0, 0.004),
        (100.0, 0.010),
        (240.0, 0.045),
        (50.0, 0.012),
    ] {
        let mut late = generate(Case::Step, &Sensors::mocap(hz, latency_s), &cfg, 4.0, 7);
        // No poses in the last 100 ms: at the end every pose has arrived in both streams.
        late.mocap.retain(|(_, z)| z.t_ns < 3_900_000_000);
        let prompt = on_time(&late, dt_ns);
        let mut a = Estimator::new(&cfg).unwrap();
        let mut on: Vec<Vec<u64>> = Vec::new();
        drive(&mut a, &prompt, |_, e| on.push(bits(e)));
        let mut b = Estimator::new(&cfg).unwrap();
        let (mut same, mut compared) = (0, 0);
        drive(&mut b, &late, |k, e| {
            let t = late.ticks[k].imu.t_ns;
            // Compare wherever the late stream has delivered every pose the prompt one has.
            let pending = (late.mocap.iter().zip(&prompt.mocap))
                .any(|((late_at, _), (prompt_at, _))| *prompt_at <= t && *late_at > t);
            if !pending {
                compared += 1;
                same += usize::from(bits(e) == on[k]);
            }
        });
        assert!(compared > 25, "{compared} periods compared");
        println!("{hz} Hz, {latency_s} s late: {same} of {compared} periods bit-identical");
        assert_eq!(
            same, compared,
            "{hz} Hz, {latency_s} s: bit-identical periods"
        );
        assert_eq!(a.counters().mocap_fused, b.counters().mocap_fused);
    }
}

#[test]
fn same_inputs_same_bytes() {
    let cfg = EstimatorConfig::default();
    let s = generate(Case::Yaw, &Sensors::mocap(240.0, 0.004), &cfg, 3.0, 11);
    let run = || {
        let mut est = Estimator::new(&cfg).unwrap();
        let mut out = Vec::new();
        drive(&mut est, &s, |_, e| out.extend(bits(e)));
        out
    };
    assert_eq!(run(), run());
}

/// Poses stamped when they arrive (the latency ignored) cost accuracy during the step: the
/// horizon is what the accuracy tests measure, not a slack bound.
#[test]
fn ignoring_the_latency_costs_accuracy() {
    // No gate: it would refuse the mis-stamped poses outright.
    let cfg = EstimatorConfig {
        innovation_gate: 0.0,
        ..EstimatorConfig::default()
    };
    let s = generate(Case::Step, &Sensors::mocap(100.0, 0.010), &cfg, 4.0, 3);
    let restamped = Stream {
        ticks: s.ticks.clone(),
        mocap: s
            .mocap
            .iter()
            .map(|(at, z)| (*at, MocapSample { t_ns: *at, ..*z }))
            .collect(),
    };
    let right = errors(&mut Estimator::new(&cfg).unwrap(), &s, cfg.period_s, 1.0);
    let wrong = errors(
        &mut Estimator::new(&cfg).unwrap(),
        &restamped,
        cfg.period_s,
        1.0,
    );
    println!("stamped at measurement: {right:.5?}\nstamped at arrival: {wrong:.5?}");
    assert!(
        wrong.pos_rms > 5.0 * right.pos_rms,
        "{wrong:?} vs {right:?}"
    );
    assert!(wrong.pos_rms > 2e-3, "{wrong:?}");
}
