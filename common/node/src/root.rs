//! Where this user's iceoryx2 files live: one root directory per user, so root's runs (a
//! `sudo` realtime run) and every user's runs coexist on one machine.
//!
//! iceoryx2 keeps its node and service files under one root path (`/tmp/iceoryx2/` by
//! default) that the first user creates `0750`; every other user's processes are then refused
//! (`InsufficientPermissions`). uam gives each user a root of their own: root keeps iceoryx2's
//! default (what third-party clients with a default config, e.g. the Python bindings, see);
//! any other user gets `$XDG_RUNTIME_DIR/uam-iceoryx2/` when that is their own directory, else
//! `/tmp/uam-<uid>/`. `UAM_IPC_ROOT` overrides both (the launcher exports it to what it starts,
//! so a `--follower-cmd` finds the same root). The shared-memory names in `/dev/shm` carry the
//! instance's prefix, and default instance names carry the launcher's pid, so users' runs do
//! not collide there either.

use std::os::unix::fs::{DirBuilderExt, MetadataExt, PermissionsExt};
use std::path::PathBuf;

/// The environment variable that names the root (the launcher sets it for its children).
pub const ROOT_ENV: &str = "UAM_IPC_ROOT";

/// iceoryx2's default root, root's own.
pub const DEFAULT_ROOT: &str = "/tmp/iceoryx2/";

/// This user's iceoryx2 root directory (ends in `/`), as chosen above; not created.
pub fn user_root() -> PathBuf {
    if let Some(r) = std::env::var_os(ROOT_ENV).filter(|r| !r.is_empty()) {
        return with_slash(PathBuf::from(r));
    }
    // SAFETY: getuid(2) cannot fail.
    let uid = unsafe { libc::getuid() };
    if uid == 0 {
        return PathBuf::from(DEFAULT_ROOT);
    }
    if let Some(x) = std::env::var_os("XDG_RUNTIME_DIR").map(PathBuf::from) {
        if std::fs::metadata(&x).is_ok_and(|m| m.is_dir() && m.uid() == uid) {
            return with_slash(x.join("uam-iceoryx2"));
        }
    }
    PathBuf::from(format!("/tmp/uam-{uid}/"))
}

fn with_slash(p: PathBuf) -> PathBuf {
    let mut s = p.into_os_string();
    if !s.to_string_lossy().ends_with('/') {
        s.push("/");
    }
    PathBuf::from(s)
}

/// Creates this user's root if missing (owner-only) and checks it is theirs: a directory
/// another user made first (in `/tmp`, anyone can) is refused with the remedy.
pub fn ensure_user_root() -> Result<PathBuf, String> {
    let root = user_root();
    // SAFETY: getuid(2) cannot fail.
    let uid = unsafe { libc::getuid() };
    if root == std::path::Path::new(DEFAULT_ROOT) {
        // iceoryx2 creates and owns its default root; only root uses it here.
        std::fs::create_dir_all(&root).map_err(|e| format!("{}: {e}", root.display()))?;
        return Ok(root);
    }
    // Created owner-only in one step: no moment at which another user could open it.
    match std::fs::DirBuilder::new().mode(0o700).create(&root) {
        Ok(()) => {}
        Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => {}
        Err(e) => return Err(format!("creating {}: {e}", root.display())),
    }
    let m = std::fs::metadata(&root).map_err(|e| format!("{}: {e}", root.display()))?;
    if !m.is_dir() || (m.uid() != uid && uid != 0) {
        return Err(format!(
            "{} is not a directory of yours (uid {uid}); remove it or set {ROOT_ENV} to one",
            root.display()
        ));
    }
    // A default root of ours that others can read (an older uam, or a plain `mkdir`, made it)
    // is made owner-only again; a root the user named in `UAM_IPC_ROOT` is left as they set it.
    let named = std::env::var_os(ROOT_ENV).is_some_and(|r| !r.is_empty());
    if !named && m.uid() == uid && m.mode() & 0o077 != 0 {
        std::fs::set_permissions(&root, std::fs::Permissions::from_mode(0o700))
            .map_err(|e| format!("{}: {e}", root.display()))?;
    }
    Ok(root)
}
