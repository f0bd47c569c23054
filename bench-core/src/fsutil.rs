//! Files: atomic writes (a reader never sees a half-written output file) that replace
//! only regular files and follow symlinks to the file they name, reads that refuse
//! anything but a regular file (a device such as `/dev/zero` would be read until memory
//! runs out), the content hashes that provenance records, and the strings of the TOML
//! files roadtest writes.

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

/// What kind of thing other than a regular file `meta` describes, for messages.
fn kind_of(meta: &std::fs::Metadata) -> &'static str {
    #[cfg(unix)]
    {
        use std::os::unix::fs::FileTypeExt;
        let t = meta.file_type();
        if t.is_char_device() || t.is_block_device() {
            return "a device";
        }
        if t.is_fifo() {
            return "a FIFO";
        }
        if t.is_socket() {
            return "a socket";
        }
    }
    if meta.is_dir() {
        "a folder"
    } else {
        "not a regular file"
    }
}

fn not_regular(meta: &std::fs::Metadata, doing: &str) -> std::io::Error {
    std::io::Error::new(
        std::io::ErrorKind::InvalidInput,
        format!(
            "it is {}, and roadtest {doing} only regular files",
            kind_of(meta)
        ),
    )
}

/// The bytes of the regular file `path` (a symlink is followed); anything else (a
/// folder, a device, a FIFO) is an error before a byte is read.
pub fn read(path: impl AsRef<Path>) -> std::io::Result<Vec<u8>> {
    let path = path.as_ref();
    let meta = std::fs::metadata(path)?;
    if !meta.is_file() {
        return Err(not_regular(&meta, "reads"));
    }
    std::fs::read(path)
}

/// [`read`] as UTF-8 text.
pub fn read_to_string(path: impl AsRef<Path>) -> std::io::Result<String> {
    let bytes = read(path)?;
    String::from_utf8(bytes)
        .map_err(|_| std::io::Error::new(std::io::ErrorKind::InvalidData, "not UTF-8 text"))
}

/// Where a write to `path` lands: the file a symlink (or a chain of them) names, so the
/// link stays and its file gets the bytes. Only a regular file is replaced: a folder, a
/// device or a FIFO at the end of the chain is an error.
pub fn write_target(path: &Path) -> std::io::Result<std::path::PathBuf> {
    let mut at = path.to_path_buf();
    for _ in 0..40 {
        match std::fs::symlink_metadata(&at) {
            Ok(m) if m.file_type().is_symlink() => {
                let link = std::fs::read_link(&at)?;
                // A relative link is relative to its own folder; join keeps an absolute one.
                at = match at.parent() {
                    Some(dir) => dir.join(link),
                    None => link,
                };
            }
            Ok(m) if !m.is_file() => return Err(not_regular(&m, "replaces")),
            _ => return Ok(at),
        }
    }
    Err(std::io::Error::other("a chain of over 40 symbolic links"))
}

/// Whether `a` and `b` name one file (through links, `..` and different spellings); for
/// a path that does not exist yet, its folder's real path and its name decide.
pub fn same_file(a: &Path, b: &Path) -> bool {
    match (real_path(a), real_path(b)) {
        (Some(x), Some(y)) => x == y,
        _ => a == b,
    }
}

/// `p` with every link resolved: its longest existing ancestor's real path, then the
/// rest of it with `.` and `..` taken lexically (what does not exist is not a link).
fn real_path(p: &Path) -> Option<std::path::PathBuf> {
    let abs = if p.is_absolute() {
        p.to_path_buf()
    } else {
        std::env::current_dir().ok()?.join(p)
    };
    let (base, rest) = abs
        .ancestors()
        .find_map(|a| Some((std::fs::canonicalize(a).ok()?, abs.strip_prefix(a).ok()?)))?;
    let mut out = base;
    for c in rest.components() {
        match c {
            std::path::Component::ParentDir => {
                out.pop();
            }
            std::path::Component::CurDir => {}
            other => out.push(other),
        }
    }
    Some(out)
}

