//! `uam model`: the resolved parameters and the model at a state, or its open-loop modes.

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::{Context, Result};
use clap::{Args, Subcommand};
use nalgebra::{UnitQuaternion, Vector3};
use serde::Deserialize;
use serde_json::json;

use uam_control::LeaderLaw;
use uam_model::modes::modes;
use uam_model::pair::{PairData, PairModel, PairState, UamView};
use uam_model::params::{ObjectModel, Params};
use uam_model::{bias, crba, gripper_jacobian, input_matrix, kinematics, rnea::gravity, VecV};
use uam_plant::closed_loop::closed_loop_modes;

#[derive(Args, Debug)]
pub struct ModelArgs {
    #[command(subcommand)]
    pub what: Option<ModelWhat>,
    #[arg(long, default_value = "paper", global = true)]
    pub preset: String,
    #[arg(long, global = true)]
    pub config: Option<PathBuf>,
    /// Object model: rigid | spring | none.
    #[arg(long, global = true, value_parser = parse::<ObjectModel>)]
    pub object: Option<ObjectModel>,
    /// Follower admittance gain beta of eq. (21), m/s per N.
    #[arg(long, global = true)]
    pub beta: Option<f64>,
    /// Rotors: ideal (at once) | realistic (first-order lag; docs/MODEL.md). The preset a
    /// `[actuators]` section of --config refines.
    #[arg(long, global = true, value_parser = ["ideal", "realistic"])]
    pub actuators: Option<String>,
    /// Sensors: ideal (the true state) | realistic (raw samples the controllers' estimator
    /// fuses; docs/MODEL.md). The preset a `[sensors]` section of --config refines. The
    /// closed-loop analysis takes their deterministic part (no noise, no bias).
    #[arg(long, global = true, value_parser = ["ideal", "realistic"])]
    pub sensors: Option<String>,
    /// Leader law for --closed-loop: model | baseline.
    #[arg(long, global = true, default_value = "model", value_parser = uam_node::args::choice::<LeaderLaw>("controller"))]
    pub controller: LeaderLaw,
    /// JSON state: {"leader": {"position", "rpy", "q", "nu"}, "follower": {...}}; default hover.
    #[arg(long)]
    pub state: Option<PathBuf>,
    /// Print JSON (the schema is in docs/MODEL.md).
    #[arg(long)]
    pub json: bool,
    /// Print one UAM as a URDF (body, arm links, joint axes and limits, inertias, gripper
    /// frame; link names are the MCAP's /tf frames).
    #[arg(long, conflicts_with = "json")]
    pub urdf: bool,
    /// With --urdf: which UAM (they share the parameters; the names differ).
    #[arg(long, default_value = "leader", value_parser = ["leader", "follower"], requires = "urdf")]
    pub role: String,
}

