//! The sensor model: what the state and wrench messages carry instead of the true values
//! (`[sensors]`, docs/MODEL.md "Sensors"). It runs inside the plant, on the plant's tick, from
//! generators seeded with `sensors.seed`, so `uam sim` and the three processes in lockstep
//! publish the very same measurements; the controllers never draw noise.
//!
//! Each sensor draws from its own ChaCha stream (biases 0, wrench 1, pose 2, IMU 3, encoders
//! 4): changing one sensor's numbers leaves the others' noise sequences unchanged. Everything
//! is preallocated in `new`; `measure` allocates nothing.

use nalgebra::{Quaternion, UnitQuaternion, Vector3};
use rand_chacha::rand_core::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal, Uniform};

use uam_model::params::{delay_periods, SensorParams};
use uam_msg::{state_source, StateV2};

/// A pure delay of `d` samples over a preallocated ring (before `d` samples have passed it
/// repeats the first one, as a sensor whose buffer starts full of its first reading).
#[derive(Debug, Clone)]
struct DelayLine<T: Copy> {
    buf: Vec<T>,
    pos: usize,
    primed: bool,
}

impl<T: Copy> DelayLine<T> {
    fn new(d: usize, fill: T) -> Self {
        DelayLine {
            buf: vec![fill; d],
            pos: 0,
            primed: false,
        }
    }

    fn push(&mut self, x: T) -> T {
        if self.buf.is_empty() {
            return x;
        }
        if !self.primed {
            self.buf.fill(x);
            self.primed = true;
        }
        let out = self.buf[self.pos];
        self.buf[self.pos] = x;
        self.pos = (self.pos + 1) % self.buf.len();
        out
    }

    /// The sample `age` pushes from leaving (0: the next out).
    fn slot(&self, age: usize) -> &T {
        &self.buf[(self.pos + age) % self.buf.len()]
    }

    fn slot_mut(&mut self, age: usize) -> &mut T {
        let n = self.buf.len();
        &mut self.buf[(self.pos + age) % n]
    }
}

/// One UAV's pose as the motion capture reports it: position, quaternion (w, x, y, z), when
/// it was measured (sim ns) and the sample's number (from 1).
#[derive(Debug, Clone, Copy, PartialEq)]
struct Pose {
    position: [f64; 3],
    quaternion: [f64; 4],
    t_ns: u64,
    seq: u64,
}

impl Pose {
    const NONE: Pose = Pose {
        position: [0.0; 3],
        quaternion: [1.0, 0.0, 0.0, 0.0],
        t_ns: 0,
        seq: 0,
    };

    fn attitude(&self) -> UnitQuaternion<f64> {
        let [w, x, y, z] = self.quaternion;
        UnitQuaternion::from_quaternion(Quaternion::new(w, x, y, z))
    }

    /// Position, then the attitude's body-frame rotation from `base`'s.
    fn deviation(&self, base: &Pose, out: &mut Vec<f64>) {
        for k in 0..3 {
            out.push(self.position[k] - base.position[k]);
        }
        let d = (base.attitude().inverse() * self.attitude()).scaled_axis();
        out.extend_from_slice(d.as_slice());
    }

    fn perturb(&mut self, k: usize, e: f64) {
        if k < 3 {
            self.position[k] += e;
        } else {
            let mut d = Vector3::zeros();
            d[k - 3] = e;
            let c = (self.attitude() * UnitQuaternion::from_scaled_axis(d))
                .into_inner()
                .coords;
            self.quaternion = [c.w, c.x, c.y, c.z];
        }
    }
}

