//! `--live [ADDR]` and `--pace F`, shared by `uam sim` and `uam run`.

use std::net::SocketAddr;
use std::path::Path;
use std::time::SystemTime;

use anyhow::Result;
use clap::Args;

use uam::viz::live::{parse_addr, Live, DEFAULT_ADDR};
use uam_model::params::Params;

#[derive(Args, Debug, Clone, Default)]
pub struct LiveArgs {
    /// Stream the run to Foxglove while it goes (WebSocket, subprotocol foxglove.sdk.v1; in
    /// Foxglove: Open connection > Foxglove WebSocket > ws://ADDR). Default 127.0.0.1:8765;
    /// port 0 picks a free one (printed).
    #[arg(long, value_name = "ADDR", num_args = 0..=1, default_missing_value = DEFAULT_ADDR, value_parser = parse_addr)]
    pub live: Option<SocketAddr>,
    /// Lockstep: run at this many sim seconds per wall second (1.0: real time, to watch it;
    /// the plant's compute figures then include the hold).
    #[arg(long, value_name = "F")]
    pub pace: Option<f64>,
}

impl LiveArgs {
    /// `--pace`, checked.
    pub fn pace(&self) -> Result<Option<f64>> {
        if let Some(f) = self.pace {
            anyhow::ensure!(
                f.is_finite() && f > 0.0,
                "--pace: {f} must be a positive number (sim seconds per wall second)"
            );
        }
        Ok(self.pace)
    }

    /// Starts the live view on `out/trajectory.csv` if `--live` was given (the run must not
    /// have created the file yet: an old one is removed here).
    pub fn start(&self, out: &Path, p: &Params, start: SystemTime) -> Result<Option<Live>> {
        let Some(addr) = self.live else {
            return Ok(None);
        };
        let csv = out.join("trajectory.csv");
        let _ = std::fs::remove_file(&csv);
        let live = Live::start(addr, csv, p, uam::mcap_log::unix_ns(start))?;
        outln!(
            "live view: ws://{} (Foxglove: Open connection > Foxglove WebSocket; layout docs/foxglove/uam-layout.json)",
            live.addr()
        );
        Ok(Some(live))
    }
}

/// Ends a live view after its run; a failure is reported, not fatal.
pub fn finish(live: Option<Live>) {
    if let Some(l) = live {
        match l.finish() {
            Ok(s) => outln!(
                "live view: {} of {} rows streamed",
                s.rows_streamed,
                s.rows_seen
            ),
            Err(e) => errln!("warning: live view: {e:#}"),
        }
    }
}
