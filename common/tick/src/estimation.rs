//! What a controller flies on: the state message itself when it is the truth or the
//! vehicle's own estimate, else (raw samples, `state_source::SENSORS`) the estimator's output
//! from the IMU every period and each new motion-capture pose at the time it was measured,
//! its body rates low-passed as a flight controller filters its gyro (`control.gyro_lpf_hz`)
//! and the joint rates as a servo drive filters its encoder (`control.joint_rate_lpf_hz`).
//! The wrench passes as it came: the follower tares and low-passes it itself (eq. 21).

use nalgebra::{Quaternion, UnitQuaternion, Vector3};
use uam_control::filter::Butterworth;
use uam_estimator::{Estimator, EstimatorConfig, ImuSample, MocapSample};
use uam_model::params::{delay_periods, Params};
use uam_msg::{state_source, StateV2, MAX_JOINTS};

/// The estimator's noise model for a run: the plant's sensor figures (a vehicle's
/// controller knows its IMU's and its motion capture's data sheets). A noise-free figure is
/// given a small floor: the filter needs a positive covariance.
pub fn estimator_config(p: &Params) -> EstimatorConfig {
    let s = &p.sensors;
    let d = EstimatorConfig::default();
    let period = p.control_period_s();
    EstimatorConfig {
        period_s: period,
        gyro_noise: s.imu.gyro_noise.max(1e-6),
        accel_noise: s.imu.accel_noise.max(1e-5),
        gyro_bias_walk: s.imu.gyro_bias_walk.max(1e-7),
        accel_bias_walk: s.imu.accel_bias_walk.max(1e-6),
        mocap_position_sigma: s.pose.position_sigma.max(1e-5),
        mocap_attitude_sigma_deg: s.pose.attitude_sigma_deg.max(1e-3),
        // A new pose is first seen `latency_s` after it was measured; two periods of margin,
        // within the IMU history (the sensor validation keeps the latency inside it).
        max_latency_s: (s.pose.latency_s + 2.0 * period)
            .max(d.max_latency_s)
            .min(61.0 * period),
        // Unused (the follower filters its wrench itself); kept below the Nyquist rate.
        wrench: uam_estimator::WrenchConfig {
            cutoff_hz: d.wrench.cutoff_hz.min(0.25 / period),
            ..d.wrench
        },
        // Every run starts hovering at rest: a velocity known to 2 cm/s (the library's 0.5 m/s
        // would take the first two poses' noise as a 0.2-0.3 m/s velocity and kick the
        // vehicle). The IMU's turn-on biases are on its data sheet: a prior any wider lets
        // the first seconds' pose noise into the bias estimates and tilts the vehicle by it.
        init_velocity_sigma: 0.02,
        init_gyro_bias_sigma: s.imu.gyro_bias.max(1e-4),
        init_accel_bias_sigma: s.imu.accel_bias.max(1e-3),
        ..d
    }
}

/// One vehicle's estimation stage (absent when the states are not raw samples).
#[derive(Debug, Clone)]
pub struct Estimation {
    est: Box<Estimator>,
    /// The gyro low-pass the attitude loops read their body rates through.
    rate: Option<Butterworth<3>>,
    /// The encoder low-pass the arm loops read their joint rates through.
    joint_rate: Option<Butterworth<MAX_JOINTS>>,
    last_pose_seq: u64,
    /// Samples the estimator refused (counted; the state is left as it was).
    pub rejected: u64,
}

impl Estimation {
    /// The stage for a run of `p`, or `None` when its states carry no raw samples.
    pub fn for_run(p: &Params) -> Result<Option<Estimation>, uam_estimator::ConfigError> {
        if !p.raw_samples() {
            return Ok(None);
        }
        Ok(Some(Estimation {
            est: Box::new(Estimator::new(&estimator_config(p))?),
            // None when the cut-off is 0 (validated below the Nyquist rate otherwise).
            rate: Butterworth::new(p.control.gyro_lpf_hz, p.control_period_s()),
            joint_rate: Butterworth::new(p.control.joint_rate_lpf_hz, p.control_period_s()),
            last_pose_seq: 0,
            rejected: 0,
        }))
    }

