//! Where a run's results go. A run never silently replaces earlier results: without `--out`
//! each run gets a folder of its own named by its UTC start (`out/run/2026-12-20T150102Z`) and
//! `out/run/latest` points at the newest; an `--out` folder that already holds results is
//! refused unless `--force` says to write over it.

use std::path::{Path, PathBuf};

use anyhow::{bail, Context, Result};

/// The `--out` and `--force` options of a command that writes results.
#[derive(clap::Args, Debug, Clone, Default)]
pub struct OutArgs {
    /// Output folder (default: a new folder per run under the command's own, e.g.
    /// out/run/<UTC time>, with out/run/latest pointing at it).
    #[arg(long = "out", value_name = "DIR")]
    pub dir: Option<PathBuf>,
    /// Write into --out even if it holds earlier results (files of the same name are replaced).
    #[arg(long)]
    pub force: bool,
}

impl OutArgs {
    /// The folder to write into, created: `--out` if given (refused if it holds results,
    /// unless `--force`), else a fresh folder under `base`, with `base/latest` moved to it.
    pub fn prepare(&self, base: &Path) -> Result<PathBuf> {
        match &self.dir {
            Some(d) => {
                if !self.force && holds_results(d) {
                    bail!(
                        "--out {}: holds earlier results; name another folder, or add --force \
                         to write over them",
                        d.display()
                    );
                }
                std::fs::create_dir_all(d)
                    .with_context(|| format!("output folder {}", d.display()))?;
                Ok(d.clone())
            }
            None => fresh_under(base),
        }
    }
}

/// What a finished run, study or sweep leaves: a folder holding none of these (a launch that
/// failed before its first period, a folder made by hand) holds no results to lose.
const RESULTS: [&str; 5] = [
    "summary.json",
    "trajectory.csv",
    "run.mcap",
    "sweep.csv",
    "index.md",
];

fn holds_results(d: &Path) -> bool {
    RESULTS.iter().any(|f| d.join(f).is_file())
}

/// `base/<UTC start>` (with `-2`, `-3`, ... if a run of the same second has it), created, and
/// `base/latest` pointing at it.
fn fresh_under(base: &Path) -> Result<PathBuf> {
    let stamp = humantime::format_rfc3339_seconds(std::time::SystemTime::now())
        .to_string()
        .replace(':', "");
    std::fs::create_dir_all(base).with_context(|| format!("output folder {}", base.display()))?;
    let mut name = stamp.clone();
    for k in 2.. {
        // create_dir (not _all) fails if it exists: two runs never share a folder.
        match std::fs::create_dir(base.join(&name)) {
            Ok(()) => break,
            Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => {
                name = format!("{stamp}-{k}")
            }
            Err(e) => return Err(e).with_context(|| format!("{}", base.join(&name).display())),
        }
    }
    point_latest(base, &name);
    Ok(base.join(name))
}

/// `base/latest` -> `name`, replaced in one rename; a failure only costs the link.
fn point_latest(base: &Path, name: &str) {
    let tmp = base.join(format!(".latest-{}", std::process::id()));
    let _ = std::fs::remove_file(&tmp);
    let linked = std::os::unix::fs::symlink(name, &tmp)
        .and_then(|()| std::fs::rename(&tmp, base.join("latest")));
    if let Err(e) = linked {
        let _ = std::fs::remove_file(&tmp);
        errln!(
            "warning: {}: not updated: {e}",
            base.join("latest").display()
        );
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn runs_get_folders_of_their_own_and_a_given_folder_is_not_written_over() {
        let tmp = tempfile::Builder::new()
            .prefix("uam-outdir-")
            .tempdir()
            .unwrap();
        let base = tmp.path().join("out");
        let fresh = OutArgs::default();
        let (a, b) = (fresh.prepare(&base).unwrap(), fresh.prepare(&base).unwrap());
        assert_ne!(a, b);
        let latest = std::fs::read_link(base.join("latest")).unwrap();
        assert_eq!(base.join(latest), b);
        std::fs::write(a.join("summary.json"), "{}").unwrap();
        let given = OutArgs {
            dir: Some(a.clone()),
            force: false,
        };
        let e = given.prepare(&base).unwrap_err().to_string();
        assert!(e.contains("--force"), "{e}");
        let forced = OutArgs {
            force: true,
            ..given
        };
        assert_eq!(forced.prepare(&base).unwrap(), a);
    }
}
