//! The figures comparing several runs (studies II and III).

use std::path::{Path, PathBuf};

use anyhow::Result;
use plotters::prelude::*;

use super::draw::{figure, fraction_set, Panel, Series, PALETTE};
use super::path3d::path3d;
use super::run::{study_name, Run};
use super::single::{deg, max_rotor, position_error, separation_change, SIDES};

/// Legend labels: the summary fields that differ between the runs (controller, beta, ...) when
/// they tell the runs apart, else the directory names (e.g. sim vs run of one scenario).
pub fn run_labels(runs: &[Run]) -> Vec<String> {
    let keys = ["scenario", "controller", "object", "beta"];
    let differing: Vec<&str> = keys
        .iter()
        .copied()
        .filter(|k| {
            let vals: Vec<Option<String>> = runs.iter().map(|r| r.summary_str(k)).collect();
            vals.iter().any(|v| v != &vals[0])
        })
        .collect();
    let labels: Vec<String> = runs
        .iter()
        .map(|r| {
            differing
                .iter()
                .filter_map(|k| {
                    let v = r.summary_str(k)?;
                    Some(match *k {
                        "beta" => format!("β = {v}"),
                        "scenario" => study_name(&v),
                        "object" => format!("{v} object"),
                        _ => v,
                    })
                })
                .collect::<Vec<_>>()
                .join(", ")
        })
        .collect();
    let unique = labels
        .iter()
        .enumerate()
        .all(|(i, a)| !a.is_empty() && labels[..i].iter().all(|b| b != a));
    if unique && !differing.is_empty() {
        labels
    } else {
        runs.iter().map(|r| r.name.clone()).collect()
    }
}

/// Title for an overlay: the study and what is compared.
pub(super) fn compare_title(runs: &[Run]) -> String {
    let scen: Vec<Option<String>> = runs.iter().map(|r| r.summary_str("scenario")).collect();
    let study = match &scen[0] {
        Some(s) if scen.iter().all(|x| x == &scen[0]) => study_name(s),
        _ => "comparison".into(),
    };
    let labels = run_labels(runs);
    let joined = labels.join(" vs ");
    // Long legends would run off the title line; the legend names the runs anyway.
    if joined.chars().count() > 60 {
        format!("{study}: {} runs", runs.len())
    } else {
        format!("{study}: {joined}")
    }
}

/// The x-axis label of every time plot.
const XL: &str = "time (s)";

/// Every overlay of several runs: tracking, errors, object forces, rotors, the 3D paths.
pub(super) fn plot_compare(runs: &[Run], out: &Path) -> Result<Vec<PathBuf>> {
    let o = Overlay::new(runs);
    let mut written = vec![o.tracking(out)?];
    written.extend(o.errors_and_forces(out)?);
    written.push(o.rotors(out)?);
    let refs: Vec<&Run> = runs.iter().collect();
    written.push(path3d(
        &refs,
        &out.join("compare_path3d.png"),
        &format!("{}: 3D paths", o.title),
    )?);
    Ok(written)
}

/// The runs of an overlay with their legend labels and which diverged.
struct Overlay<'a> {
    runs: &'a [Run],
    title: String,
    labels: Vec<String>,
    diverged: Vec<bool>,
    /// The reference is drawn once, from the longest run that did not diverge (a diverged
    /// run stops early).
    reference_run: &'a Run,
}

impl<'a> Overlay<'a> {
    fn new(runs: &'a [Run]) -> Self {
        let diverged: Vec<bool> = runs
            .iter()
            .map(|r| {
                r.summary
                    .as_ref()
                    .and_then(|s| s.get("diverged"))
                    .and_then(|d| d.as_bool())
                    == Some(true)
            })
            .collect();
        let labels = run_labels(runs)
            .into_iter()
            .zip(&diverged)
            .map(|(l, &d)| {
                if d {
                    format!("{l} (diverged, clipped)")
                } else {
                    l
                }
            })
            .collect();
        let reference_run = runs
            .iter()
            .zip(&diverged)
            .filter(|(_, &d)| !d)
            .map(|(r, _)| r)
            .max_by_key(|r| r.traj.len())
            .unwrap_or(&runs[0]);
        Overlay {
            runs,
            title: compare_title(runs),
            labels,
            diverged,
            reference_run,
        }
    }

    fn color(k: usize) -> RGBColor {
        PALETTE[k % PALETTE.len()]
    }

