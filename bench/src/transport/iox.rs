//! The iceoryx2 side of the benchmark: one publish-subscribe service per direction with the
//! system's QoS and `[u8]` slices, and an event service per direction for the blocking wait.

use std::time::Duration;

use anyhow::{Context, Result};
use iceoryx2::node::Node;
use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::port::update_connections::UpdateConnections;
use iceoryx2::prelude::*;
use uam_rt::now_ns;

use super::endpoint::{Endpoint, WaitMode};

pub(super) struct Iox {
    _node: Node<ipc::Service>,
    publisher: Publisher<ipc::Service, [u8], ()>,
    subscriber: Subscriber<ipc::Service, [u8], ()>,
    notifier: Notifier<ipc::Service>,
    listener: Listener<ipc::Service>,
    wait: WaitMode,
}

fn iox_config(prefix: &str) -> Result<Config> {
    // Defaults, not a config file found on this host: reproducible, and no lookup warning.
    let mut config = Config::default();
    config.global.prefix = FileName::new(prefix.as_bytes())
        .map_err(|e| anyhow::anyhow!("iceoryx2 prefix '{prefix}': {e:?}"))?;
    Ok(config)
}

fn service_name(s: &str) -> Result<ServiceName> {
    ServiceName::new(s).map_err(|e| anyhow::anyhow!("service name '{s}': {e:?}"))
}

impl Iox {
    pub(super) fn open(
        prefix: &str,
        base: &str,
        tx: &str,
        rx: &str,
        tx_len: usize,
        wait: WaitMode,
    ) -> Result<Iox> {
        let config = iox_config(prefix)?;
        let node = NodeBuilder::new()
            .config(&config)
            .create::<ipc::Service>()
            .context("creating the iceoryx2 node")?;
        let pubsub = |dir: &str| -> Result<_> {
            node.service_builder(&service_name(&format!("{base}/{dir}"))?)
                .publish_subscribe::<[u8]>()
                .history_size(0)
                .subscriber_max_buffer_size(1)
                .enable_safe_overflow(true)
                .open_or_create()
                .with_context(|| format!("opening the {dir} service"))
        };
        let event = |dir: &str| -> Result<_> {
            node.service_builder(&service_name(&format!("{base}/{dir}"))?)
                .event()
                .open_or_create()
                .with_context(|| format!("opening the {dir} event service"))
        };
        let publisher = pubsub(tx)?
            .publisher_builder()
            .initial_max_slice_len(tx_len)
            .create()
            .context("creating the publisher")?;
        let subscriber = pubsub(rx)?
            .subscriber_builder()
            .buffer_size(1)
            .create()
            .context("creating the subscriber")?;
        let notifier = event(tx)?
            .notifier_builder()
            .create()
            .context("creating the notifier")?;
        let listener = event(rx)?
            .listener_builder()
            .create()
            .context("creating the listener")?;
        Ok(Iox {
            _node: node,
            publisher,
            subscriber,
            notifier,
            listener,
            wait,
        })
    }

    fn try_recv(&mut self, out: &mut [u8]) -> Result<bool> {
        match self.subscriber.receive().context("receiving")? {
            Some(s) => {
                let p = s.payload();
                let n = p.len().min(out.len());
                out[..n].copy_from_slice(&p[..n]);
                Ok(true)
            }
            None => Ok(false),
        }
    }
}

impl Endpoint for Iox {
    fn send(&mut self, msg: &[u8]) -> Result<()> {
        let s = self
            .publisher
            .loan_slice_uninit(msg.len())
            .context("loaning a sample")?;
        s.write_from_slice(msg).send().context("sending")?;
        if self.wait == WaitMode::Block {
            self.notifier.notify().context("notifying")?;
        }
        Ok(())
    }

    fn recv(&mut self, out: &mut [u8], until_ns: u64) -> Result<bool> {
        loop {
            if self.try_recv(out)? {
                return Ok(true);
            }
            let now = now_ns();
            if now >= until_ns {
                return Ok(false);
            }
            match self.wait {
                WaitMode::Busy => std::hint::spin_loop(),
                WaitMode::Block => {
                    let left = Duration::from_nanos((until_ns - now).min(100_000_000));
                    // Drains every pending notification, so a stale one cannot make this spin.
                    self.listener
                        .timed_wait(|_| {}, left)
                        .context("waiting on the listener")?;
                }
            }
        }
    }

    fn refresh(&mut self) -> Result<()> {
        self.publisher
            .update_connections()
            .map_err(|e| anyhow::anyhow!("publisher connections: {e:?}"))?;
        self.subscriber
            .update_connections()
            .map_err(|e| anyhow::anyhow!("subscriber connections: {e:?}"))?;
        self.notifier
            .update_connections()
            .map_err(|e| anyhow::anyhow!("notifier connections: {e:?}"))?;
        Ok(())
    }
}
