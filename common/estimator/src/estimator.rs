//! The estimator: IMU propagation every period into the fusion horizon, late poses fused at
//! their own time and the stored IMU samples replayed from there to the present. Replaying
//! through the same `propagate` makes a late fusion give the bytes an on-time one would.

use nalgebra::UnitQuaternion;

use crate::config::{ConfigError, EstimatorConfig};
use crate::fuse::fuse;
use crate::horizon::{Entry, Horizon, HORIZON_CAPACITY};
use crate::model::Model;
use crate::predict::propagate;
use crate::sample::{ImuSample, MocapSample, Rejected};
use crate::state::{Counters, Cov, Estimate, Health, Nominal};

/// Coordinates of one horizon entry in [`Estimator::deviation`]: its nominal state's error
/// coordinates (δp, δv, δθ in the body frame, δb_g, δb_a) and its IMU sample (gyro,
/// accelerometer).
pub const ENTRY_COORDS: usize = crate::state::N_ERR + 6;

#[derive(Debug, Clone)]
pub struct Estimator {
    model: Model,
    ring: Horizon<HORIZON_CAPACITY>,
    /// Where propagation starts before the first IMU sample.
    start: Entry,
    last_mocap_ns: Option<u64>,
    initialised: bool,
    counters: Counters,
}

impl Estimator {
    /// Every buffer is allocated here (inline, fixed size); nothing is allocated afterwards.
    pub fn new(cfg: &EstimatorConfig) -> Result<Self, ConfigError> {
        cfg.validate()?;
        let model = Model::new(cfg);
        let start = Entry {
            imu: ImuSample {
                t_ns: 0,
                gyro: Default::default(),
                accel: Default::default(),
            },
            state: Nominal::default(),
            cov: Cov::from_diagonal(&model.p0),
        };
        Ok(Estimator {
            model,
            ring: Horizon::new(start),
            start,
            last_mocap_ns: None,
            initialised: false,
            counters: Counters::default(),
        })
    }

    /// Propagates the latest state one period with `imu`.
    pub fn predict(&mut self, imu: &ImuSample) -> Result<(), Rejected> {
        if !imu.is_finite() {
            self.counters.imu_not_finite += 1;
            return Err(Rejected::NotFinite);
        }
        let prev = *self.ring.latest().unwrap_or(&self.start);
        if !self.ring.is_empty() && imu.t_ns <= prev.imu.t_ns {
            self.counters.imu_out_of_order += 1;
            return Err(Rejected::OutOfOrder);
        }
        let (state, cov) = propagate(&self.model, &prev.state, &prev.cov, imu);
        self.ring.push(Entry {
            imu: *imu,
            state,
            cov,
        });
        self.counters.imu_used += 1;
        Ok(())
    }

    /// Fuses a pose at the time it was measured and brings the state back to the present.
    /// The first pose accepted starts the filter at that pose, at rest, with zero biases.
    pub fn fuse_mocap(&mut self, z: &MocapSample) -> Result<(), Rejected> {
        let (i, e) = self.check(z).inspect_err(|e| self.count(*e))?;
        let tau = (z.t_ns - e.imu.t_ns) as f64 * 1e-9;
        let rate = e.imu.gyro - e.state.gyro_bias;
        let (mut state, mut cov) = (e.state, e.cov);
        if self.initialised {
            fuse(&self.model, &mut state, &mut cov, z, tau, &rate)
                .inspect_err(|e| self.count(*e))?;
        } else {
            state = Nominal {
                position: z.position,
                attitude: z.attitude * UnitQuaternion::from_scaled_axis(rate * -tau),
                ..Nominal::default()
            };
            cov = Cov::from_diagonal(&self.model.p0);
            self.initialised = true;
        }
        if let Some(at) = self.ring.get_mut(i) {
            at.state = state;
            at.cov = cov;
        }
        self.replay_from(i);
        self.last_mocap_ns = Some(z.t_ns);
        self.counters.mocap_fused += 1;
        Ok(())
    }

    /// The horizon entry `z` is fused against, and its index.
    fn check(&self, z: &MocapSample) -> Result<(usize, Entry), Rejected> {
        if !z.is_valid() {
            return Err(Rejected::NotFinite);
        }
        let latest = self.ring.latest().ok_or(Rejected::NoImu)?.imu.t_ns;
        if self.last_mocap_ns.is_some_and(|last| z.t_ns <= last) {
            return Err(Rejected::OutOfOrder);
        }
        if z.t_ns > latest.saturating_add(self.model.lead_ns) {
            return Err(Rejected::Future);
        }
        if latest.saturating_sub(z.t_ns) > self.model.max_latency_ns {
            return Err(Rejected::TooOld);
        }
        let i = self.ring.at_or_before(z.t_ns).ok_or(Rejected::TooOld)?;
        self.ring.get(i).map(|e| (i, *e)).ok_or(Rejected::TooOld)
    }

