//! The leader's reference shaper: a reference the pair can fly passes through unchanged; one
//! it cannot (a step) becomes a path within a speed and an acceleration it can, so the
//! position loop can be quick without driving the rotors to their limits on every step.
//!
//! Per axis the shaped point follows the reference's own velocity and acceleration, plus a
//! closing speed toward it: proportional near it (`CLOSE_GAIN`), braking-limited further out
//! (`sqrt(2 a_brake e)`, half the acceleration limit, so the discrete stop never overshoots),
//! never above `ref_max_speed`; its acceleration tracks that speed (`SPEED_GAIN`) within
//! `ref_max_acc`. A feasible reference (files, Study II) that starts where the vehicle is
//! keeps the shaped point on it; Study I's 1 m steps become ~1.5 s moves.

use nalgebra::Vector3;

use crate::reference::Reference;
use uam_model::params::ControlParams;

/// Closing speed per metre of distance near the reference, 1/s.
const CLOSE_GAIN: f64 = 4.0;
/// Acceleration per m/s of speed error, 1/s: more than 4x `CLOSE_GAIN`, so the last
/// approach (`e'' = -SPEED_GAIN (e' + CLOSE_GAIN e)`) is overdamped and never overshoots.
pub(crate) const SPEED_GAIN: f64 = 20.0;

/// The closing speed toward a reference `e` away, signed: proportional near it,
/// braking-limited further out (`sqrt(a_max |e|)`, half the limit's stopping distance), never
/// above `v_max`.
pub(crate) fn closing(e: f64, v_max: f64, a_max: f64) -> f64 {
    (CLOSE_GAIN * e.abs())
        .min((a_max * e.abs()).sqrt())
        .min(v_max)
        .copysign(e)
}

#[derive(Debug, Clone)]
pub struct Shaper {
    max_speed: [f64; 3],
    max_acc: [f64; 3],
    dt: f64,
    /// Shaped position and velocity at this period; they start where the vehicle is (a
    /// scenario's first step is at its first instant).
    at: Option<(Vector3<f64>, Vector3<f64>)>,
}

impl Shaper {
    pub fn new(c: &ControlParams, dt: f64) -> Shaper {
        Shaper {
            max_speed: c.ref_max_speed,
            max_acc: c.ref_max_acc,
            dt,
            at: None,
        }
    }

    /// This period's shaped reference for the reference `r`, the vehicle at `position`.
    pub fn shape(&mut self, r: &Reference, position: &Vector3<f64>) -> Reference {
        let (mut p, mut v) = *self.at.get_or_insert((*position, r.velocity));
        let mut a = r.acceleration;
        for k in 0..3 {
            let (vm, am) = (self.max_speed[k], self.max_acc[k]);
            if vm <= 0.0 || am <= 0.0 {
                // This axis as it comes.
                (p[k], v[k]) = (r.position[k], r.velocity[k]);
                continue;
            }
            let goal = r.velocity[k] + closing(r.position[k] - p[k], vm, am);
            a[k] = (r.acceleration[k] + SPEED_GAIN * (goal - v[k])).clamp(-am, am);
        }
        let now = Reference {
            position: p,
            velocity: v,
            acceleration: a,
            ..*r
        };
        // Constant acceleration over the period: exact for a path it passes through.
        p += v * self.dt + a * (0.5 * self.dt * self.dt);
        v += a * self.dt;
        self.at = Some((p, v));
        now
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use uam_model::params::Params;

    const DT: f64 = 1e-3;

    fn shaper(speed: f64, acc: f64) -> Shaper {
        let mut c = Params::paper().control;
        c.ref_max_speed = [speed, speed, 0.0];
        c.ref_max_acc = [acc, acc, 0.0];
        Shaper::new(&c, DT)
    }

    fn at(position: Vector3<f64>) -> Reference {
        Reference {
            position,
            velocity: Vector3::zeros(),
            acceleration: Vector3::zeros(),
            yaw: 0.0,
            yaw_rate: 0.0,
        }
    }

    /// A 1 m step becomes a move within the limits that never overshoots and arrives; the
    /// unshaped axis (z) takes its step at once.
    #[test]
    fn a_step_becomes_a_move_within_the_limits() {
        let mut s = shaper(1.0, 1.5);
        let goal = at(Vector3::new(1.0, 0.0, 0.5));
        let (mut inside_at, mut prev) = (None, 0.0);
        for k in 0..4000 {
            let r = s.shape(&goal, &Vector3::zeros());
            assert!(r.velocity.x.abs() <= 1.0 + 1e-9 && r.acceleration.x.abs() <= 1.5 + 1e-12);
            assert!(
                r.position.x >= prev - 1e-12 && r.position.x <= 1.0 + 1e-9,
                "{k}"
            );
            assert_eq!(r.position.z, 0.5);
            prev = r.position.x;
            if inside_at.is_none() && (1.0 - r.position.x) < 0.05 {
                inside_at = Some(k as f64 * DT);
            }
        }
        let t = inside_at.expect("arrives");
        // A time-optimal move at these limits enters the band at 1.5 s.
        assert!(t > 1.5 && t < 2.0, "{t}");
        assert!((1.0 - prev).abs() < 1e-6, "{prev}");
    }

    /// A path the vehicle can fly, starting where it is, comes through unchanged.
    #[test]
    fn a_feasible_path_passes_through() {
        let mut s = shaper(1.0, 1.5);
        let w = 2.0 * std::f64::consts::PI / 10.0;
        let path = |t: f64| Reference {
            position: Vector3::new(0.5 * (w * t).sin(), 0.5 * (1.0 - (w * t).cos()), 2.0),
            velocity: Vector3::new(0.5 * w * (w * t).cos(), 0.5 * w * (w * t).sin(), 0.0),
            acceleration: Vector3::new(
                -0.5 * w * w * (w * t).sin(),
                0.5 * w * w * (w * t).cos(),
                0.0,
            ),
            yaw: 0.0,
            yaw_rate: 0.0,
        };
        let start = path(0.0).position;
        for k in 0..20_000 {
            let r = path(k as f64 * DT);
            let shaped = s.shape(&r, &start);
            assert!((shaped.position - r.position).norm() < 1e-4, "{k}");
        }
    }

    #[test]
    fn zero_limits_fly_the_reference_as_it_comes() {
        let mut s = shaper(0.0, 0.0);
        let goal = at(Vector3::new(1.0, -2.0, 0.5));
        assert_eq!(s.shape(&goal, &Vector3::zeros()), goal);
    }
}
