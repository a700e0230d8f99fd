//! The order in which `uam study all`'s workers take the variants: longest first.
//!
//! The variants differ by an order of magnitude in cost: a `rod` + `spring` run integrates at
//! 50 us (20 sub-steps per period) where the default rigid one takes one step, and Study II/III last 20 s
//! against Study I's 15 s. Taken in list order, the last long run starts when the other
//! workers are nearly done and the wall time is that run alone; taken longest first (the
//! classic LPT rule), the short runs fill in around the long ones at the end.

use crate::study::StudyVariant;
use uam_control::scenario::ScenarioKind;

/// Per-period cost that does not scale with the sub-steps (controllers, record, the row, the
/// figures and the MCAP log written after the run), in units of one RK4 step: measured on
/// Study I, rigid, ~4 of them.
const FIXED_PER_PERIOD: f64 = 4.0;

/// Relative cost of one variant: periods x (RK4 sub-steps + the fixed share).
pub fn estimated_cost(v: &StudyVariant) -> f64 {
    let mut p = v.preset.params();
    p.object.model = v.object;
    p.control.beta = v.beta;
    let duration = match v.scenario {
        // A trajectory file: every variant flies the same one.
        ScenarioKind::Trajectory => 1.0,
        k => k.duration_s(),
    };
    // What the calibration stage knows for free (no accuracy search).
    let substeps = f64::from(uam_plant::step::substeps_hint(&p));
    p.periods_in(duration) as f64 * (substeps + FIXED_PER_PERIOD)
}

/// Indices of `variants`, most expensive first (ties keep the list's order).
pub fn longest_first(variants: &[StudyVariant]) -> Vec<usize> {
    let cost: Vec<f64> = variants.iter().map(estimated_cost).collect();
    let mut order: Vec<usize> = (0..variants.len()).collect();
    order.sort_by(|&a, &b| cost[b].total_cmp(&cost[a]));
    order
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::study::variants;

    #[test]
    fn rod_spring_runs_come_first_and_rigid_study1_last() {
        let v = variants();
        let order = longest_first(&v);
        assert_eq!(order.len(), v.len());
        let names: Vec<&str> = order.iter().map(|&k| v[k].name.as_str()).collect();
        // The 20 s rod + spring runs (12-20 sub-steps) lead; the 15 s rigid Study I runs trail.
        assert!(
            names[..2]
                .iter()
                .all(|n| n.contains("rod_spring") && !n.starts_with("study1")),
            "{names:?}"
        );
        assert!(names[2].contains("rod_spring"), "{names:?}");
        assert!(
            names[names.len() - 2..]
                .iter()
                .all(|n| n.starts_with("study1") && n.contains("rigid")),
            "{names:?}"
        );
    }
}
