//! The Foxglove 3D panel's content drawn by our own plotting: the `foxglove.SceneUpdate` and
//! `foxglove.FrameTransforms` that the MCAP holds for one instant of a run, each entity placed
//! through the frame tree, its primitives (cubes, cylinders, spheres, arrows) turned into
//! shaded polygons and painted far to near in an orthographic view. The image shows exactly
//! what a viewer would be given; it is not a screenshot of Foxglove.

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use foxglove::messages::{Color, FrameTransforms, Pose, SceneUpdate};
use nalgebra::{Isometry3, Point3, Quaternion, Translation3, UnitQuaternion, Vector3};
use plotters::prelude::*;
use plotters::style::Color as _;

use super::draw::{pe, FONT};
use crate::mcap_log::header;
use crate::viz::scene::{SceneBuilder, FORCE_SCALE_M_PER_N};
use crate::viz::{RowLayout, Sample};
use uam_model::params::Params;
use uam_plant::trajectory::Trajectory;

struct Face {
    pts: Vec<Point3<f64>>,
    rgb: [f64; 3],
    alpha: f64,
}

fn iso(pose: &Option<Pose>) -> Isometry3<f64> {
    let Some(p) = pose else {
        return Isometry3::identity();
    };
    let t = p.position.unwrap_or_default();
    let q = p.orientation.unwrap_or(foxglove::messages::Quaternion {
        x: 0.0,
        y: 0.0,
        z: 0.0,
        w: 1.0,
    });
    Isometry3::from_parts(
        Translation3::new(t.x, t.y, t.z),
        UnitQuaternion::from_quaternion(Quaternion::new(q.w, q.x, q.y, q.z)),
    )
}

/// World pose of every frame of the tree.
fn world_poses(tf: &FrameTransforms) -> HashMap<String, Isometry3<f64>> {
    let mut out: HashMap<String, Isometry3<f64>> = HashMap::new();
    out.insert("world".into(), Isometry3::identity());
    // Parents come before children in our messages; a few passes cover any order.
    for _ in 0..tf.transforms.len() {
        for t in &tf.transforms {
            if let Some(parent) = out.get(&t.parent_frame_id).copied() {
                let local = Isometry3::from_parts(
                    Translation3::from(
                        t.translation
                            .map_or(Vector3::zeros(), |v| Vector3::new(v.x, v.y, v.z)),
                    ),
                    t.rotation.map_or(UnitQuaternion::identity(), |q| {
                        UnitQuaternion::from_quaternion(Quaternion::new(q.w, q.x, q.y, q.z))
                    }),
                );
                out.insert(t.child_frame_id.clone(), parent * local);
            }
        }
    }
    out
}

fn rgba(c: &Option<Color>) -> ([f64; 3], f64) {
    c.map_or(([0.5; 3], 1.0), |c| ([c.r, c.g, c.b], c.a))
}

/// A prism of `sides` sides along local z, height `h`, radii `r0` (bottom) and `r1` (top),
/// centred on the origin, ellipse axes `sx`, `sy` (the cylinder's diameters).
fn prism(
    m: &Isometry3<f64>,
    sx: f64,
    sy: f64,
    h: f64,
    r0: f64,
    r1: f64,
    c: ([f64; 3], f64),
) -> Vec<Face> {
    let sides = 16;
    let ring = |z: f64, r: f64| -> Vec<Point3<f64>> {
        (0..sides)
            .map(|k| {
                let a = std::f64::consts::TAU * k as f64 / sides as f64;
                m * Point3::new(0.5 * sx * r * a.cos(), 0.5 * sy * r * a.sin(), z)
            })
            .collect()
    };
    let (bot, top) = (ring(-h / 2.0, r0), ring(h / 2.0, r1));
    let mut f: Vec<Face> = (0..sides)
        .map(|k| {
            let n = (k + 1) % sides;
            Face {
                pts: vec![bot[k], bot[n], top[n], top[k]],
                rgb: c.0,
                alpha: c.1,
            }
        })
        .collect();
    f.push(Face {
        pts: bot,
        rgb: c.0,
        alpha: c.1,
    });
    f.push(Face {
        pts: top,
        rgb: c.0,
        alpha: c.1,
    });
    f
}