#[derive(Debug, Clone)]
pub struct Sensors {
    cfg: SensorParams,
    ideal: bool,
    n_joints: usize,
    control_hz: f64,
    wrench_rng: ChaCha8Rng,
    pose_rng: ChaCha8Rng,
    imu_rng: ChaCha8Rng,
    encoder_rng: ChaCha8Rng,
    /// Per UAM: the wrench's constant bias; the gyro's and accelerometer's biases (turn-on
    /// value, then a random walk).
    wrench_bias: [[f64; 6]; 2],
    gyro_bias: [[f64; 3]; 2],
    accel_bias: [[f64; 3]; 2],
    /// Low-pass state of each wrench and its gain per period (`None` before the first sample).
    wrench_lpf: Option<[[f64; 6]; 2]>,
    lpf_gain: f64,
    wrench_delay: DelayLine<[[f64; 6]; 2]>,
    /// The motion-capture sample held between samples, the index of the last sample taken.
    pose_held: [Pose; 2],
    pose_sample: Option<u64>,
    pose_delay: DelayLine<[Pose; 2]>,
}

impl Sensors {
    /// The sensors of a run (parameters already validated), every buffer allocated here.
    pub fn new(cfg: &SensorParams, control_hz: f64, n_joints: usize) -> Sensors {
        let stream = |k: u64| {
            let mut r = ChaCha8Rng::seed_from_u64(cfg.seed);
            r.set_stream(k);
            r
        };
        let mut bias_rng = stream(0);
        let mut uniform = |b: f64| {
            if b > 0.0 {
                Uniform::new_inclusive(-b, b)
                    .expect("bias bound validated finite")
                    .sample(&mut bias_rng)
            } else {
                0.0
            }
        };
        let mut wrench_bias = [[0.0; 6]; 2];
        let mut gyro_bias = [[0.0; 3]; 2];
        let mut accel_bias = [[0.0; 3]; 2];
        for i in 0..2 {
            for k in 0..6 {
                let b = if k < 3 {
                    cfg.wrench.force_bias
                } else {
                    cfg.wrench.torque_bias
                };
                wrench_bias[i][k] = uniform(b);
            }
            for k in 0..3 {
                gyro_bias[i][k] = uniform(cfg.imu.gyro_bias);
                accel_bias[i][k] = uniform(cfg.imu.accel_bias);
            }
        }
        let lpf_gain = if cfg.wrench.lpf_hz > 0.0 {
            1.0 - (-std::f64::consts::TAU * cfg.wrench.lpf_hz / control_hz).exp()
        } else {
            1.0
        };
        Sensors {
            ideal: cfg.is_ideal(),
            n_joints,
            control_hz,
            wrench_rng: stream(1),
            pose_rng: stream(2),
            imu_rng: stream(3),
            encoder_rng: stream(4),
            wrench_bias,
            gyro_bias,
            accel_bias,
            wrench_lpf: None,
            lpf_gain,
            wrench_delay: DelayLine::new(
                delay_periods(cfg.wrench.delay_s, control_hz),
                [[0.0; 6]; 2],
            ),
            pose_held: [Pose::NONE; 2],
            pose_sample: None,
            pose_delay: DelayLine::new(
                delay_periods(cfg.pose.latency_s, control_hz),
                [Pose::NONE; 2],
            ),
            cfg: cfg.clone(),
        }
    }

    /// True when the messages carry the true state (nothing is drawn).
    pub fn is_ideal(&self) -> bool {
        self.ideal
    }

    /// From now on the deterministic part only: no noise drawn, no bias, no quantisation; the
    /// rates, latencies and low-pass stay (the closed-loop linearisation's sensors).
    pub fn silence(&mut self) {
        let c = &mut self.cfg;
        (c.wrench.force_sigma, c.wrench.torque_sigma) = (0.0, 0.0);
        (c.pose.position_sigma, c.pose.attitude_sigma_deg) = (0.0, 0.0);
        (c.imu.gyro_noise, c.imu.accel_noise) = (0.0, 0.0);
        (c.imu.gyro_bias_walk, c.imu.accel_bias_walk) = (0.0, 0.0);
        (
            c.encoder.angle_sigma,
            c.encoder.rate_sigma,
            c.encoder.resolution,
        ) = (0.0, 0.0, 0.0);
        self.wrench_bias = [[0.0; 6]; 2];
        self.gyro_bias = [[0.0; 3]; 2];
        self.accel_bias = [[0.0; 3]; 2];
    }

