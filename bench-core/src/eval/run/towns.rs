//! A protocol's towns: each built-in name or map file it lists (a map path relative to
//! the protocol file's folder) and, for a protocol that takes its towns from a folder,
//! every `.xodr` there; no name twice.

use std::path::{Path, PathBuf};

use super::protocol::Protocol;

impl Protocol {
    /// The protocol's towns as (name, built-in name or map path) pairs. A map path in the
    /// protocol resolves against the protocol file's folder; a town is named by its built-in
    /// name or its file stem, and no name may appear twice.
    pub fn towns_of(
        &self,
        protocol_file: &Path,
        maps_dir: Option<&Path>,
    ) -> Result<Vec<(String, String)>, TownsError> {
        let protocol = self;
        let base = protocol_file.parent().unwrap_or(Path::new(""));
        let mut out: Vec<(String, String)> = protocol
            .protocol
            .towns
            .iter()
            .map(|t| {
                if !crate::world::towns::is_map_path(t) {
                    return (t.clone(), t.clone());
                }
                let path = base.join(t);
                let name = path
                    .file_stem()
                    .map(|s| s.to_string_lossy().into_owned())
                    .unwrap_or_else(|| t.clone());
                (name, path.display().to_string())
            })
            .collect();
        if protocol.protocol.towns_from_maps_dir {
            let Some(dir) = maps_dir else {
                return Err(TownsError::NeedsMapsDir(protocol.protocol.name.clone()));
            };
            let mut files: Vec<PathBuf> = std::fs::read_dir(dir)
                .map_err(|source| TownsError::ReadMapsDir {
                    dir: dir.to_path_buf(),
                    source,
                })?
                .filter_map(|e| e.ok().map(|e| e.path()))
                .filter(|p| p.extension().is_some_and(|x| x == "xodr"))
                .collect();
            files.sort();
            if files.is_empty() {
                return Err(TownsError::NoMaps(dir.to_path_buf()));
            }
            for f in files {
                let name = f
                    .file_stem()
                    .map(|s| s.to_string_lossy().into_owned())
                    .unwrap_or_default();
                out.push((name, f.display().to_string()));
            }
        }
        let mut names: Vec<&str> = out.iter().map(|(n, _)| n.as_str()).collect();
        names.sort();
        if let Some(w) = names.windows(2).find(|w| w[0] == w[1]) {
            return Err(TownsError::Twice {
                file: protocol_file.to_path_buf(),
                town: w[0].to_string(),
            });
        }
        Ok(out)
    }
}

/// Why a protocol's towns cannot be listed: each names the file or folder.
#[derive(Debug, thiserror::Error)]
pub enum TownsError {
    /// The protocol takes its towns from `--maps-dir` and none was given.
    #[error("protocol {0} takes its towns from --maps-dir; pass --maps-dir DIR")]
    NeedsMapsDir(String),
    /// The maps folder cannot be read.
    #[error("{}: cannot read --maps-dir: {source}", dir.display())]
    ReadMapsDir {
        /// The folder.
        dir: PathBuf,
        /// The system's reason.
        source: std::io::Error,
    },
    /// The maps folder holds no map.
    #[error("{}: no .xodr files in --maps-dir", .0.display())]
    NoMaps(PathBuf),
    /// Two towns of one name.
    #[error("{}: key `protocol.towns`: town {town} appears twice (a built-in name and a map file's stem count alike)", file.display())]
    Twice {
        /// The protocol file.
        file: PathBuf,
        /// The name given twice.
        town: String,
    },
}
