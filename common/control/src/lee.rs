//! Lee's geometric tracking controller on SE(3) (paper ref. [41]), in acceleration form:
//! position gains are per unit mass and attitude gains per unit inertia, so one function
//! serves the follower (the gains of docs/MODEL.md) and the RotorS baseline (its gains divided by
//! mass and inertia, which is what RotorS' lee_position_controller does internally).

use nalgebra::{Matrix3, Vector3};

use super::Measured;
use uam_model::G;

#[derive(Debug, Clone, Copy)]
pub struct LeeGains {
    pub kx: Vector3<f64>,
    pub kv: Vector3<f64>,
    pub kr: Vector3<f64>,
    pub kw: Vector3<f64>,
    pub max_tilt: f64,
}

#[derive(Debug, Clone, Copy)]
pub struct LeeOutput {
    /// U1, N: the desired force projected on the current thrust axis.
    pub thrust: f64,
    /// Body torque, N m.
    pub torque: Vector3<f64>,
    /// The commanded world acceleration and body angular acceleration (for the arm's RNE).
    pub acc: Vector3<f64>,
    pub omega_dot: Vector3<f64>,
}

fn vee(m: &Matrix3<f64>) -> Vector3<f64> {
    Vector3::new(m[(2, 1)], m[(0, 2)], m[(1, 0)])
}

/// One step of the controller. `mass`, `inertia`: the model it assumes; `extra_force`: a world
/// force to add to the desired thrust vector (the follower's tared load share).
#[allow(clippy::too_many_arguments)]
pub fn lee(
    g: &LeeGains,
    mass: f64,
    inertia: &Matrix3<f64>,
    m: &Measured,
    p_d: &Vector3<f64>,
    v_d: &Vector3<f64>,
    a_d: &Vector3<f64>,
    yaw_d: f64,
    yaw_rate_d: f64,
    extra_force: &Vector3<f64>,
) -> LeeOutput {
    let ex = m.position - p_d;
    let ev = m.velocity - v_d;
    let acc = -g.kx.component_mul(&ex) - g.kv.component_mul(&ev) + a_d;
    let mut f = (acc + Vector3::new(0.0, 0.0, G)) * mass + extra_force;
    // Tilt limit: keep the thrust axis within max_tilt of vertical.
    let horiz = (f.x * f.x + f.y * f.y).sqrt();
    let fz = f.z.max(1e-3);
    let max_h = fz * g.max_tilt.tan();
    if horiz > max_h {
        f.x *= max_h / horiz;
        f.y *= max_h / horiz;
    }
    f.z = fz;
    let r = m.attitude.to_rotation_matrix().into_inner();
    let b3 = f.normalize();
    let b1c = Vector3::new(yaw_d.cos(), yaw_d.sin(), 0.0);
    let b2 = b3.cross(&b1c).normalize();
    let b1 = b2.cross(&b3);
    let rd = Matrix3::from_columns(&[b1, b2, b3]);
    let e_r = vee(&(rd.transpose() * r - r.transpose() * rd)) * 0.5;
    let omega_d = r.transpose() * rd * Vector3::new(0.0, 0.0, yaw_rate_d);
    let e_w = m.omega - omega_d;
    let omega_dot = -g.kr.component_mul(&e_r) - g.kw.component_mul(&e_w);
    let torque = inertia * omega_dot + m.omega.cross(&(inertia * m.omega));
    LeeOutput {
        thrust: f.dot(&r.column(2)),
        torque,
        acc: f / mass - Vector3::new(0.0, 0.0, G),
        omega_dot,
    }
}
