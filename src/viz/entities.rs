//! The entities of the 3D scene ([`super::scene`]): quadrotor body, rotor discs, arm links,
//! gripper, the gripper's wrench arrows and the beam, each in its own frame, and the Foxglove
//! primitives they are made of.

use foxglove::messages::{
    ArrowPrimitive, Color, CubePrimitive, CylinderPrimitive, Duration, Pose, Quaternion,
    SceneEntity, SpherePrimitive, TextPrimitive, Timestamp, Vector3 as FgVec3,
};
use nalgebra::{Unit, UnitQuaternion, Vector3};

/// Arrow length per newton of gripper force, m/N.
pub const FORCE_SCALE_M_PER_N: f64 = 0.05;
/// Arrow length per newton metre of gripper torque, m/(N m).
pub const TORQUE_SCALE_M_PER_NM: f64 = 0.5;

/// Rotor k's position in the body frame (plus configuration): with eq. (24),
/// `U2 = b(w4^2 - w2^2)` is the roll torque (rotor 4 at +y, 2 at -y) and
/// `U3 = b(w1^2 - w3^2)` the pitch torque (rotor 1 at -x, 3 at +x, since tau_y = -x F).
pub fn rotor_position(k: usize, arm: f64) -> Vector3<f64> {
    match k {
        0 => Vector3::new(-arm, 0.0, 0.0),
        1 => Vector3::new(0.0, -arm, 0.0),
        2 => Vector3::new(arm, 0.0, 0.0),
        _ => Vector3::new(0.0, arm, 0.0),
    }
}

/// Seconds and nanoseconds of an epoch time in ns.
pub(super) fn stamp(ns: u64) -> Option<Timestamp> {
    Some(Timestamp::new(
        (ns / 1_000_000_000) as u32,
        (ns % 1_000_000_000) as u32,
    ))
}

pub(super) fn v3(v: &Vector3<f64>) -> FgVec3 {
    FgVec3 {
        x: v.x,
        y: v.y,
        z: v.z,
    }
}

pub(super) fn quat(q: &UnitQuaternion<f64>) -> Quaternion {
    Quaternion {
        x: q.i,
        y: q.j,
        z: q.k,
        w: q.w,
    }
}

pub(super) fn pose(p: Vector3<f64>, q: UnitQuaternion<f64>) -> Option<Pose> {
    Some(Pose {
        position: Some(v3(&p)),
        orientation: Some(quat(&q)),
    })
}

pub(super) fn rgba(r: f64, g: f64, b: f64, a: f64) -> Option<Color> {
    Some(Color { r, g, b, a })
}

/// The rotation taking `from` onto `to` (unit or not); identity for a zero vector.
pub(super) fn align(from: Vector3<f64>, to: Vector3<f64>) -> UnitQuaternion<f64> {
    if to.norm() < 1e-12 {
        return UnitQuaternion::identity();
    }
    UnitQuaternion::rotation_between(&from, &to).unwrap_or_else(|| {
        // Antiparallel: half a turn about any axis normal to `from`.
        let n = from
            .cross(&Vector3::x())
            .try_normalize(1e-9)
            .unwrap_or(Vector3::y());
        UnitQuaternion::from_axis_angle(&Unit::new_normalize(n), std::f64::consts::PI)
    })
}

/// A cylinder from `a` to `b` in the entity's frame.
pub(super) fn rod(
    a: Vector3<f64>,
    b: Vector3<f64>,
    diameter: f64,
    color: Option<Color>,
) -> CylinderPrimitive {
    let d = b - a;
    CylinderPrimitive {
        pose: pose((a + b) / 2.0, align(Vector3::z(), d)),
        size: Some(FgVec3 {
            x: diameter,
            y: diameter,
            z: d.norm(),
        }),
        bottom_scale: 1.0,
        top_scale: 1.0,
        color,
    }
}

/// An empty entity in `frame` at `ns`, locked to its frame.
fn entity(ns: u64, frame: &str, id: &str) -> SceneEntity {
    SceneEntity {
        timestamp: stamp(ns),
        frame_id: frame.to_string(),
        id: id.to_string(),
        lifetime: Some(Duration::new(0, 0)),
        frame_locked: true,
        ..SceneEntity::default()
    }
}

/// A UAM's body: a flat box and two crossed arms.
pub(super) fn body(ns: u64, name: &str, [r, g, b]: [f64; 3], arm: f64) -> SceneEntity {
    let mut body = entity(ns, name, &format!("{name}/body"));
    body.cubes.push(CubePrimitive {
        pose: pose(Vector3::zeros(), UnitQuaternion::identity()),
        size: Some(FgVec3 {
            x: 0.3 * arm,
            y: 0.3 * arm,
            z: 0.06,
        }),
        color: rgba(r, g, b, 1.0),
    });
    for k in [0, 1] {
        body.cylinders.push(rod(
            rotor_position(k, arm),
            rotor_position(k + 2, arm),
            0.015,
            rgba(0.2, 0.2, 0.2, 1.0),
        ));
    }
    body
}