    /// Whether the wrench low-pass carries state (a cut-off of 0 passes each sample).
    fn wrench_lpf_state(&self) -> bool {
        !self.ideal && self.cfg.wrench.lpf_hz > 0.0 && self.wrench_lpf.is_some()
    }

    /// Names of the states [`Sensors::deviation`] gives: the wrench's low-pass and delay
    /// line, the motion capture's held sample and its delay line (slots next out first).
    /// None with ideal sensors.
    pub fn linear_labels(&self) -> Vec<String> {
        let mut v = Vec::new();
        if self.ideal {
            return v;
        }
        let wrench = |v: &mut Vec<String>, what: &str| {
            for who in ["leader", "follower"] {
                for c in ["Fx", "Fy", "Fz", "Mx", "My", "Mz"] {
                    v.push(format!("{who} F/T {what} {c}"));
                }
            }
        };
        if self.wrench_lpf_state() {
            wrench(&mut v, "low-pass");
        }
        for age in 0..self.wrench_delay.buf.len() {
            wrench(&mut v, &format!("delayed {}", age + 1));
        }
        let pose = |v: &mut Vec<String>, what: &str| {
            for who in ["leader", "follower"] {
                for c in ["x", "y", "z", "rx", "ry", "rz"] {
                    v.push(format!("{who} mocap {what} {c}"));
                }
            }
        };
        pose(&mut v, "held");
        for age in 0..self.pose_delay.buf.len() {
            pose(&mut v, &format!("delayed {}", age + 1));
        }
        v
    }

    /// The sensors' states relative to `base`'s (the same sensors unperturbed), appended.
    pub fn deviation(&self, base: &Sensors, out: &mut Vec<f64>) {
        if self.ideal {
            return;
        }
        let wrench = |out: &mut Vec<f64>, a: &[[f64; 6]; 2], b: &[[f64; 6]; 2]| {
            for i in 0..2 {
                for k in 0..6 {
                    out.push(a[i][k] - b[i][k]);
                }
            }
        };
        if let (true, Some(a), Some(b)) =
            (self.wrench_lpf_state(), &self.wrench_lpf, &base.wrench_lpf)
        {
            wrench(out, a, b);
        }
        for age in 0..self.wrench_delay.buf.len() {
            wrench(
                out,
                self.wrench_delay.slot(age),
                base.wrench_delay.slot(age),
            );
        }
        for i in 0..2 {
            self.pose_held[i].deviation(&base.pose_held[i], out);
        }
        for age in 0..self.pose_delay.buf.len() {
            for i in 0..2 {
                self.pose_delay.slot(age)[i].deviation(&base.pose_delay.slot(age)[i], out);
            }
        }
    }

    /// Moves state `k` of [`Sensors::deviation`]'s layout by `e`.
    pub fn perturb(&mut self, k: usize, e: f64) {
        let mut k = k;
        if self.wrench_lpf_state() {
            if k < 12 {
                if let Some(y) = self.wrench_lpf.as_mut() {
                    y[k / 6][k % 6] += e;
                }
                return;
            }
            k -= 12;
        }
        let nw = 12 * self.wrench_delay.buf.len();
        if k < nw {
            self.wrench_delay.slot_mut(k / 12)[(k % 12) / 6][k % 6] += e;
            return;
        }
        k -= nw;
        if k < 12 {
            return self.pose_held[k / 6].perturb(k % 6, e);
        }
        k -= 12;
        self.pose_delay.slot_mut(k / 12)[(k % 12) / 6].perturb(k % 6, e);
    }

