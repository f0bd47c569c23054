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

/// Every built-in file, by its path in the repository.
pub const FILES: &Embedded = &[
    (
        "scenarios/protocols/README.md",
        include_bytes!("../../scenarios/protocols/README.md"),
    ),
    (
        "scenarios/protocols/free-drive.toml",
        include_bytes!("../../scenarios/protocols/free-drive.toml"),
    ),
    (
        "scenarios/protocols/in-distribution.toml",
        include_bytes!("../../scenarios/protocols/in-distribution.toml"),
    ),
    (
        "scenarios/protocols/nocrash-dense-unseen.toml",
        include_bytes!("../../scenarios/protocols/nocrash-dense-unseen.toml"),
    ),
    (
        "scenarios/protocols/nocrash-dense.toml",
        include_bytes!("../../scenarios/protocols/nocrash-dense.toml"),
    ),
    (
        "scenarios/protocols/nocrash-regular-unseen.toml",
        include_bytes!("../../scenarios/protocols/nocrash-regular-unseen.toml"),
    ),
    (
        "scenarios/protocols/nocrash-regular.toml",
        include_bytes!("../../scenarios/protocols/nocrash-regular.toml"),
    ),
    (
        "scenarios/protocols/recovery.toml",
        include_bytes!("../../scenarios/protocols/recovery.toml"),
    ),
    (
        "scenarios/protocols/unseen-town-maps.toml",
        include_bytes!("../../scenarios/protocols/unseen-town-maps.toml"),
    ),
    (
        "scenarios/protocols/unseen-town.toml",
        include_bytes!("../../scenarios/protocols/unseen-town.toml"),
    ),
    (
        "scenarios/studies/ablations.toml",
        include_bytes!("../../scenarios/studies/ablations.toml"),
    ),
    (
        "scenarios/studies/coverage-quick.toml",
        include_bytes!("../../scenarios/studies/coverage-quick.toml"),
    ),
    (
        "scenarios/studies/coverage.toml",
        include_bytes!("../../scenarios/studies/coverage.toml"),
    ),
    (
        "scenarios/studies/recovery-attribution.toml",
        include_bytes!("../../scenarios/studies/recovery-attribution.toml"),
    ),
    (
        "scenarios/towns/town-a.toml",
        include_bytes!("../../scenarios/towns/town-a.toml"),
    ),
    (
        "scenarios/towns/town-a.xodr",
        include_bytes!("../../scenarios/towns/town-a.xodr"),
    ),
    (
        "scenarios/towns/town-b.toml",
        include_bytes!("../../scenarios/towns/town-b.toml"),
    ),
    (
        "scenarios/towns/town-b.xodr",
        include_bytes!("../../scenarios/towns/town-b.xodr"),
    ),
    (
        "scenarios/towns/town-c.toml",
        include_bytes!("../../scenarios/towns/town-c.toml"),
    ),
    (
        "scenarios/towns/town-c.xodr",
        include_bytes!("../../scenarios/towns/town-c.xodr"),
    ),
    (
        "scenarios/towns/town-d.toml",
        include_bytes!("../../scenarios/towns/town-d.toml"),
    ),
    (
        "scenarios/towns/town-d.xodr",
        include_bytes!("../../scenarios/towns/town-d.xodr"),
    ),
    (
        "scenarios/vehicles/sedan.toml",
        include_bytes!("../../scenarios/vehicles/sedan.toml"),
    ),
    (
        "training/configs/compact-v1.toml",
        include_bytes!("../../training/configs/compact-v1.toml"),
    ),
    (
        "training/configs/compact.toml",
        include_bytes!("../../training/configs/compact.toml"),
    ),
    (
        "training/configs/paper-scale.toml",
        include_bytes!("../../training/configs/paper-scale.toml"),
    ),
    (
        "training/configs/paper.toml",
        include_bytes!("../../training/configs/paper.toml"),
    ),
];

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

    /// A file added to scenarios/ or training/configs/ must be added to [`FILES`] too, or
    /// an installed binary would lack it.
    #[test]
    fn every_source_file_is_built_in() {
        let repo = Path::new(env!("CARGO_MANIFEST_DIR"));
        let mut on_disk = Vec::new();
        let mut stack = vec![repo.join("scenarios"), repo.join("training/configs")];
        while let Some(dir) = stack.pop() {
            for e in std::fs::read_dir(&dir).unwrap() {
                let p = e.unwrap().path();
                if p.is_dir() {
                    stack.push(p);
                } else {
                    on_disk.push(p.strip_prefix(repo).unwrap().display().to_string());
                }
            }
        }
        on_disk.sort();
        let built_in: Vec<String> = FILES.iter().map(|(n, _)| n.to_string()).collect();
        assert_eq!(on_disk, built_in);
    }
}
