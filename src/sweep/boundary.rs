//! Where success turns to failure along the two most influential parameters: a logistic
//! regression of the runs' outcomes on both at once (on the logarithm of a `:scale` factor,
//! which is drawn log-uniform), fitted by Newton's method. Its even-odds line is the boundary;
//! along each parameter the report gives where it crosses that line with the other at the
//! middle of its sampled range.

use nalgebra::{DMatrix, DVector};
use serde::Serialize;

#[derive(Debug, Clone, Serialize)]
pub struct Boundary {
    pub column: String,
    /// The value (for a factor: the factor) at which the fit predicts 50 % success, the other
    /// parameter at the middle of its range; `None` when the outcomes do not separate.
    pub at: Option<f64>,
    /// Success is likelier above `at` (false: below).
    pub success_above: bool,
    /// `at` lies within the sampled range.
    pub within_range: bool,
}

/// Logistic coefficients `[a, b_1, .., b_k]` of `P(success) = 1 / (1 + exp(-(a + b . x)))`,
/// on standardised features with a small ridge (separable outcomes stay finite); `None` if a
/// feature is constant or Newton's method does not converge.
fn logistic(xs: &[Vec<f64>], y: &[bool]) -> Option<Vec<f64>> {
    let n = y.len();
    let k = xs.len();
    let mut stats = Vec::new();
    for x in xs {
        let mean = x.iter().sum::<f64>() / n as f64;
        let sd = (x.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / n as f64).sqrt();
        if sd.is_nan() || sd <= 0.0 {
            return None;
        }
        stats.push((mean, sd));
    }
    let row = |i: usize| -> DVector<f64> {
        DVector::from_iterator(
            k + 1,
            std::iter::once(1.0).chain((0..k).map(|j| (xs[j][i] - stats[j].0) / stats[j].1)),
        )
    };
    let mut w = DVector::zeros(k + 1);
    for _ in 0..50 {
        let mut g = DVector::zeros(k + 1);
        let mut h = DMatrix::identity(k + 1, k + 1) * 1e-3;
        g -= &w * 1e-3;
        for (i, yi) in y.iter().enumerate() {
            let z = row(i);
            let p = 1.0 / (1.0 + (-w.dot(&z)).exp());
            g += &z * (f64::from(u8::from(*yi)) - p);
            h += &z * z.transpose() * (p * (1.0 - p));
        }
        let step = h.lu().solve(&g)?;
        w += &step;
        if step.norm() < 1e-10 {
            // Back to the features' own units.
            let mut out = vec![w[0]];
            for j in 0..k {
                out[0] -= w[j + 1] * stats[j].0 / stats[j].1;
                out.push(w[j + 1] / stats[j].1);
            }
            return Some(out);
        }
    }
    None
}

/// The boundary along each of `columns` (one or two), from each run's values and outcome.
pub fn boundaries(columns: &[(String, Vec<f64>)], success: &[bool]) -> Vec<Boundary> {
    let xs: Vec<Vec<f64>> = columns
        .iter()
        .map(|(c, v)| {
            let log = c.ends_with(":scale");
            v.iter().map(|x| if log { x.ln() } else { *x }).collect()
        })
        .collect();
    let range = |x: &[f64]| {
        x.iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), v| {
                (l.min(*v), h.max(*v))
            })
    };
    let mixed = success.iter().any(|s| *s) && success.iter().any(|s| !*s);
    let fit = if mixed { logistic(&xs, success) } else { None };
    columns
        .iter()
        .enumerate()
        .map(|(j, (c, _))| {
            let none = Boundary {
                column: c.clone(),
                at: None,
                success_above: false,
                within_range: false,
            };
            let Some(w) = &fit else { return none };
            let b = w[j + 1];
            if b.abs() < 1e-12 {
                return none;
            }
            // The others at the middle of their ranges.
            let mut rest = w[0];
            for (i, x) in xs.iter().enumerate().filter(|(i, _)| *i != j) {
                let (lo, hi) = range(x);
                rest += w[i + 1] * 0.5 * (lo + hi);
            }
            let at = -rest / b;
            let (lo, hi) = range(&xs[j]);
            Boundary {
                column: c.clone(),
                at: Some(if c.ends_with(":scale") { at.exp() } else { at }),
                success_above: b > 0.0,
                within_range: at >= lo && at <= hi,
            }
        })
        .collect()
}

impl Boundary {
    /// One clause for the report: `object.length: success below 1.21`.
    pub fn describe(&self) -> String {
        match self.at {
            Some(at) => format!(
                "{}: success {} {at:.3}{}",
                self.column,
                if self.success_above { "above" } else { "below" },
                if self.within_range {
                    ""
                } else {
                    " (outside the sampled range)"
                }
            ),
            None => format!(
                "{}: no boundary (the outcomes do not separate)",
                self.column
            ),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_boundary_of_two_parameters_is_found_where_the_outcomes_change() {
        // Success when the factor is above 0.6 x (length / 1.15 m): at the middle of the
        // length range (1.15 m) the factor's edge is 0.6, at the middle of the factor's
        // (x1, on its logarithm) the length's is 1.15 / 0.6 = 1.92 m, outside 0.8-1.5.
        let mut f = Vec::new();
        let mut l = Vec::new();
        let mut y = Vec::new();
        for a in 0..30 {
            for b in 0..30 {
                let fa = 0.2 * 25f64.powf(a as f64 / 29.0);
                let lb = 0.8 + 0.7 * b as f64 / 29.0;
                f.push(fa);
                l.push(lb);
                y.push(fa > 0.6 * lb / 1.15);
            }
        }
        let cols = vec![
            ("object.grasp_stiffness_rotational:scale".to_string(), f),
            ("object.length".to_string(), l),
        ];
        let b = boundaries(&cols, &y);
        let at = b[0].at.unwrap();
        assert!(
            (at / 0.6 - 1.0).abs() < 0.05 && b[0].success_above && b[0].within_range,
            "{b:?}"
        );
        let at = b[1].at.unwrap();
        // (Extrapolated: the fit is linear in the length, the test's edge is not.)
        assert!(
            at > 1.6 && !b[1].success_above && !b[1].within_range,
            "{b:?}"
        );
        // All alike: no boundary.
        let all = boundaries(&cols, &vec![true; y.len()]);
        assert!(all.iter().all(|b| b.at.is_none()));
    }
}