/// A rotor disc at each arm's tip whose colour goes from grey (stopped) to the UAM's colour
/// (at the speed limit `max`).
pub(super) fn rotors(
    ns: u64,
    name: &str,
    [r, g, b]: [f64; 3],
    arm: f64,
    speeds: &[f64; 4],
    max: f64,
) -> SceneEntity {
    let mut rotors = entity(ns, name, &format!("{name}/rotors"));
    for (k, speed) in speeds.iter().enumerate() {
        let c = rotor_position(k, arm);
        let f = (speed / max).clamp(0.0, 1.0);
        let mix = |x: f64| 0.6 * (1.0 - f) + x * f;
        rotors.cylinders.push(CylinderPrimitive {
            pose: pose(c + Vector3::new(0.0, 0.0, 0.03), UnitQuaternion::identity()),
            size: Some(FgVec3 {
                x: 0.8 * arm,
                y: 0.8 * arm,
                z: 0.01,
            }),
            bottom_scale: 1.0,
            top_scale: 1.0,
            color: rgba(mix(r), mix(g), mix(b), 0.6),
        });
    }
    rotors
}

/// Link `k` of a UAM's arm: a cylinder from its joint to `end` and a ball at the joint.
pub(super) fn link(ns: u64, name: &str, k: usize, end: Vector3<f64>) -> SceneEntity {
    let frame = format!("{name}/link{}", k + 1);
    let mut link = entity(ns, &frame, &frame);
    link.cylinders.push(rod(
        Vector3::zeros(),
        end,
        0.02,
        rgba(0.35, 0.35, 0.35, 1.0),
    ));
    link.spheres.push(SpherePrimitive {
        pose: pose(Vector3::zeros(), UnitQuaternion::identity()),
        size: Some(FgVec3 {
            x: 0.035,
            y: 0.035,
            z: 0.035,
        }),
        color: rgba(0.1, 0.1, 0.1, 1.0),
    });
    link
}

pub(super) fn gripper(ns: u64, name: &str, [r, g, b]: [f64; 3]) -> SceneEntity {
    let frame = format!("{name}/gripper");
    let mut gripper = entity(ns, &frame, &frame);
    gripper.spheres.push(SpherePrimitive {
        pose: pose(Vector3::zeros(), UnitQuaternion::identity()),
        size: Some(FgVec3 {
            x: 0.05,
            y: 0.05,
            z: 0.05,
        }),
        color: rgba(r, g, b, 1.0),
    });
    gripper
}

/// The wrench on the gripper (world axes, at the gripper `at`), arrows scaled in N and N m.
pub(super) fn wrench(
    ns: u64,
    name: &str,
    at: Vector3<f64>,
    force: [f64; 3],
    torque: [f64; 3],
) -> SceneEntity {
    let mut wrench = entity(ns, "world", &format!("{name}/wrench"));
    wrench.frame_locked = false;
    for (v, scale, color, label) in [
        (force, FORCE_SCALE_M_PER_N, rgba(0.85, 0.1, 0.1, 1.0), "N"),
        (
            torque,
            TORQUE_SCALE_M_PER_NM,
            rgba(0.5, 0.1, 0.7, 1.0),
            "N m",
        ),
    ] {
        let v = Vector3::from(v);
        let len = v.norm() * scale;
        if !len.is_finite() || len < 1e-4 {
            continue;
        }
        let head = (0.25 * len).min(0.06);
        wrench.arrows.push(ArrowPrimitive {
            pose: pose(at, align(Vector3::x(), v)),
            shaft_length: (len - head).max(0.0),
            shaft_diameter: 0.012,
            head_length: head,
            head_diameter: 0.03,
            color,
        });
        if label == "N" {
            wrench.texts.push(TextPrimitive {
                pose: pose(at + v * scale, UnitQuaternion::identity()),
                billboard: true,
                font_size: 14.0,
                scale_invariant: true,
                color,
                text: format!("{:.1} {label}", v.norm()),
            });
        }
    }
    wrench
}

/// The beam: a box of its length and (at least 2 cm) section, in the beam's frame.
pub(super) fn beam(ns: u64, length: f64, section: f64) -> SceneEntity {
    let mut beam = entity(ns, "beam", "beam");
    let side = section.max(0.02);
    beam.cubes.push(CubePrimitive {
        pose: pose(Vector3::zeros(), UnitQuaternion::identity()),
        size: Some(FgVec3 {
            x: length,
            y: side,
            z: side,
        }),
        color: rgba(0.55, 0.4, 0.25, 1.0),
    });
    beam
}
