//! Files: atomic writes (a reader never sees a half-written output file), the content
//! hashes that provenance records, and the strings of the TOML files roadtest writes.

use std::io::Write;
use std::path::Path;

use sha2::{Digest, Sha256};

/// Lower-case hex SHA-256 of `bytes` (policy and protocol provenance).
pub fn sha256_hex(bytes: &[u8]) -> String {
    Sha256::digest(bytes)
        .iter()
        .map(|b| format!("{b:02x}"))
        .collect()
}

/// A file that could not be written, with its path.
#[derive(Debug, thiserror::Error)]
#[error("{path}: cannot write: {source}")]
pub struct WriteError {
    /// The file.
    pub path: String,
    /// The system's reason.
    pub source: std::io::Error,
}

/// `s` as a TOML string, escaped by the TOML writer itself: every name and path a run
/// records (a combining accent, an emoji, a control character) reads back as it was.
/// Rust's `{:?}` is not this: its `\u{301}` and `\0` are not TOML.
pub fn toml_string(s: &str) -> String {
    toml::Value::String(s.to_string()).to_string()
}

/// [`write_atomic`], naming the file in the error.
pub fn write(path: &Path, bytes: &[u8]) -> Result<(), WriteError> {
    write_atomic(path, bytes).map_err(|source| WriteError {
        path: path.display().to_string(),
        source,
    })
}

/// Write `bytes` to `path` through a temporary file in the same folder and a rename.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    let dir = path
        .parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    std::fs::create_dir_all(dir)?;
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    let tmp = dir.join(format!(".{name}.tmp.{}", std::process::id()));
    {
        let mut file = std::fs::File::create(&tmp)?;
        file.write_all(bytes)?;
        file.sync_all()?;
    }
    std::fs::rename(&tmp, path).inspect_err(|_| {
        let _ = std::fs::remove_file(&tmp);
    })
}

/// Files compiled into the binary: (path relative to their root, bytes).
pub type Embedded = [(&'static str, &'static [u8])];

/// The folder holding `files` on disk, written once per content: under the user's cache
/// (`$XDG_CACHE_HOME/roadtest`, else `~/.cache/roadtest`, else the system's temporary
/// folder) as `TAG-HASH/`, where HASH covers every name and byte, so another build's files
/// never mix with these and a second call finds them. The folder appears whole: it is
/// written beside its final name and renamed into place (a concurrent writer's rename
/// losing the race just uses the winner's). Why on disk at all: towns, protocols and
/// models are read as files everywhere else, with their paths in errors.
pub fn materialize(tag: &str, files: &Embedded) -> std::io::Result<std::path::PathBuf> {
    let base = std::env::var_os("XDG_CACHE_HOME")
        .filter(|v| !v.is_empty())
        .map(std::path::PathBuf::from)
        .or_else(|| std::env::var_os("HOME").map(|h| Path::new(&h).join(".cache")))
        .unwrap_or_else(std::env::temp_dir)
        .join("roadtest");
    materialize_in(&base, tag, files)
}

/// [`materialize`] under `base`.
pub fn materialize_in(
    base: &Path,
    tag: &str,
    files: &Embedded,
) -> std::io::Result<std::path::PathBuf> {
    let mut hasher = Sha256::new();
    for (name, bytes) in files {
        hasher.update((name.len() as u64).to_le_bytes());
        hasher.update(name.as_bytes());
        hasher.update((bytes.len() as u64).to_le_bytes());
        hasher.update(bytes);
    }
    let hash: String = hasher.finalize()[..6]
        .iter()
        .map(|b| format!("{b:02x}"))
        .collect();
    let root = base.join(format!("{tag}-{hash}"));
    if root.join(".complete").is_file() {
        return Ok(root);
    }
    let tmp = base.join(format!(".{tag}-{hash}.tmp.{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&tmp);
    for (name, bytes) in files {
        let path = tmp.join(name);
        std::fs::create_dir_all(path.parent().expect("a file has a folder"))?;
        std::fs::write(&path, bytes)?;
    }
    std::fs::write(tmp.join(".complete"), hash.as_bytes())?;
    match std::fs::rename(&tmp, &root) {
        Ok(()) => Ok(root),
        Err(_) if root.join(".complete").is_file() => {
            let _ = std::fs::remove_dir_all(&tmp);
            Ok(root)
        }
        Err(e) => {
            let _ = std::fs::remove_dir_all(&tmp);
            Err(e)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hostile_names_are_toml_strings_that_read_back() {
        assert_eq!(toml_string("town-a"), "\"town-a\"", "plain names as before");
        for name in [
            "cafe\u{301}",
            "\u{1F697} policy",
            "esc\u{1b}[0m",
            "nul\0",
            "quote \" and \\ back",
            "new\nline",
            "it's",
        ] {
            let text = format!("name = {}\n", toml_string(name));
            let back: toml::Table = text.parse().unwrap_or_else(|e| panic!("{text}: {e}"));
            assert_eq!(back["name"].as_str(), Some(name), "{text}");
        }
    }

    #[test]
    fn embedded_files_land_once_per_content() {
        let cache = std::env::temp_dir().join(format!("roadtest-mat-{}", std::process::id()));
        static A: &Embedded = &[("x/a.txt", b"one"), ("b.txt", b"two")];
        static B: &Embedded = &[("x/a.txt", b"ONE"), ("b.txt", b"two")];
        let a = materialize_in(&cache, "t", A).unwrap();
        assert_eq!(std::fs::read(a.join("x/a.txt")).unwrap(), b"one");
        assert_eq!(
            materialize_in(&cache, "t", A).unwrap(),
            a,
            "found the second time"
        );
        let b = materialize_in(&cache, "t", B).unwrap();
        assert_ne!(a, b, "other bytes, another folder");
        assert_eq!(std::fs::read(b.join("x/a.txt")).unwrap(), b"ONE");
        let _ = std::fs::remove_dir_all(&cache);
    }
}