    /// The state to control from: `raw` unless it carries raw samples, then the estimate
    /// after this period's IMU sample and (if new) pose. Allocates nothing.
    pub fn state(&mut self, raw: &StateV2) -> StateV2 {
        if raw.source != state_source::SENSORS {
            return *raw;
        }
        let imu = ImuSample {
            t_ns: raw.sim_time_ns,
            gyro: Vector3::from(raw.omega),
            accel: Vector3::from(raw.accel),
        };
        if self.est.predict(&imu).is_err() {
            self.rejected += 1;
        }
        if raw.pose_seq != self.last_pose_seq {
            self.last_pose_seq = raw.pose_seq;
            let [w, x, y, z] = raw.quaternion;
            let pose = MocapSample {
                t_ns: raw.pose_time_ns,
                position: Vector3::from(raw.position),
                attitude: UnitQuaternion::from_quaternion(Quaternion::new(w, x, y, z)),
            };
            if self.est.fuse_mocap(&pose).is_err() {
                self.rejected += 1;
            }
        }
        let e = self.est.estimate();
        let c = e.attitude.quaternion().coords;
        let w: [f64; 3] = e.body_rate.into();
        let w = match &mut self.rate {
            Some(f) => f.update(&w),
            None => w,
        };
        let qd = match &mut self.joint_rate {
            Some(f) => f.update(&raw.qd),
            None => raw.qd,
        };
        StateV2 {
            position: e.position.into(),
            qd,
            quaternion: [c.w, c.x, c.y, c.z],
            velocity: e.velocity.into(),
            omega: w,
            source: state_source::VEHICLE_ESTIMATE,
            pose_time_ns: raw.sim_time_ns,
            ..*raw
        }
    }
}

/// Horizon entries the closed-loop linearisation keeps per vehicle: the latest (the next
/// period propagates from it) and every one a pose still to come is fused against. A pose
/// is seen `latency_s` after it was measured, on the tick grid, so next period's pose is
/// fused `latency - 1` entries behind today's latest and replayed from there; older entries
/// are never read again.
pub fn linear_entries(p: &Params) -> usize {
    delay_periods(p.sensors.pose.latency_s, p.timing.control_hz).max(1)
}

/// Largest relative change of the covariance's diagonal over one repetition of the sample
/// schedule at which it counts as settled.
const SETTLED: f64 = 1e-12;

/// The closed-loop linearisation's view of the stage: its states (the estimator's latest
/// horizon entries, the gyro and joint-rate low-passes) as coordinates, and its covariance
/// settled.
impl Estimation {
    /// Names of the coordinates [`Estimation::deviation`] gives, and whether a mode report
    /// names them (the estimate's position, velocity and attitude echo the plant's, the
    /// filters the rates; the bias estimates are the estimator's own).
    pub fn linear_labels(&self, who: &str, entries: usize, n_joints: usize) -> Vec<(String, bool)> {
        let mut v = Vec::new();
        for j in 0..entries {
            for (b, what) in [
                "p",
                "v",
                "att",
                "gyro bias",
                "accel bias",
                "imu gyro",
                "imu accel",
            ]
            .iter()
            .enumerate()
            {
                for a in ["x", "y", "z"] {
                    let named = j == 0 && (b == 3 || b == 4);
                    v.push((format!("{who} est {what} {a} [-{j}]"), named));
                }
            }
        }
        if self.rate.is_some() {
            for a in ["x", "y", "z"] {
                for s in 0..2 {
                    v.push((format!("{who} gyro filter {a} {s}"), false));
                }
            }
        }
        if self.joint_rate.is_some() {
            for k in 0..n_joints {
                for s in 0..2 {
                    v.push((format!("{who} joint rate filter {} {s}", k + 1), false));
                }
            }
        }
        v
    }

    /// The stage's coordinates relative to `base` (the same stage unperturbed), appended.
    pub fn deviation(
        &self,
        base: &Estimation,
        entries: usize,
        n_joints: usize,
        out: &mut Vec<f64>,
    ) {
        self.est.deviation(&base.est, entries, out);
        if let (Some(a), Some(b)) = (&self.rate, &base.rate) {
            for k in 0..3 {
                let (x, y) = (a.channel_states(k), b.channel_states(k));
                out.extend_from_slice(&[x[0] - y[0], x[1] - y[1]]);
            }
        }
        if let (Some(a), Some(b)) = (&self.joint_rate, &base.joint_rate) {
            for k in 0..n_joints {
                let (x, y) = (a.channel_states(k), b.channel_states(k));
                out.extend_from_slice(&[x[0] - y[0], x[1] - y[1]]);
            }
        }
    }

    /// Moves coordinate `k` of [`Estimation::deviation`]'s layout by `e`.
    pub fn perturb(&mut self, k: usize, e: f64, entries: usize) {
        let n_est = entries * uam_estimator::ENTRY_COORDS;
        if k < n_est {
            return self.est.perturb(k, e);
        }
        let mut k = k - n_est;
        if let Some(f) = self.rate.as_mut() {
            if k < 6 {
                let mut s = f.channel_states(k / 2);
                s[k % 2] += e;
                return f.set_channel_states(k / 2, s);
            }
            k -= 6;
        }
        if let Some(f) = self.joint_rate.as_mut() {
            let mut s = f.channel_states(k / 2);
            s[k % 2] += e;
            f.set_channel_states(k / 2, s);
        }
    }

