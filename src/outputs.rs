//! What a finished simulated run leaves besides its trajectory: the MCAP log and the figures
//! (`uam sim` and `uam run` alike).

use std::path::Path;

use anyhow::Result;
use uam_model::params::Params;

/// Closes a log written during the run and gives its path.
pub type Finish = Box<dyn FnOnce() -> Result<std::path::PathBuf>>;

/// The MCAP log of a finished run (the one written during the run, closed by `stream`, else
/// converted from trajectory.csv with log times from its wall-clock `start`), and its figures
/// unless `figures` is false; failures here are reported, not fatal.
pub fn after_run(
    dir: &Path,
    p: &Params,
    start: std::time::SystemTime,
    figures: bool,
    stream: Option<Finish>,
) {
    if figures {
        match uam::figures::plot_runs(&[dir.to_path_buf()], dir) {
            Ok(figs) => outln!("{} figures in {}", figs.len(), dir.display()),
            Err(e) => errln!("warning: figures not written: {e:#}"),
        }
    }
    let written = match stream {
        Some(finish) => finish(),
        None => uam::mcap_log::write_mcap(dir, p, uam::mcap_log::unix_ns(start)),
    };
    match written {
        Ok(p) => outln!("MCAP log {}", p.display()),
        Err(e) => errln!("warning: MCAP log not written: {e:#}"),
    }
}
