//! One MAVLink 2 endpoint over UDP, on a plain `std::net::UdpSocket` (so ports can be
//! ephemeral and the bound address is known), framed by [`crate::mavframe`] (every dropped
//! frame counted by reason) and, when configured, signed and verified by [`crate::signing`].
//! `udpout`: bind an ephemeral port and send to the peer; `udpin`: bind the address and reply to
//! whoever sent the last datagram. Sending serialises into a stack buffer (no allocation).

use std::io;
use std::net::{SocketAddr, UdpSocket};
use std::sync::atomic::{AtomicU8, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Duration;

use mavlink::dialects::common::MavMessage;
use mavlink::MavHeader;

use crate::config::Endpoint;
use crate::mavframe::{self, Parsed, MAX_FRAME};
use crate::signing::Signing;

pub struct Link {
    socket: UdpSocket,
    dest: Arc<Mutex<Option<SocketAddr>>>,
    learn: bool,
    seq: AtomicU8,
    signing: Option<Arc<Signing>>,
    pub system_id: u8,
    pub component_id: u8,
}

/// The receiving side of a link (its own clone of the socket, for the rx thread).
pub struct LinkReader {
    socket: UdpSocket,
    /// `udpin`: where replies go, learnt from each datagram.
    dest: Option<Arc<Mutex<Option<SocketAddr>>>>,
    signing: Option<Arc<Signing>>,
    buf: Box<[u8; 65536]>,
}

impl Link {
    pub fn open(ep: Endpoint, system_id: u8, component_id: u8) -> io::Result<Link> {
        let (socket, dest, learn) = match ep {
            Endpoint::In(a) => (UdpSocket::bind(a)?, None, true),
            Endpoint::Out(a) => {
                let bind: SocketAddr = if a.is_ipv4() {
                    "0.0.0.0:0".parse().expect("literal")
                } else {
                    "[::]:0".parse().expect("literal")
                };
                (UdpSocket::bind(bind)?, Some(a), false)
            }
        };
        Ok(Link {
            socket,
            dest: Arc::new(Mutex::new(dest)),
            learn,
            seq: AtomicU8::new(0),
            signing: None,
            system_id,
            component_id,
        })
    }

    /// A link that sends to `dest` until a datagram arrives from elsewhere (the fake peer of a
    /// `udpin` bridge).
    pub fn open_to(
        bind: SocketAddr,
        dest: SocketAddr,
        system_id: u8,
        component_id: u8,
    ) -> io::Result<Link> {
        Ok(Link {
            socket: UdpSocket::bind(bind)?,
            dest: Arc::new(Mutex::new(Some(dest))),
            learn: true,
            seq: AtomicU8::new(0),
            signing: None,
            system_id,
            component_id,
        })
    }

    /// Signs every frame sent from now on and makes readers created after this verify.
    pub fn with_signing(mut self, s: Option<Arc<Signing>>) -> Link {
        self.signing = s;
        self
    }

    pub fn local_addr(&self) -> io::Result<SocketAddr> {
        self.socket.local_addr()
    }

    pub fn peer(&self) -> Option<SocketAddr> {
        self.dest.lock().ok().and_then(|g| *g)
    }

    /// A reader on a clone of the socket; `recv` returns after `timeout` without data.
    pub fn reader(&self, timeout: Duration) -> io::Result<LinkReader> {
        let socket = self.socket.try_clone()?;
        socket.set_read_timeout(Some(timeout))?;
        Ok(LinkReader {
            socket,
            dest: self.learn.then(|| self.dest.clone()),
            signing: self.signing.clone(),
            buf: Box::new([0u8; 65536]),
        })
    }

    /// Sends one message; `Ok(false)` if no peer is known yet (`udpin` before the first
    /// datagram).
    pub fn send(&self, msg: &MavMessage) -> io::Result<bool> {
        let Some(dest) = self.peer() else {
            return Ok(false);
        };
        let header = MavHeader {
            system_id: self.system_id as u32,
            component_id: self.component_id,
            sequence: self.seq.fetch_add(1, Ordering::Relaxed),
        };
        let mut buf = [0u8; MAX_FRAME];
        let n = mavframe::encode(header, msg, self.signing.as_deref(), &mut buf);
        self.socket.send_to(&buf[..n], dest)?;
        Ok(true)
    }
}

impl LinkReader {
    /// Waits (up to the read timeout) for one datagram and hands each of its frames to `f`;
    /// false if nothing arrived.
    pub fn recv(&mut self, mut f: impl FnMut(Parsed)) -> bool {
        let (n, from) = match self.socket.recv_from(&mut self.buf[..]) {
            Ok(x) => x,
            Err(e) => {
                // Socket errors other than the timeout (e.g. ICMP port unreachable reported on
                // the next recv) are transient on UDP: treat them as a quiet period.
                if !matches!(
                    e.kind(),
                    io::ErrorKind::WouldBlock | io::ErrorKind::TimedOut
                ) {
                    std::thread::sleep(Duration::from_millis(1));
                }
                return false;
            }
        };
        let mut good = false;
        mavframe::decode(&self.buf[..n], self.signing.as_deref(), |p| {
            good |= matches!(p, Parsed::Message(..));
            f(p)
        });
        // Replies go to the last sender of a frame that was accepted: a stray, corrupted or
        // unsigned datagram cannot redirect them.
        if good {
            if let Some(d) = &self.dest {
                if let Ok(mut g) = d.lock() {
                    *g = Some(from);
                }
            }
        }
        true
    }
}
