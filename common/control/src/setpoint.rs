//! The leader's reference when it flies to setpoints given at run time (`--scenario setpoint`,
//! fed by `uam-ros2`): from rest at the current reference to rest at the setpoint along the
//! minimum-jerk quintic, which is what a two-waypoint `--trajectory` file gives (its clamped
//! spline with zero end velocities and accelerations), timed so the path stays within the
//! same [`FlightLimits`] a file is screened against, at most at [`SETPOINT_SPEED_M_S`]. A
//! timed path ([`TimedPath`], screened by its sender as a file is) is flown from where the
//! reference rests. A setpoint or path that arrives while a path is flown waits for its end
//! (latest value wins): the reference stays C2, never a step. Nothing here allocates.

use nalgebra::Vector3;

use crate::reference::Reference;
use crate::timed_path::TimedPath;
use crate::waypoints::{FlightLimits, Waypoint};

/// Peak of the quintic's first and second derivative on [0, 1] (s = 10t^3 - 15t^4 + 6t^5).
const PEAK_RATE: f64 = 1.875;
const PEAK_ACC: f64 = 5.773_502_691_896_258;

/// Shortest path duration, s (a short hop still ramps).
const MIN_DURATION_S: f64 = 1.0;

/// Peak speed of a path to a setpoint, m/s: far below what the vehicles can fly
/// ([`FlightLimits::max_speed`]), because the pair's swing along the beam is lightly damped. A
/// 0.5 m hop flown in 1.3 s (the tilt-limited acceleration's time) leaves the leader swinging
/// by 26 cm for ten seconds; at this speed (6.25 s) it ends within a centimetre.
pub const SETPOINT_SPEED_M_S: f64 = 0.15;

/// One rest-to-rest segment.
#[derive(Debug, Clone, Copy)]
struct Segment {
    t0: f64,
    duration: f64,
    from: Vector3<f64>,
    to: Vector3<f64>,
    yaw_from: f64,
    yaw_to: f64,
}

/// What is flown next, once the path in flight ends.
#[derive(Debug, Clone, Copy)]
enum Next {
    Point(Vector3<f64>, f64),
    /// A timed path (in [`Glide::next_path`]).
    Path,
}

/// A timed path in flight: started at `t0` from `origin`, `yaw0`.
#[derive(Debug, Clone, Copy)]
struct Flying {
    t0: f64,
    origin: Vector3<f64>,
    yaw0: f64,
}

/// Flies from setpoint to setpoint, and along timed paths.
#[derive(Debug, Clone, Copy)]
pub struct Glide {
    limits: FlightLimits,
    seg: Segment,
    pending: Option<Next>,
    path: TimedPath,
    flying: Option<Flying>,
    next_path: TimedPath,
}

impl Glide {
    /// Starts holding `position`, `yaw`.
    pub fn new(limits: FlightLimits, position: Vector3<f64>, yaw: f64) -> Glide {
        Glide {
            limits: FlightLimits {
                max_speed: limits.max_speed.min(SETPOINT_SPEED_M_S),
                ..limits
            },
            seg: Segment {
                t0: 0.0,
                duration: 0.0,
                from: position,
                to: position,
                yaw_from: yaw,
                yaw_to: yaw,
            },
            pending: None,
            path: TimedPath::default(),
            flying: None,
            next_path: TimedPath::default(),
        }
    }

    /// The next place to go (world, m; yaw, rad), flown once the current path ends.
    pub fn set_target(&mut self, position: Vector3<f64>, yaw: f64) {
        self.pending = Some(Next::Point(position, yaw));
    }

    /// The next timed path, `points` offsets from where the reference rests when it starts
    /// (the caller screened them), flown once the current path ends.
    pub fn set_path(&mut self, points: &[Waypoint]) {
        self.next_path.set(points);
        self.pending = Some(Next::Path);
    }

    /// Where the reference rests once the path in flight ends (world, m; yaw, rad).
    pub fn rest(&self) -> (Vector3<f64>, f64) {
        match &self.flying {
            Some(f) => {
                let end = self.path.end();
                (f.origin + Vector3::from(end.position), f.yaw0 + end.yaw)
            }
            None => (self.seg.to, self.seg.yaw_to),
        }
    }

    /// The time a rest-to-rest path of this size needs within the limits.
    fn duration(&self, d: Vector3<f64>, dyaw: f64) -> f64 {
        let l = &self.limits;
        let horizontal = d.xy().norm();
        [
            MIN_DURATION_S,
            PEAK_RATE * d.norm() / l.max_speed,
            (PEAK_ACC * horizontal / l.max_horizontal_acc).sqrt(),
            (PEAK_ACC * d.z.abs() / l.max_vertical_acc).sqrt(),
            PEAK_RATE * dyaw.abs() / l.max_yaw_rate,
        ]
        .into_iter()
        .fold(0.0, f64::max)
    }

    /// The reference at time `t`, s (starting what waits if the path in flight ended).
    pub fn reference(&mut self, t: f64) -> Reference {
        if let Some(f) = self.flying {
            if t < f.t0 + self.path.end_time() || self.pending.is_none() {
                let mut r = self.path.sample(t - f.t0);
                r.position += f.origin;
                r.yaw += f.yaw0;
                return r;
            }
        }
        let ended = self.flying.is_some() || t >= self.seg.t0 + self.seg.duration;
        if let Some(next) = self.pending.filter(|_| ended) {
            self.start(next, t);
            return self.reference(t);
        }
        self.glide(t)
    }