    /// Brings the estimator's covariance to where it settles when the sample schedule of
    /// `window` (the states given to this stage over one whole period of its schedule, the
    /// latest last, `poses` new poses among them) repeats for ever: a copy is given the
    /// window again and again, shifted on in time, and its covariances replace this one's.
    /// The estimate itself is left alone. Returns the seconds of samples the copy took.
    pub fn settle_covariance(&mut self, window: &[StateV2], poses: u64, period_ns: u64) -> f64 {
        let mut e = self.clone();
        let n = window.len() as u64;
        let mut prev = e.est.estimate().variance;
        let mut cycles = 0u64;
        // 400 s of samples at most; the bias variances take ~40 s at PX4's figures.
        while cycles * n * period_ns < 400_000_000_000 {
            cycles += 1;
            for s in window {
                let raw = StateV2 {
                    seq: s.seq + cycles * n,
                    sim_time_ns: s.sim_time_ns + cycles * n * period_ns,
                    pose_time_ns: s.pose_time_ns + cycles * n * period_ns,
                    pose_seq: s.pose_seq + cycles * poses,
                    ..*s
                };
                e.state(&raw);
            }
            let v = e.est.estimate().variance;
            let change = (v - prev)
                .iter()
                .zip(v.iter())
                .map(|(d, x)| (d / x).abs())
                .fold(0.0, f64::max);
            prev = v;
            if change < SETTLED {
                break;
            }
        }
        self.est.copy_covariance(&e.est);
        (cycles * n * period_ns) as f64 * 1e-9
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use uam_model::params::{SensorParams, MAX_POSE_LATENCY};

    #[test]
    fn every_valid_run_gives_a_valid_estimator() {
        let mut p = Params::paper();
        p.sensors = SensorParams::realistic();
        assert!(Estimation::for_run(&p).unwrap().is_some());
        p.sensors.pose.latency_s = MAX_POSE_LATENCY as f64 * p.control_period_s();
        p.sensors.imu.gyro_noise = 0.0;
        p.sensors.pose.position_sigma = 0.0;
        p.validate().unwrap();
        estimator_config(&p).validate().unwrap();
        p.timing.control_hz = 50.0;
        p.sensors.pose.rate_hz = 0.0;
        p.sensors.pose.latency_s = 0.0;
        estimator_config(&p).validate().unwrap();
        assert!(Estimation::for_run(&Params::paper()).unwrap().is_none());
    }

    #[test]
    fn truth_passes_and_raw_samples_are_estimated() {
        let mut p = Params::paper();
        p.sensors = SensorParams::realistic();
        let mut e = Estimation::for_run(&p).unwrap().unwrap();
        let truth = StateV2 {
            position: [1.0, 2.0, 3.0],
            ..StateV2::ZERO
        };
        assert_eq!(e.state(&truth), truth);
        // At rest, level, at (1, 2, 3): the accelerometer reads +g up; the estimate starts
        // at the first pose and stays there.
        let mut out = truth;
        for k in 0..200u64 {
            let raw = StateV2 {
                seq: k + 1,
                sim_time_ns: k * 1_000_000,
                source: state_source::SENSORS,
                accel: [0.0, 0.0, uam_model::G],
                pose_time_ns: k * 1_000_000,
                pose_seq: k / 4 + 1,
                ..truth
            };
            out = e.state(&raw);
        }
        assert_eq!(e.rejected, 0);
        assert_eq!(out.source, state_source::VEHICLE_ESTIMATE);
        for k in 0..3 {
            assert!(
                (out.position[k] - truth.position[k]).abs() < 1e-6,
                "{out:?}"
            );
            assert!(out.velocity[k].abs() < 1e-6, "{out:?}");
        }
    }

    /// `control.gyro_lpf_hz` low-passes the rates the loops read: a gyro alternating at the
    /// Nyquist rate reaches them whole without it and barely with it.
    #[test]
    fn the_gyro_low_pass_keeps_the_rates_and_drops_the_noise() {
        let swing = |cutoff: f64| {
            let mut p = Params::paper();
            p.sensors = SensorParams::realistic();
            p.control.gyro_lpf_hz = cutoff;
            let mut e = Estimation::for_run(&p).unwrap().unwrap();
            let mut last = [0.0; 2];
            for k in 0..400u64 {
                let sign = if k % 2 == 0 { 1.0 } else { -1.0 };
                let raw = StateV2 {
                    seq: k + 1,
                    sim_time_ns: k * 1_000_000,
                    source: state_source::SENSORS,
                    accel: [0.0, 0.0, uam_model::G],
                    omega: [0.2 + 0.01 * sign, 0.0, 0.0],
                    pose_time_ns: k * 1_000_000,
                    pose_seq: k / 4 + 1,
                    ..StateV2::ZERO
                };
                last[(k % 2) as usize] = e.state(&raw).omega[0];
            }
            (last[0] - last[1]).abs()
        };
        let (raw, filtered) = (swing(0.0), swing(40.0));
        assert!((raw - 0.02).abs() < 1e-3, "unfiltered swing {raw}");
        assert!(filtered < 0.002 * raw, "filtered swing {filtered} of {raw}");
    }
}
