//! The MCAP log `uam run` writes while its processes run, following trajectory.csv as another
//! process appends to it (in pieces that split lines), holds the same bytes as the one
//! converted from the whole file afterwards.

use std::io::Write;

use super::{tmp, START_NS};
use uam::mcap_follow::McapFollow;
use uam::mcap_log::write_mcap;
use uam_control::scenario::ScenarioKind;
use uam_control::{LeaderLaw, RunSpec};
use uam_model::params::Params;

#[test]
fn the_log_that_follows_a_growing_trajectory_equals_the_one_converted_after_it() {
    let done = tmp("follow-source");
    let p = Params::paper();
    let spec = RunSpec {
        scenario: ScenarioKind::Study1,
        law: LeaderLaw::Model,
        duration_s: Some(0.733),
        trajectory: None,
    };
    let step = uam_plant::step::resolve(&p).unwrap();
    uam_plant::pipeline::run(&p, step, &spec, Some(&*done)).unwrap();
    let csv = std::fs::read(done.join("trajectory.csv")).unwrap();

    let run = tmp("follow-run");
    let follow = McapFollow::start(&run, &p, START_NS);
    let mut f = std::fs::File::create(run.join("trajectory.csv")).unwrap();
    // Pieces of a prime size: most end inside a line.
    for piece in csv.chunks(7919) {
        f.write_all(piece).unwrap();
        f.flush().unwrap();
        std::thread::sleep(std::time::Duration::from_millis(2));
    }
    drop(f);
    std::fs::copy(done.join("summary.json"), run.join("summary.json")).unwrap();
    let followed = follow.finish().unwrap();
    assert!(!run.join(".run.mcap.partial").exists());

    let converted = write_mcap(&done, &p, START_NS).unwrap();
    let (a, b) = (
        std::fs::read(followed).unwrap(),
        std::fs::read(converted).unwrap(),
    );
    assert!(a.len() > 1000);
    assert!(a == b, "{} bytes followed, {} converted", a.len(), b.len());
}

#[test]
fn a_follower_whose_run_wrote_nothing_leaves_no_file() {
    let d = tmp("follow-nothing");
    let follow = McapFollow::start(&d, &Params::paper(), START_NS);
    assert!(follow.finish().is_err());
    assert!(!d.join(".run.mcap.partial").exists());
    assert!(!d.join("run.mcap").exists());
}
