//! Open-loop modes of the pair at hover and the largest stable RK4 step (docs/MODEL.md).
//!
//! The pair is linearised numerically in tangent coordinates (rotations perturbed on the
//! right, in body axes), with the hover inputs held. At hover every velocity is zero, so the
//! tangent of a rotation moves with the body angular velocity exactly to first order.

use nalgebra::{Complex, DMatrix, UnitQuaternion, Vector3};

use super::pair::{BeamView, PairData, PairModel, PairState, UamView, UAM_NX};
use crate::params::ObjectModel;

/// One eigenvalue of the linearised pair.
#[derive(Debug, Clone, Copy, serde::Serialize)]
pub struct Mode {
    pub re: f64,
    pub im: f64,
    /// |lambda| / 2 pi, Hz.
    pub hz: f64,
}

#[derive(Debug, Clone, serde::Serialize)]
pub struct ModeReport {
    pub states: usize,
    pub modes: Vec<Mode>,
    pub fastest_hz: f64,
    /// Largest RK4 step for which every mode stays inside RK4's stability region, s.
    pub max_rk4_dt: f64,
}

/// Tangent coordinates in use: per UAM pose (6 + n) then velocity (6 + n); then the beam.
pub struct Tangent {
    pub n: usize,
    pub rigid: bool,
}

impl Tangent {
    pub fn of(model: &PairModel) -> Tangent {
        Tangent {
            n: model.uam[0].n,
            rigid: model.object == ObjectModel::Rigid,
        }
    }

    pub fn dim(&self) -> usize {
        4 * (6 + self.n) + if self.rigid { 12 } else { 0 }
    }

    /// Names of the coordinates, in order (`leader roll`, `follower q1 rate`, `beam pitch`).
    pub fn labels(&self) -> Vec<String> {
        let pose = |j: usize| -> String {
            match j {
                0..=2 => ["x", "y", "z"][j].to_string(),
                3..=5 => ["roll", "pitch", "yaw"][j - 3].to_string(),
                _ => format!("q{}", j - 5),
            }
        };
        let mut out = Vec::with_capacity(self.dim());
        for who in ["leader", "follower"] {
            for j in 0..6 + self.n {
                out.push(format!("{who} {}", pose(j)));
            }
            for j in 0..6 + self.n {
                out.push(format!("{who} {} rate", pose(j)));
            }
        }
        if self.rigid {
            for j in 0..6 {
                out.push(format!("beam {}", pose(j)));
            }
            for j in 0..6 {
                out.push(format!("beam {} rate", pose(j)));
            }
        }
        out
    }

    /// Whether coordinate `k` is a velocity (the time derivative of a pose coordinate).
    pub fn is_rate(&self, k: usize) -> bool {
        let per = 2 * (6 + self.n);
        if k < 2 * per {
            k % per >= 6 + self.n
        } else {
            k - 2 * per >= 6
        }
    }

    /// The tangent coordinates of `x` relative to `x0` (inverse of [`Tangent::apply`] to first
    /// order; rotations as the body-axis rotation vector of `R0^T R`).
    pub fn difference(&self, x0: &PairState, x: &PairState, out: &mut [f64]) {
        let mut k = 0;
        for i in 0..2 {
            let o = i * UAM_NX;
            for j in 0..3 {
                out[k] = x[o + j] - x0[o + j];
                k += 1;
            }
            let d = (UamView::attitude(x0, i).inverse() * UamView::attitude(x, i)).scaled_axis();
            for j in 0..3 {
                out[k] = d[j];
                k += 1;
            }
            for j in 0..self.n {
                out[k] = x[o + 7 + j] - x0[o + 7 + j];
                k += 1;
            }
            let (nu0, nu) = (UamView::nu(x0, i), UamView::nu(x, i));
            for j in 0..6 + self.n {
                out[k] = nu[j] - nu0[j];
                k += 1;
            }
        }
        if self.rigid {
            let b = 2 * UAM_NX;
            for j in 0..3 {
                out[k] = x[b + j] - x0[b + j];
                k += 1;
            }
            let d = (BeamView::attitude(x0).inverse() * BeamView::attitude(x)).scaled_axis();
            for j in 0..3 {
                out[k] = d[j];
                k += 1;
            }
            for j in 0..6 {
                out[k] = x[b + 7 + j] - x0[b + 7 + j];
                k += 1;
            }
        }
    }

