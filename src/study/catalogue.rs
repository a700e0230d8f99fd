//! The catalogue of `uam study all`: every run the results need and the overlays that compare
//! them.

use uam_control::scenario::ScenarioKind;
use uam_control::LeaderLaw;
use uam_model::params::{ObjectModel, Preset};
use LeaderLaw::{Baseline, Model};
use ObjectModel::{Rigid, Spring};
use ScenarioKind::{Study1, Study2, Study3, Trajectory};

/// One run of a study.
#[derive(Debug, Clone, PartialEq)]
pub struct StudyVariant {
    /// Subdirectory name, unique within a study set.
    pub name: String,
    /// `Study1`..`Study3`, or `Trajectory` (the file given to `uam study all --trajectory`).
    pub scenario: ScenarioKind,
    pub controller: LeaderLaw,
    pub object: ObjectModel,
    pub beta: f64,
    pub preset: Preset,
    /// `[timing] actuation_delay_periods` of the run (0: none).
    pub delay_periods: u32,
}

impl StudyVariant {
    /// A run on the `paper` preset without actuation delay.
    pub fn new(
        name: &str,
        scenario: ScenarioKind,
        controller: LeaderLaw,
        object: ObjectModel,
        beta: f64,
    ) -> Self {
        Self {
            name: name.into(),
            scenario,
            controller,
            object,
            beta,
            preset: Preset::Paper,
            delay_periods: 0,
        }
    }

    fn rod(mut self) -> Self {
        self.preset = Preset::Rod;
        self
    }

    /// The same run with one period of actuation delay, named `<name>_delay1`.
    fn delayed(&self) -> Self {
        Self {
            name: format!("{}_delay1", self.name),
            delay_periods: 1,
            ..self.clone()
        }
    }
}

/// A set of variants compared in one overlay.
#[derive(Debug, Clone, PartialEq)]
pub struct StudyGroup {
    /// Subdirectory for the comparison figures.
    pub name: String,
    pub title: String,
    /// Names of the variants compared, in legend order.
    pub members: Vec<String>,
}

impl StudyGroup {
    fn new(name: &str, title: &str, members: &[&str]) -> Self {
        Self {
            name: name.into(),
            title: title.into(),
            members: members.iter().map(|m| m.to_string()).collect(),
        }
    }
}

/// Every variant the results need, on both presets (`paper`, `rod`): Study I (rigid and
/// spring object), Study II (model on both objects vs baseline), Study III (both objects, and
/// on `paper` the beta sweep 0, 0.5, 1, 2), and each study's rigid-beam run again with one
/// period of actuation delay. Defaults: model controller, rigid object, beta 1.
pub fn variants() -> Vec<StudyVariant> {
    let run = StudyVariant::new;
    let mut v = vec![
        run("study1_rigid", Study1, Model, Rigid, 1.0),
        run("study1_spring", Study1, Model, Spring, 1.0),
        run("study1_rod_rigid", Study1, Model, Rigid, 1.0).rod(),
        run("study1_rod_spring", Study1, Model, Spring, 1.0).rod(),
        run("study2_model", Study2, Model, Rigid, 1.0),
        run("study2_spring", Study2, Model, Spring, 1.0),
        run("study2_baseline", Study2, Baseline, Rigid, 1.0),
        run("study2_rod_model", Study2, Model, Rigid, 1.0).rod(),
        run("study2_rod_spring", Study2, Model, Spring, 1.0).rod(),
        run("study2_rod_baseline", Study2, Baseline, Rigid, 1.0).rod(),
    ];
    for beta in [0.0, 0.5, 1.0, 2.0] {
        v.push(run(
            &format!("study3_beta{beta}"),
            Study3,
            Model,
            Rigid,
            beta,
        ));
    }
    v.push(run("study3_spring", Study3, Model, Spring, 1.0));
    v.push(run("study3_rod_rigid", Study3, Model, Rigid, 1.0).rod());
    v.push(run("study3_rod_spring", Study3, Model, Spring, 1.0).rod());
    let delayed: Vec<StudyVariant> = [
        "study1_rigid",
        "study2_model",
        "study3_beta1",
        "study1_rod_rigid",
        "study2_rod_model",
        "study3_rod_rigid",
    ]
    .iter()
    .filter_map(|n| v.iter().find(|x| x.name == *n).map(StudyVariant::delayed))
    .collect();
    v.extend(delayed);
    v
}

/// The comparison overlays drawn from [`variants`].
pub fn groups() -> Vec<StudyGroup> {
    let g = StudyGroup::new;
    vec![
        g(
            "compare_study1_object",
            "Study I: rigid vs spring object",
            &["study1_rigid", "study1_spring"],
        ),
        g(
            "compare_study2_controller",
            "Study II: model-based vs baseline controller",
            &["study2_model", "study2_baseline"],
        ),
        g(
            "compare_study3_beta",
            "Study III: follower admittance gain β",
            &[
                "study3_beta0",
                "study3_beta0.5",
                "study3_beta1",
                "study3_beta2",
            ],
        ),
    ]
}

/// The study on a trajectory file (`uam study all --trajectory FILE`): the same comparisons
/// as the paper's studies, on the file's path: rigid vs spring object, model-based vs
/// baseline leader, follower admittance beta 0.5, 1, 2.
pub fn trajectory_variants() -> Vec<StudyVariant> {
    let run = StudyVariant::new;
    let mut v = vec![
        run("trajectory_rigid", Trajectory, Model, Rigid, 1.0),
        run("trajectory_spring", Trajectory, Model, Spring, 1.0),
        run("trajectory_baseline", Trajectory, Baseline, Rigid, 1.0),
    ];
    for beta in [0.5, 2.0] {
        v.push(run(
            &format!("trajectory_beta{beta}"),
            Trajectory,
            Model,
            Rigid,
            beta,
        ));
    }
    v
}

/// The overlays of [`trajectory_variants`].
pub fn trajectory_groups() -> Vec<StudyGroup> {
    let g = StudyGroup::new;
    vec![
        g(
            "compare_trajectory_object",
            "Trajectory: rigid vs spring object",
            &["trajectory_rigid", "trajectory_spring"],
        ),
        g(
            "compare_trajectory_controller",
            "Trajectory: model-based vs baseline controller",
            &["trajectory_rigid", "trajectory_baseline"],
        ),
        g(
            "compare_trajectory_beta",
            "Trajectory: follower admittance gain β",
            &["trajectory_beta0.5", "trajectory_rigid", "trajectory_beta2"],
        ),
    ]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn variants_cover_the_studies_and_groups_resolve() {
        let v = variants();
        assert_eq!(v.len(), 23);
        assert_eq!(v.iter().filter(|x| x.preset == Preset::Rod).count(), 10);
        assert_eq!(v.iter().filter(|x| x.delay_periods == 1).count(), 6);
        let names: Vec<&str> = v.iter().map(|x| x.name.as_str()).collect();
        for g in groups() {
            for m in &g.members {
                assert!(names.contains(&m.as_str()), "{m}");
            }
        }
        let mut sorted = names.clone();
        sorted.sort();
        sorted.dedup();
        assert_eq!(sorted.len(), names.len(), "names are unique");
        assert!(v.iter().any(|x| x.controller == Baseline));
        assert!(v.iter().any(|x| x.object == Spring));
    }
}
