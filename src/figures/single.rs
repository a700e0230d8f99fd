//! The figures of one run (tracking, wrench, object, rotors, joints, and the estimator's
//! error when the controllers fly on an estimate).

use std::path::{Path, PathBuf};

use anyhow::Result;
use plotters::prelude::*;
use uam_plant::trajectory::Trajectory;

use super::draw::{
    figure, flag_intervals, fraction_set, Panel, Series, Spans, BLUE_T, GRAY_T, ORANGE_T, PALETTE,
    PURPLE_T, RED_T, XYZ,
};
use super::path3d::path3d;
use super::run::Run;

pub(super) const SIDES: [(&str, &str); 2] = [("l_", "leader"), ("f_", "follower")];

pub(super) fn deg(v: &[f64]) -> Vec<f64> {
    v.iter().map(|x| x.to_degrees()).collect()
}

/// Separation of the two UAVs minus its initial value (m): how much the formation stretched.
pub(super) fn separation_change(tr: &Trajectory) -> Result<Vec<f64>> {
    let l = [tr.col("l_x")?, tr.col("l_y")?, tr.col("l_z")?];
    let f = [tr.col("f_x")?, tr.col("f_y")?, tr.col("f_z")?];
    let d: Vec<f64> = (0..tr.len())
        .map(|i| {
            ((f[0][i] - l[0][i]).powi(2)
                + (f[1][i] - l[1][i]).powi(2)
                + (f[2][i] - l[2][i]).powi(2))
            .sqrt()
        })
        .collect();
    let d0 = d.first().copied().unwrap_or(0.0);
    Ok(d.iter().map(|x| x - d0).collect())
}

/// ‖p − p_ref‖ for one UAV (m).
pub(super) fn position_error(tr: &Trajectory, p: &str) -> Result<Vec<f64>> {
    let a = [
        tr.col(&format!("{p}x"))?,
        tr.col(&format!("{p}y"))?,
        tr.col(&format!("{p}z"))?,
    ];
    let r = [
        tr.col(&format!("{p}xr"))?,
        tr.col(&format!("{p}yr"))?,
        tr.col(&format!("{p}zr"))?,
    ];
    Ok((0..tr.len())
        .map(|i| {
            ((a[0][i] - r[0][i]).powi(2)
                + (a[1][i] - r[1][i]).powi(2)
                + (a[2][i] - r[2][i]).powi(2))
            .sqrt()
        })
        .collect())
}

pub(super) fn max_rotor(tr: &Trajectory, p: &str) -> Result<Vec<f64>> {
    let r = (1..=4)
        .map(|i| tr.col(&format!("{p}rotor{i}")))
        .collect::<Result<Vec<_>>>()?;
    Ok((0..tr.len())
        .map(|i| r.iter().map(|c| c[i]).fold(f64::NEG_INFINITY, f64::max))
        .collect())
}

// ---------------------------------------------------------------------------------------------
// One run

/// The x-axis label of every time plot.
const XL: &str = "time (s)";

/// Every figure of one run: tracking per UAM, the 3D path, the gripper wrench, the object,
/// the rotors and the joints.
pub(super) fn plot_single(run: &Run, out: &Path) -> Result<Vec<PathBuf>> {
    let tr = &run.traj;
    let title = run.title();
    let mut written = Vec::new();
    for (p, who) in SIDES {
        written.push(tracking(tr, &title, out, p, who)?);
    }
    written.push(path3d(
        &[run],
        &out.join("path3d.png"),
        &format!("{title}: 3D path of both UAMs"),
    )?);
    written.push(wrench(tr, &title, out)?);
    written.push(object(tr, &title, out)?);
    written.push(rotors(tr, &title, out)?);
    written.push(joints(tr, &title, out)?);
    if tr.has("l_est_pos") {
        written.push(estimator(tr, &title, out)?);
    }
    Ok(written)
}

/// Figs. 7/8: reference vs response per axis.
fn tracking(tr: &Trajectory, title: &str, out: &Path, p: &str, who: &str) -> Result<PathBuf> {
    let t = tr.col("t")?;
    let mut panels = Vec::new();
    for (axis, unit) in [("x", "m"), ("y", "m"), ("z", "m")] {
        panels.push(
            Panel::new(format!("{who} {axis}"), format!("{axis} ({unit})"))
                .with(Series::dashed(
                    "reference",
                    t,
                    tr.col(&format!("{p}{axis}r"))?.to_vec(),
                    BLACK,
                ))
                .with(Series::solid(
                    "response",
                    t,
                    tr.col(&format!("{p}{axis}"))?.to_vec(),
                    BLUE_T,
                )),
        );
    }
    panels.push(
        Panel::new(format!("{who} yaw"), "yaw (deg)")
            .with(Series::dashed(
                "reference",
                t,
                deg(tr.col(&format!("{p}yawr"))?),
                BLACK,
            ))
            .with(Series::solid(
                "response",
                t,
                deg(tr.col(&format!("{p}yaw"))?),
                BLUE_T,
            )),
    );
    let path = out.join(format!("tracking_{who}.png"));
    figure(
        &path,
        (1200, 1300),
        &format!("{title}: {who} reference vs response"),
        (4, 1),
        &panels,
        XL,
    )
}

