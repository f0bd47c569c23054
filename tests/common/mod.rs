//! Helpers the end-to-end tests share: run the binary, get a clean scratch folder.

#![allow(dead_code)]

use std::path::PathBuf;
use std::process::{Command, Output};

pub fn roadtest(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_roadtest"))
        .args(args)
        .output()
        .expect("runs")
}

/// `tests/data/NAME`, as an argument.
pub fn data(name: &str) -> String {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("tests/data")
        .join(name)
        .display()
        .to_string()
}

/// `policies/examples/NAME`, as an argument.
pub fn example(name: &str) -> String {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("policies/examples")
        .join(name)
        .display()
        .to_string()
}

/// An empty folder of this name under the test target directory.
pub fn scratch(name: &str) -> PathBuf {
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join(name);
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// `roadtest evaluate --protocol PROTOCOL --policy expert --out OUT EXTRA...`.
pub fn evaluate_expert(protocol: &str, out: &std::path::Path, extra: &[&str]) -> Output {
    let mut args = vec![
        "evaluate",
        "--protocol",
        protocol,
        "--policy",
        "expert",
        "--out",
        out.to_str().unwrap(),
    ];
    args.extend_from_slice(extra);
    roadtest(&args)
}

pub fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

pub fn stdout(o: &Output) -> String {
    String::from_utf8_lossy(&o.stdout).into_owned()
}
