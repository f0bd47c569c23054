//! What several commands resolve from their arguments, in one place: built-in towns and
//! map files, protocols, shards and engine names. Each returns an error naming the
//! argument (exit 2).

use std::path::{Path, PathBuf};

use anyhow::Result;
use bench_core::eval::Protocol;
use bench_core::world::map::RoadMap;
use bench_core::world::towns::{self, BuiltinTown};

use super::{BadInput, Context};

pub fn builtins(ctx: &Context) -> Result<Vec<BuiltinTown>> {
    towns::builtin_towns(&ctx.towns_dir()?).map_err(Into::into)
}

/// The OpenDRIVE file of a built-in town name or a map path.
pub fn map_file(ctx: &Context, name_or_path: &str) -> Result<PathBuf> {
    if towns::is_map_path(name_or_path) {
        let path = PathBuf::from(name_or_path);
        let what = match std::fs::metadata(&path) {
            Ok(m) if m.is_file() => return Ok(path),
            Ok(m) if m.is_dir() => "a folder, not an OpenDRIVE file",
            Ok(_) => "not a regular file (a pipe or a device?)",
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => "no such file",
            Err(_) => "cannot be read",
        };
        return Err(BadInput(format!("{name_or_path}: cannot read the map file: {what}")).into());
    }
    let towns = builtins(ctx)?;
    match towns.iter().find(|t| t.name() == name_or_path) {
        Some(town) => Ok(town.xodr_path.clone()),
        None => {
            let known: Vec<&str> = towns.iter().map(BuiltinTown::name).collect();
            Err(BadInput(format!(
                "{name_or_path}: not a built-in town (built-in: {}); name a map file by its path or its .xodr ending",
                known.join(", ")
            ))
            .into())
        }
    }
}

/// A built-in town name or a path to an OpenDRIVE file.
pub fn resolve_map(ctx: &Context, name_or_path: &str) -> Result<RoadMap> {
    resolve_map_with(ctx, name_or_path, true)
}

pub(super) fn resolve_map_with(ctx: &Context, name_or_path: &str, repair: bool) -> Result<RoadMap> {
    Ok(RoadMap::from_file_with(
        &map_file(ctx, name_or_path)?,
        repair,
    )?)
}

/// `--shard i/N` (or `auto/N`: the index a job array gives each task).
pub fn parse_shard(s: &str) -> Result<(usize, usize), String> {
    let (i, n) = s
        .split_once('/')
        .ok_or("expected i/N, e.g. 0/4 (or auto/N)")?;
    let n: usize = n.trim().parse().map_err(|_| "N is not a number")?;
    // `auto`: the index a job array gives each task (Kubernetes Indexed Job, Slurm).
    let i: usize = if i.trim() == "auto" {
        let (var, v) = ["JOB_COMPLETION_INDEX", "SLURM_ARRAY_TASK_ID"]
            .iter()
            .find_map(|v| std::env::var(v).ok().map(|x| (*v, x)))
            .ok_or("--shard auto/N: neither JOB_COMPLETION_INDEX nor SLURM_ARRAY_TASK_ID is set")?;
        v.trim()
            .parse()
            .map_err(|_| format!("{var}={v:?} is not a shard index"))?
    } else {
        i.trim().parse().map_err(|_| "i is not a number")?
    };
    if n == 0 || i >= n {
        return Err(format!("shard {i}/{n}: need 0 <= i < N"));
    }
    Ok((i, n))
}

fn protocol_path(ctx: &Context, name: &str) -> Result<PathBuf> {
    let p = Path::new(name);
    if p.exists() || name.ends_with(".toml") {
        Ok(p.to_path_buf())
    } else {
        Ok(ctx
            .scenarios()?
            .join("protocols")
            .join(format!("{name}.toml")))
    }
}

/// Load and validate a protocol; a missing file names the protocols that exist.
pub fn load_protocol(ctx: &Context, name: &str) -> Result<(Protocol, PathBuf, String)> {
    let path = protocol_path(ctx, name)?;
    let bytes = bench_core::fsutil::read(&path).map_err(|e| {
        let mut known: Vec<String> = ctx
            .scenarios()
            .ok()
            .and_then(|dir| std::fs::read_dir(dir.join("protocols")).ok())
            .map(|d| {
                d.filter_map(|e| e.ok().map(|e| e.path()))
                    .filter(|p| p.extension().is_some_and(|x| x == "toml"))
                    .filter_map(|p| p.file_stem().map(|s| s.to_string_lossy().into_owned()))
                    .collect()
            })
            .unwrap_or_default();
        known.sort();
        BadInput(format!(
            "{}: cannot read the protocol ({e}); built-in protocols: {}",
            path.display(),
            known.join(", ")
        ))
    })?;
    let text = String::from_utf8_lossy(&bytes);
    let protocol = Protocol::from_toml(&path.display().to_string(), &text)
        .map_err(|e| BadInput(e.to_string()))?;
    Ok((protocol, path, bench_core::fsutil::sha256_hex(&bytes)))
}

/// An `--engine` value evaluate accepts, checked here so a typo fails before training.
pub fn engine_name(s: &str) -> Result<String, String> {
    s.parse::<policies::onnx::EngineChoice>()
        .map(|_| s.to_string())
}

/// A training config path, with the names the paper's configs had before this version
/// (`seed.toml`, `seed-scale.toml`) taken as their new names (`paper.toml`,
/// `paper-scale.toml`) where the old file is gone, with a note.
pub fn training_config(given: &Path) -> PathBuf {
    let renamed = match given.file_name().and_then(|n| n.to_str()) {
        Some("seed.toml") => "paper.toml",
        Some("seed-scale.toml") => "paper-scale.toml",
        _ => return given.to_path_buf(),
    };
    let new = given.with_file_name(renamed);
    if given.exists() || !new.exists() {
        return given.to_path_buf();
    }
    eprintln!(
        "note: {} is now {} (the old name works for this version)",
        given.display(),
        new.display()
    );
    new
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_papers_configs_answer_to_their_old_names() {
        let dir =
            std::env::temp_dir().join(format!("roadtest-config-alias-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        std::fs::write(dir.join("paper.toml"), "").unwrap();
        assert_eq!(
            training_config(&dir.join("seed.toml")),
            dir.join("paper.toml")
        );
        // No new file beside it: the name is left for the config loader to refuse.
        assert_eq!(
            training_config(&dir.join("seed-scale.toml")),
            dir.join("seed-scale.toml")
        );
        assert_eq!(
            training_config(&dir.join("compact.toml")),
            dir.join("compact.toml")
        );
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
