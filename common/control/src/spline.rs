//! The smoothing of a timed path, written once for the two paths that use it: a
//! `--trajectory` file ([`crate::waypoints`]) and a timed path given at run time
//! ([`crate::timed_path`], fixed capacity). Per axis (x, y, z, yaw), a clamped C2 cubic spline
//! through the knots gives each knot a velocity and an acceleration; each segment is then the
//! quintic Hermite polynomial matching them at its two knots, with the acceleration at the
//! first and last knot set to zero. Nothing here allocates: the callers own the storage.

use nalgebra::Vector3;

use crate::reference::Reference;
use crate::waypoints::Waypoint;

/// Quintic coefficients of one segment on one axis, in the local time tau = t - t_start.
pub type Quintic = [f64; 6];

/// One knot's working row of [`fill_segments`].
pub type WorkRow = [f64; 8];

// The columns of a work row: time, value, knot velocity and acceleration, and the
// tridiagonal system (sub M[i-1] + diag M[i] + sup M[i+1] = rhs).
const T: usize = 0;
const Y: usize = 1;
const V: usize = 2;
const M: usize = 3;
const DIAG: usize = 4;
const SUP: usize = 5;
const SUB: usize = 6;
const RHS: usize = 7;

/// Position, velocity and acceleration of one axis at local time `tau`.
pub fn eval(c: &Quintic, tau: f64) -> (f64, f64, f64) {
    let p = c[0] + tau * (c[1] + tau * (c[2] + tau * (c[3] + tau * (c[4] + tau * c[5]))));
    let v = c[1] + tau * (2.0 * c[2] + tau * (3.0 * c[3] + tau * (4.0 * c[4] + tau * 5.0 * c[5])));
    let a = 2.0 * c[2] + tau * (6.0 * c[3] + tau * (12.0 * c[4] + tau * 20.0 * c[5]));
    (p, v, a)
}

/// The quintic on [0, h] with position, velocity, acceleration (p0, v0, a0) at 0 and
/// (p1, v1, a1) at h.
fn hermite5(h: f64, (p0, v0, a0): (f64, f64, f64), (p1, v1, a1): (f64, f64, f64)) -> Quintic {
    let (h2, h3) = (h * h, h * h * h);
    let dp = p1 - p0;
    [
        p0,
        v0,
        0.5 * a0,
        (20.0 * dp - (8.0 * v1 + 12.0 * v0) * h - (3.0 * a0 - a1) * h2) / (2.0 * h3),
        (-30.0 * dp + (14.0 * v1 + 16.0 * v0) * h + (3.0 * a0 - 2.0 * a1) * h2) / (2.0 * h3 * h),
        (12.0 * dp - 6.0 * (v1 + v0) * h + (a1 - a0) * h2) / (2.0 * h3 * h2),
    ]
}

fn step(w: &[WorkRow], i: usize) -> f64 {
    w[i + 1][T] - w[i][T]
}

fn slope(w: &[WorkRow], i: usize) -> f64 {
    (w[i + 1][Y] - w[i][Y]) / step(w, i)
}

/// Knot velocities (V) and accelerations (M) of the clamped cubic spline (zero end
/// velocities) through the rows' (T, Y) (Thomas algorithm on the second derivatives).
fn clamped_spline(w: &mut [WorkRow]) {
    let n = w.len() - 1;
    for r in w.iter_mut() {
        r[V] = 0.0;
        r[SUB] = 0.0;
        r[SUP] = 0.0;
    }
    let (h0, s0) = (step(w, 0), slope(w, 0));
    w[0][DIAG] = 2.0 * h0;
    w[0][SUP] = h0;
    w[0][RHS] = 6.0 * s0;
    for i in 1..n {
        let (ha, hb) = (step(w, i - 1), step(w, i));
        let rhs = 6.0 * (slope(w, i) - slope(w, i - 1));
        w[i][SUB] = ha;
        w[i][DIAG] = 2.0 * (ha + hb);
        w[i][SUP] = hb;
        w[i][RHS] = rhs;
    }
    let (hn, sn) = (step(w, n - 1), slope(w, n - 1));
    w[n][SUB] = hn;
    w[n][DIAG] = 2.0 * hn;
    w[n][RHS] = -6.0 * sn;
    for i in 1..=n {
        let k = w[i][SUB] / w[i - 1][DIAG];
        w[i][DIAG] -= k * w[i - 1][SUP];
        w[i][RHS] -= k * w[i - 1][RHS];
    }
    w[n][M] = w[n][RHS] / w[n][DIAG];
    for i in (0..n).rev() {
        w[i][M] = (w[i][RHS] - w[i][SUP] * w[i + 1][M]) / w[i][DIAG];
    }
    for i in 1..n {
        let v = slope(w, i) - step(w, i) * (2.0 * w[i][M] + w[i + 1][M]) / 6.0;
        w[i][V] = v;
    }
}

/// The segments through `knots` (at least two, times increasing): `segments` and `work` hold
/// at least one entry per segment and per knot.
pub fn fill_segments(knots: &[Waypoint], segments: &mut [[Quintic; 4]], work: &mut [WorkRow]) {
    let n = knots.len() - 1;
    let w = &mut work[..=n];
    for axis in 0..4 {
        for (r, k) in w.iter_mut().zip(knots) {
            r[T] = k.t;
            r[Y] = if axis < 3 { k.position[axis] } else { k.yaw };
        }
        clamped_spline(w);
        w[0][M] = 0.0;
        w[n][M] = 0.0;
        for (i, seg) in segments[..n].iter_mut().enumerate() {
            seg[axis] = hermite5(
                w[i + 1][T] - w[i][T],
                (w[i][Y], w[i][V], w[i][M]),
                (w[i + 1][Y], w[i + 1][V], w[i + 1][M]),
            );
        }
    }
}

/// Offsets (position, velocity, acceleration, yaw, yaw rate) at time `t` along the path
/// through `knots`; before the start and after the end, the end's pose at rest.
pub fn sample(knots: &[Waypoint], segments: &[[Quintic; 4]], t: f64) -> Reference {
    let z = Vector3::zeros();
    let last = knots[knots.len() - 1];
    if t <= 0.0 {
        return Reference {
            position: z,
            velocity: z,
            acceleration: z,
            yaw: 0.0,
            yaw_rate: 0.0,
        };
    }
    if t >= last.t {
        return Reference {
            position: Vector3::from(last.position),
            velocity: z,
            acceleration: z,
            yaw: last.yaw,
            yaw_rate: 0.0,
        };
    }
    // The segment whose start is the last knot at or before t.
    let i = knots.partition_point(|w| w.t <= t) - 1;
    let tau = t - knots[i].t;
    let s = &segments[i];
    let (px, vx, ax) = eval(&s[0], tau);
    let (py, vy, ay) = eval(&s[1], tau);
    let (pz, vz, az) = eval(&s[2], tau);
    let (yaw, rate, _) = eval(&s[3], tau);
    Reference {
        position: Vector3::new(px, py, pz),
        velocity: Vector3::new(vx, vy, vz),
        acceleration: Vector3::new(ax, ay, az),
        yaw,
        yaw_rate: rate,
    }
}
