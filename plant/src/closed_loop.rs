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
use uam_model::params::Params;
use uam_tick::linear_entries;

#[derive(Debug, thiserror::Error)]
pub enum ClosedLoopError {
    #[error(transparent)]
    Plant(#[from] PlantError),
    #[error("the closed-loop Jacobian's Schur decomposition did not converge")]
    Eigen,
    #[error("sensors.pose.rate_hz: {0} Hz against the control rate {1} Hz repeats its sample ticks only after more than 1000 periods; the closed-loop analysis unrolls one whole schedule period")]
    Schedule(f64, f64),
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
    /// Control periods the linearised map spans: 1, or with raw sensor samples one whole
    /// period of their schedule (the eigenvalues are then Floquet multipliers over it).
    pub map_periods: usize,
    /// States of the sensing chain and the estimators among `states` (0 with ideal sensors).
    pub sensing_states: usize,
    /// Seconds of samples the estimators' covariance took to settle at its periodic steady
    /// state (raw samples only).
    pub covariance_settled_s: Option<f64>,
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

/// The loop at its hover equilibrium, with the controllers primed (tare taken) on it, at
/// every phase of one period of the sample schedule.
struct Equilibrium {
    /// The plant and both controllers, as a run steps them: `at[i]` is the loop `i` periods
    /// on (`at[periods]` one whole schedule period later; with one period only `at[0]`).
    at: Vec<Stepper<Controllers>>,
    /// Periods of the map: one, or with raw samples one whole period of their schedule.
    periods: usize,
    tangent: Tangent,
    /// Rotor speeds (0 or 8), delayed inputs, controller internal states, sensing states
    /// (the plant's IMU memory and sensors), estimation states per vehicle.
    n_rotors: usize,
    n_delayed: usize,
    n_internal: usize,
    n_sensing: usize,
    n_estimation: usize,
    /// Internal-state count of the leader (the follower's follow).
    nl: usize,
    /// Horizon entries kept per estimator.
    entries: usize,
    n_joints: usize,
    /// Seconds of samples the estimators' covariance took to settle (raw samples only).
    settled_s: Option<f64>,
    scales: Vec<f64>,
    labels: Vec<String>,
    named: Vec<bool>,
}

/// Longest sample schedule the analysis unrolls, periods.
const MAX_SCHEDULE: usize = 1000;

/// The periods after which the motion capture's sample ticks repeat (sample k at the first
/// tick with floor(tick rate / control_hz) = k, `crate::sensors`), and the poses among them.
fn schedule(p: &Params) -> Result<(usize, u64), ClosedLoopError> {
    let rate = p.sensors.pose.rate_hz;
    if !p.raw_samples() || rate <= 0.0 {
        return Ok((1, 1));
    }
    let r = rate / p.timing.control_hz;
    (1..=MAX_SCHEDULE)
        .map(|n| (n, n as f64 * r))
        .find(|(_, m)| (m - m.round()).abs() < 1e-9)
        .map(|(n, m)| (n, m.round() as u64))
        .ok_or(ClosedLoopError::Schedule(rate, p.timing.control_hz))
}

impl Equilibrium {
    fn new(p: &Params, step: StepChoice, law: LeaderLaw) -> Result<Equilibrium, ClosedLoopError> {
        let mut plant = Plant::new(p, step);
        let scenario = Scenario::new(
            ScenarioKind::Hover,
            nalgebra::Vector3::from(p.init.leader_position),
            p.init.yaw_deg.to_radians(),
        );
        let mut ctrl = Controllers::new(p, scenario, law);
        let (periods, poses) = schedule(p)?;
        let raw = p.raw_samples();
        let mut settled_s = None;
        let at = if raw {
            // The deterministic part of the sensors; the controllers keep the run's noise
            // model (their estimator's gains).
            plant.sensors.silence();
            plant.drop_witness();
            let mut at = Stepper::new(plant, ctrl);
            // Primed on the equilibrium for whole schedule periods: the tares are taken, the
            // estimators' horizons full, every delay line holds the equilibrium.
            let prime = periods * (0.2 / (periods as f64 * p.control_period_s())).ceil() as usize;
            let mut window = [Vec::new(), Vec::new()];
            for k in 0..prime {
                let (states, _, r) = at.tick_published();
                r.map_err(PlantError::from)?;
                if k + periods >= prime {
                    for i in 0..2 {
                        window[i].push(states[i]);
                    }
                }
            }
            // The covariance frozen at its periodic steady state: the map is then the same
            // every schedule period.
            let period_ns = p.control_period_ns();
            for (i, r) in at.commands.responders_mut().iter_mut().enumerate() {
                if let Some(e) = r.estimation_mut() {
                    settled_s = Some(e.settle_covariance(&window[i], poses, period_ns));
                }
            }
            let mut at = vec![at];
            for i in 0..periods {
                let mut next = at[i].clone();
                next.tick().1.map_err(PlantError::from)?;
                at.push(next);
            }
            at
        } else {
            // Prime on the equilibrium: the follower tares and starts its references there.
            let mut primer = plant.clone();
            let states = primer.begin_tick();
            ctrl.commands(&primer, &states);
            vec![Stepper::new(plant, ctrl)]
        };
        let base = &at[0];
        let tangent = Tangent::of(&base.plant.model);
        let mut labels = tangent.labels();
        let mut scales = vec![1.0; tangent.dim()];
        let mut named: Vec<bool> = (0..tangent.dim()).map(|k| !tangent.is_rate(k)).collect();
        let n_rotors = base.plant.rotors.as_ref().map_or(0, |_| 8);
        for k in 0..n_rotors {
            let who = ["leader", "follower"][k / 4];
            labels.push(format!("{who} rotor {}", k % 4 + 1));
            scales.push(1.0);
            // Rotor speeds echo the commands, as filter states echo the wrench: a mode is
            // named by the coordinates that move.
            named.push(false);
        }
        let mut d0 = Vec::new();
        base.plant.delayed_inputs(&mut d0);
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
        base.commands.leader.internal(&mut c0);
        let nl = c0.len();
        base.commands.follower.internal(&mut c0);
        for s in base
            .commands
            .leader
            .internal_states()
            .into_iter()
            .chain(base.commands.follower.internal_states())
        {
            labels.push(s.name);
            scales.push(s.scale);
            named.push(s.named);
        }
        // Raw samples: the sensing chain and both estimation stages.
        let sensing = base.plant.sensing_labels();
        let n_sensing = sensing.len();
        for l in sensing {
            labels.push(l);
            scales.push(1.0);
            // Delayed and held copies of the plant's coordinates.
            named.push(false);
        }
        let entries = if raw { linear_entries(p) } else { 0 };
        let mut n_estimation = 0;
        for (i, r) in base.commands.responders().iter().enumerate() {
            if let Some(e) = r.estimation() {
                let l = e.linear_labels(["leader", "follower"][i], entries, p.n_joints());
                n_estimation = l.len();
                for (l, n) in l {
                    labels.push(l);
                    scales.push(1.0);
                    named.push(n);
                }
            }
        }
        Ok(Equilibrium {
            periods,
            tangent,
            n_rotors,
            n_delayed: d0.len(),
            n_internal: c0.len(),
            n_sensing,
            n_estimation,
            nl,
            entries,
            n_joints: p.n_joints(),
            settled_s,
            scales,
            labels,
            named,
            at,
        })
    }

    fn dim(&self) -> usize {
        self.tangent.dim()
            + self.n_rotors
            + self.n_delayed
            + self.n_internal
            + self.n_sensing
            + 2 * self.n_estimation
    }

    /// The loop a period after phase `i` runs into, what a perturbed one is measured from.
    fn after(&self, i: usize) -> &Stepper<Controllers> {
        if self.periods == 1 {
            &self.at[0]
        } else {
            &self.at[i + 1]
        }
    }

    /// `run` (a copy of the loop at phase `i`) moved by `e` along coordinate `k`.
    fn perturb(&self, run: &mut Stepper<Controllers>, i: usize, k: usize, e: f64) {
        let base = &self.at[i];
        let np = self.tangent.dim();
        let nw = np + self.n_rotors;
        let nd = nw + self.n_delayed;
        let nc = nd + self.n_internal;
        let ns = nc + self.n_sensing;
        let mut c = Vec::with_capacity(self.n_internal);
        base.commands.leader.internal(&mut c);
        base.commands.follower.internal(&mut c);
        if k < np {
            run.plant.x = self.tangent.apply(&base.plant.x, k, e);
        } else if k < nw {
            if let Some(r) = run.plant.rotors.as_mut() {
                r.speed[(k - np) / 4][(k - np) % 4] += e;
            }
        } else if k < nd {
            run.plant.perturb_delayed_input(k - nw, e);
        } else if k < nc {
            c[k - nd] += e;
        } else if k < ns {
            run.plant.perturb_sensing(k - nc, e);
        } else {
            let (v, j) = ((k - ns) / self.n_estimation, (k - ns) % self.n_estimation);
            if let Some(est) = run.commands.responders_mut()[v].estimation_mut() {
                est.perturb(j, e, self.entries);
            }
        }
        run.commands.leader.set_internal(&c[..self.nl]);
        run.commands.follower.set_internal(&c[self.nl..]);
    }

    /// One period from phase `i` of the equilibrium moved by `e` along coordinate `k`; the
    /// result as coordinates relative to the equilibrium a period on.
    fn map(&self, i: usize, k: usize, e: f64, out: &mut [f64]) -> Result<(), PlantError> {
        let mut run = self.at[i].clone();
        self.perturb(&mut run, i, k, e);
        run.tick().1?;
        self.deviation(&run, self.after(i), out);
        Ok(())
    }

    /// The coordinates of `run` relative to `reference`.
    fn deviation(
        &self,
        run: &Stepper<Controllers>,
        reference: &Stepper<Controllers>,
        out: &mut [f64],
    ) {
        let np = self.tangent.dim();
        let nw = np + self.n_rotors;
        let nd = nw + self.n_delayed;
        let nc = nd + self.n_internal;
        self.tangent
            .difference(&reference.plant.x, &run.plant.x, &mut out[..np]);
        if let (Some(r), Some(r0)) = (&run.plant.rotors, &reference.plant.rotors) {
            for (j, (w, w0)) in r.speed.concat().iter().zip(r0.speed.concat()).enumerate() {
                out[np + j] = w - w0;
            }
        }
        let (mut a, mut b) = (Vec::with_capacity(self.n_delayed), Vec::new());
        run.plant.delayed_inputs(&mut a);
        reference.plant.delayed_inputs(&mut b);
        for (j, (v, v0)) in a.iter().zip(&b).enumerate() {
            out[nw + j] = v - v0;
        }
        let (mut a, mut b) = (Vec::with_capacity(self.n_internal), Vec::new());
        run.commands.leader.internal(&mut a);
        run.commands.follower.internal(&mut a);
        reference.commands.leader.internal(&mut b);
        reference.commands.follower.internal(&mut b);
        for (j, (v, v0)) in a.iter().zip(&b).enumerate() {
            out[nd + j] = v - v0;
        }
        if self.n_sensing + self.n_estimation == 0 {
            return;
        }
        let mut rest = Vec::with_capacity(self.n_sensing + 2 * self.n_estimation);
        run.plant.sensing_deviation(&reference.plant, &mut rest);
        for (r, r0) in run
            .commands
            .responders()
            .iter()
            .zip(reference.commands.responders())
        {
            if let (Some(e), Some(e0)) = (r.estimation(), r0.estimation()) {
                e.deviation(e0, self.entries, self.n_joints, &mut rest);
            }
        }
        out[nc..].copy_from_slice(&rest);
    }

    /// The Jacobian of the one-period map from phase `i`, in unit-scaled coordinates.
    fn jacobian(&self, i: usize) -> Result<DMatrix<f64>, PlantError> {
        let n = self.dim();
        let mut a = DMatrix::zeros(n, n);
        let (mut fp, mut fm) = (vec![0.0; n], vec![0.0; n]);
        for k in 0..n {
            let e = 1e-6 * self.scales[k];
            self.map(i, k, e, &mut fp)?;
            self.map(i, k, -e, &mut fm)?;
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

/// An eigenvector of `a = Q H Qᵀ` (`h` upper Hessenberg, `q` orthogonal) for eigenvalue
/// `z`: inverse iteration on `H` (its LU with partial pivoting costs O(n²), the dense one
/// O(n³), and a long map has hundreds of modes), mapped back by `Q`.
fn hessenberg_eigenvector(
    q: &DMatrix<f64>,
    h: &DMatrix<f64>,
    z: Complex<f64>,
) -> DVector<Complex<f64>> {
    let n = h.nrows();
    let shift = z + Complex::new(1e-9 * (1.0 + z.norm()), 1e-9 * (1.0 + z.norm()));
    let mut m = h.map(|x| Complex::new(x, 0.0));
    for i in 0..n {
        m[(i, i)] -= shift;
    }
    // Elimination below the diagonal touches one row per column: rows j and j+1 swap when
    // the lower pivot is larger.
    let mut ops = Vec::with_capacity(n);
    for j in 0..n.saturating_sub(1) {
        let swap = m[(j + 1, j)].norm() > m[(j, j)].norm();
        if swap {
            for c in j..n {
                let t = m[(j, c)];
                m[(j, c)] = m[(j + 1, c)];
                m[(j + 1, c)] = t;
            }
        }
        if m[(j, j)].norm() == 0.0 {
            m[(j, j)] = Complex::new(1e-300, 0.0);
        }
        let l = m[(j + 1, j)] / m[(j, j)];
        for c in j + 1..n {
            let t = m[(j, c)];
            m[(j + 1, c)] -= l * t;
        }
        m[(j + 1, j)] = Complex::new(0.0, 0.0);
        ops.push((swap, l));
    }
    if n > 0 && m[(n - 1, n - 1)].norm() == 0.0 {
        m[(n - 1, n - 1)] = Complex::new(1e-300, 0.0);
    }
    let mut y = DVector::from_element(n, Complex::new(1.0, 0.3));
    for _ in 0..4 {
        let mut b = y.clone();
        for (j, (swap, l)) in ops.iter().enumerate() {
            if *swap {
                b.swap_rows(j, j + 1);
            }
            let t = b[j];
            b[j + 1] -= l * t;
        }
        for r in (0..n).rev() {
            let mut acc = b[r];
            for c in r + 1..n {
                acc -= m[(r, c)] * b[c];
            }
            b[r] = acc / m[(r, r)];
        }
        let norm = b.norm();
        if !(norm.is_finite() && norm > 0.0) {
            break;
        }
        y = b / Complex::new(norm, 0.0);
    }
    let qc = q.map(|x| Complex::new(x, 0.0));
    qc * y
}

/// Below this `|z|` the schedule period's multiplier is too small for its mode's shape to
/// tell a frequency (its damping is above 0.87 at any frequency below 100 Hz).
const NO_HARMONIC: f64 = 1e-12;

/// The harmonic `h` of a Floquet mode: over one schedule period of `N` control periods the
/// multiplier `z` fixes the frequency only modulo `1 / (N T)`; the mode's shape, followed
/// period by period through the one-period maps `js` and with `z`'s principal `N`-th root
/// divided out, is periodic, and `h` is its harmonic with the most energy, so that
/// `s = (ln |z| + i (arg z + 2 pi h)) / (N T)`.
fn harmonics(js: &[DMatrix<f64>], vectors: &[(Complex<f64>, DVector<Complex<f64>>)]) -> Vec<i64> {
    let (n_per, n) = (js.len(), js[0].nrows());
    let m = vectors.len();
    let mut w = DMatrix::zeros(n, 2 * m);
    for (j, (_, v)) in vectors.iter().enumerate() {
        for r in 0..n {
            w[(r, 2 * j)] = v[r].re;
            w[(r, 2 * j + 1)] = v[r].im;
        }
    }
    let mut path = Vec::with_capacity(n_per);
    for jm in js {
        let next = jm * &w;
        path.push(std::mem::replace(&mut w, next));
    }
    let hs: Vec<i64> = (0..n_per as i64)
        .map(|h| h - (n_per as i64 - 1) / 2)
        .collect();
    let tau = std::f64::consts::TAU;
    vectors
        .iter()
        .enumerate()
        .map(|(j, (z, _))| {
            if z.norm() < NO_HARMONIC {
                return 0;
            }
            let root = z.ln() / n_per as f64;
            let mut best = (0, f64::NEG_INFINITY);
            for &h in &hs {
                let mut energy = 0.0;
                let c: Vec<Complex<f64>> = (0..n_per)
                    .map(|i| {
                        let i = i as f64;
                        (-root * i - Complex::new(0.0, tau * h as f64 * i / n_per as f64)).exp()
                    })
                    .collect();
                for r in 0..n {
                    let mut acc = Complex::new(0.0, 0.0);
                    for (i, wi) in path.iter().enumerate() {
                        acc += Complex::new(wi[(r, 2 * j)], wi[(r, 2 * j + 1)]) * c[i];
                    }
                    energy += acc.norm_sqr();
                }
                if energy > best.1 {
                    best = (h, energy);
                }
            }
            best.0
        })
        .collect()
}

/// The closed loop linearised at hover: the map over [`ClosedLoopMap::periods`] control
/// periods in unit-scaled coordinates, and the loop it was taken from.
pub struct ClosedLoopMap {
    lp: Equilibrium,
    /// The one-period Jacobians, phase by phase.
    pub phases: Vec<DMatrix<f64>>,
    /// Their product: the map from phase 0 to phase 0 a schedule period on.
    pub matrix: DMatrix<f64>,
    /// Largest coordinate change over the map from the start state, unit-scaled.
    pub equilibrium_residual: f64,
}

impl ClosedLoopMap {
    /// Linearises `p`'s loop under `law` at hover, at the step the calibration stage resolves.
    pub fn new(p: &Params, law: LeaderLaw) -> Result<ClosedLoopMap, ClosedLoopError> {
        if p.actuators.esc_rate_hz > 0.0 {
            return Err(ClosedLoopError::Esc("actuators.esc_rate_hz"));
        }
        if p.actuators.quantisation_steps > 0 {
            return Err(ClosedLoopError::Esc("actuators.quantisation_steps"));
        }
        let lp = Equilibrium::new(p, resolve(p)?, law)?;
        let n = lp.dim();
        let mut f0 = vec![0.0; n];
        if lp.periods == 1 {
            lp.map(0, 0, 0.0, &mut f0)?;
        } else {
            lp.deviation(&lp.at[lp.periods], &lp.at[0], &mut f0);
        }
        let equilibrium_residual = f0
            .iter()
            .zip(&lp.scales)
            .map(|(x, s)| (x / s).abs())
            .fold(0.0, f64::max);
        let phases = (0..lp.periods)
            .map(|i| lp.jacobian(i))
            .collect::<Result<Vec<_>, _>>()?;
        let matrix = phases[1..].iter().fold(phases[0].clone(), |acc, j| j * acc);
        Ok(ClosedLoopMap {
            lp,
            phases,
            matrix,
            equilibrium_residual,
        })
    }

    /// Control periods the map spans.
    pub fn periods(&self) -> usize {
        self.lp.periods
    }

    /// The coordinates' names.
    pub fn labels(&self) -> &[String] {
        &self.lp.labels
    }

    /// The loop itself, simulated for `maps` times the map's periods from the equilibrium
    /// moved by `e` units along coordinate `k`: its deviation from the equilibrium then,
    /// unit-scaled (what `matrix^maps` predicts for small `e`).
    pub fn simulate(&self, k: usize, e: f64, maps: usize) -> Result<DVector<f64>, PlantError> {
        let lp = &self.lp;
        let mut run = lp.at[0].clone();
        lp.perturb(&mut run, 0, k, e * lp.scales[k]);
        let mut reference = lp.at[0].clone();
        for _ in 0..maps * lp.periods {
            run.tick().1?;
            reference.tick().1?;
        }
        let mut out = vec![0.0; lp.dim()];
        lp.deviation(&run, &reference, &mut out);
        Ok(DVector::from_iterator(
            out.len(),
            out.iter().zip(&lp.scales).map(|(x, s)| x / s),
        ))
    }
}

/// Linearises the closed loop at hover, integrated at the step the calibration stage
/// resolves for `p`, and reports its modes. With raw sensor samples the map is one whole
/// period of their schedule (e.g. 25 periods: 240 Hz motion capture at 1 kHz), with the
/// sensing chain and both estimation stages among its states, and its eigenvalues are the
/// loop's Floquet multipliers.
pub fn closed_loop_modes(p: &Params, law: LeaderLaw) -> Result<ClosedLoopReport, ClosedLoopError> {
    let map = ClosedLoopMap::new(p, law)?;
    let (lp, js, a) = (&map.lp, &map.phases, &map.matrix);
    let equilibrium_residual = map.equilibrium_residual;
    let period = p.control_period_s();
    let span = period * lp.periods as f64;
    let eig = eigenvalues(a)?;
    let upper: Vec<Complex<f64>> = eig.iter().copied().filter(|z| z.im >= 0.0).collect();
    let vectors: Vec<(Complex<f64>, DVector<Complex<f64>>)> = if lp.periods == 1 {
        let ac = a.map(|x| Complex::new(x, 0.0));
        upper.iter().map(|z| (*z, eigenvector(&ac, *z))).collect()
    } else {
        let (q, h) = nalgebra::linalg::Hessenberg::new(a.clone()).unpack();
        upper
            .iter()
            .map(|z| (*z, hessenberg_eigenvector(&q, &h, *z)))
            .collect()
    };
    let hs = if lp.periods == 1 {
        vec![0; vectors.len()]
    } else {
        harmonics(js, &vectors)
    };
    let mut modes = Vec::new();
    for ((z, v), h) in vectors.iter().zip(hs) {
        let s = if z.norm() > 1e-300 {
            let l = z.ln();
            Complex::new(l.re, l.im + std::f64::consts::TAU * h as f64) / span
        } else {
            Complex::new(f64::NEG_INFINITY, 0.0)
        };
        let damping = if s.norm() > 0.0 && s.re.is_finite() {
            -s.re / s.norm()
        } else {
            1.0
        };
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
        map_periods: lp.periods,
        sensing_states: lp.n_sensing + 2 * lp.n_estimation,
        covariance_settled_s: lp.settled_s,
        period_s: period,
        physics_dt_s: lp.at[0].plant.physics_dt(),
        modes,
        min_damping,
        max_abs_z,
        stable: max_abs_z < 1.0,
        equilibrium_residual,
    })
}
