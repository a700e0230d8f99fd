//! `uam study`'s runner on synthetic runs: the variants run, plot and land in index.md, a
//! failing one is reported after the others, and the outputs do not depend on the workers.

use std::path::Path;

use super::{synthetic_run, tmp};
use uam::study::{run_variants, StudyGroup, StudyOptions, StudyVariant};
use uam_control::scenario::ScenarioKind::{Study2, Study3};
use uam_control::LeaderLaw;
use uam_model::params::ObjectModel::Rigid;

#[test]
fn study_runs_variants_plots_and_writes_index() {
    let out = tmp("study");
    let variants = vec![
        StudyVariant::new("a_model", Study2, LeaderLaw::Model, Rigid, 1.0),
        StudyVariant::new("a_base", Study2, LeaderLaw::Baseline, Rigid, 1.0),
    ];
    let groups = vec![StudyGroup {
        name: "compare_a".into(),
        title: "A: model vs baseline".into(),
        members: vec!["a_model".into(), "a_base".into()],
    }];
    let runner = |v: &StudyVariant, dir: &Path| -> anyhow::Result<()> {
        synthetic_run(dir, 800, v.scenario.name(), v.controller.name(), v.beta);
        Ok(())
    };
    let report = run_variants(&out, &variants, &groups, &runner).unwrap();
    assert_eq!(report.outcomes.len(), 2);
    assert_eq!(report.comparisons.len(), 1);
    let index = std::fs::read_to_string(out.join("index.md")).unwrap();
    assert!(
        index.contains("](compare_a/compare_tracking.png)"),
        "{index}"
    );
    assert!(index.contains("a_base/tracking_leader.png"), "{index}");
    assert!(out.join("compare_a/compare_tracking.png").exists());

    // A failing variant is reported after the others ran.
    let failing = |v: &StudyVariant, dir: &Path| -> anyhow::Result<()> {
        if v.name == "a_base" {
            anyhow::bail!("boom");
        }
        synthetic_run(dir, 200, v.scenario.name(), v.controller.name(), v.beta);
        Ok(())
    };
    let out2 = tmp("study-fail");
    let e = run_variants(&out2, &variants, &groups, &failing)
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("1 of 2 study variants failed") && e.contains("a_base: boom"),
        "{e}"
    );
    assert!(std::fs::read_to_string(out2.join("index.md"))
        .unwrap()
        .contains("failed: boom"));
}

#[test]
fn study_on_several_threads_writes_what_the_serial_run_writes() {
    let variants: Vec<StudyVariant> = (0..5)
        .map(|k| {
            StudyVariant::new(
                &format!("v{k}"),
                Study3,
                LeaderLaw::Model,
                Rigid,
                k as f64 * 0.5,
            )
        })
        .collect();
    let groups = vec![StudyGroup {
        name: "compare_v".into(),
        title: "V".into(),
        members: variants.iter().map(|v| v.name.clone()).collect(),
    }];
    // Each variant's rows depend on its beta, so a run written into the wrong directory shows.
    let runner = |v: &StudyVariant, dir: &Path| -> anyhow::Result<()> {
        synthetic_run(
            dir,
            300 + (v.beta * 100.0) as usize,
            v.scenario.name(),
            v.controller.name(),
            v.beta,
        );
        Ok(())
    };
    let serial = tmp("study-serial");
    let parallel = tmp("study-parallel");
    uam::study::run_variants_on(
        &serial,
        &variants,
        &groups,
        &StudyOptions {
            jobs: 1,
            figures: true,
        },
        &runner,
    )
    .unwrap();
    let report = uam::study::run_variants_on(
        &parallel,
        &variants,
        &groups,
        &StudyOptions {
            jobs: 3,
            figures: true,
        },
        &runner,
    )
    .unwrap();
    assert_eq!(
        report
            .outcomes
            .iter()
            .map(|o| o.variant.name.as_str())
            .collect::<Vec<_>>(),
        ["v0", "v1", "v2", "v3", "v4"]
    );
    for v in &variants {
        let a = std::fs::read(serial.join(&v.name).join("trajectory.csv")).unwrap();
        let b = std::fs::read(parallel.join(&v.name).join("trajectory.csv")).unwrap();
        assert_eq!(a, b, "{}", v.name);
    }
    let strip = |d: &Path| {
        std::fs::read_to_string(d.join("index.md"))
            .unwrap()
            .replace(&d.display().to_string(), "OUT")
    };
    // The index differs only in the wall times of the runs, which this table does not hold
    // for synthetic runs; everything else, order included, must match.
    assert_eq!(strip(&serial), strip(&parallel));
}