/// Figs. 10/11: gripper wrench (force on the gripper by the object, world frame).
fn wrench(tr: &Trajectory, title: &str, out: &Path) -> Result<PathBuf> {
    let t = tr.col("t")?;
    let mut panels = Vec::new();
    for (kind, comps, unit, name) in [
        ("f", ["fx", "fy", "fz"], "N", "force"),
        ("t", ["tx", "ty", "tz"], "N m", "torque"),
    ] {
        for (p, who) in SIDES {
            let mut panel = Panel::new(format!("{who} gripper {name}"), format!("{name} ({unit})"));
            for ((comp, axis), color) in comps.iter().zip(["x", "y", "z"]).zip(XYZ) {
                panel = panel.with(Series::solid(
                    format!("{kind}_{axis}"),
                    t,
                    tr.col(&format!("{p}{comp}"))?.to_vec(),
                    color,
                ));
            }
            panels.push(panel);
        }
    }
    let path = out.join("wrench.png");
    figure(
        &path,
        (1500, 1000),
        &format!("{title}: wrench on the grippers by the object (world)"),
        (2, 2),
        &panels,
        XL,
    )
}

/// Object: Fig. 11's force-sum check, internal force, formation stretch.
fn object(tr: &Trajectory, title: &str, out: &Path) -> Result<PathBuf> {
    let t = tr.col("t")?;
    let panels = vec![
        Panel::new("force sum check: F_z^l + F_z^f", "force (N)")
            .with(Series::solid(
                "measured F_z^l + F_z^f",
                t,
                tr.col("force_sum_z")?.to_vec(),
                BLUE_T,
            ))
            .with(Series::dashed(
                "expected",
                t,
                tr.col("force_sum_expected_z")?.to_vec(),
                BLACK,
            )),
        Panel::new("internal force in the beam (tension positive)", "force (N)").with(
            Series::solid(
                "internal force",
                t,
                tr.col("internal_force")?.to_vec(),
                PURPLE_T,
            ),
        ),
        Panel::new(
            "formation: UAV separation change ‖p_f − p_l‖ − d₀",
            "change (m)",
        )
        .with(Series::solid(
            "separation change",
            t,
            separation_change(tr)?,
            ORANGE_T,
        )),
    ];
    let path = out.join("object.png");
    figure(
        &path,
        (1200, 1100),
        &format!("{title}: object forces and formation"),
        (3, 1),
        &panels,
        XL,
    )
}

/// Rotor speeds with mixer saturation and failsafe shaded.
fn rotors(tr: &Trajectory, title: &str, out: &Path) -> Result<PathBuf> {
    let t = tr.col("t")?;
    let mut panels = Vec::new();
    for (p, who) in SIDES {
        let sat = tr.col(&format!("{p}sat"))?;
        let fs = tr.col(&format!("{p}failsafe"))?;
        let merge = (t[t.len() - 1] - t[0]) * 0.002;
        let mut panel = Panel::new(
            format!(
                "{who} rotor speeds (mixer limited in {:.1}% of periods)",
                100.0 * fraction_set(sat)
            ),
            "rotor speed (rad/s)",
        );
        for i in 1..=4 {
            panel = panel.with(Series::solid(
                format!("rotor {i}"),
                t,
                tr.col(&format!("{p}rotor{i}"))?.to_vec(),
                PALETTE[i - 1],
            ));
        }
        panel.spans.push(Spans {
            label: "mixer limited".into(),
            color: RED_T,
            intervals: flag_intervals(t, sat, merge),
        });
        panel.spans.push(Spans {
            label: "failsafe".into(),
            color: GRAY_T,
            intervals: flag_intervals(t, fs, merge),
        });
        panels.push(panel);
    }
    let path = out.join("rotors.png");
    figure(
        &path,
        (1200, 900),
        &format!("{title}: rotor speeds"),
        (2, 1),
        &panels,
        XL,
    )
}

/// The estimate the controllers fly on against the truth (runs on raw sensor samples).
fn estimator(tr: &Trajectory, title: &str, out: &Path) -> Result<PathBuf> {
    let t = tr.col("t")?;
    let mut panels = Vec::new();
    for (name, unit, scale) in [
        ("est_pos", "position error (mm)", 1e3),
        ("est_vel", "velocity error (cm/s)", 1e2),
        (
            "est_att",
            "attitude error (deg)",
            180.0 / std::f64::consts::PI,
        ),
    ] {
        let mut panel = Panel::new(unit.replace(" (", " of the estimate (").to_string(), unit);
        for ((p, who), color) in SIDES.iter().zip([BLUE_T, ORANGE_T]) {
            let v = tr.col(&format!("{p}{name}"))?.iter().map(|x| x * scale);
            panel = panel.with(Series::solid(*who, t, v.collect(), color));
        }
        panels.push(panel);
    }
    let path = out.join("estimator.png");
    figure(
        &path,
        (1200, 1100),
        &format!("{title}: estimator error against the true state"),
        (3, 1),
        &panels,
        XL,
    )
}

/// Joint angles.
fn joints(tr: &Trajectory, title: &str, out: &Path) -> Result<PathBuf> {
    let t = tr.col("t")?;
    let mut panels = Vec::new();
    for (p, who) in SIDES {
        let mut panel = Panel::new(format!("{who} arm joints"), "joint angle (deg)");
        for i in 1..=tr.joints(p) {
            panel = panel.with(Series::solid(
                format!("q{i}"),
                t,
                deg(tr.col(&format!("{p}q{i}"))?),
                PALETTE[(i - 1) % PALETTE.len()],
            ));
        }
        panels.push(panel);
    }
    let path = out.join("joints.png");
    figure(
        &path,
        (1200, 900),
        &format!("{title}: arm joint angles"),
        (2, 1),
        &panels,
        XL,
    )
}
