//! What the bridge checks of a setpoint from ROS 2 before the leader gets it: the frame, the
//! numbers, the stamp's age and the size of the jump. A refused setpoint is counted by reason
//! and the leader keeps flying to the last good one.

use crate::msgs::{Header, PoseStamped, Quaternion};

/// Why a setpoint was refused.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum Refusal {
    #[error("frame is not the world frame")]
    Frame,
    #[error("non-finite number")]
    NonFinite,
    #[error("orientation is not a unit quaternion")]
    Quaternion,
    #[error("stamp older than the stale limit")]
    Stale,
    #[error("jump larger than any vehicle should fly at once")]
    Jump,
    #[error("not one transform per point, or no point, or too many")]
    Shape,
    #[error("a path the vehicles cannot fly")]
    Path,
}

/// Refusals by reason, as the stats file and /diagnostics show them.
#[derive(Debug, Clone, Copy, Default, serde::Serialize)]
pub struct Counts {
    pub accepted: u64,
    pub refused_frame: u64,
    pub refused_non_finite: u64,
    pub refused_quaternion: u64,
    pub refused_stale: u64,
    pub refused_jump: u64,
    pub refused_shape: u64,
    pub refused_path: u64,
}

impl Counts {
    pub fn count(&mut self, r: Refusal) {
        *match r {
            Refusal::Frame => &mut self.refused_frame,
            Refusal::NonFinite => &mut self.refused_non_finite,
            Refusal::Quaternion => &mut self.refused_quaternion,
            Refusal::Stale => &mut self.refused_stale,
            Refusal::Jump => &mut self.refused_jump,
            Refusal::Shape => &mut self.refused_shape,
            Refusal::Path => &mut self.refused_path,
        } += 1;
    }
    pub fn refused(&self) -> u64 {
        self.refused_frame
            + self.refused_non_finite
            + self.refused_quaternion
            + self.refused_stale
            + self.refused_jump
            + self.refused_shape
            + self.refused_path
    }
}

/// The screen's settings.
#[derive(Debug, Clone)]
pub struct Screen {
    pub frame: String,
    /// Oldest stamp accepted, relative to the bridge's clock, ns.
    pub stale_ns: i64,
    /// Farthest a setpoint may be from the last good one (or the leader, before any), m.
    pub max_jump_m: f64,
}

/// A setpoint that passed: position (world, m), yaw (rad).
pub type Target = ([f64; 3], f64);

impl Screen {
    /// `now_ns`: the bridge's clock (the stamps it publishes); `from`: where the jump is
    /// measured from.
    pub fn check(&self, m: &PoseStamped, now_ns: i64, from: [f64; 3]) -> Result<Target, Refusal> {
        self.frame(&m.header)?;
        let p = m.pose.position;
        let q = m.pose.orientation;
        let all = [p.x, p.y, p.z, q.x, q.y, q.z, q.w];
        if all.iter().any(|v| !v.is_finite()) {
            return Err(Refusal::NonFinite);
        }
        unit(&q)?;
        self.fresh(&m.header, now_ns)?;
        self.near([p.x, p.y, p.z], from)?;
        Ok(([p.x, p.y, p.z], yaw_of(&q)))
    }

    /// The frame is the world frame.
    pub fn frame(&self, h: &Header) -> Result<(), Refusal> {
        if h.frame_id.trim_start_matches('/') == self.frame {
            Ok(())
        } else {
            Err(Refusal::Frame)
        }
    }

    /// The stamp is not older than the stale limit.
    pub fn fresh(&self, h: &Header, now_ns: i64) -> Result<(), Refusal> {
        if now_ns - h.stamp.to_ns() > self.stale_ns {
            Err(Refusal::Stale)
        } else {
            Ok(())
        }
    }

    /// `p` is within the jump limit of `from`.
    pub fn near(&self, p: [f64; 3], from: [f64; 3]) -> Result<(), Refusal> {
        let d = [p[0] - from[0], p[1] - from[1], p[2] - from[2]];
        if (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt() > self.max_jump_m {
            Err(Refusal::Jump)
        } else {
            Ok(())
        }
    }
}

/// A unit quaternion (within 1e-3).
pub fn unit(q: &Quaternion) -> Result<(), Refusal> {
    let norm = (q.x * q.x + q.y * q.y + q.z * q.z + q.w * q.w).sqrt();
    if (norm - 1.0).abs() > 1e-3 {
        Err(Refusal::Quaternion)
    } else {
        Ok(())
    }
}

/// Yaw of an orientation (a reference's roll and pitch are the controller's business).
pub fn yaw_of(q: &Quaternion) -> f64 {
    (2.0 * (q.w * q.z + q.x * q.y)).atan2(1.0 - 2.0 * (q.y * q.y + q.z * q.z))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::msgs::{Header, Pose, Quaternion, Time, Vector3};

    fn pose(frame: &str, x: f64, stamp_ns: u64) -> PoseStamped {
        PoseStamped {
            header: Header {
                stamp: Time::from_ns(stamp_ns),
                frame_id: frame.into(),
            },
            pose: Pose {
                position: Vector3 { x, y: 0.0, z: 1.0 },
                orientation: Quaternion {
                    x: 0.0,
                    y: 0.0,
                    z: (0.25f64).sin(),
                    w: (0.25f64).cos(),
                },
            },
        }
    }

    #[test]
    fn refuses_frame_nan_stale_and_jump() {
        let s = Screen {
            frame: "world".into(),
            stale_ns: 500_000_000,
            max_jump_m: 2.0,
        };
        let now = 10_000_000_000;
        let from = [0.0, 0.0, 1.0];
        let (p, yaw) = s.check(&pose("world", 0.5, now as u64), now, from).unwrap();
        assert_eq!(p, [0.5, 0.0, 1.0]);
        assert!((yaw - 0.5).abs() < 1e-12);
        assert_eq!(
            s.check(&pose("map", 0.5, now as u64), now, from),
            Err(Refusal::Frame)
        );
        assert_eq!(
            s.check(&pose("world", f64::NAN, now as u64), now, from),
            Err(Refusal::NonFinite)
        );
        assert_eq!(
            s.check(&pose("world", 0.5, 1), now, from),
            Err(Refusal::Stale)
        );
        assert_eq!(
            s.check(&pose("world", 50.0, now as u64), now, from),
            Err(Refusal::Jump)
        );
        let mut bad = pose("world", 0.5, now as u64);
        bad.pose.orientation.w = 0.0;
        assert_eq!(s.check(&bad, now, from), Err(Refusal::Quaternion));
    }
}
