//! A sweep's verdict from its rows: the success rate with its Wilson 95 % interval, the worst
//! runs (with their seeds and parameter files), each parameter's influence (Spearman rank
//! correlation with the outcome), `sweep.json` and the figure `sweep.png`.

use std::path::Path;

use anyhow::{Context, Result};
use plotters::prelude::*;
use serde_json::json;

use super::coverage::Coverage;
use super::{params_of_row, SweepMeta, MAX_FORMATION_RMS_M, MAX_SATURATION, OUTCOME_COLUMNS};
use uam_model::params::Params;

/// Wilson score interval at 95 % for `k` successes of `n`.
pub fn wilson95(k: u64, n: u64) -> (f64, f64) {
    if n == 0 {
        return (0.0, 1.0);
    }
    let z = 1.959_963_984_540_054_f64;
    let (n, p) = (n as f64, k as f64 / n as f64);
    let d = 1.0 + z * z / n;
    let c = (p + z * z / (2.0 * n)) / d;
    let h = z / d * (p * (1.0 - p) / n + z * z / (4.0 * n * n)).sqrt();
    ((c - h).max(0.0), (c + h).min(1.0))
}

/// Average ranks (ties share their mean rank).
fn ranks(x: &[f64]) -> Vec<f64> {
    let mut idx: Vec<usize> = (0..x.len()).collect();
    idx.sort_by(|&a, &b| x[a].total_cmp(&x[b]));
    let mut r = vec![0.0; x.len()];
    let mut i = 0;
    while i < idx.len() {
        let mut j = i;
        while j + 1 < idx.len() && x[idx[j + 1]] == x[idx[i]] {
            j += 1;
        }
        let mean = (i + j) as f64 / 2.0;
        for &k in &idx[i..=j] {
            r[k] = mean;
        }
        i = j + 1;
    }
    r
}

/// Spearman's rank correlation (0 when either side is constant).
pub fn spearman(x: &[f64], y: &[f64]) -> f64 {
    let (rx, ry) = (ranks(x), ranks(y));
    let n = x.len() as f64;
    let (mx, my) = (rx.iter().sum::<f64>() / n, ry.iter().sum::<f64>() / n);
    let (mut sxy, mut sxx, mut syy) = (0.0, 0.0, 0.0);
    for (a, b) in rx.iter().zip(&ry) {
        sxy += (a - mx) * (b - my);
        sxx += (a - mx) * (a - mx);
        syy += (b - my) * (b - my);
    }
    if sxx == 0.0 || syy == 0.0 {
        0.0
    } else {
        sxy / (sxx * syy).sqrt()
    }
}

/// One row, read back.
struct Outcome {
    run: u64,
    seed: u64,
    values: Vec<f64>,
    diverged: bool,
    saturation: f64,
    formation_rms: f64,
    success: bool,
    error: String,
}

impl Outcome {
    /// Badness for ranking: errors and divergence first, then the formation RMS and the
    /// saturation against their limits.
    fn score(&self) -> f64 {
        if !self.error.is_empty() || self.diverged {
            f64::INFINITY
        } else {
            (self.formation_rms / MAX_FORMATION_RMS_M).max(self.saturation / MAX_SATURATION)
        }
    }
}

fn outcomes(meta: &SweepMeta, rows: &[Vec<String>]) -> Vec<Outcome> {
    let nv = meta.columns.len();
    let col = |name: &str| 2 + nv + OUTCOME_COLUMNS.iter().position(|c| *c == name).unwrap();
    let f = |r: &[String], name: &str| r[col(name)].parse::<f64>().unwrap_or(f64::NAN);
    rows.iter()
        .map(|r| Outcome {
            run: r[0].parse().unwrap_or(0),
            seed: r[1].parse().unwrap_or(0),
            values: r[2..2 + nv]
                .iter()
                .map(|v| v.parse().unwrap_or(f64::NAN))
                .collect(),
            diverged: r[col("diverged")] == "1",
            saturation: f(r, "saturation_fraction"),
            formation_rms: f(r, "formation_rms_m"),
            success: r[col("success")] == "1",
            error: r[col("error")].clone(),
        })
        .collect()
}