    fn count(&mut self, e: Rejected) {
        let c = &mut self.counters;
        match e {
            Rejected::NotFinite => c.mocap_not_finite += 1,
            Rejected::OutOfOrder => c.mocap_out_of_order += 1,
            Rejected::TooOld => c.mocap_too_old += 1,
            Rejected::Future => c.mocap_future += 1,
            Rejected::NoImu => c.mocap_no_imu += 1,
            Rejected::Singular => c.mocap_singular += 1,
            Rejected::Gated => c.mocap_gated += 1,
        }
    }

    /// Re-propagates every entry after `i` with its own IMU sample.
    fn replay_from(&mut self, i: usize) {
        for j in i + 1..self.ring.len() {
            let Some(prev) = self.ring.get(j - 1).copied() else {
                return;
            };
            if let Some(at) = self.ring.get_mut(j) {
                (at.state, at.cov) = propagate(&self.model, &prev.state, &prev.cov, &at.imu);
            }
        }
    }

    /// The next pose accepted starts the filter again (after a long outage, or a pose
    /// source that jumped).
    pub fn restart(&mut self) {
        self.initialised = false;
    }

    /// The state at the latest IMU sample.
    pub fn estimate(&self) -> Estimate {
        let e = self.ring.latest().unwrap_or(&self.start);
        let x = &e.state;
        let health = match self.last_mocap_ns {
            _ if !self.initialised => Health::Initialising,
            Some(t) if e.imu.t_ns.saturating_sub(t) <= self.model.timeout_ns => Health::Tracking,
            _ => Health::Stale,
        };
        Estimate {
            t_ns: e.imu.t_ns,
            position: x.position,
            velocity: x.velocity,
            attitude: x.attitude,
            body_rate: e.imu.gyro - x.gyro_bias,
            gyro_bias: x.gyro_bias,
            accel_bias: x.accel_bias,
            variance: e.cov.diagonal(),
            health,
        }
    }

    /// The latest `entries` horizon entries (latest first), each as [`ENTRY_COORDS`]
    /// coordinates relative to the same entry of `base`, appended to `out`: the closed-loop
    /// linearisation's states of the estimator. The covariances are not among them (at an
    /// equilibrium the innovation is zero, so a change of the gain acts at second order).
    pub fn deviation(&self, base: &Estimator, entries: usize, out: &mut Vec<f64>) {
        for j in 0..entries {
            let (Some(a), Some(b)) = (self.back(j), base.back(j)) else {
                out.extend_from_slice(&[0.0; ENTRY_COORDS]);
                continue;
            };
            let (x, y) = (&a.state, &b.state);
            out.extend_from_slice((x.position - y.position).as_slice());
            out.extend_from_slice((x.velocity - y.velocity).as_slice());
            out.extend_from_slice((y.attitude.inverse() * x.attitude).scaled_axis().as_slice());
            out.extend_from_slice((x.gyro_bias - y.gyro_bias).as_slice());
            out.extend_from_slice((x.accel_bias - y.accel_bias).as_slice());
            out.extend_from_slice((a.imu.gyro - b.imu.gyro).as_slice());
            out.extend_from_slice((a.imu.accel - b.imu.accel).as_slice());
        }
    }

    /// Moves coordinate `k` of [`Estimator::deviation`]'s layout by `e` (the attitude turned
    /// in the body frame, as the error state is).
    pub fn perturb(&mut self, k: usize, e: f64) {
        let (j, c) = (k / ENTRY_COORDS, k % ENTRY_COORDS);
        let Some(i) = self.ring.len().checked_sub(j + 1) else {
            return;
        };
        let Some(at) = self.ring.get_mut(i) else {
            return;
        };
        let x = &mut at.state;
        let (block, axis) = (c / 3, c % 3);
        match block {
            0 => x.position[axis] += e,
            1 => x.velocity[axis] += e,
            2 => {
                let mut d = nalgebra::Vector3::zeros();
                d[axis] = e;
                x.attitude *= UnitQuaternion::from_scaled_axis(d);
            }
            3 => x.gyro_bias[axis] += e,
            4 => x.accel_bias[axis] += e,
            5 => at.imu.gyro[axis] += e,
            _ => at.imu.accel[axis] += e,
        }
    }

    /// Takes every horizon entry's covariance from `from`, an estimator given the same sample
    /// schedule at the same phase (e.g. one run on until its covariance settled).
    pub fn copy_covariance(&mut self, from: &Estimator) {
        for i in 0..self.ring.len() {
            if let (Some(at), Some(src)) = (self.ring.get_mut(i), from.ring.get(i)) {
                at.cov = src.cov;
            }
        }
    }

    /// The entry `j` before the latest (0: the latest).
    fn back(&self, j: usize) -> Option<&Entry> {
        self.ring
            .len()
            .checked_sub(j + 1)
            .and_then(|i| self.ring.get(i))
    }

    pub fn counters(&self) -> Counters {
        self.counters
    }

    pub fn model(&self) -> &Model {
        &self.model
    }
}
