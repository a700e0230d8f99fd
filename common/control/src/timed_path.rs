//! A timed path given at run time (`uam-ros2`'s `MultiDOFJointTrajectory`), held in fixed
//! storage so that taking a new one allocates nothing in the leader's loop. Knots are offsets
//! from where the path starts, the first at t = 0 at rest there, like a `--trajectory` file's
//! waypoints, and smoothed by the same [`crate::spline`]; the sender screens it as a file is
//! screened ([`crate::waypoints::WaypointPath::new`]) before the leader gets it.

use crate::reference::Reference;
use crate::spline::{self, Quintic, WorkRow};
use crate::waypoints::Waypoint;
use uam_msg::MAX_TRAJECTORY_POINTS;

/// Knots of a path: its start and the points given.
const KNOTS: usize = MAX_TRAJECTORY_POINTS + 1;

#[derive(Debug, Clone, Copy)]
pub struct TimedPath {
    n: usize,
    knots: [Waypoint; KNOTS],
    segments: [[Quintic; 4]; KNOTS - 1],
    work: [WorkRow; KNOTS],
}

impl Default for TimedPath {
    fn default() -> TimedPath {
        let rest = Waypoint {
            t: 0.0,
            position: [0.0; 3],
            yaw: 0.0,
        };
        TimedPath {
            n: 0,
            knots: [rest; KNOTS],
            segments: [[[0.0; 6]; 4]; KNOTS - 1],
            work: [[0.0; 8]; KNOTS],
        }
    }
}

impl TimedPath {
    /// The path from rest at the start (t = 0, no offset) through `points` (offsets; times
    /// increasing, after 0; at most [`MAX_TRAJECTORY_POINTS`], the rest ignored).
    pub fn set(&mut self, points: &[Waypoint]) {
        let n = points.len().min(MAX_TRAJECTORY_POINTS);
        self.n = n + 1;
        self.knots[0] = Waypoint {
            t: 0.0,
            position: [0.0; 3],
            yaw: 0.0,
        };
        self.knots[1..=n].copy_from_slice(&points[..n]);
        if n > 0 {
            let knots = &self.knots[..=n];
            spline::fill_segments(knots, &mut self.segments, &mut self.work);
        }
    }

    /// Duration, s.
    pub fn end_time(&self) -> f64 {
        self.knots[self.n.max(1) - 1].t
    }

    /// The last knot (where the path rests at its end).
    pub fn end(&self) -> Waypoint {
        self.knots[self.n.max(1) - 1]
    }

    /// Offsets at time `t` from the path's start; the start's and end's pose at rest outside.
    pub fn sample(&self, t: f64) -> Reference {
        if self.n < 2 {
            return spline::sample(&self.knots[..2], &self.segments, 0.0);
        }
        spline::sample(&self.knots[..self.n], &self.segments, t)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::waypoints::{FlightLimits, WaypointPath};

    #[test]
    fn flies_the_path_a_file_with_the_same_waypoints_gives() {
        let points = [
            Waypoint {
                t: 2.0,
                position: [0.3, 0.0, 0.0],
                yaw: 0.0,
            },
            Waypoint {
                t: 4.0,
                position: [0.3, 0.2, 0.1],
                yaw: 0.2,
            },
            Waypoint {
                t: 7.0,
                position: [0.0, 0.2, 0.0],
                yaw: 0.0,
            },
        ];
        let mut rows = vec![("start".to_string(), TimedPath::default().knots[0])];
        rows.extend(points.iter().map(|p| ("p".to_string(), *p)));
        let limits = FlightLimits::from_params(&uam_model::params::Params::paper());
        let file = WaypointPath::new("test", rows, &limits).unwrap();
        let mut path = TimedPath::default();
        path.set(&points);
        assert_eq!(path.end_time(), 7.0);
        for k in 0..=800 {
            let t = k as f64 * 0.01 - 0.5;
            assert_eq!(path.sample(t), file.sample(t), "t = {t}");
        }
    }
}
