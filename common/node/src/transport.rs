//! The transport between plant and controllers: iceoryx2 publish-subscribe with latest-value
//! semantics, one builder for every service so all processes agree, services under
//! `uam/<instance>/`, a per-instance iceoryx2 prefix, stale-node cleanup at start, and the
//! release of an instance's leftovers.
//!
//! The ports themselves (the one service builder, [`Tx`], [`Rx`]) are in [`crate::ports`].

use std::fmt::Debug;

use iceoryx2::node::{NodeState, NodeView};
use iceoryx2::prelude::*;

use uam_msg::Role;

pub use crate::ports::{pubsub, Rx, Tx};
use crate::shm::{instance_file, node_monitor_file, owner_only};

/// The iceoryx2 service flavour of every process: inter-process, single-threaded ports.
pub type Ipc = ipc::Service;

/// Sized for the real port plus rogue-publisher tests (iceoryx2 has no access control, so tests
/// prove that extra writers are rejected, which needs room for them to connect).
pub const MAX_PUBLISHERS: usize = 4;
pub const MAX_SUBSCRIBERS: usize = 4;
pub const MAX_NODES: usize = 8;
/// Longest accepted instance name; keeps iceoryx2 file names well under their limit.
pub const MAX_INSTANCE_LEN: usize = 48;

#[derive(Debug, thiserror::Error)]
pub enum IpcError {
    #[error("instance name `{0}`: {1}")]
    Instance(String, &'static str),
    #[error("iceoryx2 config: {0}")]
    Config(String),
    #[error("iceoryx2 node `{name}`: {reason}")]
    Node { name: String, reason: String },
    #[error("listing iceoryx2 nodes: {0}")]
    List(String),
    #[error("service {service}: message type mismatch: this binary speaks {ours} ({size} bytes); the other side was built from a different message version, rebuild all binaries from one revision")]
    Incompatible {
        service: String,
        ours: &'static str,
        size: usize,
    },
    #[error("service {service}: {reason}")]
    Service { service: String, reason: String },
    #[error("{service}: creating {port}: {reason}")]
    Port {
        service: String,
        port: &'static str,
        reason: String,
    },
    #[error("{service}: send: {reason}")]
    Send { service: String, reason: String },
    #[error("{service}: receive: {reason}")]
    Receive { service: String, reason: String },
}

/// Which of a role's two data services.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Topic {
    /// Plant to controller.
    State,
    /// Controller to plant.
    Command,
}

impl Topic {
    pub fn name(self) -> &'static str {
        match self {
            Topic::State => "state",
            Topic::Command => "command",
        }
    }
}

/// Instance names become part of file names: letters, digits, `_` and `-` only.
pub fn check_instance(instance: &str) -> Result<(), IpcError> {
    if instance.is_empty() {
        return Err(IpcError::Instance(instance.into(), "empty"));
    }
    if instance.len() > MAX_INSTANCE_LEN {
        return Err(IpcError::Instance(
            instance.into(),
            "longer than 48 characters",
        ));
    }
    if !instance
        .chars()
        .all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-')
    {
        return Err(IpcError::Instance(
            instance.into(),
            "only letters, digits, `_` and `-` are allowed",
        ));
    }
    Ok(())
}

/// `uam/<instance>/<role>/<topic>`; the event service for wake-ups has the same name (events
/// and publish-subscribe are separate services in iceoryx2).
pub fn service_name(instance: &str, role: Role, topic: Topic) -> String {
    format!("uam/{instance}/{}/{}", role.name(), topic.name())
}

/// The iceoryx2 config of one instance: its own file prefix, so parallel runs never see each
/// other's services or nodes, under this user's root ([`crate::root`]).
pub fn config(instance: &str) -> Result<Config, IpcError> {
    check_instance(instance)?;
    let mut c = Config::default();
    let root = crate::root::ensure_user_root().map_err(IpcError::Config)?;
    let root_path = iceoryx2::prelude::Path::new(root.as_os_str().as_encoded_bytes())
        .map_err(|e| IpcError::Config(format!("root `{}`: {e:?}", root.display())))?;
    c.global.set_root_path(&root_path);
    let prefix = format!("uam_{instance}_");
    c.global.prefix = FileName::new(prefix.as_bytes())
        .map_err(|e| IpcError::Config(format!("prefix `{prefix}`: {e:?}")))?;
    // How long an opener waits for a service another process is creating (iceoryx2's default
    // is 1 s): on a loaded machine (several runs on two cores) the creator can be descheduled
    // that long, and the opener then fails with `HangsInCreation`. Still a bound.
    c.global.creation_timeout = std::time::Duration::from_secs(5);
    Ok(c)
}

