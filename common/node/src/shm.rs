//! iceoryx2's files of an instance in `/dev/shm`: which are the instance's, and owner-only
//! permissions on what iceoryx2 creates wider than that.

use iceoryx2::prelude::*;

/// Takes group and other access off what iceoryx2 0.10 leaves wider than owner-only for a
/// node: the instance's `*.global_mgmt` node counter in `/dev/shm` (created `0666`, since
/// iceoryx2 opens it with `enable_global_access`) and the node's own directory under
/// `<root>/nodes` (`0750`). iceoryx2 sets these modes with `fchmod` after creating the file, so
/// the umask cannot narrow them; everything else it creates is `0600` or `0400` already.
/// A file that has vanished meanwhile (a launcher's cleanup) is fine; one we may not change
/// (another user's) is an error.
pub(crate) fn owner_only(
    instance: &str,
    cfg: &Config,
    node: &Node<ipc::Service>,
) -> Result<(), String> {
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

/// Whether `rest`, a file name after an instance's prefix, is that instance's: iceoryx2 names
/// every file `<prefix><40 hex>` and then `_...` or `.suffix`. Another instance whose name merely
/// starts with ours has a `_` or a non-hex character within those 40.
pub(crate) fn instance_file(rest: &str) -> bool {
    rest.len() > 40
        && rest.as_bytes()[..40].iter().all(u8::is_ascii_hexdigit)
        && matches!(rest.as_bytes()[40], b'_' | b'.')
}

/// Whether `rest`, a file name in iceoryx2's `nodes` directory after an instance's prefix, is
/// one of that instance's node monitors: `<node id digits>.node_monitor`.
pub(crate) fn node_monitor_file(rest: &str) -> bool {
    rest.strip_suffix(".node_monitor")
        .is_some_and(|id| !id.is_empty() && id.bytes().all(|b| b.is_ascii_digit()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn instance_files_are_told_from_a_longer_instances() {
        let hash = "112437a14a36c452eeea7e2aefc2af954fc5a3f2";
        assert!(instance_file(&format!("{hash}.service")));
        assert!(instance_file(&format!("{hash}_3961410964.dynamic")));
        assert!(instance_file(&format!("{hash}_node.0_10_0.global_mgmt")));
        // Instance `a` must not take the files of `a_b` (prefix `uam_a_b_`) or `a_bc`.
        assert!(!instance_file(&format!("b_{hash}.service")));
        assert!(!instance_file(&format!("bc_{hash}.dynamic")));
        assert!(!instance_file(&hash[..39]));
        assert!(!instance_file(&format!("{hash}x")));
    }

    #[test]
    fn node_monitors_are_told_from_a_longer_instances() {
        assert!(node_monitor_file("3961410964.node_monitor"));
        // Instance `a` must not take `a_b`'s monitor (`uam_a_b_<id>.node_monitor`).
        assert!(!node_monitor_file("b_3961410964.node_monitor"));
        assert!(!node_monitor_file(".node_monitor"));
        assert!(!node_monitor_file("3961410964"));
    }
}
