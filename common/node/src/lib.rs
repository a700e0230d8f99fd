//! The transport between plant and controllers (SPEC 5): iceoryx2 publish-subscribe with
//! latest-value semantics, one builder for every service so all processes agree, services under
//! `uam/<instance>/`, a per-instance iceoryx2 prefix, stale-node cleanup at start, and the stop
//! flag the process loops poll.
//!
//! Nothing here allocates after setup: [`Tx::send`] copies into a loaned sample and
//! [`Rx::latest`] copies the newest sample out.

pub mod args;
pub mod backend;
pub mod plant_loop;

pub use backend::{screen, Backend, PortStats, Tick};
pub use plant_loop::{chain, exit, serve, LoopArgs};

use std::fmt::Debug;
use std::sync::atomic::{AtomicBool, AtomicI32, Ordering};

use iceoryx2::node::{NodeState, NodeView};
use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::port::update_connections::UpdateConnections;
use iceoryx2::prelude::*;
use iceoryx2::service::builder::publish_subscribe::{
    PublishSubscribeOpenError, PublishSubscribeOpenOrCreateError,
};
use iceoryx2::service::port_factory::publish_subscribe::PortFactory as PubSubFactory;

use uam_msg::{RejectCounts, Role};

/// The iceoryx2 service flavour of every process: inter-process, single-threaded ports.
pub type Ipc = ipc::Service;

/// Sized for the real port plus rogue-publisher tests (SPEC 5: no access control, so tests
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
/// other's services or nodes.
pub fn config(instance: &str) -> Result<Config, IpcError> {
    check_instance(instance)?;
    let mut c = Config::default();
    let prefix = format!("uam_{instance}_");
    c.global.prefix = FileName::new(prefix.as_bytes())
        .map_err(|e| IpcError::Config(format!("prefix `{prefix}`: {e:?}")))?;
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

/// Takes group and other access off what iceoryx2 0.10 leaves wider than owner-only for a
/// node: the instance's `*.global_mgmt` node counter in `/dev/shm` (created `0666`, since
/// iceoryx2 opens it with `enable_global_access`) and the node's own directory under
/// `<root>/nodes` (`0750`). iceoryx2 sets these modes with `fchmod` after creating the file, so
/// the umask cannot narrow them; everything else it creates is `0600` or `0400` already.
/// A file that has vanished meanwhile (a launcher's cleanup) is fine; one we may not change
/// (another user's) is an error.
fn owner_only(instance: &str, cfg: &Config, node: &Node<Ipc>) -> Result<(), String> {
    use std::os::unix::fs::PermissionsExt;
    let narrow = |path: &std::path::Path, mode: u32| -> Result<(), String> {
        match std::fs::metadata(path) {
            Ok(m) if m.permissions().mode() & 0o077 == 0 => Ok(()),
            Ok(_) => std::fs::set_permissions(path, std::fs::Permissions::from_mode(mode))
                .or_else(|e| match e.kind() {
                    std::io::ErrorKind::NotFound => Ok(()),
                    _ => Err(e),
                })
                .map_err(|e| format!("making {} owner-only: {e}", path.display())),
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(()),
            Err(e) => Err(format!("{}: {e}", path.display())),
        }
    };
    let prefix = format!("uam_{instance}_");
    if let Ok(dir) = std::fs::read_dir("/dev/shm") {
        for entry in dir.flatten() {
            let name = entry.file_name();
            let Some(rest) = name.to_str().and_then(|n| n.strip_prefix(&prefix)) else {
                continue;
            };
            // `<prefix><40 hex>_node...global_mgmt`, as in `release_instance`.
            if rest.len() > 40
                && rest.as_bytes()[..40].iter().all(u8::is_ascii_hexdigit)
                && rest[40..].starts_with("_node")
                && rest.ends_with(".global_mgmt")
            {
                narrow(&entry.path(), 0o600)?;
            }
        }
    }
    let dir = std::path::Path::new(&cfg.global.node_dir().to_string())
        .join(node.id().value().to_string());
    narrow(&dir, 0o700)
}

/// The one builder of every data service: latest value (history 0, subscriber buffer 1, safe
/// overflow: a new sample replaces an unread one), room for rogue publishers. The type name
/// carries the message version, so a mismatch fails here with [`IpcError::Incompatible`].
pub fn pubsub<T: Debug + ZeroCopySend + Copy + 'static>(
    node: &Node<Ipc>,
    name: &str,
) -> Result<PubSubFactory<Ipc, T, ()>, IpcError> {
    let svc = |reason: String| IpcError::Service {
        service: name.into(),
        reason,
    };
    let sname = ServiceName::new(name).map_err(|e| svc(format!("invalid name: {e:?}")))?;
    node.service_builder(&sname)
        .publish_subscribe::<T>()
        .history_size(0)
        .subscriber_max_buffer_size(1)
        .subscriber_max_borrowed_samples(1)
        .enable_safe_overflow(true)
        .max_publishers(MAX_PUBLISHERS)
        .max_subscribers(MAX_SUBSCRIBERS)
        .max_nodes(MAX_NODES)
        .open_or_create()
        .map_err(|e| match e {
            PublishSubscribeOpenOrCreateError::PublishSubscribeOpenError(
                PublishSubscribeOpenError::IncompatibleTypes,
            ) => IpcError::Incompatible {
                service: name.into(),
                // SAFETY: returns the static type-name string, no other effect.
                ours: unsafe { <T as ZeroCopySend>::type_name() },
                size: std::mem::size_of::<T>(),
            },
            other => svc(format!("{other:?}")),
        })
}

