//! Outputs never replace inputs: before a command runs, each file it was asked to write
//! (`--carla-json`, `--leaderboard`) is compared, as a file (through links and other
//! spellings), with what the command reads, with the run's own files and with the other
//! outputs, and must be a place `bench_core::fsutil` may write (a regular file or
//! nothing yet: a device or folder is refused now, not after the run).

use std::path::{Path, PathBuf};

use anyhow::Result;
use bench_core::fsutil::same_file;

use super::BadInput;

/// The files a policy argument reads: a model, or a manifest and the graphs it names.
pub fn policy_files(spec: &str) -> Vec<PathBuf> {
    let path = Path::new(spec);
    if !path.is_file() {
        return Vec::new();
    }
    let mut files = vec![path.to_path_buf()];
    if path.extension().is_some_and(|x| x == "toml")
        && let Ok(m) = policies::onnx::Manifest::from_file(path)
    {
        files.push(m.model.clone());
        files.extend(m.source.clone());
        if let Some(split) = &m.split {
            files.extend([split.encoder.clone(), split.head.clone()]);
        }
    }
    files
}

/// Refuse when an output names an input, or another output: `outputs` are (flag,
/// path), `inputs` (what it is, path).
pub fn refuse(outputs: &[(&str, &Path)], inputs: &[(String, PathBuf)]) -> Result<()> {
    for (i, (flag, out)) in outputs.iter().enumerate() {
        // A device, FIFO or folder is refused now, before the run, not after it.
        bench_core::fsutil::write_target(out)
            .map_err(|e| BadInput(format!("{flag} {}: {e}", out.display())))?;
        if let Some((what, _)) = inputs.iter().find(|(_, input)| same_file(out, input)) {
            return Err(BadInput(format!(
                "{flag} {}: that is {what}; roadtest does not write over what it reads or its run's files (name another file)",
                out.display()
            ))
            .into());
        }
        if let Some((other, _)) = outputs[..i].iter().find(|(_, o)| same_file(out, o)) {
            return Err(BadInput(format!(
                "{flag} {}: {other} names the same file",
                out.display()
            ))
            .into());
        }
    }
    Ok(())
}