    /// The biases of one UAM now: wrench (N, N m), gyro (rad/s), accelerometer (m/s²).
    pub fn biases(&self, i: usize) -> ([f64; 6], [f64; 3], [f64; 3]) {
        (self.wrench_bias[i], self.gyro_bias[i], self.accel_bias[i])
    }

    /// The measured states of tick `tick` from the true ones (header, flags, stamps kept):
    /// the truth itself with ideal sensors, else raw samples ([`state_source::SENSORS`]: no
    /// velocity, the latest motion-capture pose, the IMU) for the controller's estimator.
    pub fn measure(&mut self, tick: u64, truth: &[StateV2; 2]) -> [StateV2; 2] {
        let mut out = *truth;
        if self.ideal {
            return out;
        }
        for s in &mut out {
            s.source = state_source::SENSORS;
            s.velocity = [0.0; 3];
        }
        self.wrench(truth, &mut out);
        self.pose(tick, truth, &mut out);
        self.imu(&mut out);
        self.encoders(&mut out);
        out
    }

    /// Wrist F/T: truth + bias + white noise, then the electronics' low-pass, then the
    /// sample delay. Noise and bias are drawn in the world axes the message uses (the
    /// grippers stay near level, so the sensor frame's rotation is neglected).
    fn wrench(&mut self, truth: &[StateV2; 2], out: &mut [StateV2; 2]) {
        let w = &self.cfg.wrench;
        let mut raw = [[0.0; 6]; 2];
        for i in 0..2 {
            for k in 0..6 {
                let sigma = if k < 3 { w.force_sigma } else { w.torque_sigma };
                raw[i][k] = truth[i].wrench[k]
                    + self.wrench_bias[i][k]
                    + normal(&mut self.wrench_rng, sigma);
            }
        }
        let filtered = match self.wrench_lpf.as_mut() {
            None => {
                self.wrench_lpf = Some(raw);
                raw
            }
            Some(y) => {
                for i in 0..2 {
                    for k in 0..6 {
                        y[i][k] += self.lpf_gain * (raw[i][k] - y[i][k]);
                    }
                }
                *y
            }
        };
        let seen = self.wrench_delay.push(filtered);
        for i in 0..2 {
            out[i].wrench = seen[i];
        }
    }

    /// Motion capture: a noisy sample at `rate_hz` (sample k at the first tick with
    /// floor(tick rate / control_hz) = k), held until the next, seen `latency_s` later with
    /// the time it was measured and its number.
    fn pose(&mut self, tick: u64, truth: &[StateV2; 2], out: &mut [StateV2; 2]) {
        let p = &self.cfg.pose;
        let k = if p.rate_hz > 0.0 {
            (tick as f64 * p.rate_hz / self.control_hz).floor() as u64
        } else {
            tick
        };
        if self.pose_sample != Some(k) {
            self.pose_sample = Some(k);
            let sa = p.attitude_sigma_deg.to_radians();
            for i in 0..2 {
                let mut pos = truth[i].position;
                for x in &mut pos {
                    *x += normal(&mut self.pose_rng, p.position_sigma);
                }
                let [w, x, y, z] = truth[i].quaternion;
                let q = UnitQuaternion::from_quaternion(Quaternion::new(w, x, y, z));
                let d = Vector3::new(
                    normal(&mut self.pose_rng, sa),
                    normal(&mut self.pose_rng, sa),
                    normal(&mut self.pose_rng, sa),
                );
                // A small rotation in the body frame.
                let c = (q * UnitQuaternion::from_scaled_axis(d))
                    .into_inner()
                    .coords;
                self.pose_held[i] = Pose {
                    position: pos,
                    quaternion: [c.w, c.x, c.y, c.z],
                    t_ns: truth[i].sim_time_ns,
                    seq: self.pose_held[i].seq + 1,
                };
            }
        }
        let seen = self.pose_delay.push(self.pose_held);
        for i in 0..2 {
            out[i].position = seen[i].position;
            out[i].quaternion = seen[i].quaternion;
            out[i].pose_time_ns = seen[i].t_ns;
            out[i].pose_seq = seen[i].seq;
        }
    }

