//! A wrist F/T sensor's tare: the mean of its first samples, as a sensor is zeroed before it
//! is used. One sample of a noisy sensor is a poor zero: the follower's admittance integrates
//! whatever offset the tare leaves into a drift of the pair.

use uam_model::pair::{PairData, PairModel};
use uam_model::params::Params;

/// The object's wrench on each gripper (leader, follower) where every run begins, the
/// model's rest pose: what each wrist sensor reads there less its bias. A sensor zeroed in
/// flight against it keeps the load share its vehicle must carry and loses the bias.
pub fn start_load(p: &Params) -> [[f64; 6]; 2] {
    let pair = PairModel::new(p);
    let mut data = PairData::new(&pair);
    pair.sense(&mut data, &pair.initial);
    data.wrench.map(Into::into)
}

/// The running mean of the first `n` samples of `N` channels (a wrench, or the joint
/// torques it gives).
#[derive(Debug, Clone, Copy)]
pub struct Tare<const N: usize> {
    n: u32,
    count: u32,
    sum: [f64; N],
}

impl<const N: usize> Tare<N> {
    /// A tare over `n` samples (at least one).
    pub fn new(n: u32) -> Tare<N> {
        Tare {
            n: n.max(1),
            count: 0,
            sum: [0.0; N],
        }
    }

    /// Adds `raw` while the tare is in progress; returns the mean so far, or `None` once
    /// the tare was complete before this sample.
    pub fn update(&mut self, raw: &[f64; N]) -> Option<[f64; N]> {
        if self.done() {
            return None;
        }
        for (s, r) in self.sum.iter_mut().zip(raw) {
            *s += r;
        }
        self.count += 1;
        let n = f64::from(self.count);
        Some(self.sum.map(|s| s / n))
    }

    /// Whether a sample has been taken.
    pub fn started(&self) -> bool {
        self.count > 0
    }

    /// Whether every sample of the tare has been taken.
    pub fn done(&self) -> bool {
        self.count >= self.n
    }
}

/// A wrist sensor zeroed in flight: its bias is the mean of its first samples less the
/// load the model expects there at the start (`start_load`). Only samples at rest count:
/// the first (every run starts at rest) and those after it while the vehicle's reference
/// rests. A path that moves from the start (Study II's sine) loads the gripper within a few
/// periods, and a tare over it would take that load for bias.
#[derive(Debug, Clone)]
pub struct Zero {
    expected: [f64; 6],
    taring: Tare<6>,
    /// Still taking samples: the reference has rested since the start.
    open: bool,
    bias: [f64; 6],
}

impl Zero {
    /// A zero against `expected` over at most `samples` samples.
    pub fn new(expected: [f64; 6], samples: u32) -> Zero {
        Zero {
            expected,
            taring: Tare::new(samples),
            open: true,
            bias: [0.0; 6],
        }
    }

    /// `raw` less the bias (the mean so far while the tare is in progress); `resting`:
    /// whether the reference rests this period.
    pub fn apply(&mut self, raw: &[f64; 6], resting: bool) -> [f64; 6] {
        let first = self.open && !self.taring.started();
        self.open &= first || resting;
        if self.open {
            if let Some(mean) = self.taring.update(raw) {
                for k in 0..6 {
                    self.bias[k] = mean[k] - self.expected[k];
                }
            }
        }
        std::array::from_fn(|k| raw[k] - self.bias[k])
    }
}

/// Samples for a tare of `seconds` at `dt` (at least one).
pub fn samples(seconds: f64, dt: f64) -> u32 {
    ((seconds / dt).round() as u32).max(1)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_tare_is_the_mean_of_its_samples_and_then_stays() {
        let mut t = Tare::new(4);
        let mut last = None;
        for k in 0..4 {
            last = t.update(&[f64::from(k); 6]);
        }
        assert_eq!(last, Some([1.5; 6]));
        assert!(t.done());
        assert_eq!(t.update(&[100.0; 6]), None);
        assert_eq!(samples(0.2, 0.001), 200);
        assert_eq!(samples(0.0, 0.001), 1);
    }

    /// The bias is what the samples at rest read above the expected load; once the
    /// reference moves the zero keeps it, and a later rest does not re-open it.
    #[test]
    fn the_zero_takes_its_bias_from_samples_at_rest_only() {
        let expected = [0.0, 0.0, -2.0, 0.1, 0.0, 0.0];
        let biased = |extra: f64| std::array::from_fn(|k| expected[k] + 0.2 + extra);
        let mut z = Zero::new(expected, 100);
        // The first sample counts though the reference already moves.
        let out = z.apply(&biased(0.0), false);
        assert_eq!(out, expected);
        // Moving: the load the motion adds is kept, not taken for bias.
        assert_eq!(z.apply(&biased(0.5), false)[2], expected[2] + 0.5);
        assert_eq!(z.apply(&biased(0.5), true)[2], expected[2] + 0.5);
        // Resting from the start, every sample of the tare counts.
        let mut z = Zero::new(expected, 2);
        z.apply(&biased(0.0), true);
        z.apply(&biased(0.1), true);
        let out = z.apply(&biased(0.0), true);
        assert!((out[2] - (expected[2] - 0.05)).abs() < 1e-12, "{out:?}");
    }

    /// At the start each gripper carries half the object's weight, straight down (the pair
    /// is level and symmetric), on both object models and both presets.
    #[test]
    fn each_gripper_starts_with_half_the_objects_weight() {
        use uam_model::params::ObjectModel;
        for preset in [Params::paper(), Params::rod()] {
            for model in [ObjectModel::Rigid, ObjectModel::Spring] {
                let mut p = preset.clone();
                p.object.model = model;
                let half = p.object.mass * uam_model::G / 2.0;
                for w in start_load(&p) {
                    assert!((w[2] + half).abs() < 1e-6 * half, "{model:?}: {w:?}");
                    assert!(w[0].abs() < 1e-9 && w[1].abs() < 1e-9, "{model:?}: {w:?}");
                }
            }
        }
    }
}
