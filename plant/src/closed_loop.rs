//! Closed-loop modes at hover: the whole loop (the pair's plant, both controllers) as the
//! discrete one-period map `x_{k+1} = F(x_k)`, linearised, and its eigenvalues.
//!
//! `F` is exactly what a run executes in one control period: the plant senses the wrench at
//! its state, both controllers do their real discrete update on it (filters, integrated
//! references, tare held from the equilibrium), the plant mixes and applies the commands and
//! holds them over the period through its sub-stepped RK4. The state is the plant's tangent
//! coordinates (attitudes perturbed on the right, in body axes) plus every controller's
//! internal state ([`Internal`]), with lagging rotors (`[actuators]`) the eight rotor
//! speeds, and with an actuation delay the inputs waiting in its delay line. The Jacobian is taken by central differences around the
//! hover equilibrium, each state scaled by its unit. A discrete eigenvalue `z` maps to
//! `s = ln(z) / T`; `|z| < 1` for every mode is asymptotic stability of the sampled loop.

use nalgebra::{Complex, DMatrix, DVector};
use serde::Serialize;

use crate::plant::{Plant, PlantError};
use crate::step::resolve;
use crate::step_choice::StepChoice;
use crate::stepper::{Commands, Controllers, Stepper};
use uam_control::scenario::{Scenario, ScenarioKind};
use uam_control::{Internal, LeaderLaw};
use uam_model::modes::Tangent;
use uam_model::pair::PairState;
use uam_model::params::Params;