/// Wake-up events for `--strategy event`: same name as the data service.
fn event_service(
    node: &Node<Ipc>,
    name: &str,
) -> Result<iceoryx2::service::port_factory::event::PortFactory<Ipc>, IpcError> {
    let svc = |reason: String| IpcError::Service {
        service: format!("{name} (event)"),
        reason,
    };
    let sname = ServiceName::new(name).map_err(|e| svc(format!("invalid name: {e:?}")))?;
    node.service_builder(&sname)
        .event()
        .max_notifiers(MAX_PUBLISHERS)
        .max_listeners(MAX_SUBSCRIBERS)
        .max_nodes(MAX_NODES)
        .open_or_create()
        .map_err(|e| svc(format!("{e:?}")))
}

/// Sending end of one service.
pub struct Tx<T: Debug + ZeroCopySend + Copy + 'static> {
    pub name: String,
    factory: PubSubFactory<Ipc, T, ()>,
    publisher: Publisher<Ipc, T, ()>,
    notifier: Option<Notifier<Ipc>>,
}

impl<T: Debug + ZeroCopySend + Copy + 'static> Tx<T> {
    /// `notify`: also notify the same-named event service after each send.
    pub fn new(node: &Node<Ipc>, name: &str, notify: bool) -> Result<Tx<T>, IpcError> {
        let factory = pubsub::<T>(node, name)?;
        let port = |port, e: &dyn Debug| IpcError::Port {
            service: name.into(),
            port,
            reason: format!("{e:?}"),
        };
        let publisher = factory
            .publisher_builder()
            .create()
            .map_err(|e| port("publisher", &e))?;
        publisher
            .update_connections()
            .map_err(|e| port("publisher connections", &e))?;
        let notifier = if notify {
            let ev = event_service(node, name)?;
            Some(
                ev.notifier_builder()
                    .create()
                    .map_err(|e| port("notifier", &e))?,
            )
        } else {
            None
        };
        Ok(Tx {
            name: name.into(),
            factory,
            publisher,
            notifier,
        })
    }

    /// Copies `value` into shared memory and delivers it (then wakes a listener, if any).
    pub fn send(&self, value: &T) -> Result<(), IpcError> {
        let err = |e: &dyn Debug| IpcError::Send {
            service: self.name.clone(),
            reason: format!("{e:?}"),
        };
        let sample = self.publisher.loan_uninit().map_err(|e| err(&e))?;
        let sample = sample.write_payload(*value);
        sample.send().map_err(|e| err(&e))?;
        if let Some(n) = &self.notifier {
            n.notify().map_err(|e| err(&e))?;
        }
        Ok(())
    }

    /// Subscribers connected to this service (the plant's start-up handshake).
    pub fn subscribers(&self) -> usize {
        self.factory.dynamic_config().number_of_subscribers()
    }
}

/// Receiving end of one service.
pub struct Rx<T: Debug + ZeroCopySend + Copy + 'static> {
    pub name: String,
    factory: PubSubFactory<Ipc, T, ()>,
    subscriber: Subscriber<Ipc, T, ()>,
    listener: Option<Listener<Ipc>>,
}