/// Write `bytes` to `path` through a temporary file in the same folder and a rename,
/// following symlinks ([`write_target`]).
pub fn write_atomic(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    let target = write_target(path)?;
    let path = target.as_path();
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
    let written = (|| {
        let mut file = std::fs::File::create(&tmp)?;
        file.write_all(bytes)?;
        file.sync_all()?;
        std::fs::rename(&tmp, path)
    })();
    // A full disk must not keep a half-written temporary file filling it.
    written.inspect_err(|_| {
        let _ = std::fs::remove_file(&tmp);
    })
}

fn open_lock(path: &Path) -> std::io::Result<std::fs::File> {
    std::fs::OpenOptions::new()
        .create(true)
        .truncate(false)
        .write(true)
        .open(path)
}

/// Hold lock file `path` (an OS lock, created if missing) unless another process holds
/// it (None). The lock ends with the file or the process, so a killed holder leaves none
/// stale. On a file system without locks (some cluster mounts) it counts as held.
pub fn try_lock_file(path: &Path) -> std::io::Result<Option<std::fs::File>> {
    let file = open_lock(path)?;
    match file.try_lock() {
        Ok(()) | Err(std::fs::TryLockError::Error(_)) => Ok(Some(file)),
        Err(std::fs::TryLockError::WouldBlock) => Ok(None),
    }
}

/// [`try_lock_file`], waiting for another holder to let go.
pub fn lock_file(path: &Path) -> std::io::Result<std::fs::File> {
    let file = open_lock(path)?;
    // Without locks on this file system, go on unlocked (as `try_lock_file` does).
    let _ = file.lock();
    Ok(file)
}

/// Files compiled into the binary: (path relative to their root, bytes).
pub type Embedded = [(&'static str, &'static [u8])];

/// A notice for the user (a cached built-in found edited and rewritten); the library
/// prints nothing itself, so the program that uses it says where notices go.
static NOTICE: std::sync::OnceLock<fn(&str)> = std::sync::OnceLock::new();

/// Send this process's notices to `sink` (the CLI: standard error); the first call wins.
pub fn set_notice_sink(sink: fn(&str)) {
    let _ = NOTICE.set(sink);
}

fn notice(text: &str) {
    if let Some(sink) = NOTICE.get() {
        sink(text);
    }
}

