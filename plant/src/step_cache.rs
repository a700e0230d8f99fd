//! Where the calibration stage keeps its choices: in memory for the process and on disk per
//! executable (`$UAM_CACHE_DIR`, else `$XDG_CACHE_HOME/uam`, else `~/.cache/uam`;
//! `UAM_CACHE_DIR=` empty turns the disk cache off), by a key of the parameters searched.

use std::hash::{Hash, Hasher};
use std::path::PathBuf;
use std::sync::{Arc, Mutex, OnceLock};

use uam_model::params::Params;

use crate::plant::PlantError;
use crate::step_choice::{StepChoice, StepSource};

/// Parameters and executable: a rebuilt binary (another model) never reads an old choice.
pub fn key(p: &Params) -> u64 {
    let mut h = std::collections::hash_map::DefaultHasher::new();
    p.to_toml().hash(&mut h);
    if let Ok(exe) = std::env::current_exe() {
        exe.hash(&mut h);
        if let Ok(m) = std::fs::metadata(&exe) {
            m.len().hash(&mut h);
            if let Ok(t) = m.modified() {
                t.hash(&mut h);
            }
        }
    }
    h.finish()
}

/// The choices of this process, by key (a search in progress holds its slot).
pub type Slot = Arc<OnceLock<Result<StepChoice, PlantError>>>;
static MEMORY: Mutex<Vec<(u64, Slot)>> = Mutex::new(Vec::new());

/// The slot of `key` in this process, made empty if there is none yet.
pub fn slot(key: u64) -> Slot {
    let mut m = MEMORY.lock().unwrap_or_else(|e| e.into_inner());
    match m.iter().find(|(k, _)| *k == key) {
        Some((_, s)) => s.clone(),
        None => {
            let s = Arc::new(OnceLock::new());
            m.push((key, s.clone()));
            s
        }
    }
}

/// What this process has resolved for `key`, if a search has finished.
pub fn made(key: u64) -> Option<Result<StepChoice, PlantError>> {
    MEMORY
        .lock()
        .unwrap_or_else(|e| e.into_inner())
        .iter()
        .find(|(k, _)| *k == key)
        .and_then(|(_, s)| s.get().cloned())
}

fn cache_dir() -> Option<PathBuf> {
    match std::env::var_os("UAM_CACHE_DIR") {
        Some(d) if d.is_empty() => None,
        Some(d) => Some(PathBuf::from(d)),
        None => std::env::var_os("XDG_CACHE_HOME")
            .filter(|d| !d.is_empty())
            .map(|d| PathBuf::from(d).join("uam"))
            .or_else(|| std::env::var_os("HOME").map(|h| PathBuf::from(h).join(".cache/uam"))),
    }
}

fn cache_file(key: u64) -> Option<PathBuf> {
    cache_dir().map(|d| d.join(format!("physics-step-{key:016x}.json")))
}

/// A choice an earlier process kept on disk.
pub fn recall(key: u64) -> Option<StepChoice> {
    let text = std::fs::read_to_string(cache_file(key)?).ok()?;
    let c: StepChoice = serde_json::from_str(&text).ok()?;
    let sane = c.dt_s.is_finite() && c.dt_s > 0.0 && c.substeps >= 1 && c.rk4_limit_s > 0.0;
    sane.then_some(StepChoice {
        source: StepSource::Cached,
        ..c
    })
}

/// Best effort: a cache that cannot be written costs the next process a search, nothing more.
pub fn remember(key: u64, c: &StepChoice) {
    let Some(path) = cache_file(key) else {
        return;
    };
    let Some(dir) = path.parent() else {
        return;
    };
    let tmp = dir.join(format!(".{}.{}", std::process::id(), key));
    let ok = std::fs::create_dir_all(dir).is_ok()
        && serde_json::to_vec(c)
            .ok()
            .is_some_and(|b| std::fs::write(&tmp, b).is_ok());
    // Rename is atomic: a reader sees the whole file or none (parallel tests share the dir).
    if !(ok && std::fs::rename(&tmp, &path).is_ok()) {
        let _ = std::fs::remove_file(&tmp);
    }
}
