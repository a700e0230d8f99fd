//! The bridge's side of the run: the newest state, command and loop stats of each vehicle and
//! process, taken from iceoryx2 without waiting (one more subscriber on each service: the
//! loops never wait for it), and the leader's setpoint service it publishes on.

use anyhow::Result;
use uam_msg::{CommandV1, Process, Reject, Role, SetpointV1, StateV2, StatsV1, TrajectoryV1};
use uam_node::{self as ipc, IoCounters, Ipc, Rx, Topic, Tx};

/// What arrived on one service since the last look.
struct Latest<T: std::fmt::Debug + iceoryx2::prelude::ZeroCopySend + Copy + 'static> {
    rx: Rx<T>,
    value: Option<T>,
    fresh: bool,
}

impl<T: std::fmt::Debug + iceoryx2::prelude::ZeroCopySend + Copy + 'static> Latest<T> {
    fn new(node: &iceoryx2::node::Node<Ipc>, service: &str) -> Result<Latest<T>> {
        Ok(Latest {
            rx: Rx::new(node, service, false)?,
            value: None,
            fresh: false,
        })
    }
    fn poll(
        &mut self,
        check: impl Fn(&T) -> Result<(), Reject>,
        io: &mut IoCounters,
    ) -> Result<()> {
        if let Some(v) = self.rx.latest()? {
            match check(&v) {
                Ok(()) => {
                    io.received += 1;
                    self.value = Some(v);
                    self.fresh = true;
                }
                Err(r) => io.rejected.count(r),
            }
        }
        Ok(())
    }
}

/// One vehicle's newest state and command.
///
/// One more subscriber on the state service does not start the plant early: the plant waits
/// for a command publisher too, and a controller opens its state port before its command port.
pub struct VehicleFeed {
    pub role: Role,
    state: Latest<StateV2>,
    command: Latest<CommandV1>,
    n_joints: usize,
}

impl VehicleFeed {
    pub fn new(
        node: &iceoryx2::node::Node<Ipc>,
        instance: &str,
        role: Role,
        n_joints: usize,
    ) -> Result<VehicleFeed> {
        Ok(VehicleFeed {
            role,
            state: Latest::new(node, &ipc::service_name(instance, role, Topic::State))?,
            command: Latest::new(node, &ipc::service_name(instance, role, Topic::Command))?,
            n_joints,
        })
    }

    pub fn poll(&mut self, io: &mut IoCounters) -> Result<()> {
        let (role, n) = (self.role, self.n_joints);
        // Sequence numbers are the publisher's business; a latest-value reader skips some.
        self.state.poll(|s| s.validate(role, n, None), io)?;
        self.command.poll(|c| c.validate(role, n, None), io)
    }

    /// The newest state, if one arrived since the last call.
    pub fn take_fresh_state(&mut self) -> Option<StateV2> {
        std::mem::take(&mut self.state.fresh).then_some(self.state.value?)
    }
    pub fn state(&self) -> Option<&StateV2> {
        self.state.value.as_ref()
    }
    pub fn command(&self) -> Option<&CommandV1> {
        self.command.value.as_ref()
    }
    pub fn take_fresh_command(&mut self) -> Option<CommandV1> {
        std::mem::take(&mut self.command.fresh).then_some(self.command.value?)
    }
}

/// The newest stats of each loop.
pub struct StatsFeed {
    feeds: Vec<(Process, Rx<StatsV1>, Option<StatsV1>)>,
}

impl StatsFeed {
    pub fn new(node: &iceoryx2::node::Node<Ipc>, instance: &str) -> Result<StatsFeed> {
        let mut feeds = Vec::new();
        for p in Process::ALL {
            feeds.push((
                p,
                Rx::new(node, &ipc::stats_service_name(instance, p), false)?,
                None,
            ));
        }
        Ok(StatsFeed { feeds })
    }
    pub fn poll(&mut self) -> Result<()> {
        for (_, rx, last) in &mut self.feeds {
            if let Some(s) = rx.latest()? {
                *last = Some(s);
            }
        }
        Ok(())
    }
    pub fn each(&self) -> impl Iterator<Item = (Process, Option<&StatsV1>)> {
        self.feeds.iter().map(|(p, _, s)| (*p, s.as_ref()))
    }
}

/// The leader's setpoint service (`uam/<instance>/leader/setpoint`).
pub struct SetpointOut {
    tx: Tx<SetpointV1>,
    seq: u64,
}

impl SetpointOut {
    pub fn new(node: &iceoryx2::node::Node<Ipc>, instance: &str) -> Result<SetpointOut> {
        Ok(SetpointOut {
            tx: Tx::new(node, &format!("uam/{instance}/leader/setpoint"), false)?,
            seq: 0,
        })
    }
    pub fn send(&mut self, position: [f64; 3], yaw: f64) -> Result<()> {
        self.seq += 1;
        self.tx.send(&SetpointV1 {
            seq: self.seq,
            stamp_pub_ns: uam_rt::now_ns(),
            position,
            yaw,
        })?;
        Ok(())
    }
}

/// The leader's timed-path service (`uam/<instance>/leader/trajectory`).
pub struct PathOut {
    tx: Tx<TrajectoryV1>,
    seq: u64,
}

impl PathOut {
    pub fn new(node: &iceoryx2::node::Node<Ipc>, instance: &str) -> Result<PathOut> {
        Ok(PathOut {
            tx: Tx::new(node, &format!("uam/{instance}/leader/trajectory"), false)?,
            seq: 0,
        })
    }
    pub fn send(&mut self, mut m: TrajectoryV1) -> Result<()> {
        self.seq += 1;
        m.seq = self.seq;
        m.stamp_pub_ns = uam_rt::now_ns();
        self.tx.send(&m)?;
        Ok(())
    }
}
