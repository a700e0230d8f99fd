//! The plant's ports: per served role the state publisher and command subscriber, and the
//! start-up handshake that waits for the controllers to connect.

use std::time::Duration;

use anyhow::{bail, Result};

use crate::args::LoopArgs;
use crate::{self as ipc, Rx, Topic, Tx};
use uam_msg::{CommandV1, Role, StateV2};
use uam_rt::{now_ns, WaitStrategy};
use uam_tick::Backend;

/// Per role (leader, follower) the state publisher and command subscriber; `None` for a role
/// this process does not serve (`Backend::roles`): its services are never opened.
pub(crate) struct Ports {
    pub(crate) state: [Option<Tx<StateV2>>; 2],
    pub(crate) command: [Option<Rx<CommandV1>>; 2],
}

impl Ports {
    pub(crate) fn serves(&self, i: usize) -> bool {
        self.state[i].is_some()
    }
    /// The first role served: its state's `seq` and time stand for the tick.
    pub(crate) fn first(&self) -> usize {
        usize::from(!self.serves(0))
    }
}

/// The state publisher and command subscriber of each role the backend serves.
pub(crate) fn open_ports(
    node: &iceoryx2::node::Node<ipc::Ipc>,
    a: &LoopArgs,
    backend: &dyn Backend,
) -> Result<Ports> {
    let event = a.p.strategy == WaitStrategy::Event;
    let name = |r: Role, t: Topic| ipc::service_name(&a.p.instance, r, t);
    let serves = backend.roles();
    anyhow::ensure!(
        serves.iter().any(|s| *s),
        "the {} backend serves no UAM",
        backend.name()
    );
    let mut ports = Ports {
        state: [None, None],
        command: [None, None],
    };
    for (i, role) in Role::ALL.into_iter().enumerate() {
        if serves[i] {
            ports.state[i] = Some(Tx::new(node, &name(role, Topic::State), event)?);
            ports.command[i] = Some(Rx::new(node, &name(role, Topic::Command), event)?);
        }
    }
    Ok(ports)
}

/// Waits, bounded, until the served controllers' ports are connected, so state 1 is not lost
/// (history 0: a subscriber that connects later never sees earlier samples).
pub(crate) fn handshake(ports: &Ports, timeout_ms: u64) -> Result<bool> {
    let until = now_ns() + timeout_ms * 1_000_000;
    loop {
        if ipc::stop_requested() {
            return Ok(false);
        }
        let missing: Vec<&str> = Role::ALL
            .iter()
            .enumerate()
            .filter(|(i, _)| match (&ports.state[*i], &ports.command[*i]) {
                (Some(s), Some(c)) => s.subscribers() < 1 || c.publishers() < 1,
                _ => false,
            })
            .map(|(_, r)| r.name())
            .collect();
        if missing.is_empty() {
            return Ok(true);
        }
        if now_ns() > until {
            bail!(
                "{} did not connect within {:.1} s",
                missing.join(" and "),
                timeout_ms as f64 / 1e3
            );
        }
        std::thread::sleep(Duration::from_millis(1));
    }
}
