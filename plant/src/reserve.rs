//! A run that fills its disk stops cleanly: a little space is held back for the files written
//! at the end (summaries, stats, the launcher's reports), and the trajectory keeps only its
//! complete rows.

use std::io::{Read, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};

/// What the files written after the rows take, with room to spare (measured: ~30 kB).
const RESERVE_BYTES: usize = 256 << 10;

/// Space held in a file beside the trajectory until the run ends or the disk fills.
pub struct Reserve(Option<PathBuf>);

impl Reserve {
    /// Holds [`RESERVE_BYTES`] in `<dir>/.uam-reserve`; on a disk already too full for that,
    /// holds nothing (the budget check refuses such runs before they start).
    pub fn claim(dir: &Path) -> Reserve {
        let path = dir.join(".uam-reserve");
        let ok = std::fs::File::create(&path)
            .and_then(|mut f| allocate(&f).or_else(|_| write_out(&mut f)));
        if ok.is_err() {
            let _ = std::fs::remove_file(&path);
            return Reserve(None);
        }
        Reserve(Some(path))
    }

    /// Gives the space back.
    pub fn release(&mut self) {
        if let Some(p) = self.0.take() {
            let _ = std::fs::remove_file(p);
        }
    }
}

/// The blocks allocated at once, without writing them (no I/O: a run no longer waits ~1 ms
/// for a sync at its start).
fn allocate(f: &std::fs::File) -> std::io::Result<()> {
    use std::os::fd::AsRawFd;
    // SAFETY: fallocate on an open file descriptor; it touches no memory of ours.
    let r = unsafe { libc::fallocate(f.as_raw_fd(), 0, 0, RESERVE_BYTES as libc::off_t) };
    if r == 0 {
        Ok(())
    } else {
        Err(std::io::Error::last_os_error())
    }
}

/// Where `fallocate` is not supported: zeros, synced so the blocks are really taken.
fn write_out(f: &mut std::fs::File) -> std::io::Result<()> {
    f.write_all(&vec![0u8; RESERVE_BYTES])?;
    f.sync_data()
}

impl Drop for Reserve {
    fn drop(&mut self) {
        self.release();
    }
}

/// Cuts `path` after its last newline, so a row that was half written when the disk filled
/// is gone and every remaining line is complete. Returns the file's new length.
pub fn truncate_to_last_line(path: &Path) -> std::io::Result<u64> {
    let mut f = std::fs::OpenOptions::new()
        .read(true)
        .write(true)
        .open(path)?;
    let len = f.metadata()?.len();
    // A row is under 4 kB: the last newline is in the last 64 kB.
    let from = len.saturating_sub(64 << 10);
    f.seek(SeekFrom::Start(from))?;
    let mut tail = Vec::new();
    f.read_to_end(&mut tail)?;
    let keep = match tail.iter().rposition(|&b| b == b'\n') {
        Some(i) => from + i as u64 + 1,
        None => from,
    };
    f.set_len(keep)?;
    Ok(keep)
}

/// Whether `e` is the disk being full (or the user's quota spent).
pub fn is_disk_full(e: &std::io::Error) -> bool {
    use std::io::ErrorKind;
    matches!(e.kind(), ErrorKind::StorageFull | ErrorKind::QuotaExceeded)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_half_row_is_cut_and_the_reserve_is_given_back() {
        let tmp = tempfile::Builder::new()
            .prefix("uam-reserve-")
            .tempdir()
            .unwrap();
        let dir = tmp.path();
        let f = dir.join("t.csv");
        std::fs::write(&f, "a,b\n1,2\n3,").unwrap();
        assert_eq!(truncate_to_last_line(&f).unwrap(), 8);
        assert_eq!(std::fs::read_to_string(&f).unwrap(), "a,b\n1,2\n");
        let mut r = Reserve::claim(dir);
        assert!(dir.join(".uam-reserve").is_file());
        r.release();
        assert!(!dir.join(".uam-reserve").exists());
    }
}
