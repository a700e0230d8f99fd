//! The actuators' delay, in simulated time: the inputs a UAM's rotors and joints produce in a
//! period are those commanded `delay` periods before. A property of the plant model, so
//! `uam sim`, lockstep and realtime apply it identically (`[timing] actuation_delay_periods`).

use uam_model::mixer::Mixed;
use uam_model::VecU;

/// What one UAM's actuators produce: generalised inputs and the mixer's rotor solution.
pub type Inputs = (VecU, Mixed);

/// A fixed-length FIFO of both UAMs' inputs, preallocated: pushing allocates nothing.
#[derive(Debug, Clone)]
pub struct DelayLine {
    slots: Vec<[Inputs; 2]>,
    head: usize,
}

impl DelayLine {
    /// `delay` periods, filled with `initial` (the hover inputs the pair starts with: the
    /// actuators are at trim until the first command reaches them).
    pub fn new(delay: usize, initial: [Inputs; 2]) -> DelayLine {
        DelayLine {
            slots: vec![initial; delay],
            head: 0,
        }
    }

    /// Periods of delay.
    pub fn len(&self) -> usize {
        self.slots.len()
    }

    pub fn is_empty(&self) -> bool {
        self.slots.is_empty()
    }

    /// The inputs that act in `age` periods' time (0: the next to act), `age < len()`.
    pub fn slot(&self, age: usize) -> &[Inputs; 2] {
        &self.slots[(self.head + age) % self.slots.len()]
    }

    pub fn slot_mut(&mut self, age: usize) -> &mut [Inputs; 2] {
        let n = self.slots.len();
        &mut self.slots[(self.head + age) % n]
    }

    /// Takes this period's commanded inputs and returns those that act now.
    pub fn push(&mut self, commanded: [Inputs; 2]) -> [Inputs; 2] {
        if self.slots.is_empty() {
            return commanded;
        }
        let out = std::mem::replace(&mut self.slots[self.head], commanded);
        self.head = (self.head + 1) % self.slots.len();
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn inputs(x: f64) -> [Inputs; 2] {
        let mut u = VecU::zeros();
        u[0] = x;
        let m = Mixed {
            rotor_speed: [x; 4],
            u: [x, 0.0, 0.0, 0.0],
            yaw_limited: false,
            tilt_limited: false,
            clipped: false,
        };
        [(u, m), (u, m)]
    }

    #[test]
    fn zero_delay_passes_through_and_d_periods_delay_by_d() {
        let mut d0 = DelayLine::new(0, inputs(-1.0));
        assert_eq!(d0.push(inputs(5.0))[0].0[0], 5.0);
        let mut d2 = DelayLine::new(2, inputs(-1.0));
        let out: Vec<f64> = (1..=5).map(|k| d2.push(inputs(k as f64))[1].0[0]).collect();
        assert_eq!(out, [-1.0, -1.0, 1.0, 2.0, 3.0]);
        // Slot 0 is the next to act: 4, then 5.
        assert_eq!((d2.slot(0)[0].0[0], d2.slot(1)[0].0[0]), (4.0, 5.0));
        d2.slot_mut(1)[0].0[0] = 9.0;
        assert_eq!(d2.push(inputs(6.0))[0].0[0], 4.0);
        assert_eq!(d2.push(inputs(7.0))[0].0[0], 9.0);
    }
}