fn cube(m: &Isometry3<f64>, s: Vector3<f64>, c: ([f64; 3], f64)) -> Vec<Face> {
    let h = s / 2.0;
    let p = |x: f64, y: f64, z: f64| m * Point3::new(x * h.x, y * h.y, z * h.z);
    let quads = [
        [
            (-1., -1., -1.),
            (1., -1., -1.),
            (1., 1., -1.),
            (-1., 1., -1.),
        ],
        [(-1., -1., 1.), (1., -1., 1.), (1., 1., 1.), (-1., 1., 1.)],
        [
            (-1., -1., -1.),
            (1., -1., -1.),
            (1., -1., 1.),
            (-1., -1., 1.),
        ],
        [(-1., 1., -1.), (1., 1., -1.), (1., 1., 1.), (-1., 1., 1.)],
        [
            (-1., -1., -1.),
            (-1., 1., -1.),
            (-1., 1., 1.),
            (-1., -1., 1.),
        ],
        [(1., -1., -1.), (1., 1., -1.), (1., 1., 1.), (1., -1., 1.)],
    ];
    quads
        .iter()
        .map(|q| Face {
            pts: q.iter().map(|&(x, y, z)| p(x, y, z)).collect(),
            rgb: c.0,
            alpha: c.1,
        })
        .collect()
}

/// Every primitive of the scene as faces in the world frame, and the texts' anchors.
fn faces(
    scene: &SceneUpdate,
    poses: &HashMap<String, Isometry3<f64>>,
) -> (Vec<Face>, Vec<(Point3<f64>, String)>) {
    let (mut out, mut texts) = (Vec::new(), Vec::new());
    let turn_x_to_z = UnitQuaternion::rotation_between(&Vector3::z(), &Vector3::x()).unwrap();
    for e in &scene.entities {
        let Some(frame) = poses.get(&e.frame_id) else {
            continue;
        };
        for c in &e.cubes {
            let s = c.size.unwrap_or_default();
            out.extend(cube(
                &(frame * iso(&c.pose)),
                Vector3::new(s.x, s.y, s.z),
                rgba(&c.color),
            ));
        }
        for c in &e.cylinders {
            let s = c.size.unwrap_or_default();
            let m = frame * iso(&c.pose);
            out.extend(prism(
                &m,
                s.x,
                s.y,
                s.z,
                c.bottom_scale,
                c.top_scale,
                rgba(&c.color),
            ));
        }
        for s in &e.spheres {
            let d = s.size.map_or(0.05, |v| v.x);
            let m = frame * iso(&s.pose);
            // A sphere as three crossed discs reads as round from any side.
            for r in [
                UnitQuaternion::identity(),
                UnitQuaternion::from_euler_angles(std::f64::consts::FRAC_PI_2, 0.0, 0.0),
                UnitQuaternion::from_euler_angles(0.0, std::f64::consts::FRAC_PI_2, 0.0),
            ] {
                let m = m * Isometry3::from_parts(Translation3::identity(), r);
                out.extend(prism(&m, d, d, 1e-3, 1.0, 1.0, rgba(&s.color)));
            }
        }
        for a in &e.arrows {
            // Arrows point along their local x; prisms run along z.
            let m = frame * iso(&a.pose);
            let shaft = m * Isometry3::from_parts(
                Translation3::new(a.shaft_length / 2.0, 0.0, 0.0),
                turn_x_to_z,
            );
            let d = a.shaft_diameter;
            out.extend(prism(
                &shaft,
                d,
                d,
                a.shaft_length,
                1.0,
                1.0,
                rgba(&a.color),
            ));
            let head = m * Isometry3::from_parts(
                Translation3::new(a.shaft_length + a.head_length / 2.0, 0.0, 0.0),
                turn_x_to_z,
            );
            let hd = a.head_diameter;
            out.extend(prism(
                &head,
                hd,
                hd,
                a.head_length,
                1.0,
                0.02,
                rgba(&a.color),
            ));
        }
        for t in &e.texts {
            texts.push((frame * iso(&t.pose) * Point3::origin(), t.text.clone()));
        }
    }
    (out, texts)
}

/// Draws the scene of the row nearest `t` s of the run in `dir` into `out`.
pub fn scene_png(dir: &Path, p: &Params, t: f64, out: &Path) -> Result<PathBuf> {
    super::ensure_font()?;
    let s = sample_at(dir, t)?;
    let mut b = SceneBuilder::new(p);
    let tf = b.transforms(&s, 0);
    let mut scene = b.fixed(0);
    scene.entities.extend(b.scene(&s, 0).entities);
    let poses = world_poses(&tf);
    let (mut faces, texts) = faces(&scene, &poses);
    let cam = Camera::new(Vector3::from(s.beam_position));
    faces.sort_by(|a, b| cam.depth(a).total_cmp(&cam.depth(b)));
    let path = out.to_path_buf();
    paint(&path, &cam, &faces, &texts, s.t)?;
    Ok(path)
}

