//! What the bridge checks of a timed path from ROS 2 (`trajectory_msgs/MultiDOFJointTrajectory`,
//! one transform per point: the leader's body) before the leader gets it: the setpoint's
//! checks on the frame, the numbers, the stamp and each step's size, then the screening a
//! `--trajectory` file gets (`WaypointPath::new`: times increasing, peak speed, accelerations
//! and yaw rate within what the vehicles can fly), on the points as offsets from where the
//! leader's reference rests.

use uam_control::waypoints::{FlightLimits, Waypoint, WaypointPath};
use uam_msg::{TrajectoryV1, MAX_TRAJECTORY_POINTS};

use crate::msgs::MultiDofJointTrajectory;
use crate::screen::{unit, yaw_of, Refusal, Screen, Target};

/// What the errors of a path are called (the file's name in a `--trajectory` error).
const SOURCE: &str = "/uam/leader/trajectory";

/// A point at t = 0 may repeat the start (ROS 2 planners often send one) if within this, m.
const START_TOLERANCE_M: f64 = 0.01;

/// A path that passed: the message for the leader (without its seq and stamp) and where it ends.
pub struct Accepted {
    pub message: TrajectoryV1,
    pub end: Target,
}

/// `anchor`: where the leader's reference rests when the path starts (the last good target).
/// A refusal comes with its one-line reason.
pub fn check(
    screen: &Screen,
    m: &MultiDofJointTrajectory,
    now_ns: i64,
    anchor: Target,
    limits: &FlightLimits,
) -> Result<Accepted, (Refusal, String)> {
    let plain = |r: Refusal| (r, r.to_string());
    screen.frame(&m.header).map_err(plain)?;
    screen.fresh(&m.header, now_ns).map_err(plain)?;
    let mut rows = vec![("start".to_string(), rest())];
    let (mut last, mut last_yaw) = anchor;
    for (k, p) in m.points.iter().enumerate() {
        let [tf] = p.transforms.as_slice() else {
            return Err(plain(Refusal::Shape));
        };
        let (v, q) = (tf.translation, tf.rotation);
        if [v.x, v.y, v.z, q.x, q.y, q.z, q.w]
            .iter()
            .any(|x| !x.is_finite())
        {
            return Err(plain(Refusal::NonFinite));
        }
        unit(&q).map_err(plain)?;
        let pos = [v.x, v.y, v.z];
        screen.near(pos, last).map_err(plain)?;
        let t = p.time_from_start.to_ns() as f64 * 1e-9;
        let off = [
            pos[0] - anchor.0[0],
            pos[1] - anchor.0[1],
            pos[2] - anchor.0[2],
        ];
        if k == 0 && t == 0.0 && off.iter().map(|d| d * d).sum::<f64>().sqrt() < START_TOLERANCE_M {
            continue;
        }
        // Unwrapped: each turn the shorter way from the previous point's heading.
        let yaw = last_yaw + wrap(yaw_of(&q) - last_yaw);
        (last, last_yaw) = (pos, yaw);
        let w = Waypoint {
            t,
            position: off,
            yaw: yaw - anchor.1,
        };
        rows.push((format!("point {}", k + 1), w));
    }
    if rows.len() < 2 || rows.len() > MAX_TRAJECTORY_POINTS + 1 {
        return Err(plain(Refusal::Shape));
    }
    let path =
        WaypointPath::new(SOURCE, rows, limits).map_err(|e| (Refusal::Path, e.to_string()))?;
    let mut message = TrajectoryV1 {
        anchor: [anchor.0[0], anchor.0[1], anchor.0[2], anchor.1],
        n: (path.waypoints.len() - 1) as u64,
        ..TrajectoryV1::ZERO
    };
    for (slot, w) in message.points.iter_mut().zip(&path.waypoints[1..]) {
        *slot = [w.t, w.position[0], w.position[1], w.position[2], w.yaw];
    }
    Ok(Accepted {
        message,
        end: (last, last_yaw),
    })
}

fn rest() -> Waypoint {
    Waypoint {
        t: 0.0,
        position: [0.0; 3],
        yaw: 0.0,
    }
}

