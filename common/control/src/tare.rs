//! The follower's tare: the mean wrench its gripper sensor reads over the first samples, while
//! the pair hovers at its start. A noisy sensor is averaged over as many samples as its data
//! sheet says bring the tare's standard error down to a few millinewtons; a single sample's noise
//! would stay in the tare for the whole run, and the admittance (eq. 21) integrates it into a
//! drift the leader has to hold back. A noise-free sensor tares from its first sample.

use uam_model::params::WrenchSensor;

/// Standard error the tare aims at: force (N) and torque (N m).
const FORCE_ERROR: f64 = 0.0025;
const TORQUE_ERROR: f64 = 0.0001;

/// Longest tare, s: a sensor too noisy for the aim is averaged this long.
const LONGEST_S: f64 = 1.0;

#[derive(Debug, Clone)]
pub struct Tare {
    sum: [f64; 6],
    taken: u32,
    need: u32,
}

impl Tare {
    /// The samples to average for `sensor` at `period_s` (at least one).
    pub fn new(sensor: &WrenchSensor, period_s: f64) -> Tare {
        let n = (sensor.force_sigma / FORCE_ERROR)
            .powi(2)
            .max((sensor.torque_sigma / TORQUE_ERROR).powi(2))
            .min(LONGEST_S / period_s)
            .ceil();
        Tare {
            sum: [0.0; 6],
            taken: 0,
            need: if n.is_finite() { n.max(1.0) as u32 } else { 1 },
        }
    }

    /// Adds `raw` while the window is open; true if it was (this sample counted).
    pub fn add(&mut self, raw: &[f64; 6]) -> bool {
        if self.taken >= self.need {
            return false;
        }
        for (s, r) in self.sum.iter_mut().zip(raw) {
            *s += r;
        }
        self.taken += 1;
        true
    }

    /// True once the first sample is in.
    pub fn started(&self) -> bool {
        self.taken > 0
    }

    /// True once every sample of the window is in.
    pub fn done(&self) -> bool {
        self.taken >= self.need
    }

    /// The mean of the samples so far (zero before the first).
    pub fn mean(&self) -> [f64; 6] {
        let n = self.taken.max(1) as f64;
        self.sum.map(|s| s / n)
    }

    pub fn samples(&self) -> u32 {
        self.need
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use uam_model::params::SensorParams;

    #[test]
    fn a_noise_free_sensor_tares_from_its_first_sample_exactly() {
        let mut t = Tare::new(&SensorParams::default().wrench, 1e-3);
        assert_eq!(t.samples(), 1);
        let raw = [0.1, -0.3, 4.7, 0.01, 0.2, -0.003];
        assert!(t.add(&raw));
        assert!(t.done());
        assert_eq!(t.mean(), raw);
        assert!(!t.add(&[9.0; 6]));
        assert_eq!(t.mean(), raw);
    }

    /// The realistic sensor's noise averages down to the aim: the tare's spread over many
    /// windows of Gaussian samples is the aimed standard error.
    #[test]
    fn a_noisy_sensor_is_averaged_to_the_aimed_error() {
        use rand_chacha::rand_core::SeedableRng;
        use rand_distr::{Distribution, Normal};
        let s = SensorParams::realistic().wrench;
        let n = Tare::new(&s, 1e-3).samples();
        assert!((100..=1000).contains(&n), "{n} samples");
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        let f = Normal::new(0.0, s.force_sigma).unwrap();
        let tares: Vec<f64> = (0..400)
            .map(|_| {
                let mut t = Tare::new(&s, 1e-3);
                while t.add(&[f.sample(&mut rng), 0.0, 0.0, 0.0, 0.0, 0.0]) {}
                t.mean()[0]
            })
            .collect();
        let rms = (tares.iter().map(|x| x * x).sum::<f64>() / tares.len() as f64).sqrt();
        assert!(rms < 1.2 * FORCE_ERROR, "tare error {rms} N");
        assert!(
            rms > 0.3 * FORCE_ERROR,
            "tare error {rms} N: averaged far more than needed"
        );
    }
}
