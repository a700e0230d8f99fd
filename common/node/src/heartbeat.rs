//! The plant's heartbeat to the launcher: the loop bumps a tick counter, and a thread of
//! normal priority prints `progress <ticks>` twice a second while the count moves.

use std::io::Write;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::Duration;

/// What the loop and the heartbeat thread share.
#[derive(Default)]
pub(crate) struct Heartbeat {
    pub(crate) ticks: AtomicU64,
    pub(crate) done: AtomicBool,
}

/// The heartbeat thread; it ends once `done` is set (or the launcher's pipe is closed).
pub(crate) fn spawn(beat: Arc<Heartbeat>) -> JoinHandle<()> {
    std::thread::spawn(move || {
        let mut shown = 0;
        let mut k = 0u64;
        while !beat.done.load(Ordering::Relaxed) {
            std::thread::sleep(Duration::from_millis(100));
            k += 1;
            let ticks = beat.ticks.load(Ordering::Relaxed);
            // Only a loop that moves is alive: a stuck one goes quiet, and the launcher
            // notices.
            if k.is_multiple_of(5) && ticks != shown {
                shown = ticks;
                // A launcher that died closes the pipe: stop beating, never panic.
                let mut out = std::io::stdout().lock();
                if writeln!(out, "progress {ticks}")
                    .and_then(|_| out.flush())
                    .is_err()
                {
                    break;
                }
            }
        }
    })
}
