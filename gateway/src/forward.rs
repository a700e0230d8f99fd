//! One forwarded service in either direction, latest value both ways.
//!
//! Export (iceoryx2 to Zenoh): the newest sample on the iceoryx2 port is put on the key.
//! Import (Zenoh to iceoryx2): Zenoh's callback checks the attachment and size and leaves the
//! message in a one-place slot (a newer one replaces it: counted as dropped); the gateway's
//! loop takes it, validates it like any receiver does, and publishes it on iceoryx2.

use std::fmt::Debug;
use std::sync::{Arc, Mutex};
use std::thread::Thread;

use anyhow::{anyhow, Result};
use hdrhistogram::Histogram;
use iceoryx2::prelude::ZeroCopySend;
use uam_msg::{CommandV1, Reject, Role, StateV2};
use uam_node::{Ipc, Rx, Tx};
use zenoh::bytes::ZBytes;
use zenoh::pubsub::{Publisher, Subscriber};
use zenoh::qos::{CongestionControl, Priority};
use zenoh::Wait;

use crate::stats::{hop_histogram, Counters, ServiceStats};
use crate::wire::{self, WireReject};

/// What the gateway needs of a message type.
pub trait Message: Debug + ZeroCopySend + Copy + Send + 'static {
    fn seq(&self) -> u64;
    fn stamp_pub_ns(&self) -> u64;
    fn check(&self, role: Role, n_joints: usize, last: Option<u64>) -> Result<(), Reject>;
}

impl Message for StateV2 {
    fn seq(&self) -> u64 {
        self.seq
    }
    fn stamp_pub_ns(&self) -> u64 {
        self.stamp_pub_ns
    }
    fn check(&self, role: Role, n: usize, last: Option<u64>) -> Result<(), Reject> {
        self.validate(role, n, last)
    }
}

impl Message for CommandV1 {
    fn seq(&self) -> u64 {
        self.seq
    }
    fn stamp_pub_ns(&self) -> u64 {
        self.stamp_pub_ns
    }
    fn check(&self, role: Role, n: usize, last: Option<u64>) -> Result<(), Reject> {
        self.validate(role, n, last)
    }
}

/// Where a service is: its role and topic, its iceoryx2 name and its Zenoh key.
#[derive(Debug, Clone)]
pub struct Route {
    pub role: Role,
    pub topic: uam_node::Topic,
    pub service: String,
    pub key: String,
}

impl Route {
    pub fn label(&self) -> String {
        format!("{}/{}", self.role.name(), self.topic.name())
    }
}

/// The publisher options of every key: drop rather than queue (latest value), sent at once.
pub fn declare_publisher(session: &zenoh::Session, key: &str) -> Result<Publisher<'static>> {
    session
        .declare_publisher(key.to_string())
        .congestion_control(CongestionControl::Drop)
        .priority(Priority::RealTime)
        .express(true)
        .wait()
        .map_err(|e| anyhow!("zenoh publisher {key}: {e}"))
}

/// iceoryx2 to Zenoh.
pub struct Export<T: Message> {
    pub route: Route,
    pub rx: Option<Rx<T>>,
    pub publisher: Publisher<'static>,
    attachment: ZBytes,
    last_seq: Option<u64>,
    pub counters: Counters,
}

impl<T: Message> Export<T> {
    pub fn new(session: &zenoh::Session, route: Route) -> Result<Export<T>> {
        let publisher = declare_publisher(session, &route.key)?;
        Ok(Export {
            route,
            rx: None,
            publisher,
            attachment: ZBytes::from(wire::type_name::<T>()),
            last_seq: None,
            counters: Counters::default(),
        })
    }

    pub fn open(&mut self, node: &iceoryx2::node::Node<Ipc>) -> Result<()> {
        self.rx = Some(Rx::new(node, &self.route.service, false)?);
        Ok(())
    }

    /// Forwards the newest waiting sample; true if there was one.
    pub fn poll(&mut self) -> Result<bool> {
        let Some(rx) = &self.rx else { return Ok(false) };
        let mut newest: Option<T> = None;
        let mut n = 0u64;
        rx.drain(|m| {
            n += 1;
            newest = Some(*m);
        })?;
        let Some(m) = newest else { return Ok(false) };
        self.counters.dropped += n - 1;
        self.counters.note_seq(self.last_seq, m.seq());
        self.last_seq = Some(m.seq());
        match self
            .publisher
            .put(wire::encode(&m))
            .attachment(self.attachment.clone())
            .wait()
        {
            Ok(()) => self.counters.forwarded += 1,
            Err(_) => self.counters.dropped += 1,
        }
        Ok(true)
    }

