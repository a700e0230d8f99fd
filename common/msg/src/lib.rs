//! The message contract between plant and controllers (docs/BRIDGE.md, "1. The contract", documents it for third-party clients).
//!
//! Payloads are `#[repr(C)]`, plain arrays (nalgebra types are not `ZeroCopySend`), and carry
//! their version in the iceoryx2 type name so binaries built from different revisions refuse to
//! connect instead of misreading each other. Receivers validate every message: iceoryx2 has no
//! access control, so anything running as the same user can write a payload.

#[cfg(feature = "iceoryx2")]
use iceoryx2::prelude::ZeroCopySend;

mod setpoint;
mod stats;
mod trajectory;
pub use setpoint::SetpointV1;
pub use stats::{live_flags, stats_flags, Process, StatsV1, UamLiveV1, WindowV1};
pub use trajectory::{TrajectoryV1, MAX_TRAJECTORY_POINTS};

/// Largest arm the fixed-size types can carry; the configured arm may use fewer joints.
pub const MAX_JOINTS: usize = 6;

/// Which UAM a message belongs to.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u32)]
pub enum Role {
    Leader = 0,
    Follower = 1,
}

impl Role {
    pub const ALL: [Role; 2] = [Role::Leader, Role::Follower];
    pub fn name(self) -> &'static str {
        match self {
            Role::Leader => "leader",
            Role::Follower => "follower",
        }
    }
    pub fn index(self) -> usize {
        self as usize
    }
    /// The role [`Role::name`] names.
    pub fn from_name(s: &str) -> Option<Role> {
        Role::ALL.into_iter().find(|r| r.name() == s)
    }
}

/// What a state's motion fields are: [`StateV2::source`].
pub mod state_source {
    /// The true state (a simulation's ideal sensors): every field is exact and current.
    pub const TRUTH: u32 = 0;
    /// Raw measurements, for an estimator on the controller's side: `position` and
    /// `quaternion` are the latest motion-capture pose (measured at `pose_time_ns`, new when
    /// `pose_seq` changes), `omega` the gyro, `accel` the accelerometer; `velocity` is zero
    /// (no sensor measures it).
    pub const SENSORS: u32 = 1;
    /// The vehicle's own estimate (an autopilot's, through a hardware bridge): fields as for
    /// [`TRUTH`], to be used as they are.
    pub const VEHICLE_ESTIMATE: u32 = 2;
}

/// Bits of [`StateV2::flags`].
pub mod state_flags {
    /// The plant holds this UAM in failsafe (its command was stale or invalid).
    pub const FAILSAFE: u32 = 1;
    /// The plant is a hardware bridge, not a simulation.
    pub const HARDWARE: u32 = 2;
    /// The scenario has ended; controllers should stop after answering.
    pub const LAST: u32 = 4;
}

/// Bits of [`CommandV1::flags`].
pub mod command_flags {
    /// The controller's input was stale; the command is its safe hold.
    pub const HOLD: u32 = 1;
}

/// Plant to controller, once per control period: service `uam/<instance>/<role>/state`.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "iceoryx2", derive(ZeroCopySend), type_name("uam_state_v2"))]
#[repr(C)]
pub struct StateV2 {
    /// Tick number, strictly increasing within a run.
    pub seq: u64,
    /// Simulation (or hardware) time of the sample, integer nanoseconds.
    pub sim_time_ns: u64,
    /// CLOCK_MONOTONIC when published.
    pub stamp_pub_ns: u64,
    pub role: u32,
    pub n_joints: u32,
    pub flags: u32,
    /// What the motion fields are ([`state_source`]).
    pub source: u32,
    /// UAV centre of mass, world frame (z up), m.
    pub position: [f64; 3],
    /// Body-to-world rotation as a unit quaternion (w, x, y, z).
    pub quaternion: [f64; 4],
    /// Linear velocity of the UAV centre of mass, world frame, m/s.
    pub velocity: [f64; 3],
    /// Angular velocity, body frame, rad/s.
    pub omega: [f64; 3],
    /// Joint angles (rad) and rates (rad/s); entries past `n_joints` are zero.
    pub q: [f64; MAX_JOINTS],
    pub qd: [f64; MAX_JOINTS],
    /// Wrench exerted on the gripper by the object, at the gripper point, world frame:
    /// [force (N); torque (N m)] — what a wrist force/torque sensor measures.
    pub wrench: [f64; 6],
    /// Specific force at the centre of mass, body frame, m/s² (what an accelerometer
    /// measures: acceleration minus gravity; +g up at rest), over the last period.
    pub accel: [f64; 3],
    /// Simulation time at which `position` and `quaternion` were measured, ns (at most
    /// `sim_time_ns`; equal to it unless the source is [`state_source::SENSORS`]).
    pub pose_time_ns: u64,
    /// Motion-capture samples taken so far: a change says `position`/`quaternion` are new.
    pub pose_seq: u64,
}