impl<T: Debug + ZeroCopySend + Copy + 'static> Rx<T> {
    /// `listen`: also open a listener on the same-named event service.
    pub fn new(node: &Node<Ipc>, name: &str, listen: bool) -> Result<Rx<T>, IpcError> {
        let factory = pubsub::<T>(node, name)?;
        let port = |port, e: &dyn Debug| IpcError::Port {
            service: name.into(),
            port,
            reason: format!("{e:?}"),
        };
        let subscriber = factory
            .subscriber_builder()
            .buffer_size(1)
            .create()
            .map_err(|e| port("subscriber", &e))?;
        subscriber
            .update_connections()
            .map_err(|e| port("subscriber connections", &e))?;
        let listener = if listen {
            let ev = event_service(node, name)?;
            Some(
                ev.listener_builder()
                    .create()
                    .map_err(|e| port("listener", &e))?,
            )
        } else {
            None
        };
        Ok(Rx {
            name: name.into(),
            factory,
            subscriber,
            listener,
        })
    }

    /// Calls `f` for every sample waiting, oldest first (one per connected publisher at most,
    /// buffer 1): non-blocking.
    pub fn drain(&self, mut f: impl FnMut(&T)) -> Result<usize, IpcError> {
        let mut n = 0;
        loop {
            match self.subscriber.receive() {
                Ok(Some(sample)) => {
                    n += 1;
                    f(&*sample);
                }
                Ok(None) => return Ok(n),
                Err(e) => {
                    return Err(IpcError::Receive {
                        service: self.name.clone(),
                        reason: format!("{e:?}"),
                    })
                }
            }
        }
    }

    /// The newest waiting sample, if any (non-blocking).
    pub fn latest(&self) -> Result<Option<T>, IpcError> {
        let mut last = None;
        self.drain(|v| last = Some(*v))?;
        Ok(last)
    }

    /// Publishers connected to this service (the plant's start-up handshake).
    pub fn publishers(&self) -> usize {
        self.factory.dynamic_config().number_of_publishers()
    }

    /// Blocks until a wake-up event arrives or `timeout` passes (sleeps `timeout` if this
    /// receiver has no listener). Drains every pending event so the next wait blocks again.
    ///
    /// The listener's file descriptor is multiplexed here with ppoll(2), as iceoryx2's WaitSet
    /// does with epoll, because both of iceoryx2's bounded waits round the bound up: a
    /// WaitSet's epoll_wait takes whole milliseconds and `Listener::timed_wait` sets
    /// SO_RCVTIMEO, which the kernel counts in jiffies (a 100 us timeout measured 8 ms here).
    /// ppoll's timespec is served by a high-resolution timer.
    pub fn wait_event(&self, timeout: std::time::Duration) -> bool {
        use iceoryx2::prelude::FileDescriptorBased;
        match &self.listener {
            Some(l) => {
                let mut got = false;
                let _ = l.try_wait(|_| got = true);
                if got {
                    return true;
                }
                // SAFETY: the descriptor is borrowed for this call only, not stored or closed.
                let fd = unsafe { l.file_descriptor().native_handle() };
                let mut pfd = libc::pollfd {
                    fd,
                    events: libc::POLLIN,
                    revents: 0,
                };
                let ts = libc::timespec {
                    tv_sec: timeout.as_secs() as libc::time_t,
                    tv_nsec: timeout.subsec_nanos() as libc::c_long,
                };
                // SAFETY: one valid pollfd, a valid timespec, no signal mask change.
                let rc = unsafe { libc::ppoll(&mut pfd, 1, &ts, std::ptr::null()) };
                if rc > 0 {
                    let _ = l.try_wait(|_| got = true);
                }
                got
            }
            None => {
                std::thread::sleep(timeout);
                false
            }
        }
    }

    pub fn has_listener(&self) -> bool {
        self.listener.is_some()
    }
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

