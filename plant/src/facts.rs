//! What the run's metrics read of the plant besides its tick records: where the pair starts
//! and what the plant counted by the end. The plant hands it out (`Plant::facts`); the
//! metrics never hold the plant.

use nalgebra::{UnitQuaternion, Vector3};
use uam_model::params::ObjectModel;
use uam_tick::PortStats;

#[derive(Debug, Clone, Copy)]
pub struct PlantFacts {
    /// Simulated time, s.
    pub time_s: f64,
    /// The physics step in use, s.
    pub physics_dt_s: f64,
    pub object: ObjectModel,
    /// Each UAV's true position and attitude.
    pub poses: [(Vector3<f64>, UnitQuaternion<f64>); 2],
    /// Each UAM's command-port counters.
    pub stats: [PortStats; 2],
}