/// Controller to plant, answering one state: service `uam/<instance>/<role>/command`.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(
    feature = "iceoryx2",
    derive(ZeroCopySend),
    type_name("uam_command_v1")
)]
#[repr(C)]
pub struct CommandV1 {
    /// The controller's own counter, strictly increasing.
    pub seq: u64,
    /// The `seq` of the state this command answers.
    pub state_seq: u64,
    /// `stamp_pub_ns` of that state, copied back so the plant can measure sensor-to-actuation.
    pub stamp_state_pub_ns: u64,
    /// CLOCK_MONOTONIC when the controller received the state.
    pub stamp_state_recv_ns: u64,
    /// CLOCK_MONOTONIC when published.
    pub stamp_pub_ns: u64,
    pub role: u32,
    pub n_joints: u32,
    pub flags: u32,
    pub _pad: u32,
    /// U1 (thrust, N), U2, U3 (N, acting on the arm length l_a), U4 (N m) of eq. (24).
    pub u: [f64; 4],
    /// Joint torques, N m.
    pub tau: [f64; MAX_JOINTS],
    /// The controller's current position reference (world, m) and yaw reference (rad), logged
    /// by the plant; not used for actuation.
    pub ref_position: [f64; 3],
    pub ref_yaw: f64,
}

impl StateV2 {
    pub const ZERO: StateV2 = StateV2 {
        seq: 0,
        sim_time_ns: 0,
        stamp_pub_ns: 0,
        role: 0,
        n_joints: 0,
        flags: 0,
        source: state_source::TRUTH,
        position: [0.0; 3],
        quaternion: [1.0, 0.0, 0.0, 0.0],
        velocity: [0.0; 3],
        omega: [0.0; 3],
        q: [0.0; MAX_JOINTS],
        qd: [0.0; MAX_JOINTS],
        wrench: [0.0; 6],
        accel: [0.0, 0.0, 0.0],
        pose_time_ns: 0,
        pose_seq: 0,
    };
}

impl CommandV1 {
    pub const ZERO: CommandV1 = CommandV1 {
        seq: 0,
        state_seq: 0,
        stamp_state_pub_ns: 0,
        stamp_state_recv_ns: 0,
        stamp_pub_ns: 0,
        role: 0,
        n_joints: 0,
        flags: 0,
        _pad: 0,
        u: [0.0; 4],
        tau: [0.0; MAX_JOINTS],
        ref_position: [0.0; 3],
        ref_yaw: 0.0,
    };
}

/// Why a received message was rejected.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum Reject {
    #[error("non-finite value")]
    NonFinite,
    #[error("magnitude out of range")]
    Magnitude,
    #[error("sequence number not increasing")]
    Sequence,
    #[error("wrong role or joint count")]
    Header,
}

/// Received messages rejected by validation, by reason: one counter set for every receiver
/// (the plant's command ports, the controllers' state ports). Serialised flat, as
/// `rejected_non_finite`, `rejected_magnitude`, `rejected_sequence`, `rejected_header`.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct RejectCounts {
    pub rejected_non_finite: u64,
    pub rejected_magnitude: u64,
    pub rejected_sequence: u64,
    pub rejected_header: u64,
}

impl RejectCounts {
    pub fn count(&mut self, r: Reject) {
        match r {
            Reject::NonFinite => self.rejected_non_finite += 1,
            Reject::Magnitude => self.rejected_magnitude += 1,
            Reject::Sequence => self.rejected_sequence += 1,
            Reject::Header => self.rejected_header += 1,
        }
    }

    pub fn total(&self) -> u64 {
        self.rejected_non_finite
            + self.rejected_magnitude
            + self.rejected_sequence
            + self.rejected_header
    }
}

