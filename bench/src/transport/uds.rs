//! The Unix datagram socket side of the benchmark: a socket pair bound to two paths,
//! non-blocking (busy) or with a bounded read timeout (blocking).

use std::os::unix::net::UnixDatagram;
use std::path::{Path, PathBuf};
use std::time::Duration;

use anyhow::{Context, Result};
use uam_rt::now_ns;

use super::endpoint::{Endpoint, WaitMode};

pub(super) struct Uds {
    pub(super) sock: UnixDatagram,
    wait: WaitMode,
    path: PathBuf,
}

impl Uds {
    pub(super) fn bind(path: &Path, wait: WaitMode) -> Result<Uds> {
        let _ = std::fs::remove_file(path);
        let sock =
            UnixDatagram::bind(path).with_context(|| format!("binding {}", path.display()))?;
        match wait {
            WaitMode::Busy => sock.set_nonblocking(true)?,
            // The timeout only bounds the wait; a message wakes the receiver at once.
            WaitMode::Block => sock.set_read_timeout(Some(Duration::from_millis(100)))?,
        }
        Ok(Uds {
            sock,
            wait,
            path: path.to_path_buf(),
        })
    }
}

impl Drop for Uds {
    fn drop(&mut self) {
        let _ = std::fs::remove_file(&self.path);
    }
}

impl Endpoint for Uds {
    fn send(&mut self, msg: &[u8]) -> Result<()> {
        loop {
            match self.sock.send(msg) {
                Ok(_) => return Ok(()),
                Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => std::hint::spin_loop(),
                Err(e) => return Err(e).context("socket send"),
            }
        }
    }

    fn recv(&mut self, out: &mut [u8], until_ns: u64) -> Result<bool> {
        loop {
            match self.sock.recv(out) {
                Ok(_) => return Ok(true),
                Err(e)
                    if matches!(
                        e.kind(),
                        std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut
                    ) =>
                {
                    if now_ns() >= until_ns {
                        return Ok(false);
                    }
                    if self.wait == WaitMode::Busy {
                        std::hint::spin_loop();
                    }
                }
                Err(e) => return Err(e).context("socket recv"),
            }
        }
    }

    fn refresh(&mut self) -> Result<()> {
        Ok(())
    }
}

pub(super) fn socket_paths(base: &str) -> (PathBuf, PathBuf) {
    (
        PathBuf::from(format!("{base}.a.sock")),
        PathBuf::from(format!("{base}.b.sock")),
    )
}
