//! Where the process binaries come from (built if missing).

use std::path::{Path, PathBuf};
use std::process::Command;

use anyhow::{bail, Context, Result};

/// Finds the three binaries next to `dir`, building them into the same target directory and
/// profile if any is missing (a fresh clone running `cargo run --release -- run`).
pub(super) fn binaries(dir: &Path, bins: [&str; 3]) -> Result<PathBuf> {
    let missing = || bins.iter().any(|b| !dir.join(b).is_file());
    if !missing() {
        return Ok(dir.to_path_buf());
    }
    let profile = dir.file_name().and_then(|n| n.to_str()).unwrap_or("");
    let manifest = Path::new(env!("CARGO_MANIFEST_DIR")).join("Cargo.toml");
    let cargo = std::env::var_os("CARGO").unwrap_or_else(|| "cargo".into());
    let mut cmd = Command::new(&cargo);
    cmd.arg("build").arg("--manifest-path").arg(&manifest);
    match profile {
        "debug" => {}
        "release" => {
            cmd.arg("--release");
        }
        other => {
            cmd.args(["--profile", other]);
        }
    }
    // With the launcher's own package in the build, the binaries get the features of a
    // workspace build (and of `cargo run`), never a variant of their own.
    cmd.args(["-p", "uam"]);
    for b in bins {
        cmd.args(["-p", b]);
    }
    if let Some(target) = dir.parent() {
        cmd.env("CARGO_TARGET_DIR", target);
    }
    eprintln!(
        "uam run: building {} into {} ...",
        bins.join(", "),
        dir.display()
    );
    let status = cmd
        .status()
        .with_context(|| format!("running {}", Path::new(&cargo).display()))?;
    if !status.success() {
        bail!("building the process binaries failed ({status})");
    }
    if missing() {
        bail!(
            "{} still lacks {} after building",
            dir.display(),
            bins.join("/")
        );
    }
    Ok(dir.to_path_buf())
}
