//! A timed path for the leader from outside the run (`uam-ros2`'s ROS 2 topic): service
//! `uam/<instance>/leader/trajectory`, latest value like every service. The leader flies it
//! from where its reference rests, smoothed as a `--trajectory` file is.

#[cfg(feature = "iceoryx2")]
use iceoryx2::prelude::ZeroCopySend;

use crate::Reject;

/// Most points one path may carry (its start is not one of them).
pub const MAX_TRAJECTORY_POINTS: usize = 16;

/// Points as offsets from `anchor` (world axes): each `[t, dx, dy, dz, dyaw]`, t in s from
/// the path's start, m, rad. `anchor` is where the sender measured them from (the last good
/// reference it sent); the leader flies them from its own and refuses a path whose anchor is
/// not where its reference rests.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(
    feature = "iceoryx2",
    derive(ZeroCopySend),
    type_name("uam_trajectory_v1")
)]
#[repr(C)]
pub struct TrajectoryV1 {
    /// The publisher's counter, strictly increasing.
    pub seq: u64,
    /// CLOCK_MONOTONIC when published.
    pub stamp_pub_ns: u64,
    /// World position (m) and yaw (rad) the offsets start from.
    pub anchor: [f64; 4],
    /// Points used, 1 to [`MAX_TRAJECTORY_POINTS`].
    pub n: u64,
    pub points: [[f64; 5]; MAX_TRAJECTORY_POINTS],
}

impl TrajectoryV1 {
    pub const ZERO: TrajectoryV1 = TrajectoryV1 {
        seq: 0,
        stamp_pub_ns: 0,
        anchor: [0.0; 4],
        n: 0,
        points: [[0.0; 5]; MAX_TRAJECTORY_POINTS],
    };

    /// The points used.
    pub fn used(&self) -> &[[f64; 5]] {
        &self.points[..(self.n as usize).min(MAX_TRAJECTORY_POINTS)]
    }

    /// Finite numbers within the contract's bounds, 1 to [`MAX_TRAJECTORY_POINTS`] points
    /// at increasing times after 0, and a new `seq`.
    pub fn validate(&self, last_seq: Option<u64>) -> Result<(), Reject> {
        if self.n == 0 || self.n as usize > MAX_TRAJECTORY_POINTS {
            return Err(Reject::Header);
        }
        crate::all_below(&self.anchor, crate::limits::POSITION_M)?;
        let mut t = 0.0;
        for p in self.used() {
            crate::all_below(p, crate::limits::POSITION_M)?;
            if p[0] <= t {
                return Err(Reject::Header);
            }
            t = p[0];
        }
        if last_seq.is_some_and(|l| self.seq <= l) {
            return Err(Reject::Sequence);
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_bad_path_is_refused_by_reason() {
        let mut good = TrajectoryV1 {
            seq: 2,
            n: 2,
            ..TrajectoryV1::ZERO
        };
        good.points[0] = [1.0, 0.1, 0.0, 0.0, 0.0];
        good.points[1] = [2.0, 0.2, 0.0, 0.0, 0.0];
        assert_eq!(good.validate(Some(1)), Ok(()));
        assert_eq!(good.validate(Some(2)), Err(Reject::Sequence));
        let mut nan = good;
        nan.points[1][2] = f64::NAN;
        assert_eq!(nan.validate(None), Err(Reject::NonFinite));
        let mut back = good;
        back.points[1][0] = 1.0;
        assert_eq!(back.validate(None), Err(Reject::Header));
        let none = TrajectoryV1 { n: 0, ..good };
        assert_eq!(none.validate(None), Err(Reject::Header));
        let many = TrajectoryV1 { n: 17, ..good };
        assert_eq!(many.validate(None), Err(Reject::Header));
    }
}
