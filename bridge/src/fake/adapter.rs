//! The fake arm adapter and wrist sensor: joint state and wrench frames at a rate over UDP,
//! and a record of the torque frames received.

use std::net::{SocketAddr, UdpSocket};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex, MutexGuard};
use std::thread::JoinHandle;
use std::time::Duration;

use uam_msg::MAX_JOINTS;
use uam_rt::now_ns;

use super::lock;
use crate::wire::{Header, JointFrame, TorqueFrame, WrenchFrame, JOINTS_LEN, WRENCH_LEN};

/// The arm adapter and the wrist sensor: sends joint state and wrench frames at a rate and
/// records the torque frames it receives.
pub struct FakeAdapter {
    /// Where the adapter receives torque frames (the bridge's `arm.send_to`).
    pub torque_addr: SocketAddr,
    socket: Arc<UdpSocket>,
    pub sh: Arc<AdapterShared>,
    handle: Option<JoinHandle<()>>,
}

#[derive(Debug, Clone, Copy, Default)]
pub struct AdapterState {
    pub n_joints: u16,
    pub q: [f64; MAX_JOINTS],
    pub qd: [f64; MAX_JOINTS],
    /// In the sensor frame, as the sensor reports it.
    pub wrench: [f64; 6],
    pub wrench_fault: bool,
}

pub struct AdapterShared {
    stop: AtomicBool,
    silent: AtomicBool,
    pub state: Mutex<AdapterState>,
    /// (receive time, frame) of every torque frame.
    pub torques: Mutex<Vec<(u64, TorqueFrame)>>,
}

impl FakeAdapter {
    /// Binds the torque socket (send the bridge's torque frames here).
    pub fn bind(at: SocketAddr, n_joints: u16) -> std::io::Result<FakeAdapter> {
        let socket = UdpSocket::bind(at)?;
        socket.set_read_timeout(Some(Duration::from_micros(500)))?;
        Ok(FakeAdapter {
            torque_addr: socket.local_addr()?,
            socket: Arc::new(socket),
            sh: Arc::new(AdapterShared {
                stop: AtomicBool::new(false),
                silent: AtomicBool::new(false),
                state: Mutex::new(AdapterState {
                    n_joints,
                    ..AdapterState::default()
                }),
                torques: Mutex::new(Vec::new()),
            }),
            handle: None,
        })
    }

    /// Starts sending joint frames to `joints_to` and wrench frames to `wrench_to` at `hz`.
    pub fn start(
        &mut self,
        joints_to: SocketAddr,
        wrench_to: SocketAddr,
        hz: f64,
    ) -> std::io::Result<()> {
        let (socket, sh) = (self.socket.clone(), self.sh.clone());
        let period = (1e9 / hz) as u64;
        self.handle = Some(
            std::thread::Builder::new()
                .name("fake-adapter".into())
                .spawn(move || {
                    let mut next = now_ns();
                    let mut seq = 0u32;
                    let mut buf = [0u8; 512];
                    while !sh.stop.load(Ordering::Relaxed) {
                        let now = now_ns();
                        if now >= next {
                            next += period;
                            if !sh.silent.load(Ordering::Acquire) {
                                let st = *lock(&sh.state);
                                let header = Header {
                                    n_joints: st.n_joints,
                                    seq,
                                    flags: 0,
                                    stamp_ns: now,
                                };
                                let mut jb = [0u8; JOINTS_LEN];
                                JointFrame {
                                    header,
                                    q: st.q,
                                    qd: st.qd,
                                }
                                .encode(&mut jb);
                                let _ = socket.send_to(&jb, joints_to);
                                let mut wb = [0u8; WRENCH_LEN];
                                WrenchFrame {
                                    header: Header {
                                        n_joints: 0,
                                        flags: u32::from(st.wrench_fault),
                                        ..header
                                    },
                                    wrench: st.wrench,
                                }
                                .encode(&mut wb);
                                let _ = socket.send_to(&wb, wrench_to);
                                seq = seq.wrapping_add(1);
                            }
                        }
                        if let Ok((n, _)) = socket.recv_from(&mut buf) {
                            if let Ok(f) = TorqueFrame::decode(&buf[..n]) {
                                lock(&sh.torques).push((now_ns(), f));
                            }
                        }
                    }
                })?,
        );
        Ok(())
    }

    pub fn set(&self, f: impl FnOnce(&mut AdapterState)) {
        f(&mut lock(&self.sh.state));
    }

    pub fn set_silent(&self, silent: bool) {
        self.sh.silent.store(silent, Ordering::Release);
    }

    /// Sends raw bytes from the adapter's socket (malformed-frame tests).
    pub fn send_raw(&self, bytes: &[u8], to: SocketAddr) -> std::io::Result<usize> {
        self.socket.send_to(bytes, to)
    }

    pub fn torques(&self) -> MutexGuard<'_, Vec<(u64, TorqueFrame)>> {
        lock(&self.sh.torques)
    }
}

impl Drop for FakeAdapter {
    fn drop(&mut self) {
        self.sh.stop.store(true, Ordering::Release);
        if let Some(h) = self.handle.take() {
            let _ = h.join();
        }
    }
}