    /// The IMU, every period: gyro = body rate, accelerometer = specific force (the truth's
    /// `accel`), each + bias + white noise of standard deviation density·√rate. The biases
    /// walk by density·√period a period.
    fn imu(&mut self, out: &mut [StateV2; 2]) {
        let m = &self.cfg.imu;
        let (white, walk) = (self.control_hz.sqrt(), self.control_hz.sqrt().recip());
        for (i, s) in out.iter_mut().enumerate() {
            for k in 0..3 {
                self.gyro_bias[i][k] += normal(&mut self.imu_rng, m.gyro_bias_walk * walk);
                self.accel_bias[i][k] += normal(&mut self.imu_rng, m.accel_bias_walk * walk);
                s.omega[k] +=
                    self.gyro_bias[i][k] + normal(&mut self.imu_rng, m.gyro_noise * white);
                s.accel[k] +=
                    self.accel_bias[i][k] + normal(&mut self.imu_rng, m.accel_noise * white);
            }
        }
    }

    /// Joint encoders: angle + noise, quantised to `resolution`; rate + noise.
    fn encoders(&mut self, out: &mut [StateV2; 2]) {
        let e = &self.cfg.encoder;
        for s in out.iter_mut() {
            for k in 0..self.n_joints {
                let q = s.q[k] + normal(&mut self.encoder_rng, e.angle_sigma);
                s.q[k] = if e.resolution > 0.0 {
                    (q / e.resolution).round() * e.resolution
                } else {
                    q
                };
                s.qd[k] += normal(&mut self.encoder_rng, e.rate_sigma);
            }
        }
    }
}