/// An angle into (-pi, pi].
fn wrap(a: f64) -> f64 {
    let w = a.rem_euclid(std::f64::consts::TAU);
    if w > std::f64::consts::PI {
        w - std::f64::consts::TAU
    } else {
        w
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::msgs::{Header, MultiDofJointTrajectoryPoint, Quaternion, Time, Transform, Vector3};

    fn screen() -> Screen {
        Screen {
            frame: "world".into(),
            stale_ns: 500_000_000,
            max_jump_m: 2.0,
        }
    }

    fn limits() -> FlightLimits {
        FlightLimits::from_params(&uam_model::params::Params::paper())
    }

    fn path(points: &[(f64, f64, f64)]) -> MultiDofJointTrajectory {
        let point = |&(t, x, y): &(f64, f64, f64)| MultiDofJointTrajectoryPoint {
            transforms: vec![Transform {
                translation: Vector3 { x, y, z: 1.0 },
                rotation: Quaternion {
                    w: 1.0,
                    ..Default::default()
                },
            }],
            time_from_start: Time::from_ns((t * 1e9) as u64),
            ..Default::default()
        };
        MultiDofJointTrajectory {
            header: Header {
                stamp: Time::from_ns(1_000_000_000),
                frame_id: "world".into(),
            },
            joint_names: vec!["leader".into()],
            points: points.iter().map(point).collect(),
        }
    }

    const ANCHOR: Target = ([0.0, 0.0, 1.0], 0.0);

    #[test]
    fn a_flyable_path_goes_to_the_leader_as_offsets() {
        let m = path(&[(0.0, 0.0, 0.0), (3.0, 0.3, 0.0), (6.0, 0.3, 0.3)]);
        let a = check(&screen(), &m, 1_000_000_000, ANCHOR, &limits()).unwrap();
        // The repeated start is dropped; z is measured from the anchor.
        assert_eq!(a.message.n, 2);
        assert_eq!(a.message.points[0], [3.0, 0.3, 0.0, 0.0, 0.0]);
        assert_eq!(a.message.points[1], [6.0, 0.3, 0.3, 0.0, 0.0]);
        assert_eq!(a.end, ([0.3, 0.3, 1.0], 0.0));
        assert_eq!(a.message.validate(None), Ok(()));
    }

    #[test]
    fn a_bad_path_is_refused_by_reason() {
        let s = screen();
        let now = 1_000_000_000;
        let refused =
            |m: &MultiDofJointTrajectory| check(&s, m, now, ANCHOR, &limits()).err().unwrap().0;
        // Too fast for the vehicles: 1 m in 0.2 s.
        assert_eq!(refused(&path(&[(0.2, 1.0, 0.0)])), Refusal::Path);
        // Times that go back.
        assert_eq!(
            refused(&path(&[(3.0, 0.2, 0.0), (2.0, 0.4, 0.0)])),
            Refusal::Path
        );
        assert_eq!(refused(&path(&[])), Refusal::Shape);
        assert_eq!(refused(&path(&[(3.0, 50.0, 0.0)])), Refusal::Jump);
        let mut nan = path(&[(3.0, 0.2, 0.0)]);
        nan.points[0].transforms[0].translation.y = f64::NAN;
        assert_eq!(refused(&nan), Refusal::NonFinite);
        let mut map = path(&[(3.0, 0.2, 0.0)]);
        map.header.frame_id = "map".into();
        assert_eq!(refused(&map), Refusal::Frame);
        let mut two = path(&[(3.0, 0.2, 0.0)]);
        two.points[0].transforms.push(Transform::default());
        assert_eq!(refused(&two), Refusal::Shape);
        let many: Vec<_> = (1..=17)
            .map(|k| (k as f64 * 2.0, 0.01 * k as f64, 0.0))
            .collect();
        assert_eq!(refused(&path(&many)), Refusal::Shape);
        assert_eq!(
            check(
                &s,
                &path(&[(3.0, 0.2, 0.0)]),
                now + 600_000_000,
                ANCHOR,
                &limits()
            )
            .err()
            .unwrap()
            .0,
            Refusal::Stale
        );
    }
}