/// Limits a receiver applies before trusting a message; generous for a flying UAM, tight
/// enough that garbage never reaches the integrator or a rotor.
pub mod limits {
    pub const POSITION_M: f64 = 1.0e4;
    pub const VELOCITY_M_S: f64 = 1.0e3;
    pub const OMEGA_RAD_S: f64 = 1.0e3;
    pub const JOINT_RAD: f64 = 1.0e3;
    pub const WRENCH: f64 = 1.0e5;
    pub const ACCEL_M_S2: f64 = 1.0e4;
    pub const THRUST_N: f64 = 1.0e4;
    pub const TORQUE_NM: f64 = 1.0e4;
}

pub(crate) fn all_below(values: &[f64], bound: f64) -> Result<(), Reject> {
    for v in values {
        if !v.is_finite() {
            return Err(Reject::NonFinite);
        }
        if v.abs() > bound {
            return Err(Reject::Magnitude);
        }
    }
    Ok(())
}

impl StateV2 {
    /// Checks a received state: header, source, finite and sane numbers, unit quaternion, a
    /// pose no newer than the state, and a sequence number above `last_seq` (pass `None` for
    /// the first message).
    pub fn validate(
        &self,
        role: Role,
        n_joints: usize,
        last_seq: Option<u64>,
    ) -> Result<(), Reject> {
        if self.role != role as u32 || self.n_joints as usize != n_joints {
            return Err(Reject::Header);
        }
        if let Some(last) = last_seq {
            if self.seq <= last {
                return Err(Reject::Sequence);
            }
        }
        all_below(&self.position, limits::POSITION_M)?;
        all_below(&self.velocity, limits::VELOCITY_M_S)?;
        all_below(&self.omega, limits::OMEGA_RAD_S)?;
        all_below(&self.q, limits::JOINT_RAD)?;
        all_below(&self.qd, limits::OMEGA_RAD_S)?;
        all_below(&self.wrench, limits::WRENCH)?;
        all_below(&self.accel, limits::ACCEL_M_S2)?;
        if self.source > state_source::VEHICLE_ESTIMATE || self.pose_time_ns > self.sim_time_ns {
            return Err(Reject::Header);
        }
        all_below(&self.quaternion, 1.0 + 1e-6)?;
        let n2: f64 = self.quaternion.iter().map(|c| c * c).sum();
        if (n2 - 1.0).abs() > 1e-6 {
            return Err(Reject::Magnitude);
        }
        Ok(())
    }
}

impl CommandV1 {
    /// Checks a received command: header, finite and sane numbers, sequence above `last_seq`.
    pub fn validate(
        &self,
        role: Role,
        n_joints: usize,
        last_seq: Option<u64>,
    ) -> Result<(), Reject> {
        if self.role != role as u32 || self.n_joints as usize != n_joints {
            return Err(Reject::Header);
        }
        if let Some(last) = last_seq {
            if self.seq <= last {
                return Err(Reject::Sequence);
            }
        }
        all_below(&self.u[..1], limits::THRUST_N)?;
        all_below(&self.u[1..], limits::TORQUE_NM)?;
        all_below(&self.tau, limits::TORQUE_NM)?;
        all_below(&self.ref_position, limits::POSITION_M)?;
        all_below(&[self.ref_yaw], limits::JOINT_RAD)?;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn state_rejects_nan_and_backwards_seq() {
        let mut s = StateV2 {
            n_joints: 2,
            ..StateV2::ZERO
        };
        s.seq = 5;
        assert!(s.validate(Role::Leader, 2, Some(4)).is_ok());
        assert_eq!(s.validate(Role::Leader, 2, Some(5)), Err(Reject::Sequence));
        assert_eq!(s.validate(Role::Follower, 2, None), Err(Reject::Header));
        s.velocity[1] = f64::NAN;
        assert_eq!(s.validate(Role::Leader, 2, None), Err(Reject::NonFinite));
        s.velocity[1] = 1e9;
        assert_eq!(s.validate(Role::Leader, 2, None), Err(Reject::Magnitude));
    }

    #[test]
    fn command_rejects_infinite_thrust() {
        let mut c = CommandV1 {
            n_joints: 2,
            role: 1,
            ..CommandV1::ZERO
        };
        assert!(c.validate(Role::Follower, 2, None).is_ok());
        c.u[0] = f64::INFINITY;
        assert_eq!(c.validate(Role::Follower, 2, None), Err(Reject::NonFinite));
    }
}