/// After a run: cleans up dead nodes of the instance (a `kill -9` leaves their shared memory)
/// and, when no node of it is alive any more, removes the 16-byte `*.global_mgmt` file each
/// prefix leaves in `/dev/shm`. Returns (dead nodes cleaned, files removed).
pub fn release_instance(instance: &str) -> Result<(usize, usize), IpcError> {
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
        return Ok((cleaned, 0));
    }
    let prefix = format!("uam_{instance}_");
    let mut removed = 0;
    if let Ok(dir) = std::fs::read_dir("/dev/shm") {
        for entry in dir.flatten() {
            let name = entry.file_name();
            let Some(name) = name.to_str() else { continue };
            // Exactly `<prefix><40 hex>_node...global_mgmt`: another instance whose name merely
            // starts with ours has a `_` or non-hex character within those 40.
            let Some(rest) = name.strip_prefix(&prefix) else {
                continue;
            };
            let ours = rest.len() > 40
                && rest.as_bytes()[..40].iter().all(u8::is_ascii_hexdigit)
                && rest[40..].starts_with("_node")
                && rest.ends_with(".global_mgmt");
            if ours && std::fs::remove_file(entry.path()).is_ok() {
                removed += 1;
            }
        }
    }
    Ok((cleaned, removed))
}

// ---------------------------------------------------------------------------------------------
// Stopping

static STOP: AtomicBool = AtomicBool::new(false);
static SIGNAL: AtomicI32 = AtomicI32::new(0);

extern "C" fn on_signal(sig: libc::c_int) {
    // Async-signal-safe: two atomic stores.
    SIGNAL.store(sig, Ordering::SeqCst);
    STOP.store(true, Ordering::SeqCst);
}

/// SIGINT and SIGTERM set the stop flag; loops poll [`stop_requested`] once per cycle, so a
/// process stops within a period (sleeps are bounded by one period).
pub fn install_signal_handlers() {
    for sig in [libc::SIGINT, libc::SIGTERM] {
        // SAFETY: a zeroed sigaction with a plain handler and an empty mask is valid; the
        // handler only touches atomics.
        unsafe {
            let mut sa: libc::sigaction = std::mem::zeroed();
            sa.sa_sigaction = on_signal as extern "C" fn(libc::c_int) as usize;
            libc::sigemptyset(&mut sa.sa_mask);
            libc::sigaction(sig, &sa, std::ptr::null_mut());
        }
    }
}

pub fn stop_requested() -> bool {
    STOP.load(Ordering::Relaxed)
}

/// Requests a stop from inside the process (e.g. a fatal error on another thread).
pub fn request_stop() {
    STOP.store(true, Ordering::SeqCst);
}

/// The signal that requested the stop, if one did.
pub fn stop_signal() -> Option<i32> {
    match SIGNAL.load(Ordering::Relaxed) {
        0 => None,
        s => Some(s),
    }
}

// ---------------------------------------------------------------------------------------------
// Process loops shared by uam-leader and uam-follower, and the per-process stats file

/// How the processes are clocked (SPEC 6).
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Mode {
    /// The plant is the clock: each tick waits (bounded) for both answers. Deterministic.
    Lockstep,
    /// Each process on its own absolute-deadline loop; latest-value, non-blocking reads.
    Realtime,
}

impl std::str::FromStr for Mode {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "lockstep" => Ok(Mode::Lockstep),
            "realtime" => Ok(Mode::Realtime),
            _ => Err(format!(
                "unknown mode `{s}` (expected lockstep or realtime)"
            )),
        }
    }
}

impl Mode {
    pub fn name(self) -> &'static str {
        match self {
            Mode::Lockstep => "lockstep",
            Mode::Realtime => "realtime",
        }
    }
}

/// How a lockstep process waits for its next message: spin (yielding the core, since three
/// busy-polling processes on two cores starve each other) for `spin_ns`, then sleep in steps
/// of `sleep_ns`, or block on the wake-up event when the port has a listener.
#[derive(Debug, Clone, Copy)]
pub struct Poller {
    pub spin_ns: u64,
    pub sleep_ns: u64,
    idle_since: Option<u64>,
}

/// Longer than the plant's step (65-100 us), so a controller is still spinning when the next
/// state comes; measured best of 20-1000 us here (docs/ARCHITECTURE.md, "Processes and timing").
pub const LOCKSTEP_SPIN_NS: u64 = 150_000;
pub const LOCKSTEP_SLEEP_NS: u64 = 20_000;

