//! One MAVLink 2 endpoint over UDP, on a plain `std::net::UdpSocket` (so ports can be
//! ephemeral and the bound address is known), with the `mavlink` crate's framing and CRC.
//! `udpout`: bind an ephemeral port and send to the peer; `udpin`: bind the address and reply to
//! whoever sent the last datagram. Sending serialises into a stack buffer (no allocation).

use std::io::{self, Read};
use std::net::{SocketAddr, UdpSocket};
use std::sync::atomic::{AtomicU8, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Duration;

use mavlink::dialects::common::MavMessage;
use mavlink::error::MessageReadError;
use mavlink::{MavHeader, MavlinkReader};

use crate::config::Endpoint;

pub struct Link {
    socket: UdpSocket,
    dest: Arc<Mutex<Option<SocketAddr>>>,
    learn: bool,
    seq: AtomicU8,
    pub system_id: u8,
    pub component_id: u8,
}

/// Reads one datagram per `read`, remembering the sender for `udpin` replies.
struct DatagramRead {
    socket: UdpSocket,
    dest: Option<Arc<Mutex<Option<SocketAddr>>>>,
}

impl Read for DatagramRead {
    fn read(&mut self, buf: &mut [u8]) -> io::Result<usize> {
        let (n, from) = self.socket.recv_from(buf)?;
        if let Some(d) = &self.dest {
            if let Ok(mut g) = d.lock() {
                *g = Some(from);
            }
        }
        Ok(n)
    }
}

pub struct LinkReader {
    reader: MavlinkReader<DatagramRead>,
}

/// What one `recv` gave.
pub enum Received {
    Message(MavHeader, Box<MavMessage>),
    /// Nothing within the read timeout.
    Timeout,
    /// A frame that failed to parse (unknown id, bad payload); counted, dropped.
    Malformed,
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
            system_id,
            component_id,
        })
    }

    pub fn local_addr(&self) -> io::Result<SocketAddr> {
        self.socket.local_addr()
    }

    pub fn peer(&self) -> Option<SocketAddr> {
        self.dest.lock().ok().and_then(|g| *g)
    }

    /// A reader on a clone of the socket, returning `Timeout` after `timeout` without data.
    pub fn reader(&self, timeout: Duration) -> io::Result<LinkReader> {
        let socket = self.socket.try_clone()?;
        socket.set_read_timeout(Some(timeout))?;
        Ok(LinkReader {
            reader: MavlinkReader::new(DatagramRead {
                socket,
                dest: self.learn.then(|| self.dest.clone()),
            }),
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
        let mut buf = [0u8; 300];
        let n = {
            let mut w: &mut [u8] = &mut buf;
            mavlink::write_v2_msg(&mut w, header, msg)
                .map_err(|e| io::Error::other(e.to_string()))?
        };
        self.socket.send_to(&buf[..n], dest)?;
        Ok(true)
    }
}

impl LinkReader {
    pub fn recv(&mut self) -> Received {
        match self.reader.read_any_message::<MavMessage>() {
            Ok((h, m)) => Received::Message(h, Box::new(m)),
            Err(MessageReadError::Io(e))
                if matches!(
                    e.kind(),
                    io::ErrorKind::WouldBlock | io::ErrorKind::TimedOut
                ) =>
            {
                Received::Timeout
            }
            // Socket errors (e.g. ICMP port unreachable reported on the next recv) are transient
            // on UDP: treat them as a quiet period.
            Err(MessageReadError::Io(_)) => {
                std::thread::sleep(Duration::from_millis(1));
                Received::Timeout
            }
            Err(MessageReadError::Parse(_)) => Received::Malformed,
        }
    }
}