#[derive(Debug, thiserror::Error)]
pub enum ClosedLoopError {
    #[error(transparent)]
    Plant(#[from] PlantError),
    #[error("the closed-loop Jacobian's Schur decomposition did not converge")]
    Eigen,
    #[error("{0}: the closed-loop analysis takes an ESC that follows every sub-step continuously (0); its hold and steps are not smooth states (simulate them instead)")]
    Esc(&'static str),
}

/// Eigenvalues through a Schur decomposition with a bounded iteration count (nalgebra's
/// `complex_eigenvalues` iterates without bound and can hang on a defective matrix, e.g. a
/// repeated eigenvalue 1 when beta = 0 freezes the follower's reference).
fn eigenvalues(a: &DMatrix<f64>) -> Result<DVector<Complex<f64>>, ClosedLoopError> {
    for eps in [f64::EPSILON, 1e-13, 1e-11] {
        if let Some(s) = nalgebra::linalg::Schur::try_new(a.clone(), eps, 20_000) {
            return Ok(s.complex_eigenvalues());
        }
    }
    Err(ClosedLoopError::Eigen)
}

/// One closed-loop eigenvalue (one per complex-conjugate pair, `Im z >= 0`).
#[derive(Debug, Clone, Serialize)]
pub struct ClosedLoopMode {
    pub z_re: f64,
    pub z_im: f64,
    pub z_abs: f64,
    /// `s = ln(z) / T`, 1/s and rad/s.
    pub s_re: f64,
    pub s_im: f64,
    pub hz: f64,
    /// `-Re s / |s|`; negative for a growing mode.
    pub damping: f64,
    /// The states the mode lives in: name and share of the (unit-scaled) eigenvector, largest
    /// first, among the coordinates that move (velocities repeat their coordinate times |s|;
    /// filter states echo the wrench, i.e. the deformation of the grasp).
    pub states: Vec<(String, f64)>,
}

#[derive(Debug, Clone, Serialize)]
pub struct ClosedLoopReport {
    pub states: usize,
    pub period_s: f64,
    pub physics_dt_s: f64,
    /// Least damped first.
    pub modes: Vec<ClosedLoopMode>,
    pub min_damping: f64,
    pub max_abs_z: f64,
    /// Every `|z| < 1`.
    pub stable: bool,
    /// Largest coordinate change over one period from the start state, unit-scaled: the
    /// linearisation is only meaningful at an equilibrium (this is ~1e-12 there).
    pub equilibrium_residual: f64,
}

/// The loop at its hover equilibrium, with the controllers primed (tare taken) on it.
struct Equilibrium {
    /// The plant and both controllers, as a run steps them.
    at: Stepper<Controllers>,
    tangent: Tangent,
    x0: PairState,
    /// The rotor speeds at the equilibrium (empty with ideal actuators: no rotor states).
    w0: Vec<f64>,
    /// The actuators' delay line at the equilibrium (empty without actuation delay).
    d0: Vec<f64>,
    c0: Vec<f64>,
    /// Internal-state count of the leader (the follower's follow).
    nl: usize,
    scales: Vec<f64>,
    labels: Vec<String>,
    named: Vec<bool>,
}

impl Equilibrium {
    fn new(p: &Params, step: StepChoice, law: LeaderLaw) -> Equilibrium {
        let plant = Plant::new(p, step);
        let scenario = Scenario::new(
            ScenarioKind::Hover,
            nalgebra::Vector3::from(p.init.leader_position),
            p.init.yaw_deg.to_radians(),
        );
        let mut ctrl = Controllers::new(p, scenario, law);
        // Prime on the equilibrium: the follower tares and starts its references there.
        let mut primer = plant.clone();
        let states = primer.begin_tick();
        ctrl.commands(&primer, &states);
        let tangent = Tangent::of(&plant.model);
        let mut labels = tangent.labels();
        let mut scales = vec![1.0; tangent.dim()];
        let mut named: Vec<bool> = (0..tangent.dim()).map(|k| !tangent.is_rate(k)).collect();
        let w0: Vec<f64> = plant.rotors.iter().flat_map(|r| r.speed.concat()).collect();
        for (k, _) in w0.iter().enumerate() {
            let who = ["leader", "follower"][k / 4];
            labels.push(format!("{who} rotor {}", k % 4 + 1));
            scales.push(1.0);
            // Rotor speeds echo the commands, as filter states echo the wrench: a mode is
            // named by the coordinates that move.
            named.push(false);
        }
        let mut d0 = Vec::new();
        plant.delayed_inputs(&mut d0);
        let n_in = 4 + p.n_joints();
        for k in 0..d0.len() {
            let who = ["leader", "follower"][(k / n_in) % 2];
            let c = k % n_in;
            let what = if c < 4 {
                format!("U{}", c + 1)
            } else {
                format!("tau{}", c - 3)
            };
            labels.push(format!("{who} {what} delayed {}", k / (2 * n_in) + 1));
            // Echoes of the commands, like the rotor speeds.
            scales.push(1.0);
            named.push(false);
        }
        let mut c0 = Vec::new();
        ctrl.leader.internal(&mut c0);
        let nl = c0.len();
        ctrl.follower.internal(&mut c0);
        for s in ctrl
            .leader
            .internal_states()
            .into_iter()
            .chain(ctrl.follower.internal_states())
        {
            labels.push(s.name);
            scales.push(s.scale);
            named.push(s.named);
        }
        Equilibrium {
            x0: plant.x,
            at: Stepper::new(plant, ctrl),
            tangent,
            w0,
            d0,
            c0,
            nl,
            scales,
            labels,
            named,
        }
    }

    fn dim(&self) -> usize {
        self.tangent.dim() + self.w0.len() + self.d0.len() + self.c0.len()
    }

    /// One period from the equilibrium moved by `e` along coordinate `k`; the result as
    /// coordinates relative to the equilibrium.
    fn map(&self, k: usize, e: f64, out: &mut [f64]) -> Result<(), PlantError> {
        let np = self.tangent.dim();
        let nw = np + self.w0.len();
        let nd = nw + self.d0.len();
        let mut run = self.at.clone();
        let mut c = self.c0.clone();
        if k < np {
            run.plant.x = self.tangent.apply(&self.x0, k, e);
        } else if k < nw {
            if let Some(r) = run.plant.rotors.as_mut() {
                r.speed[(k - np) / 4][(k - np) % 4] += e;
            }
        } else if k < nd {
            run.plant.perturb_delayed_input(k - nw, e);
        } else {
            c[k - nd] += e;
        }
        run.commands.leader.set_internal(&c[..self.nl]);
        run.commands.follower.set_internal(&c[self.nl..]);
        run.tick().1?;
        self.tangent
            .difference(&self.x0, &run.plant.x, &mut out[..np]);
        if let Some(r) = &run.plant.rotors {
            for (j, w) in r.speed.concat().iter().enumerate() {
                out[np + j] = w - self.w0[j];
            }
        }
        let mut delayed = Vec::with_capacity(self.d0.len());
        run.plant.delayed_inputs(&mut delayed);
        for (j, v) in delayed.iter().enumerate() {
            out[nw + j] = v - self.d0[j];
        }
        let mut after = Vec::with_capacity(self.c0.len());
        run.commands.leader.internal(&mut after);
        run.commands.follower.internal(&mut after);
        for (j, v) in after.iter().enumerate() {
            out[nd + j] = v - self.c0[j];
        }
        Ok(())
    }

    /// The Jacobian of the one-period map in unit-scaled coordinates.
    fn jacobian(&self) -> Result<DMatrix<f64>, PlantError> {
        let n = self.dim();
        let mut a = DMatrix::zeros(n, n);
        let (mut fp, mut fm) = (vec![0.0; n], vec![0.0; n]);
        for k in 0..n {
            let e = 1e-6 * self.scales[k];
            self.map(k, e, &mut fp)?;
            self.map(k, -e, &mut fm)?;
            for r in 0..n {
                // Scaled: row r in units of scales[r], column k per unit of scales[k].
                a[(r, k)] = (fp[r] - fm[r]) / (2.0 * e) * self.scales[k] / self.scales[r];
            }
        }
        Ok(a)
    }
}

/// An eigenvector of `a` for eigenvalue `z` by inverse iteration in complex arithmetic.
fn eigenvector(a: &DMatrix<Complex<f64>>, z: Complex<f64>) -> DVector<Complex<f64>> {
    let n = a.nrows();
    let shift = z + Complex::new(1e-9 * (1.0 + z.norm()), 1e-9 * (1.0 + z.norm()));
    let m = a - DMatrix::<Complex<f64>>::identity(n, n) * shift;
    let lu = m.lu();
    let mut v = DVector::from_element(n, Complex::new(1.0, 0.3));
    for _ in 0..4 {
        match lu.solve(&v) {
            Some(w) => {
                let norm = w.norm();
                if !(norm.is_finite() && norm > 0.0) {
                    break;
                }
                v = w / Complex::new(norm, 0.0);
            }
            None => break,
        }
    }
    v
}

/// Linearises the closed loop at hover, integrated at the step the calibration stage
/// resolves for `p`, and reports its modes.
pub fn closed_loop_modes(p: &Params, law: LeaderLaw) -> Result<ClosedLoopReport, ClosedLoopError> {
    if p.actuators.esc_rate_hz > 0.0 {
        return Err(ClosedLoopError::Esc("actuators.esc_rate_hz"));
    }
    if p.actuators.quantisation_steps > 0 {
        return Err(ClosedLoopError::Esc("actuators.quantisation_steps"));
    }
    let lp = Equilibrium::new(p, resolve(p)?, law);
    let mut f0 = vec![0.0; lp.dim()];
    lp.map(0, 0.0, &mut f0)?;
    let equilibrium_residual = f0
        .iter()
        .zip(&lp.scales)
        .map(|(x, s)| (x / s).abs())
        .fold(0.0, f64::max);
    let a = lp.jacobian()?;
    let period = p.control_period_s();
    let eig = eigenvalues(&a)?;
    let ac = a.map(|x| Complex::new(x, 0.0));
    let mut modes = Vec::new();
    for z in eig.iter().filter(|z| z.im >= 0.0) {
        let s = if z.norm() > 1e-300 {
            z.ln() / period
        } else {
            Complex::new(f64::NEG_INFINITY, 0.0)
        };
        let damping = if s.norm() > 0.0 && s.re.is_finite() {
            -s.re / s.norm()
        } else {
            1.0
        };
        let v = eigenvector(&ac, *z);
        let mut w: Vec<(usize, f64)> = (0..lp.dim())
            .filter(|&k| lp.named[k])
            .map(|k| (k, v[k].norm()))
            .collect();
        let total: f64 = w.iter().map(|(_, x)| x * x).sum::<f64>().max(1e-300);
        w.sort_by(|x, y| y.1.total_cmp(&x.1));
        let states = w
            .iter()
            .take(3)
            .map(|(k, x)| (lp.labels[*k].clone(), x * x / total))
            .collect();
        modes.push(ClosedLoopMode {
            z_re: z.re,
            z_im: z.im,
            z_abs: z.norm(),
            s_re: s.re,
            s_im: s.im,
            hz: s.im.abs() / (2.0 * std::f64::consts::PI),
            damping,
            states,
        });
    }
    modes.sort_by(|x, y| x.damping.total_cmp(&y.damping));
    let max_abs_z = eig.iter().map(|z| z.norm()).fold(0.0, f64::max);
    let min_damping = modes
        .iter()
        .map(|m| m.damping)
        .fold(f64::INFINITY, f64::min);
    Ok(ClosedLoopReport {
        states: lp.dim(),
        period_s: period,
        physics_dt_s: lp.at.plant.physics_dt(),
        modes,
        min_damping,
        max_abs_z,
        stable: max_abs_z < 1.0,
        equilibrium_residual,
    })
}