/// The trajectory row of the run in `dir` nearest `t` s, decoded.
fn sample_at(dir: &Path, t: f64) -> Result<Sample> {
    let csv = dir.join("trajectory.csv");
    let tr = Trajectory::read(&csv)?;
    anyhow::ensure!(!tr.is_empty(), "{}: no data rows", csv.display());
    let names = header(&csv)?;
    let layout = RowLayout::new(&names, &csv.display().to_string())?;
    let times = tr.col("t")?;
    let i = (0..tr.len())
        .min_by(|&a, &b| (times[a] - t).abs().total_cmp(&(times[b] - t).abs()))
        .unwrap_or(0);
    let row = names
        .iter()
        .map(|n| tr.col(n).map(|c| c[i]))
        .collect::<Result<Vec<_>>>()?;
    Ok(layout.sample(&row))
}

/// Orthographic camera: azimuth and elevation of the eye, looking at the beam's centre.
struct Camera {
    eye: Vector3<f64>,
    right: Vector3<f64>,
    up: Vector3<f64>,
    centre: Vector3<f64>,
    w: i32,
    h: i32,
    scale: f64,
}

impl Camera {
    fn new(centre: Vector3<f64>) -> Camera {
        let (az, el) = (35f64.to_radians(), 25f64.to_radians());
        let eye = Vector3::new(el.cos() * az.cos(), el.cos() * az.sin(), el.sin());
        let right = Vector3::new(-az.sin(), az.cos(), 0.0);
        let up = eye.cross(&right) * -1.0;
        let up = if up.z < 0.0 { -up } else { up };
        Camera {
            eye,
            right,
            up,
            centre,
            w: 1200,
            h: 900,
            scale: 560.0,
        }
    }

    /// A world point's pixel.
    fn px(&self, q: &Point3<f64>) -> (i32, i32) {
        let d = q.coords - self.centre;
        (
            (self.w as f64 / 2.0 + d.dot(&self.right) * self.scale) as i32,
            (self.h as f64 * 0.55 - d.dot(&self.up) * self.scale) as i32,
        )
    }

    /// A face's mean distance towards the eye (faces are painted far to near).
    fn depth(&self, f: &Face) -> f64 {
        f.pts
            .iter()
            .map(|q| (q.coords - self.centre).dot(&self.eye))
            .sum::<f64>()
            / f.pts.len() as f64
    }
}

/// The picture: a grid for scale, the faces far to near with a fixed light, the labels, the
/// title and the legend line.
fn paint(
    path: &Path,
    cam: &Camera,
    faces: &[Face],
    texts: &[(Point3<f64>, String)],
    t: f64,
) -> Result<()> {
    let light = Vector3::new(0.3, -0.4, 0.87).normalize();
    let root = BitMapBackend::new(path, (cam.w as u32, cam.h as u32)).into_drawing_area();
    pe(root.fill(&WHITE))?;
    // A 2 m square grid of 0.25 m on the horizontal plane 0.35 m below the beam, for scale.
    let centre = cam.centre;
    let gz = centre.z - 0.35;
    for k in -4..=4 {
        let o = k as f64 * 0.25;
        for (a, bq) in [
            (
                Point3::new(centre.x + o, centre.y - 1.0, gz),
                Point3::new(centre.x + o, centre.y + 1.0, gz),
            ),
            (
                Point3::new(centre.x - 1.0, centre.y + o, gz),
                Point3::new(centre.x + 1.0, centre.y + o, gz),
            ),
        ] {
            pe(root.draw(&PathElement::new(
                vec![cam.px(&a), cam.px(&bq)],
                RGBColor(220, 220, 230),
            )))?;
        }
    }
    for f in faces {
        let n = (f.pts[1] - f.pts[0]).cross(&(f.pts[2] - f.pts[0]));
        let lit = n
            .try_normalize(1e-12)
            .map_or(0.8, |n| 0.6 + 0.4 * n.dot(&light).abs());
        let c = f.rgb.map(|v| (v * lit * 255.0).clamp(0.0, 255.0) as u8);
        let pts: Vec<(i32, i32)> = f.pts.iter().map(|q| cam.px(q)).collect();
        pe(root.draw(&Polygon::new(
            pts,
            RGBColor(c[0], c[1], c[2]).mix(f.alpha.max(0.35)).filled(),
        )))?;
    }
    for (q, text) in texts {
        let (x, y) = cam.px(q);
        pe(root.draw(&Text::new(
            text.clone(),
            (x + 6, y - 6),
            (FONT, 20).into_font(),
        )))?;
    }
    let title = format!(
        "3D scene at t = {t:.2} s (the /scene and /tf messages of run.mcap, drawn by uam plot --scene-at)"
    );
    pe(root.draw(&Text::new(title, (20, 20), (FONT, 22).into_font())))?;
    let note = format!(
        "blue: leader, orange: follower; red arrows: gripper force, {:.0} cm per N; purple: torque; rotor discs shade with speed",
        FORCE_SCALE_M_PER_N * 100.0
    );
    pe(root.draw(&Text::new(note, (20, cam.h - 36), (FONT, 18).into_font())))?;
    pe(root.present()).with_context(|| path.display().to_string())?;
    Ok(())
}