/// The folder holding `files` on disk, written once per content: under the user's cache
/// (`$XDG_CACHE_HOME/roadtest`, else `~/.cache/roadtest`, else the system's temporary
/// folder) as `TAG-HASH/`, where HASH covers every name and byte, so another build's files
/// never mix with these and a second call finds them. The folder appears whole: it is
/// written beside its final name and renamed into place (a concurrent writer's rename
/// losing the race just uses the winner's). A folder found is checked against the
/// binary's bytes on every first use in a process: a file edited or deleted there is
/// written again, with a one-line notice, so a run that says `builtin:` read the
/// binary's bytes. Why on disk at all: towns, protocols and models are read as files
/// everywhere else, with their paths in errors.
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
        repair(&root, files)?;
        return Ok(root);
    }
    let tmp = base.join(format!(".{tag}-{hash}.tmp.{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&tmp);
    let written = (|| {
        for (name, bytes) in files {
            let path = tmp.join(name);
            std::fs::create_dir_all(path.parent().expect("a file has a folder"))?;
            std::fs::write(&path, bytes)?;
        }
        std::fs::write(tmp.join(".complete"), hash.as_bytes())?;
        std::fs::rename(&tmp, &root)
    })();
    match written {
        Ok(()) => Ok(root),
        Err(e) => {
            // A full disk must not keep a partial folder filling it.
            let _ = std::fs::remove_dir_all(&tmp);
            if root.join(".complete").is_file() {
                repair(&root, files)?;
                Ok(root)
            } else {
                Err(e)
            }
        }
    }
}

/// Write again every file under `root` whose bytes are not `files`' (edited, deleted,
/// replaced by something else), with one notice naming them.
fn repair(root: &Path, files: &Embedded) -> std::io::Result<()> {
    let mut rewritten = Vec::new();
    for (name, bytes) in files {
        let path = root.join(name);
        let meta = std::fs::symlink_metadata(&path).ok();
        let same = meta.as_ref().is_some_and(|m| m.is_file())
            && std::fs::read(&path).is_ok_and(|b| b == *bytes);
        if !same {
            if meta.is_some_and(|m| m.is_dir()) {
                std::fs::remove_dir_all(&path)?;
            } else {
                let _ = std::fs::remove_file(&path);
            }
            if let Some(dir) = path.parent() {
                std::fs::create_dir_all(dir)?;
            }
            write_atomic(&path, bytes)?;
            rewritten.push(*name);
        }
    }
    if !rewritten.is_empty() {
        let shown: Vec<&str> = rewritten.iter().take(3).copied().collect();
        let more = rewritten.len().saturating_sub(shown.len());
        notice(&format!(
            "notice: {}: {} cached file(s) differed from this binary's and were written again ({}{})",
            root.display(),
            rewritten.len(),
            shown.join(", "),
            if more > 0 {
                format!(" and {more} more")
            } else {
                String::new()
            }
        ));
    }
    Ok(())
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

    #[cfg(unix)]
    #[test]
    fn writes_follow_links_replace_only_regular_files_and_reads_refuse_devices() {
        let dir = std::env::temp_dir().join(format!("roadtest-fs-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        let file = dir.join("real.csv");
        let link = dir.join("link.csv");
        std::os::unix::fs::symlink("real.csv", &link).unwrap();
        write(&link, b"row\n").unwrap();
        assert!(
            std::fs::symlink_metadata(&link)
                .unwrap()
                .file_type()
                .is_symlink()
        );
        assert_eq!(
            std::fs::read(&file).unwrap(),
            b"row\n",
            "the named file got the bytes"
        );
        for not_regular in [Path::new("/dev/null"), dir.as_path()] {
            let e = write(not_regular, b"x").unwrap_err().to_string();
            assert!(e.contains("replaces only regular files"), "{e}");
        }
        let e = read("/dev/zero").unwrap_err().to_string();
        assert!(
            e.contains("a device") && e.contains("reads only regular files"),
            "{e}"
        );
        assert!(read(&dir).unwrap_err().to_string().contains("a folder"));
        assert!(same_file(&link, &file), "a link and its file");
        assert!(
            same_file(&dir.join("new/../real.csv"), &file),
            "`..` past a missing folder"
        );
        assert!(
            same_file(&dir.join("./later.csv"), &dir.join("later.csv")),
            "neither exists"
        );
        assert!(!same_file(&dir.join("a.csv"), &file));
        let leftovers: Vec<_> = std::fs::read_dir(&dir)
            .unwrap()
            .filter_map(|e| e.ok())
            .filter(|e| e.file_name().to_string_lossy().contains(".tmp."))
            .collect();
        assert!(leftovers.is_empty(), "no temporary file left behind");
        let _ = std::fs::remove_dir_all(&dir);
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
        // Edited and deleted cached files are written again from the binary's bytes.
        std::fs::write(a.join("x/a.txt"), b"edited").unwrap();
        std::fs::remove_file(a.join("b.txt")).unwrap();
        assert_eq!(materialize_in(&cache, "t", A).unwrap(), a);
        assert_eq!(std::fs::read(a.join("x/a.txt")).unwrap(), b"one");
        assert_eq!(std::fs::read(a.join("b.txt")).unwrap(), b"two");
        let b = materialize_in(&cache, "t", B).unwrap();
        assert_ne!(a, b, "other bytes, another folder");
        assert_eq!(std::fs::read(b.join("x/a.txt")).unwrap(), b"ONE");
        let _ = std::fs::remove_dir_all(&cache);
    }
}
