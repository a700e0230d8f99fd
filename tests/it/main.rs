//! The integration tests of this crate, one test binary (one link of the whole stack).

mod bad_input;
mod bridge_vehicles;
mod custom;
mod foxglove_mcap;
mod live;
mod operating;
mod output;
mod physics_step;
mod plot_mcap;
mod processes;
mod remote;
mod remote_tls;
mod ros2;
mod shm_permissions;
mod slurm;
mod slurm_script;
mod study_docs;
mod support;
mod sweep;
mod timing;
mod top;
mod urdf;