impl Poller {
    pub fn new(spin_ns: u64, sleep_ns: u64) -> Poller {
        Poller {
            spin_ns,
            sleep_ns,
            idle_since: None,
        }
    }
    /// A message arrived: the next wait starts spinning again.
    pub fn reset(&mut self) {
        self.idle_since = None;
    }
    /// One bounded wait step: returns by `deadline_ns` at the latest.
    pub fn idle<T: Debug + ZeroCopySend + Copy + 'static>(
        &mut self,
        rx: Option<&Rx<T>>,
        deadline_ns: u64,
    ) {
        let now = uam_rt::now_ns();
        let since = *self.idle_since.get_or_insert(now);
        if now >= deadline_ns {
            return;
        }
        if let Some(rx) = rx.filter(|r| r.has_listener()) {
            let wait = (deadline_ns - now).min(10_000_000);
            rx.wait_event(std::time::Duration::from_nanos(wait));
        } else if now - since < self.spin_ns {
            std::thread::yield_now();
        } else {
            let _ = uam_rt::sleep_until_ns((now + self.sleep_ns).min(deadline_ns));
        }
    }
}

/// Transport counters of one process, written to its stats file.
#[derive(Debug, Clone, Copy, Default, serde::Serialize, serde::Deserialize)]
pub struct IoCounters {
    /// Messages received and accepted.
    pub received: u64,
    /// Rejected by validation, by reason.
    #[serde(flatten)]
    pub rejected: RejectCounts,
    /// Commands that answered an older state than the one due (lockstep: late answers).
    pub late_answers: u64,
    /// Messages sent.
    pub sent: u64,
    /// Periods in which the input was stale (controllers: a hold was sent instead).
    pub stale_periods: u64,
    /// Hold commands sent (controllers).
    pub holds: u64,
    /// Stale episodes entered.
    pub stale_entries: u64,
    /// Trajectory rows the logger could not take in time (realtime; zero in lockstep).
    pub rows_dropped: u64,
}

/// How a process ended.
#[derive(Debug, Clone, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum End {
    /// Ran to the scenario's end.
    Completed,
    /// SIGINT/SIGTERM.
    Stopped,
    /// A fatal error (its one-line text).
    Failed(String),
}

/// What a process writes to its `--stats FILE` at exit (the launcher merges `latency`).
#[derive(Debug, serde::Serialize)]
pub struct ProcessStats<'a> {
    pub process: &'a str,
    pub mode: Mode,
    pub end: End,
    pub counters: IoCounters,
    pub knobs: &'a [uam_rt::KnobResult],
    /// `LatencyStats::to_bytes` as JSON.
    pub latency: serde_json::Value,
}

/// Writes the stats file; errors are returned as text (the caller reports them on stderr).
pub fn write_stats(
    path: &std::path::Path,
    stats: &ProcessStats,
    latency: &uam_rt::LatencyStats,
) -> Result<(), String> {
    let lat = latency.to_bytes().map_err(|e| e.to_string())?;
    let v: serde_json::Value = serde_json::from_slice(&lat).map_err(|e| e.to_string())?;
    let s = ProcessStats {
        latency: v,
        end: stats.end.clone(),
        ..*stats
    };
    let text = serde_json::to_string_pretty(&s).map_err(|e| e.to_string())?;
    std::fs::write(path, text).map_err(|e| format!("{}: {e}", path.display()))
}

/// A stats file read back by the launcher.
#[derive(Debug)]
pub struct ReadStats {
    pub process: String,
    pub end: End,
    pub counters: IoCounters,
    pub knobs: Vec<uam_rt::KnobResult>,
    pub latency: uam_rt::LatencyStats,
}

pub fn read_stats(path: &std::path::Path) -> Result<ReadStats, String> {
    #[derive(serde::Deserialize)]
    struct File {
        process: String,
        end: End,
        counters: IoCounters,
        knobs: Vec<uam_rt::KnobResult>,
        latency: serde_json::Value,
    }
    let text = std::fs::read(path).map_err(|e| format!("{}: {e}", path.display()))?;
    let f: File = serde_json::from_slice(&text).map_err(|e| format!("{}: {e}", path.display()))?;
    let bytes = serde_json::to_vec(&f.latency).map_err(|e| e.to_string())?;
    let latency =
        uam_rt::LatencyStats::from_bytes(&bytes).map_err(|e| format!("{}: {e}", path.display()))?;
    Ok(ReadStats {
        process: f.process,
        end: f.end,
        counters: f.counters,
        knobs: f.knobs,
        latency,
    })
}