    /// Starts what waited, from where the reference rests.
    fn start(&mut self, next: Next, t: f64) {
        self.pending = None;
        let (from, yaw_from) = self.rest();
        self.flying = None;
        match next {
            Next::Point(to, yaw_to) => {
                self.seg = Segment {
                    t0: t,
                    duration: self.duration(to - from, yaw_to - yaw_from),
                    from,
                    to,
                    yaw_from,
                    yaw_to,
                };
            }
            Next::Path => {
                self.path = self.next_path;
                self.flying = Some(Flying {
                    t0: t,
                    origin: from,
                    yaw0: yaw_from,
                });
            }
        }
    }

    /// The rest-to-rest segment's reference at `t`.
    fn glide(&self, t: f64) -> Reference {
        let s = &self.seg;
        let tau = if s.duration > 0.0 {
            ((t - s.t0) / s.duration).clamp(0.0, 1.0)
        } else {
            1.0
        };
        let (p, v, a) = quintic(tau);
        let (v, a) = if s.duration > 0.0 {
            (v / s.duration, a / (s.duration * s.duration))
        } else {
            (0.0, 0.0)
        };
        let d = s.to - s.from;
        let dyaw = s.yaw_to - s.yaw_from;
        Reference {
            position: s.from + d * p,
            velocity: d * v,
            acceleration: d * a,
            yaw: s.yaw_from + dyaw * p,
            yaw_rate: dyaw * v,
        }
    }
}

/// s, s', s'' of the minimum-jerk quintic at tau in [0, 1].
fn quintic(t: f64) -> (f64, f64, f64) {
    let (t2, t3) = (t * t, t * t * t);
    (
        t3 * (10.0 - 15.0 * t + 6.0 * t2),
        30.0 * t2 * (1.0 - t) * (1.0 - t),
        60.0 * t * (1.0 - t) * (1.0 - 2.0 * t),
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    fn limits() -> FlightLimits {
        FlightLimits::from_params(&uam_model::params::Params::paper())
    }

    #[test]
    fn flies_within_the_limits_and_arrives_at_rest() {
        let l = limits();
        let start = Vector3::new(0.0, 0.0, 1.0);
        let mut g = Glide::new(l, start, 0.0);
        assert_eq!(g.reference(0.0).position, start);
        g.set_target(Vector3::new(3.0, -2.0, 2.0), 0.5);
        let (mut vmax, mut amax) = (0.0f64, 0.0f64);
        let mut last = g.reference(1.0);
        for k in 1..12000 {
            let r = g.reference(1.0 + k as f64 * 0.005);
            vmax = vmax.max(r.velocity.norm());
            amax = amax.max(r.acceleration.xy().norm());
            // Continuous: no step between samples.
            assert!((r.position - last.position).norm() < 0.02);
            last = r;
        }
        assert!(vmax <= SETPOINT_SPEED_M_S + 1e-9 && vmax > 0.1, "{vmax}");
        assert!(amax <= l.max_horizontal_acc + 1e-9, "{amax}");
        assert!((last.position - Vector3::new(3.0, -2.0, 2.0)).norm() < 1e-12);
        assert_eq!(last.velocity.norm(), 0.0);
        assert!((last.yaw - 0.5).abs() < 1e-12);
    }

    #[test]
    fn a_new_target_waits_for_the_path_in_flight() {
        let mut g = Glide::new(limits(), Vector3::zeros(), 0.0);
        g.set_target(Vector3::new(1.0, 0.0, 0.0), 0.0);
        let mid = g.reference(0.0);
        g.set_target(Vector3::new(0.0, 1.0, 0.0), 0.0);
        // Still on the first path, heading to x = 1.
        let r = g.reference(0.5);
        assert_eq!(r.position.y, 0.0);
        assert!(r.position.x > mid.position.x);
        let end = g.reference(1000.0);
        let later = g.reference(2000.0);
        assert!(
            (later.position - Vector3::new(0.0, 1.0, 0.0)).norm() < 1e-12,
            "{end:?}"
        );
    }

    #[test]
    fn a_timed_path_is_flown_from_where_the_reference_rests() {
        let start = Vector3::new(1.0, 0.0, 2.0);
        let mut g = Glide::new(limits(), start, 0.0);
        g.set_target(Vector3::new(1.5, 0.0, 2.0), 0.0);
        let first = g.reference(0.0);
        let points = [
            Waypoint {
                t: 3.0,
                position: [0.0, 0.4, 0.0],
                yaw: 0.0,
            },
            Waypoint {
                t: 6.0,
                position: [-0.3, 0.4, 0.1],
                yaw: 0.1,
            },
        ];
        g.set_path(&points);
        assert_eq!(g.rest().0, Vector3::new(1.5, 0.0, 2.0));
        let mut last = first;
        let mut began = None;
        for k in 1..4000 {
            let t = k as f64 * 0.005;
            let r = g.reference(t);
            assert!((r.position - last.position).norm() < 0.01, "a step at {t}");
            if began.is_none() && r.position.y > 0.0 {
                began = Some(t);
            }
            last = r;
        }
        // The setpoint's glide first (at the setpoint's speed), then the path from its end.
        assert!(began.unwrap() > 6.0, "{began:?}");
        let end = Vector3::new(1.2, 0.4, 2.1);
        assert!((last.position - end).norm() < 1e-12, "{last:?}");
        assert!((last.yaw - 0.1).abs() < 1e-12);
        assert_eq!(g.rest().0, last.position);
    }
}