/// Writes sweep.json, worst/run_K.toml and sweep.png; returns the one-line verdict (which
/// begins with what a partial merge lacks).
pub fn write(
    out: &Path,
    meta: &SweepMeta,
    base: &Params,
    rows: &[Vec<String>],
    wall_s: Option<f64>,
    cov: &Coverage,
) -> Result<String> {
    let o = outcomes(meta, rows);
    let n = o.len() as u64;
    let k = o.iter().filter(|x| x.success).count() as u64;
    let (lo, hi) = wilson95(k, n);
    let rate = if n > 0 { k as f64 / n as f64 } else { 0.0 };
    let scores: Vec<f64> = o.iter().map(Outcome::score).collect();
    let mut influence: Vec<(String, f64)> = meta
        .columns
        .iter()
        .enumerate()
        .map(|(i, c)| {
            let x: Vec<f64> = o.iter().map(|r| r.values[i]).collect();
            (c.clone(), spearman(&x, &scores))
        })
        .collect();
    influence.sort_by(|a, b| b.1.abs().total_cmp(&a.1.abs()));
    let mut order: Vec<usize> = (0..o.len()).collect();
    order.sort_by(|&a, &b| {
        scores[b]
            .total_cmp(&scores[a])
            .then(o[a].run.cmp(&o[b].run))
    });
    let header = super::header(&meta.columns);
    let worst_dir = out.join("worst");
    std::fs::create_dir_all(&worst_dir)
        .with_context(|| format!("cannot create {}", worst_dir.display()))?;
    let csv = out.join("sweep.csv");
    let mut worst = vec![];
    for &i in order.iter().take(5) {
        let r = &o[i];
        let file = worst_dir.join(format!("run_{}.toml", r.run));
        if let Ok(p) = params_of_row(base, &header, &rows[i]) {
            std::fs::write(&file, p.to_toml()).with_context(|| file.display().to_string())?;
        }
        worst.push(json!({
            "run": r.run,
            "sensors_seed": r.seed,
            "success": r.success,
            "diverged": r.diverged,
            "formation_rms_m": r.formation_rms,
            "saturation_fraction": r.saturation,
            "error": r.error,
            "replay": format!("uam sim --sweep-row {}:{}", csv.display(), r.run),
            "params": file.display().to_string(),
        }));
    }
    let partial = cov.missing.as_ref().map_or(String::new(), |m| {
        format!("partial merge, {}; ", m.describe())
    });
    let verdict = format!(
        "{partial}{k} of {n} runs succeeded: success rate {:.1} % (Wilson 95 % interval {:.1}-{:.1} %); {} diverged",
        100.0 * rate,
        100.0 * lo,
        100.0 * hi,
        o.iter().filter(|x| x.diverged).count()
    );
    // Where success turns to failure along the two most influential parameters.
    let top: Vec<(String, Vec<f64>)> = influence
        .iter()
        .take(2)
        .filter_map(|(c, _)| {
            let i = meta.columns.iter().position(|x| x == c)?;
            Some((c.clone(), o.iter().map(|r| r.values[i]).collect()))
        })
        .collect();
    let success: Vec<bool> = o.iter().map(|r| r.success).collect();
    let boundaries = super::boundary::boundaries(&top, &success);
    let mut doc = json!({
        "meta": meta,
        "runs": n,
        "successes": k,
        "success_rate": rate,
        "wilson_95": [lo, hi],
        "criteria": {
            "diverged": false,
            "saturation_fraction_below": MAX_SATURATION,
            "formation_rms_m_at_most": MAX_FORMATION_RMS_M,
        },
        "diverged": o.iter().filter(|x| x.diverged).count(),
        "errors": o.iter().filter(|x| !x.error.is_empty()).count(),
        "influence_spearman": influence.iter().map(|(c, r)| json!({"column": c, "rho": r})).collect::<Vec<_>>(),
        "boundary": boundaries,
        "worst": worst,
        "wall_s": wall_s,
        "verdict": verdict,
    });
    for (key, v) in cov.json() {
        doc[key] = v;
    }
    let jp = out.join("sweep.json");
    std::fs::write(&jp, serde_json::to_string_pretty(&doc)? + "\n")
        .with_context(|| jp.display().to_string())?;
    if !influence.is_empty() && n > 0 {
        let top: Vec<(usize, String)> = influence
            .iter()
            .take(2)
            .map(|(c, _)| (meta.columns.iter().position(|x| x == c).unwrap(), c.clone()))
            .collect();
        if let Err(e) = figure(&out.join("sweep.png"), &o, &top, &influence, &boundaries) {
            errln!("warning: sweep.png not written: {e:#}");
        }
    }
    if boundaries.is_empty() {
        return Ok(verdict);
    }
    let clauses: Vec<String> = boundaries.iter().map(|b| b.describe()).collect();
    Ok(format!("{verdict}\nboundary: {}", clauses.join("; ")))
}