    pub fn stats(&self) -> ServiceStats {
        ServiceStats {
            direction: "export",
            service: self.route.label(),
            key: self.route.key.clone(),
            counters: self.counters,
            hop_ns: None,
        }
    }
}

/// The one-place slot between Zenoh's callback and the gateway's loop.
struct Slot<T> {
    value: Option<T>,
    dropped: u64,
    rejected_type: u64,
    rejected_size: u64,
}

/// Zenoh to iceoryx2.
pub struct Import<T: Message> {
    pub route: Route,
    pub tx: Option<Tx<T>>,
    _subscriber: Subscriber<()>,
    slot: Arc<Mutex<Slot<T>>>,
    n_joints: usize,
    last_seq: Option<u64>,
    pub counters: Counters,
    hop: Histogram<u64>,
}

impl<T: Message> Import<T> {
    /// `wake`: the gateway's loop thread, unparked when a message arrives.
    pub fn new(
        session: &zenoh::Session,
        route: Route,
        n_joints: usize,
        wake: Thread,
    ) -> Result<Import<T>> {
        let slot = Arc::new(Mutex::new(Slot {
            value: None,
            dropped: 0,
            rejected_type: 0,
            rejected_size: 0,
        }));
        let s = Arc::clone(&slot);
        let subscriber = session
            .declare_subscriber(route.key.clone())
            .callback(move |sample| {
                let payload = sample.payload().to_bytes();
                let att = sample.attachment().map(|a| a.to_bytes());
                let decoded = wire::decode::<T>(&payload, att.as_deref());
                let mut g = s.lock().unwrap_or_else(|p| p.into_inner());
                match decoded {
                    Ok(m) => {
                        if g.value.replace(m).is_some() {
                            g.dropped += 1;
                        }
                        drop(g);
                        wake.unpark();
                    }
                    Err(WireReject::Type) => g.rejected_type += 1,
                    Err(WireReject::Size) => g.rejected_size += 1,
                }
            })
            .wait()
            .map_err(|e| anyhow!("zenoh subscriber {}: {e}", route.key))?;
        Ok(Import {
            route,
            tx: None,
            _subscriber: subscriber,
            slot,
            n_joints,
            last_seq: None,
            counters: Counters::default(),
            hop: hop_histogram(),
        })
    }

    /// `event`: also notify the service's event (receivers with `--strategy event`).
    pub fn open(&mut self, node: &iceoryx2::node::Node<Ipc>, event: bool) -> Result<()> {
        self.tx = Some(Tx::new(node, &self.route.service, event)?);
        Ok(())
    }

    /// Validates and publishes the message waiting in the slot; true if there was one.
    pub fn poll(&mut self) -> Result<bool> {
        let m = {
            let mut g = self.slot.lock().unwrap_or_else(|p| p.into_inner());
            g.value.take()
        };
        let Some(m) = m else { return Ok(false) };
        let Some(tx) = &self.tx else {
            // Not connected on this side yet: nobody to give it to.
            self.counters.dropped += 1;
            return Ok(true);
        };
        match m.check(self.route.role, self.n_joints, self.last_seq) {
            Err(r) => self.counters.rejected.count(r),
            Ok(()) => {
                self.counters.note_seq(self.last_seq, m.seq());
                self.last_seq = Some(m.seq());
                tx.send(&m)?;
                let now = uam_rt::now_ns();
                self.hop
                    .saturating_record(now.saturating_sub(m.stamp_pub_ns()).max(1));
                self.counters.forwarded += 1;
            }
        }
        Ok(true)
    }

    /// Counters with what Zenoh's callback counted.
    pub fn totals(&self) -> Counters {
        let g = self.slot.lock().unwrap_or_else(|p| p.into_inner());
        let mut c = self.counters;
        c.dropped += g.dropped;
        c.rejected_type += g.rejected_type;
        c.rejected_size += g.rejected_size;
        c
    }

    pub fn stats(&self) -> ServiceStats {
        ServiceStats {
            direction: "import",
            service: self.route.label(),
            key: self.route.key.clone(),
            counters: self.totals(),
            hop_ns: Some(uam_rt::LatencySummary::of(&self.hop)),
        }
    }
}
