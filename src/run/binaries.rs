//! Where the process binaries come from (built if missing).

#[allow(unused_imports)]
use super::*;

/// Finds the built-in binaries a run uses next to `dir`, building them into the same target
/// directory and profile if any is missing (a fresh clone running `cargo run --release -- run`).
pub(super) fn binaries(dir: &Path, bins: &[&str]) -> Result<PathBuf> {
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
        cmd.args(["-p", *b]);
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

/// The program and leading arguments of each slot (plant, leader, follower): the built-in
/// binary in `dir`, or the replacement `--leader-bin`, `--follower-bin` or `--follower-cmd`
/// names. A replacement gets the slot's own flags after its leading arguments, nothing more.
pub(super) fn programs(
    a: &RunArgs,
    dir: &Path,
    bins: [&str; 3],
) -> Result<[(PathBuf, Vec<String>); 3]> {
    let mut out = bins.map(|b| (dir.join(b), Vec::new()));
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
    let replaced = [
        false,
        a.leader_bin.is_some(),
        a.follower_bin.is_some() || a.follower_cmd.is_some(),
    ];
    bins.into_iter()
        .zip(replaced)
        .filter(|(_, r)| !r)
        .map(|(b, _)| b)
        .collect()
}
