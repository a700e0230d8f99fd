//! The wire side of a controller: wraps what a law computes into a `CommandV1` answering
//! one state (sequence, stamps, header) and builds the HOLD command when the input is stale.
//! The process harness and the in-process pipeline both answer through it, so their commands
//! are the same bytes.

use crate::estimation::Estimation;
use uam_control::{hover_thrust, Controller, Measured};
use uam_model::params::Params;
use uam_msg::{command_flags, CommandV1, Role, StateV2};

#[derive(Debug, Clone)]
pub struct Responder {
    role: Role,
    n_joints: usize,
    /// The controller's own counter, strictly increasing.
    seq: u64,
    /// The command last sent (a HOLD keeps its joint torques and references).
    last: CommandV1,
    hover_thrust: f64,
    /// The estimator the controller flies on when the states are raw samples.
    estimation: Option<Estimation>,
}

impl Responder {
    pub fn new(role: Role, p: &Params) -> Responder {
        Responder {
            role,
            n_joints: p.n_joints(),
            seq: 0,
            last: CommandV1 {
                role: role as u32,
                n_joints: p.n_joints() as u32,
                ..CommandV1::ZERO
            },
            hover_thrust: hover_thrust(p),
            estimation: Estimation::for_run(p).expect(
                "validated parameters give a valid estimator configuration (estimator_config clamps it)",
            ),
        }
    }

    /// The command answering state `s` (validated by the caller), received at `recv_ns`
    /// (CLOCK_MONOTONIC; the pipeline passes 0). `stamp_pub_ns` is left for the sender.
    pub fn answer<C: Controller + ?Sized>(
        &mut self,
        ctrl: &mut C,
        s: &StateV2,
        recv_ns: u64,
    ) -> CommandV1 {
        let a = match self.estimation.as_mut() {
            Some(e) => ctrl.step(&Measured::from(&e.state(s))),
            None => ctrl.step(&Measured::from(s)),
        };
        self.seq += 1;
        self.last = CommandV1 {
            seq: self.seq,
            state_seq: s.seq,
            stamp_state_pub_ns: s.stamp_pub_ns,
            stamp_state_recv_ns: recv_ns,
            role: self.role as u32,
            n_joints: self.n_joints as u32,
            u: a.u,
            tau: a.tau,
            ref_position: a.ref_position,
            ref_yaw: a.ref_yaw,
            ..CommandV1::ZERO
        };
        self.last
    }

    /// The estimation stage the controller flies on (`None`: the states carry the truth).
    pub fn estimation(&self) -> Option<&Estimation> {
        self.estimation.as_ref()
    }

    pub fn estimation_mut(&mut self) -> Option<&mut Estimation> {
        self.estimation.as_mut()
    }

    /// The safe hold when the input is stale: level attitude (no attitude torque), hover
    /// thrust, the joint torques and references of the last command; flagged
    /// [`command_flags::HOLD`]. It answers `last`, the newest state received (at
    /// `last_recv_ns`), and carries that state's stamps.
    pub fn hold(&mut self, last: &StateV2, last_recv_ns: u64) -> CommandV1 {
        self.seq += 1;
        let mut c = self.last;
        c.seq = self.seq;
        c.state_seq = last.seq;
        c.stamp_state_pub_ns = last.stamp_pub_ns;
        c.stamp_state_recv_ns = last_recv_ns;
        c.u = [self.hover_thrust, 0.0, 0.0, 0.0];
        c.flags |= command_flags::HOLD;
        self.last = c;
        c
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use uam_control::{Actuation, Controller, Measured};

    /// A law that answers with fixed torques and references.
    struct Fixed;
    impl Controller for Fixed {
        fn step(&mut self, _: &Measured) -> Actuation {
            Actuation {
                u: [20.0, 0.1, -0.1, 0.01],
                tau: [0.5, -0.5, 0.0, 0.0, 0.0, 0.0],
                ref_position: [1.0, 2.0, 3.0],
                ref_yaw: 0.3,
            }
        }
    }

    #[test]
    fn answers_and_holds_carry_the_headers_and_stamps_of_their_state() {
        let p = Params::paper();
        let mut r = Responder::new(Role::Follower, &p);
        let s = StateV2 {
            seq: 7,
            stamp_pub_ns: 1_000,
            role: Role::Follower as u32,
            n_joints: p.n_joints() as u32,
            ..StateV2::ZERO
        };
        let c = r.answer(&mut Fixed, &s, 1_500);
        assert_eq!((c.seq, c.state_seq), (1, 7));
        assert_eq!(
            (c.stamp_state_pub_ns, c.stamp_state_recv_ns),
            (1_000, 1_500)
        );
        assert_eq!((c.role, c.n_joints), (1, p.n_joints() as u32));
        assert_eq!(c.flags & command_flags::HOLD, 0);
        assert!(c.validate(Role::Follower, p.n_joints(), None).is_ok());
        // Stale input: the HOLD answers the newest state received, with its stamps (the
        // receive stamp was 0 when the hold copied the last command).
        let h = r.hold(&s, 1_500);
        assert_eq!((h.seq, h.state_seq), (2, 7));
        assert_eq!(
            (h.stamp_state_pub_ns, h.stamp_state_recv_ns),
            (1_000, 1_500)
        );
        assert_ne!(h.flags & command_flags::HOLD, 0);
        assert_eq!(h.u, [hover_thrust(&p), 0.0, 0.0, 0.0]);
        assert_eq!(h.tau, c.tau, "a hold keeps the joint torques");
        assert_eq!(h.ref_position, c.ref_position);
        assert!(h
            .validate(Role::Follower, p.n_joints(), Some(c.seq))
            .is_ok());
    }
}
