//! The files a study derives for its cells: each cell's training config (the base with
//! the cell's data, inputs, seed and the study's `[train]` overrides), each perturbed
//! protocol, and where a collection lives. Text in, text out: the CLI reads the files and
//! has the trainer check the config.

use std::path::{Path, PathBuf};

use super::StudyError;
use super::plan::{Cell, CollectionSpec, Study};

/// Where a study's collection lives.
pub fn collection_dir(out: &Path, name: &str, spec: &CollectionSpec) -> PathBuf {
    spec.dataset
        .clone()
        .unwrap_or_else(|| out.join("collections").join(name))
}

/// The cell's training config: the base (`base_text`, read from `base_path`) with the
/// cell's data, inputs, seed and the study's `[train]` overrides.
pub fn cell_config(
    study: &Study,
    cell: &Cell,
    base_path: &Path,
    base_text: &str,
    dataset: &Path,
) -> Result<String, StudyError> {
    let bad = |m: String| StudyError::Config(format!("{}: {m}", base_path.display()));
    let mut cfg: toml::Table = toml::from_str(base_text).map_err(|e| bad(e.to_string()))?;
    let table = |cfg: &mut toml::Table, key: &str| -> Result<toml::Table, StudyError> {
        match cfg.remove(key) {
            Some(toml::Value::Table(t)) => Ok(t),
            _ => Err(bad(format!("has no [{key}] table"))),
        }
    };
    let mut data = table(&mut cfg, "data")?;
    data.insert("dataset".into(), dataset.display().to_string().into());
    match cell.minutes {
        Some(m) => data.insert("minutes".into(), m.into()),
        None => data.remove("minutes"),
    };
    let mut model = table(&mut cfg, "model")?;
    if let Some(name) = &cell.inputs {
        let set = &study.file.inputs[name];
        for (key, v) in [
            ("rgb", set.rgb),
            ("lidar", set.lidar),
            ("waypoints", set.waypoints),
            ("telemetry", set.telemetry),
            ("route", set.route),
            ("command", set.command),
        ] {
            if let Some(v) = v {
                model.insert(key.into(), v.into());
            }
        }
    }
    let mut train = table(&mut cfg, "train")?;
    for (k, v) in &study.file.train {
        train.insert(k.clone(), v.clone());
    }
    train.insert("seed".into(), (cell.training_seed as i64).into());
    cfg.insert("data".into(), data.into());
    cfg.insert("model".into(), model.into());
    cfg.insert("train".into(), train.into());
    let body = toml::to_string(&cfg)
        .map_err(|e| StudyError::Config(format!("cannot write the cell's config: {e}")))?;
    Ok(format!(
        "# Cell {} of study {} ({}): {} with the cell's data, inputs and seed.\n{body}",
        cell.name,
        study.file.study.name,
        study.path.display(),
        study.file.study.base,
    ))
}

/// The protocol `protocol_text` (read from `path`, named `protocol` in the study) with
/// the perturbation's keys in its `[perturb]` table, renamed `NAME@PERTURB` so its runs
/// are never taken for the protocol's own. Checked as a protocol.
pub fn perturbed_protocol(
    study: &Study,
    protocol: &str,
    path: &Path,
    protocol_text: &str,
    perturb: &str,
) -> Result<String, StudyError> {
    let bad = |m: String| StudyError::Config(format!("{}: {m}", path.display()));
    let mut t: toml::Table = toml::from_str(protocol_text).map_err(|e| bad(e.to_string()))?;
    let keys = &study.file.perturbs[perturb];
    let section = t
        .entry("perturb")
        .or_insert_with(|| toml::Table::new().into());
    let Some(section) = section.as_table_mut() else {
        return Err(bad("[perturb] is not a table".into()));
    };
    for (k, v) in keys {
        section.insert(k.clone(), v.clone());
    }
    let name = t
        .get("protocol")
        .and_then(|p| p.get("name"))
        .and_then(|n| n.as_str())
        .unwrap_or(protocol)
        .to_string();
    if let Some(p) = t.get_mut("protocol").and_then(|p| p.as_table_mut()) {
        p.insert("name".into(), format!("{name}@{perturb}").into());
    }
    let body = toml::to_string(&t)
        .map_err(|e| StudyError::Config(format!("cannot write the perturbed protocol: {e}")))?;
    let out = format!(
        "# {} under perturbation {perturb} of study {} ({}).\n{body}",
        path.display(),
        study.file.study.name,
        study.path.display(),
    );
    let source = format!(
        "{} (perturbs.{perturb} on {protocol})",
        study.path.display()
    );
    crate::eval::Protocol::from_toml(&source, &out)
        .map_err(|e| StudyError::Config(e.to_string()))?;
    Ok(out)
}
