//! Pacing a lockstep run to a multiple of real time (`--pace`), so it can be watched live.

use std::time::{Duration, Instant};

/// Sleeps until `wall_s` seconds after `start` (returns at once if that has passed).
pub fn hold_until(start: Instant, wall_s: f64) {
    if !(wall_s.is_finite() && wall_s > 0.0) {
        return;
    }
    let due = start + Duration::from_secs_f64(wall_s);
    let now = Instant::now();
    if due > now {
        std::thread::sleep(due - now);
    }
}
