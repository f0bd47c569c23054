//! Built-in procedural towns: a TOML spec per town in `scenarios/towns/`, the OpenDRIVE
//! generated from it committed beside it, and the generator that turns one into the
//! other. A generated town loads back through exactly the same path as any user map.

pub mod layout;
pub mod spec;
pub mod writer;

use std::path::{Path, PathBuf};

pub use spec::{Role, TownSpec};

use crate::config::ConfigError;
pub use writer::Generated;

/// Generate a town's OpenDRIVE from its spec (`path` names the spec in errors).
pub fn generate(spec: &TownSpec, path: &str) -> Result<Generated, ConfigError> {
    let layout = layout::Layout::from_spec(spec, path)?;
    Ok(writer::write(spec, &layout))
}

/// A built-in town on disk: its spec and where its generated map lives.
#[derive(Debug, Clone)]
pub struct BuiltinTown {
    /// Its spec.
    pub spec: TownSpec,
    /// The spec file.
    pub spec_path: PathBuf,
    /// The committed OpenDRIVE file generated from it.
    pub xodr_path: PathBuf,
}

impl BuiltinTown {
    /// The town's name.
    pub fn name(&self) -> &str {
        &self.spec.town.name
    }
}

/// The built-in towns in `dir` (every `*.toml`), sorted by name.
pub fn builtin_towns(dir: &Path) -> Result<Vec<BuiltinTown>, ConfigError> {
    let entries = std::fs::read_dir(dir).map_err(|source| ConfigError::Read {
        path: dir.display().to_string(),
        source,
    })?;
    let mut paths: Vec<PathBuf> = entries
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "toml"))
        .collect();
    paths.sort();
    let mut towns = Vec::new();
    for spec_path in paths {
        let spec = TownSpec::from_file(&spec_path)?;
        let xodr_path = spec_path.with_extension("xodr");
        towns.push(BuiltinTown {
            spec,
            spec_path,
            xodr_path,
        });
    }
    towns.sort_by(|a, b| a.spec.town.name.cmp(&b.spec.town.name));
    Ok(towns)
}
/// Whether `name_or_path` names a map file (it holds a path separator or ends in
/// `.xodr`) rather than a built-in town. The two never shadow each other: a file in the
/// working directory called `town-b` is not the built-in town-b, and `town-b.xodr` is a file.
pub fn is_map_path(name_or_path: &str) -> bool {
    name_or_path.contains('/') || name_or_path.contains('\\') || name_or_path.ends_with(".xodr")
}
