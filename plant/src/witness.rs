//! The estimator's error against the truth. A replica of the controllers' built-in estimator
//! runs on the very samples the plant publishes; the estimator is deterministic, so its
//! estimate is the one the built-in leader and follower fly on, and the plant, which holds
//! the true state, measures it. A controller of your own with its own estimator is not seen.

use nalgebra::{Quaternion, UnitQuaternion, Vector3};
use uam_model::params::Params;
use uam_msg::StateV2;
use uam_tick::Estimation;

/// One estimate's error: position (m), velocity (m/s) and attitude (rad), each a norm.
pub type EstimateError = [f64; 3];

/// Both vehicles' estimators, as their controllers run them.
#[derive(Debug, Clone)]
pub struct Witness {
    est: Box<[Estimation; 2]>,
}

impl Witness {
    /// `None` when the states carry the truth: no estimator runs.
    pub fn for_run(p: &Params) -> Option<Witness> {
        let e = Estimation::for_run(p).ok().flatten()?;
        Some(Witness {
            est: Box::new([e.clone(), e]),
        })
    }

    /// Takes this period's published samples; returns each estimate's error against `truth`.
    /// Allocates nothing.
    pub fn observe(
        &mut self,
        published: &[StateV2; 2],
        truth: &[StateV2; 2],
    ) -> [EstimateError; 2] {
        let mut out = [[0.0; 3]; 2];
        for i in 0..2 {
            out[i] = error(&self.est[i].state(&published[i]), &truth[i]);
        }
        out
    }
}

fn attitude(s: &StateV2) -> UnitQuaternion<f64> {
    let [w, x, y, z] = s.quaternion;
    UnitQuaternion::from_quaternion(Quaternion::new(w, x, y, z))
}

fn error(estimate: &StateV2, truth: &StateV2) -> EstimateError {
    let d = |a: [f64; 3], b: [f64; 3]| (Vector3::from(a) - Vector3::from(b)).norm();
    [
        d(estimate.position, truth.position),
        d(estimate.velocity, truth.velocity),
        attitude(estimate).angle_to(&attitude(truth)),
    ]
}
