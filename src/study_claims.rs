//! The paper's claims against the study's numbers: docs/RESULTS.md's claims table, each
//! verdict decided here from the runs' summaries (so a change in the numbers changes it).

use std::fmt::Write as _;

use serde_json::Value;

use crate::summary_value::{diverged, num};

fn leader_rms(s: &Value) -> f64 {
    num(s, &["leader", "rms_position_error_m"])
}

fn formation(s: &Value) -> f64 {
    num(s, &["formation_rms_m"])
}

fn force(s: &Value) -> f64 {
    num(s, &["internal_force_rms_n"])
}

/// The claims table; `run(name)` is a study variant's summary.
pub fn claims(run: &dyn Fn(&str) -> Value) -> String {
    let mut md = String::from("| claim | our number | verdict |\n|---|---|---|\n");
    for row in [model_vs_baseline(run), held(run), beta(run), force_sum(run)] {
        md.push_str(&row);
    }
    md.push_str(
        "| Model matches Gazebo within 0.04 m (Fig. 7) | not reproduced: no Gazebo/RotorS here. `uam sim --open-loop` integrates the pair under a given input CSV so the comparison can be made against another engine on the same inputs | **not reproduced** |\n",
    );
    md
}

fn model_vs_baseline(run: &dyn Fn(&str) -> Value) -> String {
    let pairs = [
        ("paper", run("study2_model"), run("study2_baseline")),
        ("rod", run("study2_rod_model"), run("study2_rod_baseline")),
    ];
    let numbers: Vec<String> = pairs
        .iter()
        .map(|(pr, m, b)| {
            format!(
                "`{pr}`: leader RMS {:.3} m (model) vs {:.3} m (baseline), formation RMS {:.4} vs {:.4} m",
                leader_rms(m),
                leader_rms(b),
                formation(m),
                formation(b)
            )
        })
        .collect();
    let better = pairs
        .iter()
        .all(|(_, m, b)| !diverged(m) && leader_rms(m) < leader_rms(b));
    let ratios: Vec<String> = pairs
        .iter()
        .map(|(_, m, b)| format!("{:.1}x", leader_rms(b) / leader_rms(m)))
        .collect();
    format!(
        "| The model-based leader outperforms the classical nonlinear tracking controller (Study II; baseline: RotorS Lee SE(3) + joint PD) | {} | {} |\n",
        numbers.join("; "),
        if better {
            format!("**confirmed** ({} lower leader RMS)", ratios.join(" / "))
        } else {
            "**refuted**: the baseline tracks as well or better".into()
        }
    )
}

fn held(run: &dyn Fn(&str) -> Value) -> String {
    let runs: Vec<Value> = [
        "study1_rigid",
        "study1_spring",
        "study1_rod_rigid",
        "study1_rod_spring",
    ]
    .iter()
    .map(|n| run(n))
    .collect();
    let lost = runs.iter().filter(|s| diverged(s)).count();
    let (lo, hi) = runs
        .iter()
        .map(formation)
        .fold((f64::INFINITY, 0.0f64), |(lo, hi), f| {
            (lo.min(f), hi.max(f))
        });
    let sat = runs
        .iter()
        .map(|s| num(s, &["saturation_fraction"]))
        .fold(0.0f64, f64::max);
    let steps: Vec<&Value> = runs
        .iter()
        .filter_map(|s| s.get("leader_settling").and_then(Value::as_array))
        .flatten()
        .collect();
    let settled = steps
        .iter()
        .filter(|st| st.get("settling_time_s").is_some_and(Value::is_number))
        .count();
    let mut numbers = String::new();
    let _ = write!(
        numbers,
        "{lost} of 4 runs diverge (both presets, both object models); formation RMS {lo:.4}-{hi:.4} m; mixer limited in at most {:.1} % of periods; {settled} of {} leader steps settle (5 cm band) before the next one",
        100.0 * sat,
        steps.len()
    );
    let verdict = if lost == 0 && sat < 0.01 {
        if settled == steps.len() {
            "**confirmed**"
        } else {
            "**confirmed, with the stabilised law** (docs/MODEL.md); the leader is slow"
        }
    } else {
        "**refuted**: the pair is not held"
    };
    format!("| The pair is held together through Study I | {numbers} | {verdict} |\n")
}

fn beta(run: &dyn Fn(&str) -> Value) -> String {
    let b = ["study3_beta0.5", "study3_beta1", "study3_beta2"].map(run);
    let b0 = &run("study3_beta0");
    let lost0 = if diverged(b0) {
        format!("beta = 0 is lost at {:.2} s", num(b0, &["diverged_at_s"]))
    } else {
        "beta = 0 holds".into()
    };
    let numbers = format!(
        "internal force RMS {:.3} / {:.3} / {:.3} N and formation RMS {:.4} / {:.4} / {:.4} m for beta 0.5 / 1 / 2; {lost0}",
        force(&b[0]),
        force(&b[1]),
        force(&b[2]),
        formation(&b[0]),
        formation(&b[1]),
        formation(&b[2])
    );
    let verdict = if b.iter().any(diverged) {
        "**not decided**: a run of the sweep diverged"
    } else if force(&b[2]) > force(&b[0]) {
        "**confirmed** for the internal force: beta = 2 oscillates more than 0.5"
    } else {
        "**refuted** for this controller: a larger beta lowers the internal force"
    };
    format!("| beta = 2 oscillates (Study III) | {numbers} | {verdict} |\n")
}

fn force_sum(run: &dyn Fn(&str) -> Value) -> String {
    let e = |n: &str| num(&run(n), &["force_sum_error_max_n"]);
    let (s1, s3, spring) = (e("study1_rigid"), e("study3_beta1"), e("study1_spring"));
    format!(
        "| Fig. 11: `F_x^l ~ -F_x^f ~ 0`, `F_y^l ~ -F_y^f ~ 0`, `F_z^l + F_z^f = m_l g` | rigid beam: `F_z^l + F_z^f` against `-m_l (a_oz + g)` (the beam's acceleration measured on its own) within {s1:.3} N in Study I and {s3:.3} N in Study III; massless `spring` object: {spring:.3} N, an identity there (errata 10) | {} |\n",
        if s1.max(s3) < 0.05 {
            "**confirmed** (forces on the grippers, z up)"
        } else {
            "**refuted**: the sum does not match"
        }
    )
}
