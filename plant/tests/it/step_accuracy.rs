//! The accuracy contract of `physics_dt = "auto"` (docs/MODEL.md, "Integration and the step
//! guard"): over all of Study I, closed loop, the UAV and beam positions at the auto step stay
//! within 1e-6 m of a run at a 4x finer step, on both presets and both object models. RK4's
//! error goes as the fourth power of the step, so the finer run's own error is 1/256 of the
//! step's and the gap is the step's error to 0.4 % (a 16x finer run took four times as long).

use uam_control::scenario::ScenarioKind;
use uam_control::{LeaderLaw, RunSpec};
use uam_model::params::{ObjectModel, Params, PhysicsDt};
use uam_plant::accuracy::{step_error, step_gap};
use uam_plant::step::resolve;
use uam_plant::step::{CONTRACT_M, MARGIN, WINDOW_S};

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
    let g = step_gap(&p, resolve(&p).unwrap(), &study1(), 4);
    assert_eq!(g.periods, 15_000);
    assert!(
        (g.reference_dt_s * 4.0 - g.dt_s).abs() < 1e-15,
        "reference step {} vs {}",
        g.reference_dt_s,
        g.dt_s
    );
    assert!(
        g.max_gap_m < CONTRACT_M,
        "{preset} {object:?}: auto step {:.3e} s is {:.3e} m from the 4x finer run",
        g.dt_s,
        g.max_gap_m
    );
    // The largest such step: one sub-step fewer fails the search's own test (unless that is
    // beyond the stability rule).
    let c = resolve(&p).unwrap();
    assert_eq!(c.dt_s, g.dt_s);
    assert!(c.meets_contract, "{c:?}");
    let stable_k = p.substeps_for(c.stable_dt_s);
    if c.substeps > stable_k {
        let mut q = p.clone();
        q.timing.physics_dt =
            PhysicsDt::Seconds(1.0 / p.timing.control_hz / f64::from(c.substeps - 1));
        let spec = RunSpec {
            duration_s: Some(WINDOW_S),
            ..study1()
        };
        let coarser = step_error(&q, resolve(&q).unwrap(), &spec).max_gap_m;
        assert!(
            coarser * MARGIN > CONTRACT_M,
            "{} sub-steps would pass too: {coarser:.3e} m",
            c.substeps - 1
        );
    }
    println!(
        "{preset} {object:?}: dt {:.4e} s ({} sub-steps, stability alone {stable_k}), gap to dt/4 {:.3e} m",
        g.dt_s, c.substeps, g.max_gap_m
    );
}

#[test]
fn auto_step_meets_the_contract_paper_rigid() {
    check("paper", ObjectModel::Rigid);
}

/// The spring's 575 Hz mode: the stable 0.333 ms step is 1.13e-6 m off; the search refines it.
#[test]
fn auto_step_meets_the_contract_paper_spring() {
    check("paper", ObjectModel::Spring);
}

/// The rod's light links: the stable 1 ms step is 2.4e-5 m off; the search refines it.
#[test]
fn auto_step_meets_the_contract_rod_rigid() {
    check("rod", ObjectModel::Rigid);
}

/// The stiffest pair: the stable 83 us step is 2.8e-5 m off; the search refines it.
#[test]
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
    let coarse = step_gap(&p, resolve(&p).unwrap(), &study1(), 16);
    assert!(
        coarse.max_gap_m > 1e-8,
        "2 ms: gap {:.3e} m",
        coarse.max_gap_m
    );
    // The Richardson estimate (from dt/2) is of the same order as the gap to dt/16.
    let est = step_error(&p, resolve(&p).unwrap(), &study1());
    assert!(
        est.max_gap_m > 0.3 * coarse.max_gap_m && est.max_gap_m < 3.0 * coarse.max_gap_m,
        "estimate {:.3e} vs gap {:.3e}",
        est.max_gap_m,
        coarse.max_gap_m
    );
}

/// Sensor noise does not drive the step: a run with realistic sensors integrates at the ideal
/// pair's step (the noise moves the run by decimetres, the step by 1e-4 m; docs/MODEL.md).
#[test]
fn realistic_sensors_take_the_ideal_pairs_step() {
    use uam_model::params::SensorParams;
    for preset in ["paper", "rod"] {
        let ideal = Params::preset(preset).unwrap();
        let mut noisy = ideal.clone();
        noisy.sensors = SensorParams::realistic();
        let (a, b) = (
            uam_plant::step::resolve(&ideal).unwrap(),
            uam_plant::step::resolve(&noisy).unwrap(),
        );
        assert_eq!(a.dt_s, b.dt_s, "{preset}");
        assert!(b.meets_contract, "{preset}: {b:?}");
    }
}

/// A closed loop that loses the pair whatever the step (beta = 0: the follower ignores the
/// wrench, the paper's unstable case) keeps the stability rule's step, flagged as not meeting
/// the contract: no finer step would save it, and searching would take the finest one.
#[test]
fn an_unstable_closed_loop_keeps_the_stable_step() {
    let mut p = Params::paper();
    p.control.beta = 0.0;
    let c = uam_plant::step::resolve(&p).unwrap();
    assert_eq!(c.dt_s, c.stable_dt_s, "{c:?}");
    assert!(!c.meets_contract, "{c:?}");
}
