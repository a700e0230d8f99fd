//! Owner-only permissions on what iceoryx2 creates wider than that.

use iceoryx2::prelude::*;

use crate::transport::{instance_file, Ipc};

/// Takes group and other access off what iceoryx2 0.10 leaves wider than owner-only for a
/// node: the instance's `*.global_mgmt` node counter in `/dev/shm` (created `0666`, since
/// iceoryx2 opens it with `enable_global_access`) and the node's own directory under
/// `<root>/nodes` (`0750`). iceoryx2 sets these modes with `fchmod` after creating the file, so
/// the umask cannot narrow them; everything else it creates is `0600` or `0400` already.
/// A file that has vanished meanwhile (a launcher's cleanup) is fine; one we may not change
/// (another user's) is an error.
pub(crate) fn owner_only(instance: &str, cfg: &Config, node: &Node<Ipc>) -> Result<(), String> {
    use std::os::unix::fs::PermissionsExt;
    let narrow = |path: &std::path::Path, mode: u32| -> Result<(), String> {
        match std::fs::metadata(path) {
            Ok(m) if m.permissions().mode() & 0o077 == 0 => Ok(()),
            Ok(_) => std::fs::set_permissions(path, std::fs::Permissions::from_mode(mode))
                .or_else(|e| match e.kind() {
                    std::io::ErrorKind::NotFound => Ok(()),
                    _ => Err(e),
                })
                .map_err(|e| format!("making {} owner-only: {e}", path.display())),
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(()),
            Err(e) => Err(format!("{}: {e}", path.display())),
        }
    };
    let prefix = format!("uam_{instance}_");
    if let Ok(dir) = std::fs::read_dir("/dev/shm") {
        for entry in dir.flatten() {
            let name = entry.file_name();
            let Some(rest) = name.to_str().and_then(|n| n.strip_prefix(&prefix)) else {
                continue;
            };
            // `<prefix><40 hex>_node...global_mgmt`: the instance's node counter.
            if instance_file(rest)
                && rest[40..].starts_with("_node")
                && rest.ends_with(".global_mgmt")
            {
                narrow(&entry.path(), 0o600)?;
            }
        }
    }
    let dir = std::path::Path::new(&cfg.global.node_dir().to_string())
        .join(node.id().value().to_string());
    narrow(&dir, 0o700)
}