/// Removes what nodes of earlier, crashed runs of this instance left behind (shared memory and
/// files stay after `kill -9` until someone cleans up). Returns how many dead nodes were removed.
pub fn cleanup_stale(config: &Config) -> Result<usize, IpcError> {
    let mut dead = Vec::new();
    Node::<Ipc>::list(config, |state| {
        if let NodeState::Dead(view) = state {
            dead.push(view);
        }
        CallbackProgression::Continue
    })
    .map_err(|e| IpcError::List(format!("{e:?}")))?;
    let n = dead.len();
    for view in dead {
        // Another process may be cleaning the same node at the same moment: not an error.
        let _ = view.try_remove_stale_resources();
    }
    Ok(n)
}

/// A node of this instance, after cleaning up dead ones. Signal handling is ours (see
/// [`install_signal_handlers`]), so iceoryx2 installs none.
pub fn node(instance: &str, name: &str) -> Result<(Node<Ipc>, usize), IpcError> {
    let cfg = config(instance)?;
    let cleaned = cleanup_stale(&cfg)?;
    let node_name = NodeName::new(name).map_err(|e| IpcError::Node {
        name: name.into(),
        reason: format!("{e:?}"),
    })?;
    let node = NodeBuilder::new()
        .name(&node_name)
        .config(&cfg)
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<Ipc>()
        .map_err(|e| IpcError::Node {
            name: name.into(),
            reason: format!("{e:?}"),
        })?;
    owner_only(instance, &cfg, &node).map_err(|reason| IpcError::Node {
        name: name.into(),
        reason,
    })?;
    Ok((node, cleaned))
}

/// One service of an instance as iceoryx2 lists it: its name, pattern and the names of the
/// nodes registered at it (what shows that the follower never opens a leader service).
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
pub struct ServiceEntry {
    pub name: String,
    pub pattern: String,
    pub nodes: Vec<String>,
}

/// Every service under the instance's prefix with its participating nodes.
pub fn list_services(instance: &str) -> Result<Vec<ServiceEntry>, IpcError> {
    let cfg = config(instance)?;
    let mut out = Vec::new();
    Ipc::list(&cfg, |details| {
        let nodes = details
            .dynamic_details
            .as_ref()
            .map(|d| {
                d.nodes
                    .iter()
                    .map(|n| match n {
                        NodeState::Alive(v) => v
                            .details()
                            .as_ref()
                            .map(|d| d.name().to_string())
                            .unwrap_or_else(|| "?".into()),
                        NodeState::Dead(v) => format!(
                            "dead:{}",
                            v.details()
                                .as_ref()
                                .map(|d| d.name().to_string())
                                .unwrap_or_else(|| "?".into())
                        ),
                        NodeState::Inaccessible(id) => format!("inaccessible:{id:?}"),
                        NodeState::Undefined(id) => format!("undefined:{id:?}"),
                    })
                    .collect()
            })
            .unwrap_or_default();
        out.push(ServiceEntry {
            name: details.static_details.name().to_string(),
            pattern: format!("{:?}", details.static_details.messaging_pattern()),
            nodes,
        });
        CallbackProgression::Continue
    })
    .map_err(|e| IpcError::List(format!("{e:?}")))?;
    out.sort_by(|a, b| (&a.name, &a.pattern).cmp(&(&b.name, &b.pattern)));
    Ok(out)
}

/// The instances that have files of this user's in `/dev/shm` (`uam_<instance>_<40 hex>...`), whether or not a
/// node of theirs is alive: how `uam ls --clean` finds what a killed process left with no node
/// file beside it (a test killed before it released its instance).
pub fn shm_instances() -> Vec<String> {
    let Ok(rd) = std::fs::read_dir("/dev/shm") else {
        return Vec::new();
    };
    use std::os::unix::fs::MetadataExt;
    // SAFETY: geteuid(2) cannot fail.
    let me = unsafe { libc::geteuid() };
    let mut out: Vec<String> = rd
        .flatten()
        .filter(|e| e.metadata().is_ok_and(|m| m.uid() == me))
        .filter_map(|e| instance_of(e.file_name().to_str()?).map(str::to_string))
        .collect();
    out.sort();
    out.dedup();
    out
}

/// The instance a `/dev/shm` file name belongs to: what stands between `uam_` and the first
/// `_` that [`instance_file`] accepts the rest after.
fn instance_of(name: &str) -> Option<&str> {
    let rest = name.strip_prefix("uam_")?;
    rest.match_indices('_')
        .map(|(i, _)| i)
        .find(|&i| i > 0 && instance_file(&rest[i + 1..]))
        .map(|i| &rest[..i])
        .filter(|inst| check_instance(inst).is_ok())
}

/// What [`release_instance`] did.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Released {
    /// Dead nodes whose resources were cleaned up.
    pub dead_cleaned: usize,
    /// Files of the instance removed: its `*.global_mgmt` node counter and whatever services
    /// dead nodes left (0 while a node is alive).
    pub files_removed: usize,
    /// Nodes of the instance still alive (not dead): the node counter stays for them.
    pub alive: usize,
}