/// `sigma * N(0, 1)`; nothing drawn for sigma 0.
fn normal(rng: &mut ChaCha8Rng, sigma: f64) -> f64 {
    if sigma > 0.0 {
        let z: f64 = StandardNormal.sample(rng);
        sigma * z
    } else {
        0.0
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use uam_msg::StateV2;

    fn level(n: usize) -> [StateV2; 2] {
        let mut s = StateV2 {
            n_joints: n as u32,
            quaternion: [1.0, 0.0, 0.0, 0.0],
            ..StateV2::ZERO
        };
        s.wrench = [0.0, 0.0, -2.0, 0.0, 0.0, 0.0];
        s.q[0] = 1.0;
        [s, s]
    }

    #[test]
    fn ideal_sensors_pass_the_truth_through() {
        let mut s = Sensors::new(&SensorParams::ideal(), 1000.0, 2);
        let t = level(2);
        let m = s.measure(0, &t);
        assert_eq!(m[0].wrench, t[0].wrench);
        assert_eq!(m[1].q, t[1].q);
    }

    #[test]
    fn noise_has_the_configured_spread_and_the_bias_stays() {
        let cfg = SensorParams::realistic();
        let mut s = Sensors::new(&cfg, 1000.0, 2);
        let t = level(2);
        let (bias, _, _) = s.biases(0);
        let n = 20000;
        let (mut sum, mut sum2) = (0.0, 0.0);
        for k in 0..n {
            let m = s.measure(k, &t);
            let e = m[0].wrench[0] - t[0].wrench[0];
            sum += e;
            sum2 += e * e;
        }
        let mean = sum / n as f64;
        let sd = (sum2 / n as f64 - mean * mean).sqrt();
        assert!(
            (mean - bias[0]).abs() < 0.003,
            "mean {mean}, bias {}",
            bias[0]
        );
        assert!((sd - cfg.wrench.force_sigma).abs() < 0.003, "sd {sd}");
        assert!(bias[0].abs() <= cfg.wrench.force_bias);
    }

    #[test]
    fn motion_capture_holds_between_samples_and_lags() {
        let mut cfg = SensorParams::ideal();
        cfg.pose.position_sigma = 1e-3;
        cfg.pose.rate_hz = 250.0;
        cfg.pose.latency_s = 0.002;
        let mut s = Sensors::new(&cfg, 1000.0, 2);
        let mut xs = vec![];
        for k in 0..12 {
            let mut t = level(2);
            t[0].position[0] = k as f64;
            xs.push(s.measure(k, &t)[0].position[0]);
        }
        // Samples at ticks 0, 4, 8, seen two ticks later; the first sample fills the line.
        let near = |a: f64, b: f64| (a - b).abs() < 0.01;
        assert!(near(xs[0], 0.0) && near(xs[3], 0.0), "{xs:?}");
        assert!(
            near(xs[6], 4.0) && near(xs[9], 4.0) && near(xs[10], 8.0),
            "{xs:?}"
        );
        assert_eq!(xs[6], xs[7]);
    }

    #[test]
    fn raw_samples_carry_the_imu_with_its_noise_density_and_the_poses_stamps() {
        let cfg = SensorParams::realistic();
        let mut s = Sensors::new(&cfg, 1000.0, 2);
        let mut t = level(2);
        t[0].accel = [0.0, 0.0, uam_model::G];
        let n = 20000;
        let (mut sum, mut sum2, mut last) = (0.0, 0.0, t[0]);
        for k in 0..n {
            t[0].sim_time_ns = k * 1_000_000;
            let m = s.measure(k, &t);
            assert_eq!(m[0].source, state_source::SENSORS);
            assert_eq!(m[0].velocity, [0.0; 3], "no sensor measures velocity");
            let e = m[0].omega[1];
            sum += e;
            sum2 += e * e;
            last = m[0];
        }
        let mean = sum / n as f64;
        let sd = (sum2 / n as f64 - mean * mean).sqrt();
        let want = cfg.imu.gyro_noise * 1000f64.sqrt();
        assert!(
            (sd / want - 1.0).abs() < 0.05,
            "gyro sd {sd}, density gives {want}"
        );
        // 240 Hz with 4 ms latency: the pose seen at the last tick was measured 4 to 8 ms
        // earlier, and about 240 poses a second were taken.
        let age = t[0].sim_time_ns - last.pose_time_ns;
        assert!((4_000_000..=8_000_000).contains(&age), "pose age {age} ns");
        let per_s = last.pose_seq as f64 / (n as f64 * 1e-3);
        assert!((per_s - 240.0).abs() < 1.0, "{per_s} poses/s");
        assert!(
            (last.accel[2] - uam_model::G).abs() < 0.2,
            "{:?}",
            last.accel
        );
    }

    #[test]
    fn encoders_quantise() {
        let mut cfg = SensorParams::ideal();
        cfg.encoder.resolution = 0.01;
        let mut s = Sensors::new(&cfg, 1000.0, 2);
        let mut t = level(2);
        t[0].q[0] = 0.123456;
        let m = s.measure(0, &t);
        assert!((m[0].q[0] - 0.12).abs() < 1e-12, "{}", m[0].q[0]);
    }

    #[test]
    fn a_seed_reproduces_and_another_differs() {
        let mut a = SensorParams::realistic();
        let b = a.clone();
        let run = |c: &SensorParams| {
            let mut s = Sensors::new(c, 1000.0, 2);
            (0..50)
                .map(|k| s.measure(k, &level(2))[1])
                .collect::<Vec<_>>()
        };
        let (ra, rb) = (run(&a), run(&b));
        assert!(ra
            .iter()
            .zip(&rb)
            .all(|(x, y)| x.wrench == y.wrench && x.omega == y.omega));
        a.seed = 1;
        let rc = run(&a);
        assert!(ra.iter().zip(&rc).any(|(x, y)| x.wrench != y.wrench));
    }
}
