//! A model trained once per training config: a cell whose config (less the dataset's
//! path) and dataset (its manifest and format file) are those of a finished cell of any
//! study beside this one (`runs/studies/*/cells/*`) gets a copy of that cell's exported
//! policy instead of training again. Training is reproducible on one machine — the same
//! config, seed and dataset give the same checkpoint bytes (docs/training.md) — so the
//! copy is the model this cell would have trained. Recovery attribution's `jitter`
//! cells, for example, are the ablations' `route-command` cells (the compact config on
//! `data/demos` under the same seeds). The cell's marker names where its model came
//! from; `study run --no-reuse` trains every cell itself.
//!
//! A cell records its key in `train.key` when it starts training, so only cells trained
//! by a binary that knows keys can give their model; the dataset is fingerprinted by its
//! manifest (every recording with its seeded start and frame count), not by the
//! recordings' bytes, so a recording rewritten by hand behind the manifest's back is not
//! seen.

use std::path::{Path, PathBuf};

use anyhow::{Context as _, Result};
use bench_core::fsutil::sha256_hex;

use super::run::CELL_DONE;

/// The key file in a cell's folder.
pub const KEY_FILE: &str = "train.key";

/// The training key of `config_text` (a cell's `train.toml`) on `dataset`: what makes
/// two trainings the same — every key of the config but `data.dataset`, and the
/// dataset's manifest and format file.
pub fn key(config_text: &str, dataset: &Path) -> Result<String> {
    let mut cfg: toml::Table = toml::from_str(config_text).context("a cell's config")?;
    if let Some(data) = cfg.get_mut("data").and_then(|d| d.as_table_mut()) {
        data.remove("dataset");
    }
    let mut bytes = toml::to_string(&cfg)?.into_bytes();
    for name in [
        training::dataset::MANIFEST_FILE,
        training::dataset::FORMAT_FILE,
    ] {
        let path = dataset.join(name);
        let content =
            std::fs::read(&path).with_context(|| format!("{}: cannot read", path.display()))?;
        bytes.extend_from_slice(format!("\n{name} {}", sha256_hex(&content)).as_bytes());
    }
    Ok(sha256_hex(&bytes))
}

/// Record `key` as the training of the cell in `dir`.
pub fn record(dir: &Path, key: &str) -> Result<()> {
    let text = format!(
        "# The training key of this cell (roadtest study run): its config less data.dataset, and the dataset's manifest.\n{key}\n"
    );
    Ok(bench_core::fsutil::write(
        &dir.join(KEY_FILE),
        text.as_bytes(),
    )?)
}

fn recorded(dir: &Path) -> Option<String> {
    let text = std::fs::read_to_string(dir.join(KEY_FILE)).ok()?;
    text.lines()
        .find(|l| !l.starts_with('#') && !l.trim().is_empty())
        .map(|l| l.trim().to_string())
}

fn subdirs(dir: &Path) -> Vec<PathBuf> {
    let mut v: Vec<PathBuf> = std::fs::read_dir(dir)
        .into_iter()
        .flatten()
        .flatten()
        .map(|e| e.path())
        .filter(|p| p.is_dir())
        .collect();
    v.sort();
    v
}

/// The first finished cell (by path) in the studies beside `out` — `out` itself
/// included — whose recorded key is `key`, other than `me`.
pub fn donor(out: &Path, me: &Path, key: &str) -> Option<PathBuf> {
    let root = match out.parent() {
        Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
        _ => PathBuf::from("."),
    };
    let me = std::fs::canonicalize(me).unwrap_or_else(|_| me.to_path_buf());
    subdirs(&root)
        .into_iter()
        .flat_map(|study| subdirs(&study.join("cells")))
        .find(|cell| {
            std::fs::canonicalize(cell).is_ok_and(|c| c != me)
                && cell.join(CELL_DONE).is_file()
                && cell.join("policy").join("policy.toml").is_file()
                && recorded(cell).as_deref() == Some(key)
        })
}

