//! The filters the laws put on measured signals: a first-order low-pass and a second-order
//! Butterworth low-pass (the `biquad` crate's Direct Form 2 Transposed), both started at their
//! first sample so a tared signal starts at zero, and both with their states exposed for the
//! closed-loop linearisation.

use biquad::{Biquad, Coefficients, DirectForm2Transposed, Hertz, Type, Q_BUTTERWORTH_F64};

/// First-order low-pass, discretised exactly for a fixed step.
#[derive(Debug, Clone, Copy)]
pub struct LowPass<const N: usize> {
    alpha: f64,
    pub y: [f64; N],
    primed: bool,
}

impl<const N: usize> LowPass<N> {
    pub fn new(cutoff_hz: f64, dt: f64) -> Self {
        LowPass {
            alpha: 1.0 - (-2.0 * std::f64::consts::PI * cutoff_hz * dt).exp(),
            y: [0.0; N],
            primed: false,
        }
    }
    /// Starts at the first sample, so a tared signal starts at zero.
    pub fn update(&mut self, x: &[f64; N]) -> [f64; N] {
        if !self.primed {
            self.y = *x;
            self.primed = true;
        }
        for k in 0..N {
            self.y[k] += self.alpha * (x[k] - self.y[k]);
        }
        self.y
    }
}

/// Second-order Butterworth low-pass per channel (bilinear transform, pre-warped at the
/// cut-off): -40 dB per decade instead of -20, so a stiff grasp's structural vibration a few
/// hundred hertz up does not reach a law that acts on the wrench.
#[derive(Debug, Clone, Copy)]
pub struct Butterworth<const N: usize> {
    coeffs: Coefficients<f64>,
    f: [DirectForm2Transposed<f64>; N],
    primed: bool,
}

impl<const N: usize> Butterworth<N> {
    /// `None` if the cut-off is not below the Nyquist rate `0.5 / dt`.
    pub fn new(cutoff_hz: f64, dt: f64) -> Option<Self> {
        let fs = Hertz::<f64>::from_hz(1.0 / dt).ok()?;
        let f0 = Hertz::<f64>::from_hz(cutoff_hz).ok()?;
        let coeffs =
            Coefficients::<f64>::from_params(Type::LowPass, fs, f0, Q_BUTTERWORTH_F64).ok()?;
        Some(Butterworth {
            coeffs,
            f: [DirectForm2Transposed::<f64>::new(coeffs); N],
            primed: false,
        })
    }

    /// Starts in the steady state of the first sample (unit DC gain: output = input).
    pub fn update(&mut self, x: &[f64; N]) -> [f64; N] {
        let c = self.coeffs;
        if !self.primed {
            for k in 0..N {
                self.f[k].s2 = (c.b2 - c.a2) * x[k];
                self.f[k].s1 = (c.b1 - c.a1) * x[k] + self.f[k].s2;
            }
            self.primed = true;
        }
        let mut y = [0.0; N];
        for k in 0..N {
            y[k] = self.f[k].run(x[k]);
        }
        y
    }

    /// Channel `k`'s two states, for the closed-loop linearisation.
    pub fn channel_states(&self, k: usize) -> [f64; 2] {
        [self.f[k].s1, self.f[k].s2]
    }

    pub fn set_channel_states(&mut self, k: usize, s: [f64; 2]) {
        self.f[k].s1 = s[0];
        self.f[k].s2 = s[1];
    }
}

/// The wrench filter of a law: first order (`order = 1`) or Butterworth (`order = 2`).
#[derive(Debug, Clone, Copy)]
pub enum WrenchFilter<const N: usize> {
    First(LowPass<N>),
    Second(Butterworth<N>),
}

impl<const N: usize> WrenchFilter<N> {
    /// Orders other than 2 give the first-order filter (the config validates the order).
    pub fn new(order: u8, cutoff_hz: f64, dt: f64) -> Self {
        match (order, Butterworth::new(cutoff_hz, dt)) {
            (2, Some(b)) => WrenchFilter::Second(b),
            _ => WrenchFilter::First(LowPass::new(cutoff_hz, dt)),
        }
    }

    pub fn update(&mut self, x: &[f64; N]) -> [f64; N] {
        match self {
            WrenchFilter::First(f) => f.update(x),
            WrenchFilter::Second(f) => f.update(x),
        }
    }

    /// States per channel (1 or 2), for the closed-loop linearisation.
    pub fn states_per_channel(&self) -> usize {
        match self {
            WrenchFilter::First(_) => 1,
            WrenchFilter::Second(_) => 2,
        }
    }