#[derive(Subcommand, Debug)]
pub enum ModelWhat {
    /// Eigenfrequencies of the linearised open-loop pair at hover and the largest RK4 step.
    Modes {
        #[arg(long)]
        json: bool,
        /// The whole closed loop (plant and both controllers, discrete, one control period)
        /// linearised at hover: discrete eigenvalues, damping, the states of each mode.
        #[arg(long)]
        closed_loop: bool,
        /// How many of the least-damped modes to print.
        #[arg(long, default_value_t = 16)]
        top: usize,
        /// With --closed-loop: also the delay margin (the actuation delay added to the run's at
        /// which the linearised loop first goes unstable, with Study I simulated just below and
        /// just above it) and each loop's gain margins (the factors on its gains, up and down,
        /// that keep the linearised loop stable).
        #[arg(long, requires = "closed_loop")]
        margins: bool,
    },
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct UamStateIn {
    position: [f64; 3],
    #[serde(default)]
    rpy: [f64; 3],
    q: Vec<f64>,
    #[serde(default)]
    nu: Vec<f64>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct StateIn {
    leader: UamStateIn,
    follower: UamStateIn,
}

fn matrix(m: &nalgebra::DMatrix<f64>) -> Vec<Vec<f64>> {
    (0..m.nrows())
        .map(|r| (0..m.ncols()).map(|c| m[(r, c)]).collect())
        .collect()
}

fn parse<T: std::str::FromStr<Err = String>>(s: &str) -> Result<T, String> {
    s.parse()
}

pub fn run(a: ModelArgs) -> Result<ExitCode> {
    // The presets first, a config file's keys over them, then the flags that set one value.
    let mut base = Params::preset(&a.preset)?;
    if let Some(name) = &a.actuators {
        base.actuators =
            uam_model::params::ActuatorParams::preset(name).map_err(anyhow::Error::msg)?;
    }
    if let Some(name) = &a.sensors {
        base.sensors = uam_model::params::SensorParams::preset(name).map_err(anyhow::Error::msg)?;
    }
    let mut p = Params::load_over(base, a.config.as_deref())?;
    if let Some(o) = a.object {
        p.object.model = o;
    }
    if let Some(b) = a.beta {
        p.control.beta = b;
    }
    p.validate()?;
    if a.urdf {
        anyhow::ensure!(
            a.what.is_none(),
            "--urdf prints the URDF only: drop `modes`"
        );
        out!("{}", uam::urdf::urdf(&p, &a.role));
        return Ok(ExitCode::SUCCESS);
    }
    let pair = PairModel::new(&p);
    match a.what {
        Some(ModelWhat::Modes {
            json,
            closed_loop: true,
            top,
            margins,
        }) => {
            let code = closed_loop(&p, &a.preset, a.controller, json, top)?;
            if margins {
                delay_margin(&p, a.controller, json)?;
                gain_margins(&p, a.controller, json)?;
            }
            Ok(code)
        }
        Some(ModelWhat::Modes { json, .. }) => open_loop(&p, &pair, json),
        None => {
            let mut x = pair.initial;
            if let Some(path) = &a.state {
                read_state(path, p.n_joints(), &mut x)?;
            }
            at_state(&p, &pair, &x, a.json)
        }
    }
}

/// `uam model modes`: the open-loop modes at hover, the step in use and its implied error.
fn open_loop(p: &Params, pair: &PairModel, json: bool) -> Result<ExitCode> {
    let r = modes(pair);
    if json {
        outln!("{}", serde_json::to_string_pretty(&r)?);
    } else {
        outln!(
            "{:?} object, {} states; open loop at hover, hover inputs held",
            p.object.model,
            r.states
        );
        outln!(
            "fastest mode {:.1} Hz; largest stable RK4 step {:.3e} s (configured {})",
            r.fastest_hz,
            r.max_rk4_dt,
            p.timing.physics_dt
        );
        // The step in use, how it was chosen, and the position error it implies over all
        // of Study I (closed loop, model-based leader): Richardson from a run at half the
        // step (docs/MODEL.md, "Integration and the step guard").
        let c = uam_plant::step::resolve(p)?;
        match c.window_error_m {
            Some(w) => outln!(
                "physics_dt auto: stability alone {:.4e} s; accuracy search ({}): {:.4e} s, {} per period, window error {:.2e} m x {} {} the contract {:.0e} m",
                c.stable_dt_s,
                if c.source == uam_plant::step::StepSource::Cached { "cached" } else { "searched now" },
                c.dt_s,
                c.substeps,
                w,
                uam_plant::step::MARGIN,
                if c.meets_contract { "within" } else { "OVER" },
                uam_plant::step::CONTRACT_M
            ),
            None => outln!("physics_dt configured: {:.4e} s, {} per period", c.dt_s, c.substeps),
        }
        let spec = uam_control::RunSpec {
            scenario: uam_control::scenario::ScenarioKind::Study1,
            law: uam_control::LeaderLaw::Model,
            duration_s: None,
            trajectory: None,
        };
        let e = uam_plant::accuracy::step_error(p, c, &spec);
        outln!(
            "implied position error over all of Study I at {:.4e} s: {:.2e} m (estimated from a run at half the step)",
            e.dt_s, e.max_gap_m
        );
        outln!("{:>14} {:>14} {:>10}", "re (1/s)", "im (rad/s)", "Hz");
        for m in r.modes.iter().filter(|m| m.im >= 0.0).take(12) {
            outln!("{:>14.3} {:>14.3} {:>10.2}", m.re, m.im, m.hz);
        }
    }
    Ok(ExitCode::SUCCESS)
}

/// Lays a `--state` file (docs/MODEL.md) over the hover state `x`.
fn read_state(path: &Path, n: usize, x: &mut PairState) -> Result<()> {
    let text = std::fs::read_to_string(path).with_context(|| path.display().to_string())?;
    let s: StateIn = serde_json::from_str(&text).with_context(|| path.display().to_string())?;
    for (i, u) in [s.leader, s.follower].iter().enumerate() {
        anyhow::ensure!(
            u.q.len() == n,
            "{}: q has {} values for {n} joints",
            path.display(),
            u.q.len()
        );
        anyhow::ensure!(
            u.nu.is_empty() || u.nu.len() == 6 + n,
            "{}: nu has {} values, expected {}",
            path.display(),
            u.nu.len(),
            6 + n
        );
        let all = u.position.iter().chain(&u.rpy).chain(&u.q).chain(&u.nu);
        anyhow::ensure!(
            all.clone().all(|v| v.is_finite()),
            "{}: non-finite value",
            path.display()
        );
        let r = UnitQuaternion::from_euler_angles(u.rpy[0], u.rpy[1], u.rpy[2]);
        UamView::set_pose(x, i, &Vector3::from(u.position), &r, &u.q);
        let mut nu = VecV::zeros();
        for (k, v) in u.nu.iter().enumerate() {
            nu[k] = *v;
        }
        UamView::set_nu(x, i, &nu);
    }
    Ok(())
}

/// The model at state `x`: mass matrix, bias, gravity, input matrix and gripper Jacobian of
/// each UAM, with the resolved parameters.
fn at_state(p: &Params, pair: &PairModel, x: &PairState, json: bool) -> Result<ExitCode> {
    let n = p.n_joints();
    let mut data = PairData::new(pair);
    let mut out = serde_json::Map::new();
    out.insert("params".into(), serde_json::to_value(p)?);
    let nv = 6 + n;
    for (i, name) in ["leader", "follower"].iter().enumerate() {
        let m = &pair.uam[i];
        let d = &mut data.uam[i];
        kinematics(
            m,
            d,
            &UamView::position(x, i),
            &UamView::attitude(x, i),
            &UamView::joints(x, i),
        );
        crba(m, d);
        let h = bias(m, d, &UamView::nu(x, i));
        let g = gravity(m, d);
        gripper_jacobian(m, d);
        input_matrix(m, d);
        let mm = nalgebra::DMatrix::from_fn(nv, nv, |r, c| d.mass_matrix[(r, c)]);
        let b = nalgebra::DMatrix::from_fn(nv, 4 + n, |r, c| d.input[(r, c)]);
        let j = nalgebra::DMatrix::from_fn(6, nv, |r, c| d.jacobian[(r, c)]);
        out.insert(
            name.to_string(),
            json!({
                "mass_matrix": matrix(&mm),
                "bias": h.as_slice()[..nv].to_vec(),
                "gravity": g.as_slice()[..nv].to_vec(),
                "input_matrix": matrix(&b),
                "gripper_jacobian": matrix(&j),
                "gripper_position": [d.tool_position.x, d.tool_position.y, d.tool_position.z],
                "total_mass": m.total_mass,
            }),
        );
    }
    if json {
        outln!(
            "{}",
            serde_json::to_string_pretty(&serde_json::Value::Object(out))?
        );
    } else {
        outln!("{}", p.to_toml());
        for name in ["leader", "follower"] {
            outln!("[{name}] {}", serde_json::to_string(&out[name])?);
        }
    }
    Ok(ExitCode::SUCCESS)
}

/// A mode's states and their shares: `leader x 26% / beam x 29%`.
fn shares(states: &[(String, f64)]) -> String {
    let parts: Vec<String> = states
        .iter()
        .map(|(n, w)| format!("{n} {:.0}%", 100.0 * w))
        .collect();
    parts.join(" / ")
}

/// `uam model modes --closed-loop --margins`: the delay margin and its confirming runs.
fn delay_margin(p: &Params, law: LeaderLaw, json: bool) -> Result<()> {
    let m = uam_plant::margins::delay_margin(p, law)?;
    if json {
        outln!("{}", serde_json::to_string_pretty(&m)?);
        return Ok(());
    }
    let ms = |d: u32| d as f64 * m.period_s * 1e3;
    let sim = |c: &Option<uam_plant::margins::SimCheck>| match c {
        Some(c) => match c.diverged_at_s {
            Some(t) => format!("{} periods diverge at {t:.2} s", c.added_periods),
            None => format!("{} periods hold", c.added_periods),
        },
        None => "not simulated".into(),
    };
    match (m.stable_periods, m.unstable_periods) {
        (_, Some(0)) => outln!("delay margin: none (the loop is unstable without added delay)"),
        (Some(s), None) => outln!(
            "delay margin: at least {s} periods ({:.1} ms): stable up to the search's limit",
            ms(s)
        ),
        (Some(s), Some(u)) => {
            outln!(
                "delay margin: {s} periods ({:.1} ms) of added actuation delay; at {u} the loop grows at {:+.3} 1/s, {:.2} Hz ({})",
                ms(s),
                m.growth_per_s.unwrap_or(f64::NAN),
                m.hz.unwrap_or(f64::NAN),
                shares(&m.states)
            );
            outln!(
                "simulated (Study I, {:.0} s): {}; {}",
                m.simulated_s,
                sim(&m.below),
                sim(&m.above)
            );
        }
        _ => {}
    }
    Ok(())
}

/// `uam model modes --closed-loop --margins`: how far each loop's gains scale either way.
fn gain_margins(p: &Params, law: LeaderLaw, json: bool) -> Result<()> {
    let m = uam_plant::margins::gain_margins(p, law)?;
    if json {
        outln!("{}", serde_json::to_string_pretty(&m)?);
        return Ok(());
    }
    let limit = uam_plant::margins::MAX_GAIN_FACTOR;
    for g in &m {
        let up =
            g.up.map_or(format!("beyond x{limit}"), |k| format!("x{k:.2}"));
        let down = g.down.map_or(format!("beyond x{:.4}", 1.0 / limit), |k| {
            format!("x{k:.3}")
        });
        outln!(
            "gain margin, {}: stable from {down} to {up} of its gains",
            g.gains.name()
        );
    }
    Ok(())
}

/// `uam model modes --closed-loop`: exit 0 when every mode is inside the unit circle, 3 when not.
fn closed_loop(
    p: &Params,
    preset: &str,
    law: LeaderLaw,
    json: bool,
    top: usize,
) -> Result<ExitCode> {
    let r = closed_loop_modes(p, law)?;
    if json {
        outln!("{}", serde_json::to_string_pretty(&r)?);
    } else {
        outln!(
            "closed loop at hover: preset {preset}, {:?} object, {} leader, beta {}; {} states, T = {} s, physics dt {:.3e} s",
            p.object.model,
            law.name(),
            p.control.beta,
            r.states,
            r.period_s,
            r.physics_dt_s
        );
        if r.map_periods > 1 || r.sensing_states > 0 {
            outln!(
                "raw sensor samples: the map spans {} periods (one period of the sample schedule), {} of its states the sensing chain and both estimators (their covariance at its periodic steady state, settled over {:.0} s of samples); |z| are Floquet multipliers over the {} periods, s = ln(z) / ({} T) on the branch of the mode's own harmonic",
                r.map_periods,
                r.sensing_states,
                r.covariance_settled_s.unwrap_or(0.0),
                r.map_periods,
                r.map_periods
            );
        }
        outln!(
            "{:>10} {:>10} {:>9} {:>8}  states (share of the mode)",
            "|z|",
            "Re s 1/s",
            "Hz",
            "damping"
        );
        for m in r.modes.iter().take(top) {
            outln!(
                "{:>10.6} {:>10.3} {:>9.3} {:>8.4}  {}",
                m.z_abs,
                m.s_re,
                m.hz,
                m.damping,
                shares(&m.states)
            );
        }
        outln!(
            "{}: max |z| = {:.6}, minimum damping ratio = {:.4}; below 100 Hz {:.4} (above: structural modes of the object); equilibrium residual {:.1e}",
            if r.stable { "STABLE" } else { "UNSTABLE" },
            r.max_abs_z,
            r.min_damping,
            r.modes
                .iter()
                .filter(|m| m.hz < 100.0)
                .map(|m| m.damping)
                .fold(f64::INFINITY, f64::min),
            r.equilibrium_residual
        );
    }
    Ok(if r.stable {
        ExitCode::SUCCESS
    } else {
        ExitCode::from(3)
    })
}