/// After a run: cleans up dead nodes of the instance (a `kill -9` leaves their shared memory)
/// and, when no node of it is alive any more, removes the 16-byte `*.global_mgmt` file each
/// prefix leaves in `/dev/shm` and any service files still under the prefix. While any node of
/// the instance is alive (one this launcher did not start: a third-party client, a test's node)
/// the file is that node's node counter and stays; the next release of the instance after the
/// last node has left removes it.
pub fn release_instance(instance: &str) -> Result<Released, IpcError> {
    let cfg = config(instance)?;
    let cleaned = cleanup_stale(&cfg)?;
    let mut alive = 0;
    Node::<Ipc>::list(&cfg, |state| {
        if !matches!(state, NodeState::Dead(_)) {
            alive += 1;
        }
        CallbackProgression::Continue
    })
    .map_err(|e| IpcError::List(format!("{e:?}")))?;
    if alive > 0 {
        return Ok(Released {
            dead_cleaned: cleaned,
            files_removed: 0,
            alive,
        });
    }
    // No node of the instance is alive, so every file under its prefix is stale: the node
    // counter, and any service that iceoryx2's dead-node cleanup left whole (seen after a
    // `kill -9` of a whole run: a stats service's static and dynamic configs, no port in them).
    // So is a node monitor that no listing reports: a process killed while it created its
    // node leaves `nodes/uam_<instance>_<id>.node_monitor` without the node's other files.
    let prefix = format!("uam_{instance}_");
    let services = crate::root::user_root().join("services");
    let nodes = crate::root::user_root().join("nodes");
    let mut removed = 0;
    for dir in [
        std::path::Path::new("/dev/shm"),
        services.as_path(),
        nodes.as_path(),
    ] {
        let Ok(rd) = std::fs::read_dir(dir) else {
            continue;
        };
        for entry in rd.flatten() {
            let name = entry.file_name();
            let ours = name
                .to_str()
                .and_then(|n| n.strip_prefix(&prefix))
                .is_some_and(|rest| instance_file(rest) || node_monitor_file(rest));
            if ours && std::fs::remove_file(entry.path()).is_ok() {
                removed += 1;
            }
        }
    }
    Ok(Released {
        dead_cleaned: cleaned,
        files_removed: removed,
        alive: 0,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_and_instances() {
        assert_eq!(
            service_name("t1", Role::Follower, Topic::Command),
            "uam/t1/follower/command"
        );
        assert!(check_instance("run_12-a").is_ok());
        assert!(check_instance("a/b").is_err());
        assert!(check_instance("").is_err());
        assert!(config("x y").is_err());
    }

    /// A test's own instance, released when the test ends, passed or failed: declared before
    /// the node, so it drops after it, when no node of the instance is alive.
    struct Scratch(String);

    impl Drop for Scratch {
        fn drop(&mut self) {
            let _ = release_instance(&self.0);
        }
    }

    #[test]
    fn a_shm_file_names_its_instance() {
        let hash = "112437a14a36c452eeea7e2aefc2af954fc5a3f2";
        assert_eq!(
            instance_of(&format!("uam_ut12_{hash}.service")),
            Some("ut12")
        );
        assert_eq!(
            instance_of(&format!("uam_a_b_{hash}_node.0_10_0.global_mgmt")),
            Some("a_b")
        );
        assert_eq!(instance_of(&format!("iox2_{hash}.service")), None);
        assert_eq!(instance_of("uam_plain"), None);
    }

    #[test]
    fn latest_value_round_trip_and_listing() {
        use uam_msg::StateV2;
        let inst = format!("ut{}", std::process::id());
        let _released = Scratch(inst.clone());
        let (node, _) = node(&inst, "uam-test").unwrap();
        let name = service_name(&inst, Role::Leader, Topic::State);
        let tx = Tx::<StateV2>::new(&node, &name, false).unwrap();
        let rx = Rx::<StateV2>::new(&node, &name, false).unwrap();
        assert_eq!(tx.subscribers(), 1);
        assert_eq!(rx.publishers(), 1);
        for seq in 1..=3 {
            tx.send(&StateV2 {
                seq,
                ..StateV2::ZERO
            })
            .unwrap();
        }
        // Buffer 1 with safe overflow: only the newest survives.
        assert_eq!(rx.latest().unwrap().map(|s| s.seq), Some(3));
        assert_eq!(rx.latest().unwrap(), None);
        let list = list_services(&inst).unwrap();
        assert!(
            list.iter()
                .any(|s| s.name == name && s.nodes == vec!["uam-test".to_string()]),
            "{list:?}"
        );
    }

    #[test]
    fn wrong_type_is_refused() {
        use uam_msg::{CommandV1, StateV2};
        let inst = format!("ut{}b", std::process::id());
        let _released = Scratch(inst.clone());
        let (node, _) = node(&inst, "uam-test").unwrap();
        let name = service_name(&inst, Role::Leader, Topic::State);
        let _tx = Tx::<StateV2>::new(&node, &name, false).unwrap();
        let e = Rx::<CommandV1>::new(&node, &name, false).err().unwrap();
        assert!(matches!(e, IpcError::Incompatible { .. }), "{e}");
        assert!(e.to_string().contains("uam_command_v1"), "{e}");
    }
}
