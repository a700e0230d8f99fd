//! The disk budget of a run: what it will write, checked against the free space of its output
//! folder before anything starts (`uam sim`, `uam run`).
//!
//! A row of trajectory.csv is about 22 bytes per column (measured: 1565 bytes for the 71 columns
//! of two 3-joint arms); 24 are counted. The MCAP log made from it takes 0.5-0.6 of the CSV
//! (measured 0.51 and 0.59); 0.6 is counted. The figures take ~1.4 MB (2 counted), the JSON
//! files and logs of a short run well under 1 MB (1 counted); a three-process run's stats
//! files grow with its length (their list of long-compute and late events: 6.2 MB for a loaded
//! one-hour lockstep run), 2 kB per simulated second counted.

use std::path::Path;

use anyhow::{bail, Result};
use clap::Args;

const BYTES_PER_COLUMN: u64 = 24;
const MCAP_PER_CSV: f64 = 0.6;
const FIGURES: u64 = 2 << 20;
const SMALL_FILES: u64 = 1 << 20;
const STATS_PER_S: f64 = 2000.0;

#[derive(Args, Debug, Clone)]
pub struct DiskArgs {
    /// Refuse a run whose output would take more than this share of the output folder's free
    /// space (0 < share <= 1).
    #[arg(long, default_value_t = 0.5)]
    pub disk_share: f64,
    /// Skip the disk budget (a run that fills the disk still stops cleanly, with complete rows).
    #[arg(long)]
    pub no_disk_check: bool,
}

impl Default for DiskArgs {
    fn default() -> DiskArgs {
        DiskArgs {
            disk_share: 0.5,
            no_disk_check: false,
        }
    }
}

/// Bytes a run of `rows` trajectory rows of `n_joints`-joint arms writes, with or without its
/// figures, with `stats_s` seconds of the processes' stats files (0 in one process).
pub fn estimate(rows: u64, n_joints: usize, figures: bool, stats_s: f64) -> u64 {
    let row = BYTES_PER_COLUMN * uam_plant::trajectory::columns(n_joints).len() as u64;
    let csv = rows.saturating_add(1).saturating_mul(row);
    let mcap = (csv as f64 * MCAP_PER_CSV) as u64;
    csv.saturating_add(mcap)
        .saturating_add(if figures { FIGURES } else { 0 })
        .saturating_add(SMALL_FILES)
        .saturating_add((stats_s.max(0.0) * STATS_PER_S) as u64)
}

/// Free bytes (for an unprivileged user) of the file system holding `dir`, or its nearest
/// existing ancestor.
pub fn free_bytes(dir: &Path) -> Result<u64> {
    let abs = std::path::absolute(dir)?;
    let existing = abs
        .ancestors()
        .find(|d| d.exists())
        .unwrap_or(Path::new("/"));
    let c = std::ffi::CString::new(existing.as_os_str().as_encoded_bytes())?;
    // SAFETY: a zeroed statvfs is a valid out-parameter; `c` is a NUL-terminated path.
    let mut s: libc::statvfs = unsafe { std::mem::zeroed() };
    if unsafe { libc::statvfs(c.as_ptr(), &mut s) } != 0 {
        bail!(
            "free space of {}: {}",
            existing.display(),
            std::io::Error::last_os_error()
        );
    }
    Ok((s.f_bavail as u64).saturating_mul(s.f_frsize as u64))
}

/// Refuses, in one line, a run that would not fit in `out`'s free space or take more than the
/// allowed share of it; `remedy` says what shrinks it.
pub fn check(d: &DiskArgs, out: &Path, bytes: u64, remedy: &str) -> Result<()> {
    anyhow::ensure!(
        d.disk_share.is_finite() && d.disk_share > 0.0 && d.disk_share <= 1.0,
        "--disk-share: {} must be in (0, 1]",
        d.disk_share
    );
    if d.no_disk_check {
        return Ok(());
    }
    let free = free_bytes(out)?;
    if bytes as f64 > d.disk_share * free as f64 {
        bail!(
            "this run would write about {} into {}, which has {} free (at most {:.0}% of it \
             allowed, --disk-share): {remedy}",
            human(bytes),
            out.display(),
            human(free),
            d.disk_share * 100.0
        );
    }
    Ok(())
}

/// Bytes as `1.5 GB`.
pub fn human(b: u64) -> String {
    let units = ["B", "kB", "MB", "GB", "TB", "PB", "EB"];
    let mut v = b as f64;
    let mut u = 0;
    while v >= 1000.0 && u + 1 < units.len() {
        v /= 1000.0;
        u += 1;
    }
    if u == 0 {
        format!("{b} B")
    } else {
        format!("{v:.1} {}", units[u])
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn estimate_scales_with_rows_and_refuses_what_cannot_fit() {
        let hour = estimate(3_600_000, 3, false, 0.0);
        // 71 columns x 24 bytes x 1.6 per row, 3.6 M rows: ~9.8 GB.
        assert!((9.0e9..11.0e9).contains(&(hour as f64)), "{}", human(hour));
        let thinned = estimate(3_600, 3, false, 3600.0);
        assert!(thinned < 20_000_000, "{}", human(thinned));
        assert_eq!(human(1_500_000_000), "1.5 GB");
        let d = DiskArgs::default();
        let e = check(&d, Path::new("/tmp"), u64::MAX / 2, "shorten it").unwrap_err();
        assert!(e.to_string().contains("shorten it"), "{e}");
        check(&d, Path::new("/tmp"), 1, "").unwrap();
    }
}
