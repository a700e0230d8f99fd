//! The fusion horizon: a fixed ring of the latest IMU samples with the filter state and
//! covariance after each, so a late pose can be fused against the state of its own time and
//! the IMU replayed from there.

use crate::sample::ImuSample;
use crate::state::{Cov, Nominal};

/// Periods of history kept (the config's latency limit is checked against it): 63 ms at
/// 1 kHz, beyond the 2-25 ms motion-capture chains and most of EKF2's configured delays.
pub const HORIZON_CAPACITY: usize = 64;

/// One period: the IMU sample that ended it and the state it led to.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Entry {
    pub imu: ImuSample,
    pub state: Nominal,
    pub cov: Cov,
}

/// Oldest-first ring of at most `N` entries; pushing onto a full ring drops the oldest.
#[derive(Debug, Clone)]
pub struct Horizon<const N: usize> {
    entries: [Entry; N],
    /// Physical index of the oldest entry.
    head: usize,
    len: usize,
}

impl<const N: usize> Horizon<N> {
    pub fn new(fill: Entry) -> Self {
        Horizon {
            entries: [fill; N],
            head: 0,
            len: 0,
        }
    }

    pub fn len(&self) -> usize {
        self.len
    }

    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// `i` counts from the oldest entry (0) to the latest (`len - 1`).
    pub fn get(&self, i: usize) -> Option<&Entry> {
        (i < self.len).then(|| &self.entries[(self.head + i) % N])
    }

    pub fn get_mut(&mut self, i: usize) -> Option<&mut Entry> {
        (i < self.len).then(|| &mut self.entries[(self.head + i) % N])
    }

    pub fn latest(&self) -> Option<&Entry> {
        self.len.checked_sub(1).and_then(|i| self.get(i))
    }

    pub fn push(&mut self, e: Entry) {
        if self.len == N {
            self.entries[self.head] = e;
            self.head = (self.head + 1) % N;
        } else {
            self.entries[(self.head + self.len) % N] = e;
            self.len += 1;
        }
    }

    /// The latest entry measured at or before `t_ns`, if the ring reaches back that far.
    pub fn at_or_before(&self, t_ns: u64) -> Option<usize> {
        (0..self.len)
            .rev()
            .find(|&i| self.entries[(self.head + i) % N].imu.t_ns <= t_ns)
    }

    pub fn clear(&mut self) {
        self.head = 0;
        self.len = 0;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Vector3;

    fn entry(t_ns: u64) -> Entry {
        Entry {
            imu: ImuSample {
                t_ns,
                gyro: Vector3::zeros(),
                accel: Vector3::zeros(),
            },
            state: Nominal::default(),
            cov: Cov::zeros(),
        }
    }

    #[test]
    fn keeps_the_latest_n_oldest_first() {
        let mut h = Horizon::<4>::new(entry(0));
        assert!(h.latest().is_none());
        for t in 1..=6 {
            h.push(entry(t * 10));
        }
        assert_eq!(h.len(), 4);
        let times: Vec<u64> = (0..4).map(|i| h.get(i).unwrap().imu.t_ns).collect();
        assert_eq!(times, [30, 40, 50, 60]);
        assert!(h.get(4).is_none());
        assert_eq!(h.latest().unwrap().imu.t_ns, 60);
    }

    #[test]
    fn finds_the_entry_at_or_before_a_time() {
        let mut h = Horizon::<4>::new(entry(0));
        for t in 1..=6 {
            h.push(entry(t * 10));
        }
        assert_eq!(h.at_or_before(29), None);
        assert_eq!(h.at_or_before(30), Some(0));
        assert_eq!(h.at_or_before(45), Some(1));
        assert_eq!(h.at_or_before(1000), Some(3));
    }
}
