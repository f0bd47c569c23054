//! What the binary carries: the built-in towns, protocols, studies, vehicle and training configs,
//! compiled in so that a copied or installed binary runs without its source tree
//! (`scenarios/` and `training/configs/` of the checkout it was built from). They are
//! written once to the user's cache ([`bench_core::fsutil::materialize`]) and read from
//! there like any file; `--scenarios DIR` (or `ROADTEST_SCENARIOS`) reads a folder
//! instead, and `roadtest scenarios export DIR` writes one out for editing.

use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::sync::OnceLock;

use anyhow::{Context as _, Result};
use bench_core::fsutil::Embedded;
use clap::Subcommand;

/// Every built-in file, by its path in the repository: every file under `scenarios/` and
/// `training/configs/`, as `build.rs` lists them.
pub const FILES: &Embedded = include!(concat!(env!("OUT_DIR"), "/builtin_files.rs"));

static ROOT: OnceLock<PathBuf> = OnceLock::new();

/// The folder the built-in files are in (scenarios/ and training/configs/ below it),
/// written to the cache on the first call and remembered for the rest of the process.
pub fn root() -> Result<PathBuf> {
    if let Some(root) = ROOT.get() {
        return Ok(root.clone());
    }
    let root = bench_core::fsutil::materialize("builtin", FILES)
        .context("cannot write the built-in scenarios to the cache (set XDG_CACHE_HOME to a writable folder, or pass --scenarios DIR)")?;
    Ok(ROOT.get_or_init(|| root).clone())
}

/// How run.toml names a file: `builtin:PATH` for one of the built-ins (its bytes are the
/// binary's, whichever cache folder they were read from), else the path as given. Only a
/// process that read the built-ins can hold one, so this never writes them.
pub fn label(path: &Path) -> String {
    if let Some(root) = ROOT.get()
        && let Ok(rel) = path.strip_prefix(root)
    {
        return format!("builtin:{}", rel.display());
    }
    path.display().to_string()
}

/// The file a [`label`] names (a `builtin:` label resolves among the built-ins).
pub fn resolve(label: &str) -> Result<PathBuf> {
    match label.strip_prefix("builtin:") {
        Some(rel) => Ok(root()?.join(rel)),
        None => Ok(PathBuf::from(label)),
    }
}

#[derive(Subcommand)]
pub enum ScenariosCommand {
    /// Write the built-in protocols, towns, vehicle and training configs to DIR, to edit
    /// and use with --scenarios DIR/scenarios.
    #[command(
        after_help = "Example:\n  roadtest scenarios export my-suite && roadtest --scenarios my-suite/scenarios evaluate --protocol recovery"
    )]
    Export {
        /// Where to write them (created; existing files of the same name are replaced).
        dir: PathBuf,
    },
}

pub fn run(cmd: ScenariosCommand) -> Result<ExitCode> {
    match cmd {
        ScenariosCommand::Export { dir } => {
            for (name, bytes) in FILES {
                bench_core::fsutil::write(&dir.join(name), bytes)?;
            }
            println!("wrote {} built-in files to {}", FILES.len(), dir.display());
            Ok(ExitCode::SUCCESS)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// What an installed binary needs is there, byte for byte as in the checkout.
    #[test]
    fn the_built_in_files_are_the_checkouts() {
        let repo = Path::new(env!("CARGO_MANIFEST_DIR"));
        for needed in [
            "scenarios/protocols/recovery.toml",
            "scenarios/towns/town-a.xodr",
            "scenarios/vehicles/sedan.toml",
            "scenarios/studies/ablations.toml",
            "training/configs/paper.toml",
        ] {
            assert!(FILES.iter().any(|(n, _)| *n == needed), "{needed}");
        }
        for (name, bytes) in FILES {
            assert_eq!(
                bench_core::fsutil::read(repo.join(name)).unwrap(),
                *bytes,
                "{name}"
            );
        }
        let names: Vec<&str> = FILES.iter().map(|(n, _)| *n).collect();
        assert!(
            names.is_sorted(),
            "sorted, so the cache folder's hash is stable"
        );
    }
}
