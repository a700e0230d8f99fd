//! The launcher's entry in this user's list of runs: `<root>/uam-instances/<instance>.json`
//! (the root of `uam_node::root`), written once the processes are started and removed when the
//! run ends; `uam ls` reads it. A launcher that was killed leaves its entry behind, which is
//! how `uam ls` tells a dead run.

use std::path::PathBuf;

use serde::{Deserialize, Serialize};

/// One process of a run as the entry records it.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct EntryProcess {
    pub role: String,
    pub binary: String,
    pub pid: u32,
}

/// What `uam ls` knows of a run.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Entry {
    pub instance: String,
    pub launcher_pid: u32,
    pub mode: String,
    pub scenario: String,
    /// The run's output folder, absolute.
    pub out: String,
    /// Unix time the processes were started, s.
    pub started_unix_s: f64,
    pub processes: Vec<EntryProcess>,
}

/// The directory of the entries.
pub fn dir() -> PathBuf {
    uam_node::root::user_root().join("uam-instances")
}

/// A written entry; dropping it removes the file.
pub struct Registration(Option<PathBuf>);

impl Registration {
    /// Writes `e`; a failure is a warning (the run does not depend on being listed).
    pub fn write(e: &Entry) -> Registration {
        let d = dir();
        let path = d.join(format!("{}.json", e.instance));
        // The root first, owner-only: the entry is written while the run's processes start,
        // and a plain `create_dir_all` here could make the root before they do, world-readable.
        let ok = uam_node::root::ensure_user_root()
            .map_err(std::io::Error::other)
            .and_then(|_| std::fs::create_dir_all(&d))
            .and_then(|_| {
                serde_json::to_vec_pretty(e)
                    .map_err(std::io::Error::other)
                    .and_then(|b| std::fs::write(&path, b))
            })
            .map_err(|err| errln!("uam run: warning: {}: {err}", path.display()));
        Registration(ok.ok().map(|_| path))
    }
}

impl Drop for Registration {
    fn drop(&mut self) {
        if let Some(p) = self.0.take() {
            let _ = std::fs::remove_file(p);
        }
    }
}

/// Every entry in the directory (unreadable ones are skipped).
pub fn read_all() -> Vec<(PathBuf, Entry)> {
    let Ok(rd) = std::fs::read_dir(dir()) else {
        return Vec::new();
    };
    let mut out: Vec<(PathBuf, Entry)> = rd
        .flatten()
        .map(|f| f.path())
        .filter(|p| p.extension().is_some_and(|x| x == "json"))
        .filter_map(|p| {
            let e = serde_json::from_slice(&std::fs::read(&p).ok()?).ok()?;
            Some((p, e))
        })
        .collect();
    out.sort_by(|a, b| a.1.started_unix_s.total_cmp(&b.1.started_unix_s));
    out
}
