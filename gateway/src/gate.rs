//! The forwarded services and each role's start-up handshake: the controller's gateway
//! announces its connected controller with a liveliness token; the plant's gateway opens that
//! role's iceoryx2 ports only once it sees the token.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;

use anyhow::Result;
use uam_msg::{CommandV1, Role, StateV2};
use uam_node::{self as ipc, Topic};
use zenoh::liveliness::LivelinessToken;
use zenoh::sample::SampleKind;
use zenoh::Wait;

use crate::forward::{Export, Import, Route};
use crate::stats::ServiceStats;

/// One forwarded service.
pub(crate) enum Fwd {
    ExportState(Export<StateV2>),
    ExportCommand(Export<CommandV1>),
    ImportState(Import<StateV2>),
    ImportCommand(Import<CommandV1>),
}

impl Fwd {
    pub(crate) fn route(&self) -> &Route {
        match self {
            Fwd::ExportState(f) => &f.route,
            Fwd::ExportCommand(f) => &f.route,
            Fwd::ImportState(f) => &f.route,
            Fwd::ImportCommand(f) => &f.route,
        }
    }
    pub(crate) fn is_open(&self) -> bool {
        match self {
            Fwd::ExportState(f) => f.rx.is_some(),
            Fwd::ExportCommand(f) => f.rx.is_some(),
            Fwd::ImportState(f) => f.tx.is_some(),
            Fwd::ImportCommand(f) => f.tx.is_some(),
        }
    }
    pub(crate) fn open(
        &mut self,
        node: &iceoryx2::node::Node<ipc::Ipc>,
        event: bool,
    ) -> Result<()> {
        match self {
            Fwd::ExportState(f) => f.open(node),
            Fwd::ExportCommand(f) => f.open(node),
            Fwd::ImportState(f) => f.open(node, event),
            Fwd::ImportCommand(f) => f.open(node, event),
        }
    }
    pub(crate) fn poll(&mut self) -> Result<bool> {
        match self {
            Fwd::ExportState(f) => f.poll(),
            Fwd::ExportCommand(f) => f.poll(),
            Fwd::ImportState(f) => f.poll(),
            Fwd::ImportCommand(f) => f.poll(),
        }
    }
    pub(crate) fn stats(&self) -> ServiceStats {
        match self {
            Fwd::ExportState(f) => f.stats(),
            Fwd::ExportCommand(f) => f.stats(),
            Fwd::ImportState(f) => f.stats(),
            Fwd::ImportCommand(f) => f.stats(),
        }
    }
}

/// Which end of a role's link this gateway is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Side {
    /// Exports the state, imports the command: waits for the controller's gateway.
    Plant,
    /// Imports the state, exports the command: announces its connected controller.
    Controller,
    /// Anything else (one direction only, or --no-wait): no handshake.
    Plain,
}

pub(crate) struct Gate {
    pub(crate) role: Role,
    pub(crate) side: Side,
    /// The controller's gateway's token is alive (plant side).
    remote: Arc<AtomicBool>,
    _watch: Option<zenoh::pubsub::Subscriber<()>>,
    pub(crate) token: Option<LivelinessToken>,
    opened: bool,
    lost_reported: bool,
}

/// Each role's gate: its side of the handshake, from what is forwarded (`wanted`: export?,
/// role, topic), and on the plant side a watch on the controller's gateway's token.
pub(crate) fn gates(
    session: &zenoh::Session,
    key_instance: &str,
    wanted: &[(bool, Role, Topic)],
    no_wait: bool,
) -> Result<Vec<Gate>> {
    let has = |export: bool, role: Role, topic: Topic| wanted.contains(&(export, role, topic));
    let mut gates = Vec::new();
    for role in Role::ALL {
        let side = if no_wait {
            Side::Plain
        } else if has(true, role, Topic::State) && has(false, role, Topic::Command) {
            Side::Plant
        } else if has(false, role, Topic::State) && has(true, role, Topic::Command) {
            Side::Controller
        } else {
            Side::Plain
        };
        let remote = Arc::new(AtomicBool::new(false));
        let watch = if side == Side::Plant {
            let flag = Arc::clone(&remote);
            Some(
                session
                    .liveliness()
                    .declare_subscriber(token_key(key_instance, role))
                    .history(true)
                    .callback(move |s| flag.store(s.kind() == SampleKind::Put, Ordering::Relaxed))
                    .wait()
                    .map_err(|e| anyhow::anyhow!("zenoh liveliness subscriber: {e}"))?,
            )
        } else {
            None
        };
        gates.push(Gate {
            role,
            side,
            remote,
            _watch: watch,
            token: None,
            opened: false,
            lost_reported: false,
        });
    }
    Ok(gates)
}

fn token_key(key_instance: &str, role: Role) -> String {
    format!("uam/{key_instance}/{}/connected", role.name())
}

/// One step of each role's start-up handshake (see the crate's documentation).
pub(crate) fn handshake(
    name: &str,
    event: bool,
    key_instance: &str,
    session: &zenoh::Session,
    node: &iceoryx2::node::Node<ipc::Ipc>,
    fwd: &mut [Fwd],
    gates: &mut [Gate],
) -> Result<()> {
    for g in gates.iter_mut() {
        let role = g.role;
        let mine = move |f: &&Fwd| f.route().role == role;
        match g.side {
            Side::Plain => {}
            Side::Plant => {
                let alive = g.remote.load(Ordering::Relaxed);
                if g.opened {
                    if !alive && !g.lost_reported {
                        uam_node::errln!(
                            "{}: the {}'s gateway has left (its Zenoh session closed or was lost)",
                            name,
                            g.role.name()
                        );
                        g.lost_reported = true;
                    } else if alive {
                        g.lost_reported = false;
                    }
                    continue;
                }
                if !alive {
                    continue;
                }
                let matched = fwd.iter().filter(mine).all(|f| match f {
                    Fwd::ExportState(e) => e
                        .publisher
                        .matching_status()
                        .wait()
                        .map(|m| m.matching())
                        .unwrap_or(false),
                    _ => true,
                });
                if matched {
                    for f in fwd.iter_mut().filter(|f| f.route().role == g.role) {
                        if !f.is_open() {
                            f.open(node, event)?;
                        }
                    }
                    g.opened = true;
                    uam_node::errln!("{}: the {}'s gateway is connected", name, g.role.name());
                }
            }
            Side::Controller => {
                if g.token.is_some() {
                    continue;
                }
                let ready = fwd.iter().filter(mine).all(|f| match f {
                    Fwd::ImportState(i) => i.tx.as_ref().is_some_and(|t| t.subscribers() >= 1),
                    Fwd::ExportCommand(e) => {
                        e.rx.as_ref().is_some_and(|r| r.publishers() >= 1)
                            && e.publisher
                                .matching_status()
                                .wait()
                                .map(|m| m.matching())
                                .unwrap_or(false)
                    }
                    _ => true,
                });
                if ready {
                    g.token = Some(
                        session
                            .liveliness()
                            .declare_token(token_key(key_instance, g.role))
                            .wait()
                            .map_err(|e| anyhow::anyhow!("zenoh liveliness token: {e}"))?,
                    );
                    g.opened = true;
                    uam_node::errln!(
                        "{}: the {} is connected; announced to the plant's gateway",
                        name,
                        g.role.name()
                    );
                }
            }
        }
    }
    Ok(())
}