    pub fn states(&self, out: &mut Vec<f64>) {
        match self {
            WrenchFilter::First(f) => out.extend_from_slice(&f.y),
            WrenchFilter::Second(f) => {
                for b in &f.f {
                    out.push(b.s1);
                    out.push(b.s2);
                }
            }
        }
    }

    /// Reads `N * states_per_channel()` values.
    pub fn set_states(&mut self, x: &[f64]) {
        match self {
            WrenchFilter::First(f) => f.y.copy_from_slice(&x[..N]),
            WrenchFilter::Second(f) => {
                for (k, b) in f.f.iter_mut().enumerate() {
                    b.s1 = x[2 * k];
                    b.s2 = x[2 * k + 1];
                }
            }
        }
    }
}

/// A first-order low-pass on one command channel, off at cut-off 0 (then it passes the
/// signal and has no state): the yaw torque filter of both laws.
#[derive(Debug, Clone, Copy)]
pub struct CommandFilter(Option<LowPass<1>>);

impl CommandFilter {
    pub fn new(cutoff_hz: f64, dt: f64) -> Self {
        CommandFilter((cutoff_hz > 0.0).then(|| LowPass::new(cutoff_hz, dt)))
    }

    pub fn update(&mut self, x: f64) -> f64 {
        match &mut self.0 {
            Some(f) => f.update(&[x])[0],
            None => x,
        }
    }

    /// States for the closed-loop linearisation: one when on, none when off.
    pub fn states(&self, out: &mut Vec<f64>) {
        if let Some(f) = &self.0 {
            out.push(f.y[0]);
        }
    }

    /// Reads its states from the front of `x`; returns how many it read.
    pub fn set_states(&mut self, x: &[f64]) -> usize {
        match &mut self.0 {
            Some(f) => {
                f.y[0] = x[0];
                1
            }
            None => 0,
        }
    }

    pub fn is_on(&self) -> bool {
        self.0.is_some()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn butterworth_starts_at_its_first_sample_and_has_unit_dc_gain() {
        let mut f = Butterworth::<1>::new(20.0, 1e-3).unwrap();
        for _ in 0..100 {
            assert!((f.update(&[3.0])[0] - 3.0).abs() < 1e-12);
        }
    }

    #[test]
    fn butterworth_is_minus_3_db_at_cutoff_and_rolls_off_at_40_db_per_decade() {
        let gain = |hz: f64| {
            let mut f = Butterworth::<1>::new(20.0, 1e-3).unwrap();
            let w = 2.0 * std::f64::consts::PI * hz;
            let mut peak: f64 = 0.0;
            for k in 0..20_000 {
                let y = f.update(&[(w * k as f64 * 1e-3).sin()])[0];
                if k > 10_000 {
                    peak = peak.max(y.abs());
                }
            }
            peak
        };
        assert!((gain(20.0) - std::f64::consts::FRAC_1_SQRT_2).abs() < 0.02);
        // Above the cut-off the bilinear map is steeper than the analogue (20/f)^2.
        assert!(gain(200.0) < (20.0f64 / 200.0).powi(2));
        // A first-order filter passes 10x more there.
        let mut lp = LowPass::<1>::new(20.0, 1e-3);
        let w = 2.0 * std::f64::consts::PI * 200.0;
        let mut peak: f64 = 0.0;
        for k in 0..20_000 {
            let y = lp.update(&[(w * k as f64 * 1e-3).sin()])[0];
            if k > 10_000 {
                peak = peak.max(y.abs());
            }
        }
        assert!(peak > 5.0 * gain(200.0));
    }

    #[test]
    fn a_command_filter_is_a_first_order_lag_or_nothing() {
        let mut off = CommandFilter::new(0.0, 1e-3);
        assert!(!off.is_on());
        assert_eq!(off.update(2.5), 2.5);
        let mut out = Vec::new();
        off.states(&mut out);
        assert!(out.is_empty() && off.set_states(&[1.0]) == 0);
        // 1 Hz: a step from 0 to 1 reaches 1 - 1/e after one time constant (159 ms).
        let mut on = CommandFilter::new(1.0, 1e-3);
        on.update(0.0);
        let mut y = 0.0;
        for _ in 0..159 {
            y = on.update(1.0);
        }
        assert!((y - (1.0 - (-1.0f64).exp())).abs() < 0.01, "{y}");
        on.states(&mut out);
        assert_eq!(out, vec![y]);
        assert_eq!(on.set_states(&[0.25]), 1);
        assert!((on.update(0.25) - 0.25).abs() < 1e-12);
    }

    #[test]
    fn a_cutoff_at_or_above_nyquist_is_refused() {
        assert!(Butterworth::<1>::new(500.0, 1e-3).is_none());
        assert!(Butterworth::<1>::new(0.0, 1e-3).is_none());
    }
}
