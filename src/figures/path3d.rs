//! The 3D path of both UAMs.

use std::path::{Path, PathBuf};

use anyhow::Result;
use plotters::prelude::*;

use super::draw::{
    finite_range, pe, segments, tick_formatter, BLUE_T, FONT, GRAY_T, ORANGE_T, P3, PALETTE,
};
use super::run::Run;
use super::Trajectory;
use plotters::coord::ranged3d::Cartesian3d;
use plotters::coord::types::RangedCoordf64;

/// The drawing area of [`path3d`]: world x, z (plotters' vertical) and y.
type Chart3<'a, 'b> = ChartContext<
    'a,
    BitMapBackend<'b>,
    Cartesian3d<RangedCoordf64, RangedCoordf64, RangedCoordf64>,
>;

/// The box drawn: x0, x1, y0, y1, z0, z1 (world, m).
type Bounds = (f64, f64, f64, f64, f64, f64);

/// Fig. 9: 3D path of both UAMs. plotters' 3D y axis is vertical, so world z is drawn on it.
pub(super) fn path3d(runs: &[&Run], path: &Path, title: &str) -> Result<PathBuf> {
    let (x0, x1, y0, y1, z0, z1) = bounds(runs)?;
    {
        let root = BitMapBackend::new(path, (1200, 1000)).into_drawing_area();
        pe(root.fill(&WHITE))?;
        let mut chart = pe(ChartBuilder::on(&root)
            .caption(title, (FONT, 24))
            .margin(20)
            .build_cartesian_3d(x0..x1, z0..z1, y0..y1))?;
        chart.with_projection(|mut pb| {
            pb.yaw = 0.6;
            pb.pitch = 0.35;
            pb.scale = 0.85;
            pb.into_matrix()
        });
        axes(&mut chart, (x0, x1, y0, y1, z0, z1))?;
        let single = runs.len() == 1;
        for (k, r) in runs.iter().enumerate() {
            paths(&mut chart, r, k, single)?;
            // The beam's span between the two UAVs at a few instants shows the formation.
            if single {
                formation(&mut chart, &r.traj)?;
            }
        }
        pe(chart
            .configure_series_labels()
            .position(SeriesLabelPosition::UpperRight)
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK.mix(0.4))
            .label_font((FONT, 15))
            .draw())?;
        pe(root.present())?;
    }
    Ok(path.to_path_buf())
}

/// Equal spans in x and y so the horizontal path is not distorted; z gets its own range
/// (at least 1 m) because the studies move far less vertically.
fn bounds(runs: &[&Run]) -> Result<Bounds> {
    let mut xs = Vec::new();
    let mut ys = Vec::new();
    let mut zs = Vec::new();
    for r in runs {
        for p in ["l_", "f_"] {
            xs.extend_from_slice(r.traj.col(&format!("{p}x"))?);
            ys.extend_from_slice(r.traj.col(&format!("{p}y"))?);
            zs.extend_from_slice(r.traj.col(&format!("{p}z"))?);
        }
    }
    let rx = finite_range(xs.into_iter()).unwrap_or((0.0, 1.0));
    let ry = finite_range(ys.into_iter()).unwrap_or((0.0, 1.0));
    let rz = finite_range(zs.into_iter()).unwrap_or((0.0, 1.0));
    let half = [rx, ry].iter().map(|r| r.1 - r.0).fold(0.5, f64::max) * 0.55;
    let half_z = ((rz.1 - rz.0) * 0.55).max(0.5);
    let mid = |r: (f64, f64)| (r.0 + r.1) / 2.0;
    let (cx, cy, cz) = (mid(rx), mid(ry), mid(rz));
    Ok((
        cx - half,
        cx + half,
        cy - half,
        cy + half,
        cz - half_z,
        cz + half_z,
    ))
}

/// The axes, their ticks and their names.
fn axes(chart: &mut Chart3, (x0, x1, y0, y1, z0, z1): Bounds) -> Result<()> {
    // About 10 ticks per axis (plotters' default count).
    let fx = tick_formatter((x1 - x0) / 10.0);
    let fy = tick_formatter((y1 - y0) / 10.0);
    let fz = tick_formatter((z1 - z0) / 10.0);
    pe(chart
        .configure_axes()
        .x_formatter(&fx)
        .y_formatter(&fz)
        .z_formatter(&fy)
        .label_style((FONT, 13))
        .light_grid_style(RGBColor(235, 235, 235))
        .bold_grid_style(RGBColor(200, 200, 200))
        .max_light_lines(3)
        .draw())?;
    // 3D axes have no descriptions in plotters: put the names beside the tick labels,
    // which for this view run along (x, z_min, y_max), (x_max, z_min, y) and (x_min, z, y_max).
    let lab = (FONT, 17).into_font().color(&BLACK);
    for (text, at, dx, dy) in [
        ("x (m)", ((x0 + x1) / 2.0, z0, y1), -60, 30),
        ("y (m)", (x1, z0, (y0 + y1) / 2.0), 40, 30),
        ("z (m)", (x0, z1, y1), -20, -30),
    ] {
        pe(chart.draw_series(std::iter::once(
            EmptyElement::at(at) + Text::new(text, (dx, dy), lab.clone()),
        )))?;
    }
    Ok(())
}

