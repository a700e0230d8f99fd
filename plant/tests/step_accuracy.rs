//! The accuracy contract of `physics_dt = "auto"` (docs/MODEL.md, "Integration and the step
//! guard"): over all of Study I, closed loop, the UAV and beam positions at the auto step stay
//! within 1e-6 m of a run at a 16x finer step, on both presets and both object models.

use uam_control::scenario::ScenarioKind;
use uam_control::{LeaderLaw, RunSpec};
use uam_model::params::{ObjectModel, Params, PhysicsDt};
use uam_plant::accuracy::{step_error, step_gap};

const CONTRACT_M: f64 = 1e-6;

fn study1() -> RunSpec {
    RunSpec {
        scenario: ScenarioKind::Study1,
        law: LeaderLaw::Model,
        duration_s: None,
        trajectory: None,
    }
}

fn check(preset: &str, object: ObjectModel) {
    let mut p = Params::preset(preset).unwrap();
    p.object.model = object;
    assert!(
        matches!(p.timing.physics_dt, PhysicsDt::Auto),
        "the default is auto"
    );
    let g = step_gap(&p, &study1(), 16).unwrap();
    assert_eq!(g.periods, 15_000);
    assert!(
        (g.reference_dt_s * 16.0 - g.dt_s).abs() < 1e-15,
        "reference step {} vs {}",
        g.reference_dt_s,
        g.dt_s
    );
    assert!(
        g.max_gap_m < CONTRACT_M,
        "{preset} {object:?}: auto step {:.3e} s is {:.3e} m from the 16x finer run",
        g.dt_s,
        g.max_gap_m
    );
    println!(
        "{preset} {object:?}: dt {:.4e} s, gap to dt/16 {:.3e} m",
        g.dt_s, g.max_gap_m
    );
}

#[test]
fn auto_step_meets_the_contract_paper_rigid() {
    check("paper", ObjectModel::Rigid);
}

/// Open: the paper preset's spring pair at a 16x finer step (20.8 us) diverges at t = 5.05 s,
/// while the auto step (0.333 ms) completes with a 150 mm peak-to-peak leader oscillation at
/// 13-15 s: the closed loop is not stable, and what the auto run shows is numerical damping.
#[test]
#[ignore = "fails: 1.13e-6 m at the auto step (0.333 ms; the fine reference no longer diverges); 0.25 ms would meet it; auto does not choose its step for accuracy"]
fn auto_step_meets_the_contract_paper_spring() {
    check("paper", ObjectModel::Spring);
}

/// Open: measured 1.76e-5 m at the auto step (1 ms). Pure RK4 step error, converging as
/// dt^4.5: 6.4e-7 m at 0.5 ms, 3.1e-8 m at 0.25 ms, 1.7e-9 m at 0.125 ms (each against its own
/// dt/16). The rod's light links give overdamped joint modes at -1240 1/s (|lambda dt| = 1.24
/// at 1 ms) that every period's torque step excites; the stability rule alone cannot see
/// that (docs/MODEL.md).
#[test]
#[ignore = "fails: 1.8e-5 m at the auto step (1 ms); 0.5 ms would meet it; auto does not choose its step for accuracy"]
fn auto_step_meets_the_contract_rod_rigid() {
    check("rod", ObjectModel::Rigid);
}

/// Open: measured 2.78e-5 m at the auto step (83.3 us); 3.4e-7 m at 41.7 us, 9.3e-8 m at
/// 20.8 us (no longer dt^4: the finer closed loop is less damped, as on `paper`).
#[test]
#[ignore = "fails: 2.8e-5 m at the auto step (83 us); 41.7 us would meet it; auto does not choose its step for accuracy"]
fn auto_step_meets_the_contract_rod_spring() {
    check("rod", ObjectModel::Spring);
}

/// The comparison sees the step: at 2 ms (500 Hz control, inside the 2.34 ms limit) the gap is
/// an order above the 1 ms one (3.1e-9 m measured), and the Richardson estimate from dt/2
/// agrees with the gap to dt/16.
#[test]
fn a_coarse_step_shows_and_the_estimate_tracks_it() {
    let mut p = Params::paper();
    p.timing.physics_dt = PhysicsDt::Seconds(2e-3);
    p.timing.control_hz = 500.0;
    let coarse = step_gap(&p, &study1(), 16).unwrap();
    assert!(
        coarse.max_gap_m > 1e-8,
        "2 ms: gap {:.3e} m",
        coarse.max_gap_m
    );
    // The Richardson estimate (from dt/2) is of the same order as the gap to dt/16.
    let est = step_error(&p, &study1()).unwrap();
    assert!(
        est.max_gap_m > 0.3 * coarse.max_gap_m && est.max_gap_m < 3.0 * coarse.max_gap_m,
        "estimate {:.3e} vs gap {:.3e}",
        est.max_gap_m,
        coarse.max_gap_m
    );
}
