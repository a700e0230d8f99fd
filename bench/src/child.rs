//! Waiting for a benchmark's child run, bounded: a hung run is killed and named, never waited
//! on forever.

use std::process::{Child, ExitStatus};
use std::time::{Duration, Instant};

use anyhow::{bail, ensure, Result};

/// Polls `child` every 50 ms until it exits; after `limit_s` kills it and fails with
/// "`what` did not finish within N s".
pub fn wait_bounded(child: &mut Child, limit_s: f64, what: &str) -> Result<ExitStatus> {
    let until = Instant::now() + Duration::from_secs_f64(limit_s);
    loop {
        if let Some(s) = child.try_wait()? {
            return Ok(s);
        }
        if Instant::now() > until {
            let _ = child.kill();
            let _ = child.wait();
            bail!("{what} did not finish within {limit_s:.0} s");
        }
        std::thread::sleep(Duration::from_millis(50));
    }
}

/// [`wait_bounded`] for a `uam run` (`what`, e.g. "uam run --ros2") whose stderr is piped:
/// fails with its last stderr line unless it exited successfully.
pub fn wait_run(child: &mut Child, limit_s: f64, what: &str) -> Result<()> {
    let status = wait_bounded(child, limit_s, what)?;
    let mut stderr = String::new();
    if let Some(mut e) = child.stderr.take() {
        use std::io::Read;
        let _ = e.read_to_string(&mut stderr);
    }
    ensure!(
        status.success(),
        "{what} failed ({status}): {}",
        stderr.lines().last().unwrap_or("")
    );
    Ok(())
}
