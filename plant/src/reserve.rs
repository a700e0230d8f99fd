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
        let ok = std::fs::File::create(&path).and_then(|mut f| {
            f.write_all(&vec![0u8; RESERVE_BYTES])
                .and_then(|_| f.sync_data())
        });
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
