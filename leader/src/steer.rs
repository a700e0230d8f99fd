//! `--scenario setpoint`: the leader's law, its reference flown to the newest setpoint on
//! `uam/<instance>/leader/setpoint` along [`Glide`]'s smoothed path, and along the newest
//! timed path on `uam/<instance>/leader/trajectory` (`uam-ros2` publishes both). The services
//! are polled once a step without waiting (latest value); a setpoint or path that fails
//! validation is refused and counted, and the last good one stays the target.

use anyhow::Result;
use nalgebra::Vector3;
use uam_control::setpoint::Glide;
use uam_control::waypoints::FlightLimits;
use uam_control::waypoints::Waypoint;
use uam_control::{Actuation, Controller, Leader, Measured};
use uam_model::params::Params;
use uam_msg::{SetpointV1, TrajectoryV1, MAX_TRAJECTORY_POINTS};
use uam_node::{Ipc, Rx};

/// The iceoryx2 service the setpoints arrive on.
pub fn service(instance: &str) -> String {
    format!("uam/{instance}/leader/setpoint")
}

/// The iceoryx2 service the timed paths arrive on.
pub fn path_service(instance: &str) -> String {
    format!("uam/{instance}/leader/trajectory")
}

/// Farthest a path's anchor may lie from where the reference rests, m and rad: the sender
/// measured its points from there, so a path from elsewhere is not the one it screened.
const ANCHOR_TOLERANCE: f64 = 0.01;

/// Why a path was refused (no allocation: the leader's loop checks it).
enum PathRefusal {
    Invalid(uam_msg::Reject),
    /// How far its anchor is from where the reference rests, m and rad.
    Anchor(f64, f64),
}

impl std::fmt::Display for PathRefusal {
    fn fmt(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
        match self {
            PathRefusal::Invalid(r) => write!(f, "{r}"),
            PathRefusal::Anchor(m, rad) => write!(
                f,
                "its anchor is {m:.3} m, {rad:.3} rad from where the reference rests"
            ),
        }
    }
}

pub struct Steered {
    inner: Leader,
    rx: Rx<SetpointV1>,
    paths: Rx<TrajectoryV1>,
    glide: Glide,
    last_seq: Option<u64>,
    last_path_seq: Option<u64>,
    /// A path's points as waypoints (fixed storage: taking a path allocates nothing).
    points: [Waypoint; MAX_TRAJECTORY_POINTS],
    pub accepted: u64,
    pub refused: u64,
    pub paths_accepted: u64,
    pub paths_refused: u64,
}

impl Steered {
    pub fn new(
        inner: Leader,
        node: &iceoryx2::node::Node<Ipc>,
        instance: &str,
        p: &Params,
    ) -> Result<Steered> {
        let start = inner.reference(0.0);
        Ok(Steered {
            rx: Rx::new(node, &service(instance), false)?,
            paths: Rx::new(node, &path_service(instance), false)?,
            glide: Glide::new(FlightLimits::from_params(p), start.position, start.yaw),
            inner,
            last_seq: None,
            last_path_seq: None,
            points: [Waypoint {
                t: 0.0,
                position: [0.0; 3],
                yaw: 0.0,
            }; MAX_TRAJECTORY_POINTS],
            accepted: 0,
            refused: 0,
            paths_accepted: 0,
            paths_refused: 0,
        })
    }

    fn poll_path(&mut self) {
        let Ok(Some(tr)) = self.paths.latest() else {
            return;
        };
        match self.check_path(&tr) {
            Ok(()) => {
                self.last_path_seq = Some(tr.seq);
                self.paths_accepted += 1;
                let n = tr.used().len();
                for (w, p) in self.points.iter_mut().zip(tr.used()) {
                    *w = Waypoint {
                        t: p[0],
                        position: [p[1], p[2], p[3]],
                        yaw: p[4],
                    };
                }
                self.glide.set_path(&self.points[..n]);
            }
            Err(why) => {
                if self.paths_refused == 0 {
                    uam_node::errln!(
                        "uam-leader: path {} refused ({why}); holding the last good reference",
                        tr.seq
                    );
                }
                self.paths_refused += 1;
            }
        }
    }

    fn check_path(&self, tr: &TrajectoryV1) -> Result<(), PathRefusal> {
        tr.validate(self.last_path_seq)
            .map_err(PathRefusal::Invalid)?;
        let (rest, yaw) = self.glide.rest();
        let a = tr.anchor;
        let off = (Vector3::new(a[0], a[1], a[2]) - rest).norm();
        let yaw_off = (a[3] - yaw).abs();
        if off > ANCHOR_TOLERANCE || yaw_off > ANCHOR_TOLERANCE {
            return Err(PathRefusal::Anchor(off, yaw_off));
        }
        Ok(())
    }

    fn poll(&mut self) {
        let Ok(Some(sp)) = self.rx.latest() else {
            return;
        };
        match sp.validate(self.last_seq) {
            Ok(()) => {
                self.last_seq = Some(sp.seq);
                self.accepted += 1;
                self.glide.set_target(Vector3::from(sp.position), sp.yaw);
            }
            Err(why) => {
                if self.refused == 0 {
                    uam_node::errln!(
                        "uam-leader: setpoint {} refused ({why}); holding the last good one",
                        sp.seq
                    );
                }
                self.refused += 1;
            }
        }
    }
}

impl Controller for Steered {
    fn step(&mut self, m: &Measured) -> Actuation {
        self.poll();
        self.poll_path();
        let r = self.glide.reference(m.t);
        self.inner.steer(r);
        self.inner.step(m)
    }
}