/// Copy `donor`'s exported policy into `dir/policy` (whole or not at all: it is copied
/// beside and renamed into place).
pub fn adopt(donor: &Path, dir: &Path) -> Result<()> {
    let from = donor.join("policy");
    let partial = dir.join("policy.partial");
    let _ = std::fs::remove_dir_all(&partial);
    std::fs::create_dir_all(&partial)
        .with_context(|| format!("{}: cannot create", partial.display()))?;
    for entry in std::fs::read_dir(&from).with_context(|| format!("{}", from.display()))? {
        let path = entry?.path();
        if path.is_file() {
            let to = partial.join(path.file_name().expect("a file has a name"));
            std::fs::copy(&path, &to)
                .with_context(|| format!("cannot copy {} to {}", path.display(), to.display()))?;
        }
    }
    let target = dir.join("policy");
    std::fs::rename(&partial, &target)
        .with_context(|| format!("cannot move {} to {}", partial.display(), target.display()))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::cli::study::plan::Study;
    use crate::cli::study::run::cell_config;

    #[test]
    fn recovery_attributions_jitter_cells_are_the_ablations_route_command_cells() {
        let tmp = std::env::temp_dir().join(format!("roadtest-presets-{}", std::process::id()));
        dataset(&tmp, "recording,frames\nx,600\n");
        let load = |name: &str| {
            let path = Path::new("scenarios/studies").join(format!("{name}.toml"));
            Study::from_file(&path).unwrap()
        };
        let (ablations, attribution) = (load("ablations"), load("recovery-attribution"));
        let key_of = |study: &Study, name: &str| {
            let cell = study.cells.iter().find(|c| c.name == name).unwrap();
            key(
                &cell_config(study, cell, Path::new("data/demos")).unwrap(),
                &tmp,
            )
            .unwrap()
        };
        for seed in 1..=3 {
            let shared = key_of(&ablations, &format!("demos-route-command-all-seed{seed}"));
            assert_eq!(
                key_of(&attribution, &format!("jitter-all-seed{seed}")),
                shared
            );
            let other = key_of(&ablations, &format!("demos-waypoints-all-seed{seed}"));
            assert_ne!(other, shared);
        }
        std::fs::remove_dir_all(&tmp).unwrap();
    }

    fn dataset(dir: &Path, manifest: &str) {
        std::fs::create_dir_all(dir).unwrap();
        std::fs::write(dir.join(training::dataset::MANIFEST_FILE), manifest).unwrap();
        std::fs::write(
            dir.join(training::dataset::FORMAT_FILE),
            "format = \"v2\"\n",
        )
        .unwrap();
    }

    #[test]
    fn the_key_ignores_the_datasets_path_and_comments_but_not_its_manifest_or_the_config() {
        let tmp = std::env::temp_dir().join(format!("roadtest-reuse-{}", std::process::id()));
        let (a, b, c) = (tmp.join("a"), tmp.join("b"), tmp.join("c"));
        dataset(&a, "recording,frames\nx,600\n");
        dataset(&b, "recording,frames\nx,600\n");
        dataset(&c, "recording,frames\nx,601\n");
        let cfg = |path: &Path, seed: u64| {
            format!(
                "# cell {seed}\n[data]\ndataset = {:?}\n[train]\nseed = {seed}\n",
                path.display().to_string()
            )
        };
        let k = key(&cfg(&a, 1), &a).unwrap();
        assert_eq!(key(&cfg(&b, 1), &b).unwrap(), k, "same data elsewhere");
        assert_ne!(key(&cfg(&c, 1), &c).unwrap(), k, "another manifest");
        assert_ne!(key(&cfg(&a, 2), &a).unwrap(), k, "another seed");
        // A cell records its key; a finished cell with it is a donor, not to itself.
        let study = tmp.join("studies/s1/cells");
        let (done, me) = (study.join("x-seed1"), tmp.join("studies/s2/cells/y-seed1"));
        std::fs::create_dir_all(done.join("policy")).unwrap();
        std::fs::create_dir_all(&me).unwrap();
        std::fs::write(done.join("policy/policy.toml"), "").unwrap();
        record(&done, &k).unwrap();
        let out = tmp.join("studies/s2");
        assert_eq!(donor(&out, &me, &k), None, "not finished yet");
        std::fs::write(done.join(CELL_DONE), "").unwrap();
        assert_eq!(donor(&out, &me, &k), Some(done.clone()));
        assert_eq!(donor(&out, &done, &k), None, "not its own donor");
        assert_eq!(donor(&out, &me, "other"), None);
        adopt(&done, &me).unwrap();
        assert!(me.join("policy/policy.toml").is_file());
        std::fs::remove_dir_all(&tmp).unwrap();
    }
}
