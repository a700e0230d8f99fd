//! `uam-bench model`: ns per call of the model's hot paths at the paper's parameters.

use std::hint::black_box;

use anyhow::{ensure, Context, Result};
use uam_model::integrate::rk4_step;
use uam_model::pair::{PairData, PairModel, UamView};
use uam_model::params::Params;
use uam_model::uam::forward_dynamics_kinematics_done;
use uam_model::{bias, crba, kinematics, UamData, UamModel};
use uam_rt::now_ns;

#[derive(clap::Args)]
pub struct Args {
    /// Seconds spent timing each figure.
    #[arg(long, default_value_t = 1.0)]
    seconds: f64,
}

/// Calls `f` in batches until `seconds` have passed (after a tenth as warm-up); ns per call.
fn time_it(seconds: f64, mut f: impl FnMut()) -> (f64, u64) {
    let run = |ns: u64, f: &mut dyn FnMut()| {
        let (t0, mut n) = (now_ns(), 0u64);
        while now_ns() - t0 < ns {
            for _ in 0..64 {
                f();
            }
            n += 64;
        }
        ((now_ns() - t0) as f64 / n as f64, n)
    };
    let ns = (seconds * 1e9) as u64;
    run(ns / 10, &mut f);
    run(ns, &mut f)
}

pub fn run(a: &Args) -> Result<()> {
    ensure!(
        a.seconds.is_finite() && a.seconds > 0.0 && a.seconds <= 600.0,
        "--seconds {}: must be in (0, 600]",
        a.seconds
    );
    let p = Params::paper();
    p.validate().context("paper parameters")?;
    let uam = UamModel::new(&p);
    let mut ud = UamData::new(&uam);
    let pair = PairModel::new(&p);
    let mut pd = PairData::new(&pair);
    let x0 = pair.initial;
    let u = pair.hover_inputs(&mut pd, &x0);
    let (pos, att, q, nu) = (
        UamView::position(&x0, 0),
        UamView::attitude(&x0, 0),
        UamView::joints(&x0, 0),
        UamView::nu(&x0, 0),
    );
    let step = uam_plant::step::resolve(&p).context("physics step")?;
    let (dt, substeps) = (step.dt_s, step.substeps);

    let mh = time_it(a.seconds, || {
        kinematics(
            &uam,
            &mut ud,
            black_box(&pos),
            black_box(&att),
            black_box(&q),
        );
        crba(&uam, &mut ud);
        black_box(bias(&uam, &mut ud, black_box(&nu)));
        black_box(&ud.mass_matrix);
    });
    let deriv = time_it(a.seconds, || {
        black_box(pair.derivative(&mut pd, black_box(&x0), black_box(&u)));
    });
    // The derivative's parts, timed alone in the same run: the object half (`sense`: both
    // UAMs' kinematics and gripper Jacobians, the object wrenches, the beam rows) and each
    // UAM's M + h + solve (`forward_dynamics_kinematics_done`).
    let sense = time_it(a.seconds, || {
        black_box(pair.sense(&mut pd, black_box(&x0)));
    });
    let nu1 = UamView::nu(&x0, 1);
    let fd = time_it(a.seconds, || {
        for (i, n) in [(0, &nu), (1, &nu1)] {
            black_box(forward_dynamics_kinematics_done(
                &pair.uam[i],
                &mut pd.uam[i],
                black_box(n),
                black_box(&u[i]),
                &pd.wrench[i],
            ));
        }
    });
    let parts = (sense.0 + fd.0, sense.1.min(fd.1));
    let mut x = x0;
    let step = time_it(a.seconds, || {
        x = x0;
        black_box(rk4_step(&pair, &mut pd, &mut x, black_box(&u), dt));
    });
    let period = time_it(a.seconds, || {
        x = x0;
        for _ in 0..substeps {
            black_box(rk4_step(&pair, &mut pd, &mut x, black_box(&u), dt));
        }
    });
    let period_ns = p.control_period_ns() as f64;
    println!(
        "model at Params::paper(), {} joints, {} substeps of {} us per {:.0} Hz period",
        p.n_joints(),
        substeps,
        dt * 1e6,
        p.timing.control_hz
    );
    println!(
        "{:<46} {:>10} {:>12} {:>10}",
        "", "ns/call", "calls", "% period"
    );
    for (name, (ns, n)) in [
        ("M + h of one UAM (kinematics, CRBA, RNE)", mh),
        ("object half (kinematics, Jacobians, wrenches)", sense),
        ("M + h + solve of both UAMs", fd),
        ("sum of the derivative's parts", parts),
        ("pair derivative (2 UAMs + object)", deriv),
        ("one RK4 step (4 derivatives)", step),
        (
            &*format!("one control period ({substeps} RK4 steps)"),
            period,
        ),
    ] {
        println!(
            "{name:<46} {ns:>10.0} {n:>12} {:>9.2}%",
            100.0 * ns / period_ns
        );
    }
    println!(
        "pair derivative / sum of its parts: {:.3} (the rest is assembling the state derivative)",
        deriv.0 / parts.0
    );
    Ok(())
}