/// A plotted outcome: (label, value of a run, limit), both in display units.
type Metric = (&'static str, fn(&Outcome) -> f64, f64);

fn pe(e: impl std::fmt::Display) -> anyhow::Error {
    anyhow::anyhow!("plotting failed: {e}")
}

/// The outcome against the most influential parameters, one column each: formation RMS (mm,
/// top) and mixer-limited periods (%, bottom), each with its limit dashed; successes green,
/// failures red, diverged runs at the top edge; the boundary a vertical line where it lies in
/// the sampled range.
fn figure(
    path: &Path,
    o: &[Outcome],
    top: &[(usize, String)],
    influence: &[(String, f64)],
    boundaries: &[super::boundary::Boundary],
) -> Result<()> {
    crate::figures::ensure_font()?;
    let root = BitMapBackend::new(path, (600 * top.len() as u32, 800)).into_drawing_area();
    root.fill(&WHITE).map_err(pe)?;
    let panels = root.split_evenly((2, top.len()));
    let metrics: [Metric; 2] = [
        (
            "formation RMS, mm",
            |r| r.formation_rms * 1000.0,
            MAX_FORMATION_RMS_M * 1000.0,
        ),
        (
            "mixer limited, % of periods",
            |r| r.saturation * 100.0,
            MAX_SATURATION * 100.0,
        ),
    ];
    for (row, metric) in metrics.iter().enumerate() {
        let (_, value, limit) = *metric;
        let ymax = o
            .iter()
            .filter(|r| !r.diverged)
            .map(value)
            .filter(|v| v.is_finite())
            .fold(limit * 1.5, f64::max)
            * 1.1;
        for (col, (i, name)) in top.iter().enumerate() {
            let rho = influence
                .iter()
                .find(|(c, _)| c == name)
                .map_or(0.0, |x| x.1);
            let edge = boundaries
                .iter()
                .find(|b| &b.column == name && b.within_range)
                .and_then(|b| b.at);
            let area = &panels[row * top.len() + col];
            panel(area, o, (*i, name), rho, metric, ymax, edge)?;
        }
    }
    root.present().map_err(pe)?;
    Ok(())
}

/// One panel: `metric` of every run against parameter column `i` (`name`, its rank
/// correlation `rho`), up to `ymax`, with the boundary at `edge`.
fn panel(
    area: &DrawingArea<BitMapBackend, plotters::coord::Shift>,
    o: &[Outcome],
    (i, name): (usize, &str),
    rho: f64,
    &(label, value, limit): &Metric,
    ymax: f64,
    edge: Option<f64>,
) -> Result<()> {
    let green = RGBColor(44, 160, 44);
    let red = RGBColor(214, 39, 40);
    let xs: Vec<f64> = o
        .iter()
        .map(|r| r.values[i])
        .filter(|v| v.is_finite())
        .collect();
    let (x0, x1) = xs
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &v| {
            (a.min(v), b.max(v))
        });
    let pad = ((x1 - x0) * 0.05).max(1e-9);
    let mut chart = ChartBuilder::on(area)
        .caption(
            format!("{name} (Spearman ρ = {rho:.2})"),
            ("sans-serif", 18),
        )
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(60)
        .build_cartesian_2d(x0 - pad..x1 + pad, 0.0..ymax)
        .map_err(pe)?;
    chart
        .configure_mesh()
        .light_line_style(TRANSPARENT)
        .x_desc(name)
        .y_desc(label)
        .label_style(("sans-serif", 13))
        .draw()
        .map_err(pe)?;
    chart
        .draw_series(DashedLineSeries::new(
            [(x0 - pad, limit), (x1 + pad, limit)],
            6,
            4,
            BLACK.stroke_width(1),
        ))
        .map_err(pe)?
        .label("limit")
        .legend(|(x, y)| PathElement::new([(x - 8, y), (x + 8, y)], BLACK));
    if let Some(at) = edge {
        let blue = RGBColor(31, 119, 180);
        chart
            .draw_series(LineSeries::new(
                [(at, 0.0), (at, ymax)],
                blue.stroke_width(2),
            ))
            .map_err(pe)?
            .label("boundary: 50 % success")
            .legend(move |(x, y)| PathElement::new([(x - 8, y), (x + 8, y)], blue.stroke_width(2)));
    }
    let pts = |ok: bool| {
        o.iter()
            .filter(move |r| r.success == ok)
            .map(|r| {
                let v = value(r);
                let y = if r.diverged || !v.is_finite() {
                    ymax * 0.98
                } else {
                    v.min(ymax * 0.98)
                };
                (r.values[i], y)
            })
            .collect::<Vec<_>>()
    };
    chart
        .draw_series(
            pts(true)
                .into_iter()
                .map(|p| Circle::new(p, 3, green.filled())),
        )
        .map_err(pe)?
        .label("success")
        .legend(move |(x, y)| Circle::new((x, y), 3, green.filled()));
    chart
        .draw_series(
            pts(false)
                .into_iter()
                .map(|p| Cross::new(p, 4, red.stroke_width(2))),
        )
        .map_err(pe)?
        .label("failure (diverged: top edge)")
        .legend(move |(x, y)| Cross::new((x, y), 4, red.stroke_width(2)));
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::UpperRight)
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .label_font(("sans-serif", 13))
        .draw()
        .map_err(pe)?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wilson_matches_the_textbook() {
        // 95 of 100: 0.888-0.978 (Wilson 1927; e.g. Newcombe 1998, table I).
        let (lo, hi) = wilson95(95, 100);
        assert!(
            (lo - 0.8883).abs() < 5e-4 && (hi - 0.9785).abs() < 5e-4,
            "{lo} {hi}"
        );
        let (lo, hi) = wilson95(10, 10);
        assert!(lo > 0.69 && lo < 0.73 && hi > 1.0 - 1e-12, "{lo} {hi}");
    }

    #[test]
    fn spearman_of_monotone_and_reversed() {
        let x = [1.0, 2.0, 3.0, 4.0];
        assert!((spearman(&x, &[1.0, 4.0, 9.0, f64::INFINITY]) - 1.0).abs() < 1e-12);
        assert!((spearman(&x, &[4.0, 3.0, 2.0, 1.0]) + 1.0).abs() < 1e-12);
        assert_eq!(spearman(&x, &[1.0; 4]), 0.0);
    }
}
