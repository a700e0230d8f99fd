//! A setpoint for the leader from outside the run (`uam-ros2`'s ROS 2 topic): service
//! `uam/<instance>/leader/setpoint`, latest value like every service. The leader flies to it
//! along a smoothed path; a setpoint it cannot take is refused and the last good one held.

#[cfg(feature = "iceoryx2")]
use iceoryx2::prelude::ZeroCopySend;

use crate::Reject;

/// Where the leader's centre of mass should go: world frame, m; yaw about world z, rad.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(
    feature = "iceoryx2",
    derive(ZeroCopySend),
    type_name("uam_setpoint_v1")
)]
#[repr(C)]
pub struct SetpointV1 {
    /// The publisher's counter, strictly increasing.
    pub seq: u64,
    /// CLOCK_MONOTONIC when published.
    pub stamp_pub_ns: u64,
    pub position: [f64; 3],
    pub yaw: f64,
}

impl SetpointV1 {
    pub const ZERO: SetpointV1 = SetpointV1 {
        seq: 0,
        stamp_pub_ns: 0,
        position: [0.0; 3],
        yaw: 0.0,
    };

    /// Finite numbers within the contract's position bound, and a new `seq`.
    pub fn validate(&self, last_seq: Option<u64>) -> Result<(), Reject> {
        crate::all_below(&self.position, crate::limits::POSITION_M)?;
        crate::all_below(&[self.yaw], crate::limits::JOINT_RAD)?;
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
    fn a_bad_setpoint_is_refused_by_reason() {
        let good = SetpointV1 {
            seq: 2,
            position: [0.5, 0.5, 2.0],
            ..SetpointV1::ZERO
        };
        assert_eq!(good.validate(Some(1)), Ok(()));
        assert_eq!(good.validate(Some(2)), Err(Reject::Sequence));
        let nan = SetpointV1 {
            yaw: f64::NAN,
            ..good
        };
        assert_eq!(nan.validate(None), Err(Reject::NonFinite));
        let far = SetpointV1 {
            position: [0.0, 0.0, 1e6],
            ..good
        };
        assert_eq!(far.validate(None), Err(Reject::Magnitude));
    }
}
