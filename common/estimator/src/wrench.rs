//! The wrist force/torque sensor's filter, six axes: a tare (the mean of the first samples, as
//! a real sensor is zeroed at the start of a run) then a low-pass. Both low-passes are the
//! zero-order-hold discretisations of their continuous filters, so a step's samples lie
//! exactly on the continuous step response.

use nalgebra::{Matrix2, Vector2};

use crate::config::{ConfigError, WrenchConfig};
use crate::sample::Rejected;

/// `[force; torque]`, N and N m.
pub type Wrench = [f64; 6];

#[derive(Debug, Clone, Copy, PartialEq)]
enum LowPass {
    /// y += a (u - y).
    First { a: f64 },
    /// x = [y, ẏ]: x ← Ad x + Bd u.
    Second { ad: Matrix2<f64>, bd: Vector2<f64> },
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WrenchFilter {
    lowpass: LowPass,
    tare_samples: u32,
    /// Samples averaged so far; the tare is in progress while below `tare_samples`.
    count: u32,
    sum: Wrench,
    offset: Wrench,
    state: [Vector2<f64>; 6],
    rejected: u64,
}

/// Butterworth damping: the second-order filter has the Butterworth poles.
const ZETA: f64 = std::f64::consts::FRAC_1_SQRT_2;

/// exp(A dt) and ∫exp(A s) ds B for ÿ = ω² (u - y) - 2ζω ẏ (closed form: complex poles
/// -σ ± iω_d).
fn second_order(cutoff_hz: f64, dt: f64) -> LowPass {
    let w = std::f64::consts::TAU * cutoff_hz;
    let (sigma, wd) = (ZETA * w, w * (1.0 - ZETA * ZETA).sqrt());
    let a = Matrix2::new(0.0, 1.0, -w * w, -2.0 * sigma);
    let decay = (-sigma * dt).exp();
    let ad = (Matrix2::identity() * (wd * dt).cos()
        + (a + Matrix2::identity() * sigma) * ((wd * dt).sin() / wd))
        * decay;
    // A⁻¹ in closed form (det A = ω²).
    let a_inv = Matrix2::new(-2.0 * sigma, -1.0, w * w, 0.0) / (w * w);
    let bd = a_inv * (ad - Matrix2::identity()) * Vector2::new(0.0, w * w);
    LowPass::Second { ad, bd }
}

impl WrenchFilter {
    pub fn new(cfg: &WrenchConfig, period_s: f64) -> Result<Self, ConfigError> {
        cfg.validate(period_s)?;
        let lowpass = match cfg.order {
            1 => LowPass::First {
                a: 1.0 - (-std::f64::consts::TAU * cfg.cutoff_hz * period_s).exp(),
            },
            _ => second_order(cfg.cutoff_hz, period_s),
        };
        Ok(WrenchFilter {
            lowpass,
            tare_samples: cfg.tare_samples,
            count: 0,
            sum: [0.0; 6],
            offset: [0.0; 6],
            state: [Vector2::zeros(); 6],
            rejected: 0,
        })
    }

    /// The tared, filtered wrench; zero while the tare is being measured.
    pub fn update(&mut self, raw: &Wrench) -> Result<Wrench, Rejected> {
        if !raw.iter().all(|v| v.is_finite()) {
            self.rejected += 1;
            return Err(Rejected::NotFinite);
        }
        if self.count < self.tare_samples {
            for (s, r) in self.sum.iter_mut().zip(raw) {
                *s += r;
            }
            self.count += 1;
            if self.count == self.tare_samples {
                let n = f64::from(self.count);
                self.offset = self.sum.map(|s| s / n);
            }
            return Ok([0.0; 6]);
        }
        let mut out = [0.0; 6];
        for k in 0..6 {
            let u = raw[k] - self.offset[k];
            let x = &mut self.state[k];
            match self.lowpass {
                LowPass::First { a } => x.x += a * (u - x.x),
                LowPass::Second { ad, bd } => *x = ad * *x + bd * u,
            }
            out[k] = x.x;
        }
        Ok(out)
    }

    /// Measures the tare again over the next `tare_samples` samples (at least one) and
    /// restarts the low-pass from zero.
    pub fn retare(&mut self) {
        self.tare_samples = self.tare_samples.max(1);
        self.count = 0;
        self.sum = [0.0; 6];
        self.state = [Vector2::zeros(); 6];
    }

    /// Sets the tare (a known offset) and ends any tare in progress.
    pub fn set_tare(&mut self, offset: &Wrench) {
        self.offset = *offset;
        self.count = self.tare_samples;
    }

    pub fn tare(&self) -> Option<Wrench> {
        (self.count >= self.tare_samples).then_some(self.offset)
    }

    /// Non-finite samples refused since construction.
    pub fn rejected(&self) -> u64 {
        self.rejected
    }
}
