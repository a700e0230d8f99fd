//! A rigid body's true motion and the sensors on it: IMU samples with white noise at the
//! configured densities and constant plus random-walk biases, and motion-capture poses with
//! noise, delivered late. Everything is generated before a run, so a run's loop only hands
//! samples over (and allocates nothing).

use nalgebra::{UnitQuaternion, Vector3};
use rand_chacha::rand_core::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};
use uam_estimator::{EstimatorConfig, ImuSample, MocapSample, GRAVITY};

#[derive(Debug, Clone, Copy)]
pub struct Truth {
    pub p: Vector3<f64>,
    pub v: Vector3<f64>,
    pub a: Vector3<f64>,
    pub q: UnitQuaternion<f64>,
    /// Body rates.
    pub w: Vector3<f64>,
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Case {
    /// At rest, slightly tilted, yawed.
    Hover,
    /// At rest, level (body z is world z), yawed.
    Level,
    /// 1 m along x and 0.5 m up, minimum-jerk over 1.5 s from t = 1.5 s (peak 2.6 m/s²),
    /// pitching up to 10° with the x acceleration.
    Step,
    /// At rest in position, 5° of roll, yawing at 1 rad/s.
    Yaw,
}

const STEP_T0: f64 = 1.5;
const STEP_T: f64 = 1.5;
/// Peak of the minimum-jerk profile's second derivative, at τ = (3 - √3)/6.
const S2_MAX: f64 = 5.773502691896258;

/// Minimum-jerk profile and its first three derivatives in τ ∈ [0, 1].
fn min_jerk(tau: f64) -> [f64; 4] {
    if tau <= 0.0 {
        return [0.0; 4];
    }
    if tau >= 1.0 {
        return [1.0, 0.0, 0.0, 0.0];
    }
    let t2 = tau * tau;
    let t3 = t2 * tau;
    [
        10.0 * t3 - 15.0 * t3 * tau + 6.0 * t3 * t2,
        30.0 * t2 - 60.0 * t3 + 30.0 * t2 * t2,
        60.0 * tau - 180.0 * t2 + 120.0 * t3,
        60.0 - 360.0 * tau + 360.0 * t2,
    ]
}

/// Body rates of ZYX Euler angles (R = Rz(ψ) Ry(θ) Rx(φ)) and their rates.
fn body_rates(phi: f64, theta: f64, dphi: f64, dtheta: f64, dpsi: f64) -> Vector3<f64> {
    Vector3::new(
        dphi - dpsi * theta.sin(),
        dtheta * phi.cos() + dpsi * phi.sin() * theta.cos(),
        -dtheta * phi.sin() + dpsi * phi.cos() * theta.cos(),
    )
}

pub fn truth(case: Case, t: f64) -> Truth {
    let base = Vector3::new(0.3, -0.2, 1.0);
    match case {
        Case::Hover => Truth {
            p: base,
            v: Vector3::zeros(),
            a: Vector3::zeros(),
            q: UnitQuaternion::from_euler_angles(0.02, -0.01, 0.5),
            w: Vector3::zeros(),
        },
        Case::Level => Truth {
            q: UnitQuaternion::from_euler_angles(0.0, 0.0, 0.5),
            ..truth(Case::Hover, t)
        },
        Case::Step => {
            let s = min_jerk((t - STEP_T0) / STEP_T);
            let dir = Vector3::new(1.0, 0.0, 0.5);
            let theta_max = 10f64.to_radians();
            let theta = theta_max * s[2] / S2_MAX;
            let dtheta = theta_max * s[3] / (S2_MAX * STEP_T);
            Truth {
                p: base + dir * s[0],
                v: dir * (s[1] / STEP_T),
                a: dir * (s[2] / (STEP_T * STEP_T)),
                q: UnitQuaternion::from_euler_angles(0.0, theta, 0.3),
                w: body_rates(0.0, theta, 0.0, dtheta, 0.0),
            }
        }
        Case::Yaw => {
            let (phi, rate) = (5f64.to_radians(), 1.0);
            Truth {
                p: base,
                v: Vector3::zeros(),
                a: Vector3::zeros(),
                q: UnitQuaternion::from_euler_angles(phi, 0.0, rate * t),
                w: body_rates(phi, 0.0, 0.0, 0.0, rate),
            }
        }
    }
}

/// What the sensors are and how the poses arrive.
#[derive(Debug, Clone, Copy)]
pub struct Sensors {
    pub mocap_hz: f64,
    pub latency_s: f64,
    /// Noise and bias walks on (false: exact IMU and poses, constant biases).
    pub noisy: bool,
    pub gyro_bias: Vector3<f64>,
    pub accel_bias: Vector3<f64>,
}

impl Sensors {
    pub fn mocap(hz: f64, latency_s: f64) -> Self {
        Sensors {
            mocap_hz: hz,
            latency_s,
            noisy: true,
            gyro_bias: Vector3::new(0.01, -0.02, 0.015),
            accel_bias: Vector3::new(0.15, -0.1, 0.2),
        }
    }
}

/// One period's worth: the IMU sample ending at `imu.t_ns`, the truth then and the true
/// biases.
#[derive(Debug, Clone, Copy)]
pub struct Tick {
    pub imu: ImuSample,
    pub truth: Truth,
    pub gyro_bias: Vector3<f64>,
    pub accel_bias: Vector3<f64>,
}

pub struct Stream {
    pub ticks: Vec<Tick>,
    /// Poses in arrival order: (the time they are handed over, ns; the sample).
    pub mocap: Vec<(u64, MocapSample)>,
}

fn normal3(rng: &mut ChaCha8Rng) -> Vector3<f64> {
    Vector3::from_fn(|_, _| StandardNormal.sample(rng))
}

fn ns(t: f64) -> u64 {
    (t * 1e9).round() as u64
}

/// `seconds` of IMU ticks (the first ends at one period) and the poses measured in them.
pub fn generate(case: Case, s: &Sensors, cfg: &EstimatorConfig, seconds: f64, seed: u64) -> Stream {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let dt = cfg.period_s;
    let k = if s.noisy { 1.0 } else { 0.0 };
    let (mut bg, mut ba) = (s.gyro_bias, s.accel_bias);
    let n = (seconds / dt).round() as u64;
    let mut ticks = Vec::with_capacity(n as usize);
    for i in 1..=n {
        let mid = truth(case, (i as f64 - 0.5) * dt);
        let f_body = mid.q.inverse() * (mid.a - GRAVITY);
        let white = 1.0 / dt.sqrt();
        let imu = ImuSample {
            t_ns: ns(i as f64 * dt),
            gyro: mid.w + bg + normal3(&mut rng) * (k * cfg.gyro_noise * white),
            accel: f_body + ba + normal3(&mut rng) * (k * cfg.accel_noise * white),
        };
        ticks.push(Tick {
            imu,
            truth: truth(case, i as f64 * dt),
            gyro_bias: bg,
            accel_bias: ba,
        });
        bg += normal3(&mut rng) * (k * cfg.gyro_bias_walk * dt.sqrt());
        ba += normal3(&mut rng) * (k * cfg.accel_bias_walk * dt.sqrt());
    }
    let mut mocap = Vec::new();
    let att_sigma = cfg.mocap_attitude_sigma_deg.to_radians();
    for j in 1.. {
        let t = j as f64 / s.mocap_hz;
        if t > seconds {
            break;
        }
        let tr = truth(case, t);
        let z = MocapSample {
            t_ns: ns(t),
            position: tr.p + normal3(&mut rng) * (k * cfg.mocap_position_sigma),
            attitude: tr.q * UnitQuaternion::from_scaled_axis(normal3(&mut rng) * (k * att_sigma)),
        };
        mocap.push((ns(t + s.latency_s), z));
    }
    Stream { ticks, mocap }
}
