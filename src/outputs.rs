//! What a finished simulated run leaves besides its trajectory: the MCAP log and the figures
//! (`uam sim` and `uam run` alike).

use std::path::Path;

use uam_model::params::Params;

/// The MCAP log of a finished run (log times from its wall-clock `start`), and its figures
/// unless `figures` is false; failures here are reported, not fatal.
pub fn after_run(dir: &Path, p: &Params, start: std::time::SystemTime, figures: bool) {
    if figures {
        match uam::figures::plot_runs(&[dir.to_path_buf()], dir) {
            Ok(figs) => outln!("{} figures in {}", figs.len(), dir.display()),
            Err(e) => errln!("warning: figures not written: {e:#}"),
        }
    }
    match uam::mcap_log::write_mcap(dir, p, uam::mcap_log::unix_ns(start)) {
        Ok(p) => outln!("MCAP log {}", p.display()),
        Err(e) => errln!("warning: MCAP log not written: {e:#}"),
    }
}