/// Options of a controller process's loop.
#[derive(Debug, Clone, Copy)]
pub struct ControllerOpts {
    pub role: Role,
    pub mode: Mode,
    pub strategy: uam_rt::WaitStrategy,
    pub period_ns: u64,
    /// Realtime: phase after the plant's tick.
    pub offset_ns: u64,
    pub stale_periods: u64,
    pub n_joints: usize,
    /// No first state within this: error (the plant never came up).
    pub startup_timeout_ns: u64,
    /// No state for this long after having had some: error (the plant died or hangs).
    pub peer_timeout_ns: u64,
    /// Lockstep: how long a waiter yields before it sleeps ([`LOCKSTEP_SPIN_NS`]).
    pub spin_ns: u64,
}

impl ControllerOpts {
    /// The options both controller binaries build from their command line. The phase offset
    /// defaults to half a period after the plant's tick, or none when the plant's event wakes
    /// the controller (the expected time is then the tick itself).
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        role: Role,
        p: &uam_model::params::Params,
        mode: Mode,
        strategy: uam_rt::WaitStrategy,
        offset_us: Option<u64>,
        startup_timeout_ms: u64,
        peer_timeout_ms: u64,
        spin_us: u64,
    ) -> ControllerOpts {
        let period_ns = p.control_period_ns();
        let default_offset = if strategy == uam_rt::WaitStrategy::Event {
            0
        } else {
            period_ns / 2
        };
        ControllerOpts {
            role,
            mode,
            strategy,
            period_ns,
            offset_ns: offset_us
                .map(|u| u * 1000)
                .unwrap_or(default_offset)
                .min(period_ns - 1),
            stale_periods: p.timing.stale_periods as u64,
            n_joints: p.n_joints(),
            startup_timeout_ns: startup_timeout_ms * 1_000_000,
            peer_timeout_ns: peer_timeout_ms * 1_000_000,
            spin_ns: spin_us * 1000,
        }
    }
}