    /// `x` moved by `e` along tangent coordinate `k`.
    pub fn apply(&self, x: &PairState, k: usize, e: f64) -> PairState {
        let mut y = *x;
        let per = 2 * (6 + self.n);
        if k < 2 * per {
            let (i, j) = (k / per, k % per);
            let o = i * UAM_NX;
            let pose = 6 + self.n;
            if j < 3 {
                y[o + j] += e;
            } else if j < 6 {
                let mut a = Vector3::zeros();
                a[j - 3] = e;
                let r = UamView::attitude(x, i) * UnitQuaternion::from_scaled_axis(a);
                let p = UamView::position(x, i);
                let q = UamView::joints(x, i);
                UamView::set_pose(&mut y, i, &p, &r, &q);
            } else if j < pose {
                y[o + 7 + (j - 6)] += e;
            } else {
                let mut nu = UamView::nu(x, i);
                nu[j - pose] += e;
                UamView::set_nu(&mut y, i, &nu);
            }
        } else {
            let j = k - 2 * per;
            let b = 2 * UAM_NX;
            if j < 3 {
                y[b + j] += e;
            } else if j < 6 {
                let mut a = Vector3::zeros();
                a[j - 3] = e;
                let r = BeamView::attitude(x) * UnitQuaternion::from_scaled_axis(a);
                BeamView::set_pose(&mut y, &BeamView::position(x), &r);
            } else {
                y[b + 7 + (j - 6)] += e;
            }
        }
        y
    }

    /// The state derivative in tangent coordinates (valid at zero velocity).
    fn project(&self, x: &PairState, dx: &PairState) -> Vec<f64> {
        let mut out = Vec::with_capacity(self.dim());
        for i in 0..2 {
            let o = i * UAM_NX;
            let nv = 6 + self.n;
            // Pose rates: v_E, omega_B (body), qdot.
            for k in 0..3 {
                out.push(dx[o + k]);
            }
            let nu = UamView::nu(x, i);
            for k in 3..nv {
                out.push(nu[k]);
            }
            let v_off = o + 7 + crate::MAX_JOINTS;
            for k in 0..6 {
                out.push(dx[v_off + k]);
            }
            for k in 0..self.n {
                out.push(dx[v_off + 6 + k]);
            }
        }
        if self.rigid {
            let b = 2 * UAM_NX;
            for k in 0..3 {
                out.push(dx[b + k]);
            }
            let w = BeamView::omega_body(x);
            out.extend_from_slice(&[w.x, w.y, w.z]);
            for k in 0..6 {
                out.push(dx[b + 7 + k]);
            }
        }
        out
    }
}

/// |R(z)| of classical RK4.
fn rk4_gain(z: Complex<f64>) -> f64 {
    let one = Complex::new(1.0, 0.0);
    (one + z + z * z / 2.0 + z * z * z / 6.0 + z * z * z * z / 24.0).norm()
}

/// Largest h with |R(h lambda)| <= 1 (lambda in the left half-plane).
fn rk4_limit(lambda: Complex<f64>) -> f64 {
    let mut h = 1e-3 / lambda.norm();
    while rk4_gain(lambda * h) <= 1.0 + 1e-12 && h < 1e3 {
        h *= 1.1;
    }
    let (mut lo, mut hi) = (h / 1.1, h);
    for _ in 0..60 {
        let mid = 0.5 * (lo + hi);
        if rk4_gain(lambda * mid) <= 1.0 + 1e-12 {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    lo
}

/// Linearises the pair at its initial hover with hover inputs held.
pub fn modes(model: &PairModel) -> ModeReport {
    let mut data = PairData::new(model);
    let x0 = model.initial;
    let u = model.hover_inputs(&mut data, &x0);
    let t = Tangent::of(model);
    let dim = t.dim();
    let mut a = DMatrix::<f64>::zeros(dim, dim);
    for k in 0..dim {
        let eps = 1e-6;
        let xp = t.apply(&x0, k, eps);
        let xm = t.apply(&x0, k, -eps);
        let fp = model
            .derivative(&mut data, &xp, &u)
            .map(|d| t.project(&xp, &d));
        let fm = model
            .derivative(&mut data, &xm, &u)
            .map(|d| t.project(&xm, &d));
        if let (Some(fp), Some(fm)) = (fp, fm) {
            for r in 0..dim {
                a[(r, k)] = (fp[r] - fm[r]) / (2.0 * eps);
            }
        }
    }
    let eig = a.complex_eigenvalues();
    let mut modes: Vec<Mode> = eig
        .iter()
        .map(|l| Mode {
            re: l.re,
            im: l.im,
            hz: l.norm() / (2.0 * std::f64::consts::PI),
        })
        .collect();
    modes.sort_by(|x, y| y.hz.total_cmp(&x.hz));
    let fastest_hz = modes.first().map_or(0.0, |m| m.hz);
    let max_rk4_dt = eig
        .iter()
        .filter(|l| l.norm() > 1e-3 && l.re <= 1e-9 * l.norm())
        .map(|l| rk4_limit(*l))
        .fold(f64::INFINITY, f64::min);
    ModeReport {
        states: dim,
        modes,
        fastest_hz,
        max_rk4_dt,
    }
}