    /// Run `k`'s line in an overlay.
    fn series<'b>(&self, k: usize, x: &'b [f64], y: Vec<f64>) -> Series<'b> {
        Series::solid(self.labels[k].clone(), x, y, Self::color(k)).clipped(self.diverged[k])
    }

    /// Tracking: leader (with the reference) and follower responses.
    fn tracking(&self, out: &Path) -> Result<PathBuf> {
        let mut panels = Vec::new();
        for (axis, unit) in [("x", "m"), ("y", "m"), ("z", "m"), ("yaw", "deg")] {
            for (p, who) in SIDES {
                let mut panel = Panel::new(format!("{who} {axis}"), format!("{axis} ({unit})"));
                let conv = |v: &[f64]| if axis == "yaw" { deg(v) } else { v.to_vec() };
                if p == "l_" {
                    let r0 = &self.reference_run.traj;
                    panel = panel.with(Series::dashed(
                        "reference",
                        r0.col("t")?,
                        conv(r0.col(&format!("l_{axis}r"))?),
                        BLACK,
                    ));
                }
                for (k, r) in self.runs.iter().enumerate() {
                    panel = panel.with(self.series(
                        k,
                        r.traj.col("t")?,
                        conv(r.traj.col(&format!("{p}{axis}"))?),
                    ));
                }
                panels.push(panel);
            }
        }
        figure(
            &out.join("compare_tracking.png"),
            (1600, 1400),
            &format!("{}: tracking", self.title),
            (4, 2),
            &panels,
            XL,
        )
    }

    /// Errors (leader tracking error, formation stretch) and the object's forces.
    fn errors_and_forces(&self, out: &Path) -> Result<[PathBuf; 2]> {
        let mut e_l = Panel::new("leader position error ‖p_l − p_l,ref‖", "error (m)");
        let mut e_f = Panel::new(
            "formation: UAV separation change ‖p_f − p_l‖ − d₀",
            "change (m)",
        );
        let mut fi = Panel::new("internal force in the beam (tension positive)", "force (N)");
        let mut fs = Panel::new("force sum error (F_z^l + F_z^f) − expected", "force (N)");
        for (k, r) in self.runs.iter().enumerate() {
            let tr = &r.traj;
            let t = tr.col("t")?;
            e_l = e_l.with(self.series(k, t, position_error(tr, "l_")?));
            e_f = e_f.with(self.series(k, t, separation_change(tr)?));
            fi = fi.with(self.series(k, t, tr.col("internal_force")?.to_vec()));
            let s = tr.col("force_sum_z")?;
            let e = tr.col("force_sum_expected_z")?;
            fs = fs.with(self.series(k, t, s.iter().zip(e).map(|(a, b)| a - b).collect()));
        }
        let errors = figure(
            &out.join("compare_errors.png"),
            (1200, 900),
            &format!("{}: errors", self.title),
            (2, 1),
            &[e_l, e_f],
            XL,
        )?;
        let forces = figure(
            &out.join("compare_forces.png"),
            (1200, 900),
            &format!("{}: object forces", self.title),
            (2, 1),
            &[fi, fs],
            XL,
        )?;
        Ok([errors, forces])
    }

    /// Rotors: the fastest rotor per period, with each run's saturation share in the legend.
    fn rotors(&self, out: &Path) -> Result<PathBuf> {
        let mut panels = Vec::new();
        for (p, who) in SIDES {
            let mut panel = Panel::new(format!("{who}: fastest rotor"), "rotor speed (rad/s)");
            for (k, r) in self.runs.iter().enumerate() {
                let tr = &r.traj;
                let sat = fraction_set(tr.col(&format!("{p}sat"))?);
                panel = panel.with(
                    Series::solid(
                        format!("{} (limited {:.1}%)", self.labels[k], 100.0 * sat),
                        tr.col("t")?,
                        max_rotor(tr, p)?,
                        Self::color(k),
                    )
                    .clipped(self.diverged[k]),
                );
            }
            panels.push(panel);
        }
        figure(
            &out.join("compare_rotors.png"),
            (1200, 900),
            &format!("{}: rotor speeds", self.title),
            (2, 1),
            &panels,
            XL,
        )
    }
}

#[cfg(test)]
mod tests {
    use super::super::draw::flag_intervals;
    use super::*;
    use uam_plant::trajectory::Trajectory;

    fn tmp(name: &str) -> tempfile::TempDir {
        tempfile::Builder::new()
            .prefix(&format!("uam-plot-{name}-"))
            .tempdir()
            .unwrap()
    }

    #[test]
    fn reads_by_header_and_reports_missing_column() {
        let d = tmp("hdr");
        let p = d.path().join("trajectory.csv");
        std::fs::write(&p, "t,extra,l_q1,l_q2\n0,1,0.5,0.25\n0.001,2,0.5,0.25\n").unwrap();
        let tr = Trajectory::read(&p).unwrap();
        assert_eq!(tr.len(), 2);
        assert_eq!(tr.col("extra").unwrap(), &[1.0, 2.0]);
        assert_eq!(tr.joints("l_"), 2);
        let e = tr.col("l_x").unwrap_err().to_string();
        assert!(e.ends_with("no column `l_x`"), "{e}");
        assert!(!e.contains('\n'));
    }

    #[test]
    fn bad_number_is_one_line_error() {
        let d = tmp("bad");
        let p = d.path().join("trajectory.csv");
        std::fs::write(&p, "t,a\n0,1\n0.001,abc\n").unwrap();
        let e = Trajectory::read(&p).unwrap_err().to_string();
        assert!(
            e.contains("line 3, column `a`: `abc` is not a number"),
            "{e}"
        );
        let e = Trajectory::read(&d.path().join("nope.csv"))
            .unwrap_err()
            .to_string();
        assert!(e.starts_with("cannot read"), "{e}");
    }

    #[test]
    fn intervals_merge_and_fraction() {
        let t: Vec<f64> = (0..10).map(|i| i as f64 * 0.1).collect();
        let f = [0., 1., 1., 0., 1., 0., 0., 0., 1., 1.];
        let iv = flag_intervals(&t, &f, 0.15);
        assert_eq!(iv.len(), 2);
        assert!((iv[0].0 - 0.1).abs() < 1e-12 && (iv[0].1 - 0.5).abs() < 1e-9);
        assert!((fraction_set(&f) - 0.5).abs() < 1e-12);
    }
}
