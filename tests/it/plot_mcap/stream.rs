//! The MCAP log `uam sim` writes while its run goes holds the same bytes as the one converted
//! from the run's trajectory.csv afterwards (same start time).

use super::{tmp, START_NS};
use uam::mcap_log::write_mcap;
use uam::mcap_stream::McapStream;
use uam_control::scenario::ScenarioKind;
use uam_control::{LeaderLaw, RunSpec};
use uam_model::params::Params;
use uam_plant::pipeline::{run_with, RunOptions};

#[test]
fn the_log_written_during_a_run_equals_the_one_converted_after_it() {
    // 1234 rows: the last is neither a typed-message nor a scene row (the tap keeps it back
    // as the last); 1231 rows: the last is both.
    for (name, duration) in [("stream", 1.233), ("stream-on-stride", 1.230)] {
        streamed_equals_converted(name, duration);
    }
}

fn streamed_equals_converted(name: &str, duration: f64) {
    let run = tmp(name);
    let p = Params::paper();
    let spec = RunSpec {
        scenario: ScenarioKind::Study1,
        law: LeaderLaw::Model,
        duration_s: Some(duration),
        trajectory: None,
    };
    let step = uam_plant::step::resolve(&p).unwrap();
    let (stream, tap) = McapStream::start(&run, &p, START_NS);
    let opts = RunOptions {
        tap: Some(tap),
        ..RunOptions::default()
    };
    let s = run_with(&p, step, &spec, Some(&*run), opts).unwrap();
    assert!(!s.diverged);
    let streamed = stream.finish().unwrap();
    assert!(!run.join(".run.mcap.partial").exists());

    let after = tmp(&format!("{name}-after"));
    for f in ["trajectory.csv", "summary.json"] {
        std::fs::copy(run.join(f), after.join(f)).unwrap();
    }
    let converted = write_mcap(&after, &p, START_NS).unwrap();
    let (a, b) = (
        std::fs::read(streamed).unwrap(),
        std::fs::read(converted).unwrap(),
    );
    assert!(a.len() > 1000);
    assert!(a == b, "{} bytes streamed, {} converted", a.len(), b.len());
}

#[test]
fn a_stream_dropped_before_its_run_leaves_no_file() {
    let d = tmp("stream-dropped");
    let (stream, tap) = McapStream::start(&d, &Params::paper(), START_NS);
    drop(tap);
    drop(stream);
    assert!(!d.join(".run.mcap.partial").exists());
    assert!(!d.join("run.mcap").exists());
}
