//! The ports of one service: the one builder every process opens a data service with
//! ([`pubsub`]), the sending end [`Tx`] and the receiving end [`Rx`], each with its optional
//! event port for `--strategy event`. Nothing here allocates after setup: [`Tx::send`] copies
//! into a loaned sample and [`Rx::latest`] copies the newest sample out.

use std::fmt::Debug;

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

use crate::transport::{Ipc, IpcError, MAX_NODES, MAX_PUBLISHERS, MAX_SUBSCRIBERS};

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
