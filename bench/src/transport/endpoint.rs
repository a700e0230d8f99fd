//! What both transports offer the benchmark: one side of a ping-pong link, and the sequence
//! number every message carries in its first 8 bytes.

use anyhow::Result;
use clap::ValueEnum;
use serde::Serialize;

/// How a receiver waits for the next message.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum WaitMode {
    /// Spin on a non-blocking receive.
    Busy,
    /// Block in the kernel (iceoryx2 listener / blocking recv) until woken.
    Block,
}

/// One side of a ping-pong link.
pub(super) trait Endpoint {
    fn send(&mut self, msg: &[u8]) -> Result<()>;
    /// Waits for a message until `until_ns` (CLOCK_MONOTONIC); `false` on timeout.
    fn recv(&mut self, out: &mut [u8], until_ns: u64) -> Result<bool>;
    /// Picks up peers that appeared since the ports were created.
    fn refresh(&mut self) -> Result<()>;
}

pub(super) fn seq_of(b: &[u8]) -> u64 {
    let mut s = [0u8; 8];
    s.copy_from_slice(&b[..8]);
    u64::from_le_bytes(s)
}

pub(super) fn set_seq(b: &mut [u8], seq: u64) {
    b[..8].copy_from_slice(&seq.to_le_bytes());
}
