//! The coupled UAM model (paper Sec. II; choices and errata in docs/MODEL.md), one algorithm per file.
//!
//! An immutable [`UamModel`] built from [`Params`](crate::params::Params) and a preallocated
//! [`UamData`] workspace; free functions fill the workspace:
//! [`kinematics`] (frames), [`rnea`] (inverse dynamics), [`crba`] (mass matrix),
//! [`gripper_jacobian`], [`input_matrix`], then [`forward_dynamics`]. The pair and its object
//! live in [`pair`] and [`object`]; [`integrate`] steps them; [`modes`] linearises them.

// Numeric kernels index several fixed-size arrays with one joint or axis index; iterator
// chains there hide which index is which.
#![allow(clippy::needless_range_loop)]

pub mod crba;
pub mod integrate;
pub mod jacobian;
pub mod kinematics;
pub mod mass_solve;
pub mod mixer;
pub mod modes;
pub mod object;
pub mod pair;
pub mod params;
pub mod rnea;
pub mod uam;

pub use crba::crba;
pub use jacobian::{gripper_jacobian, input_matrix};
pub use kinematics::kinematics;
pub use rnea::{bias, rnea};
pub use uam::{forward_dynamics, UamData, UamModel};

use nalgebra::{Matrix3, SMatrix, SVector, Vector3};

/// Largest arm the model's fixed-size workspaces carry; the configured arm may use fewer
/// joints. The message types carry as many (`uam_msg::MAX_JOINTS`, checked equal in
/// `uam-control`), so the model does not depend on the transport.
pub const MAX_JOINTS: usize = 6;

/// Gravitational acceleration, m/s^2; gravity is -G e3 in the world frame.
pub const G: f64 = 9.81;
/// Largest generalised velocity: `[v_E (3), omega_B (3), qdot (MAX_JOINTS)]`.
pub const NV: usize = 6 + MAX_JOINTS;
/// Largest input vector: `[U1..U4, tau_1..tau_n]`.
pub const NU: usize = 4 + MAX_JOINTS;

pub type VecV = SVector<f64, NV>;
pub type MatV = SMatrix<f64, NV, NV>;
pub type VecU = SVector<f64, NU>;
pub type Vec6 = SVector<f64, 6>;
pub type Mat6 = SMatrix<f64, 6, 6>;

/// Skew-symmetric matrix: `skew(a) * b == a.cross(&b)`.
#[inline]
pub fn skew(a: &Vector3<f64>) -> Matrix3<f64> {
    Matrix3::new(0.0, -a.z, a.y, a.z, 0.0, -a.x, -a.y, a.x, 0.0)
}
