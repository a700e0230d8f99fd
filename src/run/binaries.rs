//! Where the process binaries come from (built if missing).

use std::path::{Path, PathBuf};
use std::process::Command;

use anyhow::{bail, Context, Result};

use super::args::RunArgs;

/// The one command that installs `uam` with its process binaries (README, "Install").
pub(crate) const INSTALL_HINT: &str = "./install.sh from a uam checkout";

/// Where each built-in binary of `bins` is, in this order: `--bin-dir` alone if given;
/// otherwise next to this executable; then, for a `uam` that cargo built inside its source tree
/// (`cargo run --release -- run` on a fresh clone), built there into the same target directory
/// and profile; otherwise on `PATH` (an installed `uam`). A build tree builds before it looks
/// on `PATH`, so an older installed uam-plant never runs beside a newer launcher.
pub(super) fn binaries(bin_dir: Option<&Path>, bins: &[&str]) -> Result<Vec<PathBuf>> {
    if let Some(d) = bin_dir {
        let missing: Vec<&str> = bins
            .iter()
            .copied()
            .filter(|b| !d.join(b).is_file())
            .collect();
        if !missing.is_empty() {
            bail!("--bin-dir {}: no {}", d.display(), missing.join(", "));
        }
        return Ok(bins.iter().map(|b| d.join(b)).collect());
    }
    let exe = std::env::current_exe().context("locating the uam executable")?;
    let dir = exe.parent().context("executable has no directory")?;
    if bins.iter().all(|b| dir.join(b).is_file()) {
        return Ok(bins.iter().map(|b| dir.join(b)).collect());
    }
    if let Some(manifest) = build_tree(dir) {
        build(&manifest, dir, bins)?;
        return Ok(bins.iter().map(|b| dir.join(b)).collect());
    }
    let mut found = Vec::new();
    let mut missing = Vec::new();
    for b in bins {
        match dir
            .join(b)
            .is_file()
            .then(|| dir.join(b))
            .or_else(|| on_path(b))
        {
            Some(f) => found.push(f),
            None => missing.push(*b),
        }
    }
    if !missing.is_empty() {
        bail!(
            "{} not found next to {} or on PATH: install uam with its processes ({INSTALL_HINT}), \
             or name their directory with --bin-dir",
            missing.join(", "),
            exe.display()
        );
    }
    Ok(found)
}

/// The source tree's Cargo.toml when `dir` is a profile directory of a cargo target directory
/// and the tree this `uam` was built from is still there.
fn build_tree(dir: &Path) -> Option<PathBuf> {
    let target = dir.parent()?;
    let cargo_made =
        target.join("CACHEDIR.TAG").is_file() || target.join(".rustc_info.json").is_file();
    let manifest = Path::new(env!("CARGO_MANIFEST_DIR")).join("Cargo.toml");
    (cargo_made && manifest.is_file()).then_some(manifest)
}

/// The first `name` on `PATH` that is an executable file.
fn on_path(name: &str) -> Option<PathBuf> {
    use std::os::unix::fs::PermissionsExt;
    let path = std::env::var_os("PATH")?;
    std::env::split_paths(&path)
        .filter(|d| !d.as_os_str().is_empty())
        .map(|d| d.join(name))
        .find(|f| {
            std::fs::metadata(f).is_ok_and(|m| m.is_file() && m.permissions().mode() & 0o111 != 0)
        })
}

/// Builds `bins` into the target directory and profile `dir` belongs to.
fn build(manifest: &Path, dir: &Path, bins: &[&str]) -> Result<()> {
    let missing = || bins.iter().any(|b| !dir.join(b).is_file());
    let profile = dir.file_name().and_then(|n| n.to_str()).unwrap_or("");
    let cargo = std::env::var_os("CARGO").unwrap_or_else(|| "cargo".into());
    let mut cmd = Command::new(&cargo);
    cmd.arg("build").arg("--manifest-path").arg(manifest);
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
        cmd.args(["-p", *b]);
    }
    if let Some(target) = dir.parent() {
        cmd.env("CARGO_TARGET_DIR", target);
    }
    errln!(
        "uam run: building {} into {} ...",
        bins.join(", "),
        dir.display()
    );
    let status = cmd
        .status()
        .with_context(|| format!("running {}", Path::new(&cargo).display()))?;
    if !status.success() {
        bail!("building the process binaries failed ({status}); or install uam with its processes ({INSTALL_HINT})");
    }
    if missing() {
        bail!(
            "{} still lacks {} after building",
            dir.display(),
            bins.join("/")
        );
    }
    Ok(())
}

/// The program and leading arguments of each slot (plant, leader, follower): the built-in
/// binary in `dir`, or the replacement `--leader-bin`, `--follower-bin` or `--follower-cmd`
/// names. A replacement gets the slot's own flags after its leading arguments, nothing more.
pub(super) fn programs(
    a: &RunArgs,
    found: &[PathBuf],
    bins: [&str; 3],
) -> Result<[(PathBuf, Vec<String>); 3]> {
    // `found` holds the built-in binaries that run, in slot order (see `builtin`); a replaced
    // slot's entry is overwritten below.
    let replaced = builtin_replaced(a);
    let mut it = found.iter();
    let mut out = [0, 1, 2].map(|i| {
        let prog = match replaced[i] {
            true => None,
            false => it.next().cloned(),
        };
        (prog.unwrap_or_else(|| PathBuf::from(bins[i])), Vec::new())
    });
    if let Some(b) = &a.leader_bin {
        anyhow::ensure!(b.is_file(), "--leader-bin {}: no such file", b.display());
        out[1] = (b.clone(), Vec::new());
    }
    if let Some(b) = &a.follower_bin {
        anyhow::ensure!(b.is_file(), "--follower-bin {}: no such file", b.display());
        out[2] = (b.clone(), Vec::new());
    }
    if let Some(c) = &a.follower_cmd {
        let mut words = c.split_whitespace().map(str::to_string);
        let program = words.next().context(
            "--follower-cmd: empty command (expected e.g. \"python3 examples/python/follower.py\")",
        )?;
        out[2] = (PathBuf::from(program), words.collect());
    }
    Ok(out)
}

/// The built-in binaries of `bins` that the run uses (a replaced slot's is not needed).
pub(super) fn builtin<'a>(a: &RunArgs, bins: [&'a str; 3]) -> Vec<&'a str> {
    let replaced = builtin_replaced(a);
    bins.into_iter()
        .zip(replaced)
        .filter(|(_, r)| !r)
        .map(|(b, _)| b)
        .collect()
}

/// Which slots (plant, leader, follower) a replacement fills.
fn builtin_replaced(a: &RunArgs) -> [bool; 3] {
    [
        false,
        a.leader_bin.is_some(),
        a.follower_bin.is_some() || a.follower_cmd.is_some(),
    ]
}
