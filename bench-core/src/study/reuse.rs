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

use super::StudyError;
use super::plan::CELL_DONE;
use crate::fsutil::sha256_hex;

/// The key file in a cell's folder.
pub const KEY_FILE: &str = "train.key";

/// The training key of `config_text` (a cell's `train.toml`) on `dataset`: what makes
/// two trainings the same — every key of the config but `data.dataset`, and the files of
/// the dataset named in `fingerprint` (the training crate's manifest and format file).
pub fn key(config_text: &str, dataset: &Path, fingerprint: &[&str]) -> Result<String, StudyError> {
    let mut cfg: toml::Table = toml::from_str(config_text)
        .map_err(|e| StudyError::Config(format!("a cell's config: {e}")))?;
    if let Some(data) = cfg.get_mut("data").and_then(|d| d.as_table_mut()) {
        data.remove("dataset");
    }
    let mut bytes = toml::to_string(&cfg)
        .map_err(|e| StudyError::Config(format!("a cell's config: {e}")))?
        .into_bytes();
    for name in fingerprint {
        let path = dataset.join(name);
        let content = crate::fsutil::read(&path).map_err(StudyError::read(&path))?;
        bytes.extend_from_slice(format!("\n{name} {}", sha256_hex(&content)).as_bytes());
    }
    Ok(sha256_hex(&bytes))
}

/// Record `key` as the training of the cell in `dir`.
pub fn record(dir: &Path, key: &str) -> Result<(), StudyError> {
    let text = format!(
        "# The training key of this cell (roadtest study run): its config less data.dataset, and the dataset's manifest.\n{key}\n"
    );
    Ok(crate::fsutil::write(&dir.join(KEY_FILE), text.as_bytes())?)
}

fn recorded(dir: &Path) -> Option<String> {
    let text = crate::fsutil::read_to_string(dir.join(KEY_FILE)).ok()?;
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
pub fn adopt(donor: &Path, dir: &Path) -> Result<(), StudyError> {
    let from = donor.join("policy");
    let partial = dir.join("policy.partial");
    let _ = std::fs::remove_dir_all(&partial);
    std::fs::create_dir_all(&partial).map_err(StudyError::write(&partial))?;
    for entry in std::fs::read_dir(&from).map_err(StudyError::read(&from))? {
        let path = entry.map_err(StudyError::read(&from))?.path();
        if path.is_file() {
            let to = partial.join(path.file_name().expect("a file has a name"));
            std::fs::copy(&path, &to).map_err(StudyError::write(&to))?;
        }
    }
    let target = dir.join("policy");
    std::fs::rename(&partial, &target).map_err(StudyError::write(&target))
}

#[cfg(test)]
mod tests {
    use super::*;

    const FILES: &[&str] = &["manifest.csv", "dataset.toml"];

    fn dataset(dir: &Path, manifest: &str) {
        std::fs::create_dir_all(dir).unwrap();
        std::fs::write(dir.join(FILES[0]), manifest).unwrap();
        std::fs::write(dir.join(FILES[1]), "format = \"v2\"\n").unwrap();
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
        let k = key(&cfg(&a, 1), &a, FILES).unwrap();
        assert_eq!(
            key(&cfg(&b, 1), &b, FILES).unwrap(),
            k,
            "same data elsewhere"
        );
        assert_ne!(key(&cfg(&c, 1), &c, FILES).unwrap(), k, "another manifest");
        assert_ne!(key(&cfg(&a, 2), &a, FILES).unwrap(), k, "another seed");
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
