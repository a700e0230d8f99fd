//! One control period of the loop, written once: the plant publishes both states, the
//! commands answer them, each command is screened once, the plant applies them and
//! integrates. `uam sim`'s pipeline, the open loop, the accuracy search and the closed-loop
//! linearisation all advance through [`Stepper::tick`]; the processes make the same calls in
//! the same order across the transport, so their trajectories are the same bytes.

use uam_control::scenario::Scenario;
use uam_control::{make_pair, Follower, Leader, LeaderLaw};
use uam_model::integrate::IntegrateError;
use uam_model::params::Params;
use uam_msg::{CommandV1, Role, StateV2};
use uam_tick::{screen, Responder};

use crate::plant::Plant;
use crate::record::TickRecord;

/// What answers the plant's states each period: the two controllers, or an open-loop table.
pub trait Commands {
    /// Both UAMs' commands for this period, answering `states`, the ones `plant` just
    /// published.
    fn commands(&mut self, plant: &Plant, states: &[StateV2; 2]) -> [CommandV1; 2];
}

/// Both controllers, each answering through its [`Responder`] (the processes' controller
/// harness answers the same way).
#[derive(Debug, Clone)]
pub struct Controllers {
    pub leader: Leader,
    pub follower: Follower,
    resp: [Responder; 2],
}

impl Controllers {
    pub fn new(p: &Params, scenario: Scenario, law: LeaderLaw) -> Controllers {
        let (leader, follower) = make_pair(p, scenario, law);
        Controllers {
            leader,
            follower,
            resp: Role::ALL.map(|r| Responder::new(r, p)),
        }
    }
}

impl Controllers {
    /// The leader's and the follower's answering side (their estimation stages).
    pub fn responders(&self) -> &[Responder; 2] {
        &self.resp
    }

    pub fn responders_mut(&mut self) -> &mut [Responder; 2] {
        &mut self.resp
    }
}

impl Commands for Controllers {
    fn commands(&mut self, _: &Plant, states: &[StateV2; 2]) -> [CommandV1; 2] {
        // No receive stamps in one process.
        [
            self.resp[0].answer(&mut self.leader, &states[0], 0),
            self.resp[1].answer(&mut self.follower, &states[1], 0),
        ]
    }
}

/// The plant and what commands it, advanced one period at a time.
#[derive(Debug, Clone)]
pub struct Stepper<C> {
    pub plant: Plant,
    pub commands: C,
    /// The newest accepted command `seq` of each role (screening).
    accepted: [Option<u64>; 2],
}

impl<C: Commands> Stepper<C> {
    pub fn new(plant: Plant, commands: C) -> Stepper<C> {
        Stepper {
            plant,
            commands,
            accepted: [None; 2],
        }
    }

    /// One period; the record is returned also when the integration diverged (the error says
    /// so).
    pub fn tick(&mut self) -> (TickRecord, Result<(), IntegrateError>) {
        let (_, rec, r) = self.tick_published();
        (rec, r)
    }

    /// [`Stepper::tick`], also giving the states the plant published.
    pub fn tick_published(&mut self) -> ([StateV2; 2], TickRecord, Result<(), IntegrateError>) {
        let states = self.plant.begin_tick();
        let cmds = self.commands.commands(&self.plant, &states);
        let (rec, r) = screened_tick(&mut self.plant, &cmds, &mut self.accepted);
        (states, rec, r)
    }
}

/// The second half of a tick as the plant-side loop does it: each command screened once
/// (against the newest accepted one of its role; a rejected one is counted and applied as
/// missing), then `end_tick`.
pub fn screened_tick(
    plant: &mut Plant,
    cmds: &[CommandV1; 2],
    accepted: &mut [Option<u64>; 2],
) -> (TickRecord, Result<(), IntegrateError>) {
    let n = plant.n_joints();
    let [ok_l, ok_f] = [0, 1].map(|i| {
        screen(
            &cmds[i],
            Role::ALL[i],
            n,
            &mut accepted[i],
            &mut plant.stats[i],
        )
        .copied()
    });
    plant.end_tick([ok_l.as_ref(), ok_f.as_ref()])
}
