//! A wrist F/T sensor's tare: the mean of its first samples, as a sensor is zeroed before it
//! is used. One sample of a noisy sensor is a poor zero: the follower's admittance integrates
//! whatever offset the tare leaves into a drift of the pair.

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

    /// Whether every sample of the tare has been taken.
    pub fn done(&self) -> bool {
        self.count >= self.n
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
}