#[derive(Debug, thiserror::Error)]
pub enum LoopError {
    #[error(transparent)]
    Ipc(#[from] IpcError),
    #[error(transparent)]
    Rt(#[from] uam_rt::RtError),
    #[error("no state from the plant within {0:.1} s of start")]
    NoFirstState(f64),
    #[error("no state from the plant for {0:.1} s (last state seq {1})")]
    PlantSilent(f64, u64),
}

/// Validates every waiting state; the newest valid one is returned (older ones it supersedes
/// are dropped: latest value).
fn fresh_state(
    rx: &Rx<uam_msg::StateV1>,
    o: &ControllerOpts,
    last_seq: &mut Option<u64>,
    io: &mut IoCounters,
) -> Result<Option<uam_msg::StateV1>, IpcError> {
    let mut fresh = None;
    rx.drain(|s| match s.validate(o.role, o.n_joints, *last_seq) {
        Ok(()) => {
            *last_seq = Some(s.seq);
            io.received += 1;
            fresh = Some(*s);
        }
        Err(r) => io.rejected.count(r),
    })?;
    Ok(fresh)
}

/// The controller loop of `uam-leader` and `uam-follower`: answer each fresh state; in
/// realtime, a state older than `stale_periods` gets the controller's hold instead. Returns
/// when the plant's last state has been answered, on a stop request, or with an error.
pub fn run_controller<C: uam_control::Controller>(
    ctrl: &mut C,
    o: &ControllerOpts,
    rx: &Rx<uam_msg::StateV1>,
    tx: &Tx<uam_msg::CommandV1>,
    stats: &mut uam_rt::LatencyStats,
    io: &mut IoCounters,
) -> Result<End, LoopError> {
    use uam_msg::state_flags;
    use uam_rt::{now_ns, Metric, MonotonicClock, Pacer, WaitStrategy};
    let start = now_ns();
    let mut last_seq = None;
    let mut last: Option<uam_msg::StateV1> = None;
    let mut last_fresh_ns = start;
    let silent =
        |last: &Option<uam_msg::StateV1>, last_fresh_ns: u64, now: u64| -> Result<(), LoopError> {
            match last {
                None if now - start > o.startup_timeout_ns => {
                    Err(LoopError::NoFirstState((now - start) as f64 * 1e-9))
                }
                Some(s) if now - last_fresh_ns > o.peer_timeout_ns => Err(LoopError::PlantSilent(
                    (now - last_fresh_ns) as f64 * 1e-9,
                    s.seq,
                )),
                _ => Ok(()),
            }
        };
    let answer = |ctrl: &mut C,
                  s: &uam_msg::StateV1,
                  recv: u64,
                  stats: &mut uam_rt::LatencyStats,
                  io: &mut IoCounters|
     -> Result<(), IpcError> {
        stats.record_span(Metric::IpcState, s.stamp_pub_ns, recv);
        let mut c = ctrl.step(s);
        c.stamp_state_recv_ns = recv;
        c.stamp_pub_ns = now_ns();
        tx.send(&c)?;
        io.sent += 1;
        Ok(())
    };
    match o.mode {
        Mode::Lockstep => {
            let mut poll = Poller::new(o.spin_ns, LOCKSTEP_SLEEP_NS);
            loop {
                if stop_requested() {
                    return Ok(End::Stopped);
                }
                let t0 = now_ns();
                if let Some(s) = fresh_state(rx, o, &mut last_seq, io)? {
                    poll.reset();
                    answer(ctrl, &s, t0, stats, io)?;
                    stats.record_compute(t0, now_ns());
                    last = Some(s);
                    last_fresh_ns = t0;
                    if s.flags & state_flags::LAST != 0 {
                        return Ok(End::Completed);
                    }
                    continue;
                }
                silent(&last, last_fresh_ns, t0)?;
                // Bounded: at most until the next stop/timeout check.
                poll.idle(Some(rx), t0 + 10_000_000);
            }
        }
        Mode::Realtime => {
            let mut pacer = Pacer::new(MonotonicClock, o.period_ns, o.offset_ns, 0, o.strategy)?;
            let mut stale = false;
            loop {
                if stop_requested() {
                    return Ok(End::Stopped);
                }
                let tick = if o.strategy == WaitStrategy::Event && rx.has_listener() {
                    pacer.wait_event(|_deadline, bound| {
                        let now = now_ns();
                        if bound > now {
                            rx.wait_event(std::time::Duration::from_nanos(bound - now))
                        } else {
                            false
                        }
                    })
                } else {
                    pacer.wait()
                };
                stats.record_tick(&tick);
                let t0 = now_ns();
                if let Some(s) = fresh_state(rx, o, &mut last_seq, io)? {
                    answer(ctrl, &s, t0, stats, io)?;
                    stats.record_compute(t0, now_ns());
                    last = Some(s);
                    last_fresh_ns = t0;
                    stale = false;
                    if s.flags & state_flags::LAST != 0 {
                        return Ok(End::Completed);
                    }
                    continue;
                }
                if let Some(s) = last {
                    if t0.saturating_sub(last_fresh_ns) > o.stale_periods * o.period_ns {
                        // Stale input: the safe hold, every period, until states return.
                        if !stale {
                            io.stale_entries += 1;
                            stale = true;
                        }
                        io.stale_periods += 1;
                        let mut c = ctrl.hold(&s);
                        c.stamp_pub_ns = now_ns();
                        tx.send(&c)?;
                        io.sent += 1;
                        io.holds += 1;
                        stats.record_compute(t0, now_ns());
                    }
                }
                silent(&last, last_fresh_ns, t0)?;
            }
        }
    }
}

/// Everything a controller process does around its loop: signals, node (after stale-node
/// cleanup), its two ports (only `<role>/*`), RT knobs, the `ready` line on stdout, the loop,
/// and the stats file at exit (also after an error).
pub fn serve_controller<C: uam_control::Controller>(
    ctrl: &mut C,
    o: &ControllerOpts,
    instance: &str,
    stats_path: Option<&std::path::Path>,
    knobs: &uam_rt::RtKnobs,
) -> Result<End, LoopError> {
    use std::io::Write;
    use uam_msg::{CommandV1, StateV1};
    install_signal_handlers();
    let role = o.role.name();
    let (node, cleaned) = node(instance, &format!("uam-{role}"))?;
    if cleaned > 0 {
        eprintln!("uam-{role}: removed {cleaned} dead iceoryx2 node(s) of instance {instance}");
    }
    let event = o.strategy == uam_rt::WaitStrategy::Event;
    let rx = Rx::<StateV1>::new(&node, &service_name(instance, o.role, Topic::State), event)?;
    let tx = Tx::<CommandV1>::new(
        &node,
        &service_name(instance, o.role, Topic::Command),
        event,
    )?;
    let applied = uam_rt::apply(knobs);
    for k in applied.iter().filter(|k| !k.applied) {
        eprintln!("uam-{role}: warning: {k}");
    }
    let mut stats =
        uam_rt::LatencyStats::new(role, o.period_ns).on_cpu(uam_rt::pinned_cpu(knobs, &applied));
    let mut io = IoCounters::default();
    println!("ready uam-{role} {}", std::process::id());
    let _ = std::io::stdout().flush();
    let result = run_controller(ctrl, o, &rx, &tx, &mut stats, &mut io);
    if let Some(path) = stats_path {
        let end = match &result {
            Ok(e) => e.clone(),
            Err(e) => End::Failed(e.to_string()),
        };
        let ps = ProcessStats {
            process: role,
            mode: o.mode,
            end,
            counters: io,
            knobs: &applied,
            latency: serde_json::Value::Null,
        };
        if let Err(e) = write_stats(path, &ps, &stats) {
            eprintln!("uam-{role}: writing stats: {e}");
        }
    }
    result
}

/// The RT knobs a process asks for: SCHED_FIFO, mlockall and pinning in realtime, only a
/// 1 ns timer slack in lockstep (its short sleeps would otherwise be stretched by 50 us).
pub fn knobs_for(mode: Mode, rt: bool, fifo_priority: i32, cpu: Option<usize>) -> uam_rt::RtKnobs {
    match (mode, rt) {
        (Mode::Realtime, true) => uam_rt::RtKnobs {
            fifo_priority: Some(fifo_priority),
            mlockall: true,
            cpu,
            timer_slack_ns: Some(1),
        },
        _ => uam_rt::RtKnobs {
            fifo_priority: None,
            mlockall: false,
            cpu,
            timer_slack_ns: Some(1),
        },
    }
}

/// Reads the resolved parameters a launcher wrote (complete TOML, validated).
pub fn read_params(path: &std::path::Path) -> Result<uam_model::params::Params, String> {
    let text = std::fs::read_to_string(path).map_err(|e| format!("{}: {e}", path.display()))?;
    let p: uam_model::params::Params = toml::from_str(&text)
        .map_err(|e| format!("{}: {}", path.display(), e.to_string().replace('\n', " ")))?;
    p.validate()
        .map_err(|e| format!("{}: {e}", path.display()))?;
    Ok(p)
}

/// Writes `v` as pretty JSON (for binaries without their own serde_json).
pub fn write_json<T: serde::Serialize>(path: &std::path::Path, v: &T) -> Result<(), String> {
    let text = serde_json::to_string_pretty(v).map_err(|e| e.to_string())?;
    std::fs::write(path, text + "\n").map_err(|e| format!("{}: {e}", path.display()))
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

    #[test]
    fn latest_value_round_trip_and_listing() {
        use uam_msg::StateV1;
        let inst = format!("ut{}", std::process::id());
        let (node, _) = node(&inst, "uam-test").unwrap();
        let name = service_name(&inst, Role::Leader, Topic::State);
        let tx = Tx::<StateV1>::new(&node, &name, false).unwrap();
        let rx = Rx::<StateV1>::new(&node, &name, false).unwrap();
        assert_eq!(tx.subscribers(), 1);
        assert_eq!(rx.publishers(), 1);
        for seq in 1..=3 {
            tx.send(&StateV1 {
                seq,
                ..StateV1::ZERO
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
        use uam_msg::{CommandV1, StateV1};
        let inst = format!("ut{}b", std::process::id());
        let (node, _) = node(&inst, "uam-test").unwrap();
        let name = service_name(&inst, Role::Leader, Topic::State);
        let _tx = Tx::<StateV1>::new(&node, &name, false).unwrap();
        let e = Rx::<CommandV1>::new(&node, &name, false).err().unwrap();
        assert!(matches!(e, IpcError::Incompatible { .. }), "{e}");
        assert!(e.to_string().contains("uam_command_v1"), "{e}");
    }
}
