//! The leader's reference at one instant, whatever produces it (a scenario's steps or a
//! waypoint file).

use nalgebra::Vector3;

/// A reference for the leader UAV: position, velocity, acceleration (world) and yaw.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Reference {
    pub position: Vector3<f64>,
    pub velocity: Vector3<f64>,
    pub acceleration: Vector3<f64>,
    pub yaw: f64,
    pub yaw_rate: f64,
}