/// One UAM's path (`suffix` "r": its reference) as drawn points (x, z, y).
fn points(tr: &Trajectory, p: &str, suffix: &str) -> Result<Vec<P3>> {
    let x = tr.col(&format!("{p}x{suffix}"))?;
    let y = tr.col(&format!("{p}y{suffix}"))?;
    let z = tr.col(&format!("{p}z{suffix}"))?;
    // A few thousand points are plenty for a path drawn across ~1000 pixels.
    let stride = (tr.len() / 4000).max(1);
    Ok((0..tr.len())
        .step_by(stride)
        .filter(|&i| x[i].is_finite() && y[i].is_finite() && z[i].is_finite())
        .map(|i| (x[i], z[i], y[i]))
        .collect())
}

/// Run `k`'s leader and follower paths (and, for the first, the leader's reference).
fn paths(chart: &mut Chart3, r: &Run, k: usize, single: bool) -> Result<()> {
    let tr = &r.traj;
    let (cl, cf) = if single {
        (BLUE_T, ORANGE_T)
    } else {
        (PALETTE[k % PALETTE.len()], PALETTE[k % PALETTE.len()])
    };
    let tag = if single {
        String::new()
    } else {
        format!(" ({})", r.name)
    };
    if k == 0 {
        let style = ShapeStyle {
            color: BLACK.to_rgba(),
            filled: false,
            stroke_width: 1,
        };
        pe(chart.draw_series(DashedLineSeries::new(points(tr, "l_", "r")?, 6, 5, style)))?
            .label("leader reference")
            .legend(move |(x, y)| {
                PathElement::new(vec![(x, y), (x + 8, y), (x + 12, y), (x + 20, y)], style)
            });
    }
    let ls = ShapeStyle {
        color: cl.to_rgba(),
        filled: false,
        stroke_width: 2,
    };
    let fs = ShapeStyle {
        color: cf.mix(if single { 1.0 } else { 0.55 }),
        filled: false,
        stroke_width: 2,
    };
    pe(chart.draw_series(segments(&points(tr, "l_", "")?, ls)))?
        .label(format!("leader{tag}"))
        .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], ls));
    pe(chart.draw_series(segments(&points(tr, "f_", "")?, fs)))?
        .label(format!("follower{tag}"))
        .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], fs));
    Ok(())
}

/// The leader-follower line at 8 instants and the start points.
fn formation(chart: &mut Chart3, tr: &Trajectory) -> Result<()> {
    // Pairs at the same instant, both finite (a diverged tail may be NaN).
    let col = |name: &str| tr.col(name);
    let (lx, ly, lz) = (col("l_x")?, col("l_y")?, col("l_z")?);
    let (fx, fy, fz) = (col("f_x")?, col("f_y")?, col("f_z")?);
    let pairs: Vec<(P3, P3)> = (0..tr.len())
        .map(|i| ((lx[i], lz[i], ly[i]), (fx[i], fz[i], fy[i])))
        .filter(|(a, b)| [a.0, a.1, a.2, b.0, b.1, b.2].iter().all(|v| v.is_finite()))
        .collect();
    let Some(&first) = pairs.first() else {
        return Ok(());
    };
    let last = pairs[pairs.len() - 1];
    let every = (pairs.len() / 8).max(1);
    let beam = ShapeStyle {
        color: GRAY_T.mix(0.8),
        filled: false,
        stroke_width: 2,
    };
    pe(chart.draw_series(
        pairs
            .iter()
            .step_by(every)
            .chain(std::iter::once(&last))
            .map(|&(a, b)| PathElement::new(vec![a, b], beam)),
    ))?
    .label("leader–follower line (8 instants)")
    .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], beam));
    let start = ShapeStyle {
        color: BLACK.to_rgba(),
        filled: true,
        stroke_width: 1,
    };
    pe(chart.draw_series(
        [first.0, first.1]
            .into_iter()
            .map(|p| Circle::new(p, 5, start)),
    ))?
    .label("start")
    .legend(move |(x, y)| Circle::new((x + 10, y), 5, start));
    Ok(())
}

// ---------------------------------------------------------------------------------------------
// Several runs
