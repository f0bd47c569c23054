//! `policy.toml`: which ONNX file, which contract, and which ONNX input and output
//! names carry which contract tensors. A bare `.onnx` gets the default manifest: inputs
//! named as the contract names them, the output `action` (or the only output), K = 5.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use bench_core::contract::{self, Input};
use serde::Deserialize;

use crate::error::FileError;

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct File {
    policy: PolicySection,
    #[serde(default)]
    inputs: BTreeMap<String, String>,
    #[serde(default)]
    outputs: BTreeMap<String, String>,
    split: Option<SplitSection>,
}

/// The same policy as two graphs (`roadtest policy split` writes them).
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct SplitSection {
    encoder: String,
    head: String,
}

/// A policy shipped also as a per-frame encoder and a temporal head: the runner encodes
/// only the newest frame each step and keeps the last K encodings.
#[derive(Debug, Clone, PartialEq)]
pub struct SplitFiles {
    /// One frame of every input (`[B, 1, ...]`) -> `encoding [B, 1, d]`.
    pub encoder: PathBuf,
    /// `encodings [B, K, d]` -> the action.
    pub head: PathBuf,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct PolicySection {
    name: String,
    model: String,
    contract: String,
    #[serde(default = "k5")]
    history_k: usize,
    /// Only channels-last, the contract's layout, is supported.
    #[serde(default = "nhwc")]
    layout: String,
}

fn k5() -> usize {
    contract::HISTORY_K
}
fn nhwc() -> String {
    "channels-last".into()
}

/// A policy description, from a manifest or defaulted for a bare `.onnx` file.
#[derive(Debug, Clone, PartialEq)]
pub struct Manifest {
    /// The policy's name.
    pub name: String,
    /// The ONNX file.
    pub model: PathBuf,
    /// The contract it declares (a bare `.onnx`: the current one).
    pub contract: String,
    /// Frames of history the model takes.
    pub history_k: usize,
    /// Contract input -> ONNX input name.
    pub inputs: BTreeMap<String, String>,
    /// The ONNX output carrying the action (None: `action`, or the only output).
    pub action_output: Option<String>,
    /// The manifest file, if there was one.
    pub source: Option<PathBuf>,
    /// The split form, if the policy ships one (`[split]`).
    pub split: Option<SplitFiles>,
}

impl Manifest {
    /// The default manifest of a bare model file.
    pub fn for_model(model: &Path) -> Self {
        let name = model
            .file_stem()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_else(|| "onnx".into());
        Self {
            name,
            model: model.to_path_buf(),
            contract: contract::NAME.to_string(),
            history_k: contract::HISTORY_K,
            inputs: default_inputs(),
            action_output: None,
            source: None,
            split: None,
        }
    }

    /// Read and check a `policy.toml`; the model path is relative to it.
    pub fn from_file(path: &Path) -> Result<Self, FileError> {
        let text = bench_core::fsutil::read_to_string(path).map_err(|source| FileError::Read {
            path: path.to_path_buf(),
            source,
        })?;
        let f: File = toml::from_str(&text).map_err(|e| FileError::Format {
            path: path.to_path_buf(),
            message: e.to_string().trim_end().to_string(),
        })?;
        check(path, &f)?;
        let p = f.policy;
        let dir = path.parent().unwrap_or(Path::new("."));
        let inputs = if f.inputs.is_empty() {
            default_inputs()
        } else {
            f.inputs
        };
        Ok(Self {
            name: p.name,
            model: dir.join(&p.model),
            contract: p.contract,
            history_k: p.history_k,
            inputs,
            action_output: f.outputs.get(contract::ACTION).cloned(),
            source: Some(path.to_path_buf()),
            split: f.split.map(|s| SplitFiles {
                encoder: dir.join(s.encoder),
                head: dir.join(s.head),
            }),
        })
    }

    /// This manifest without its split form (the single graph only).
    pub fn single_graph(&self) -> Self {
        Self {
            split: None,
            ..self.clone()
        }
    }

    /// The ONNX input name that carries contract input `input`.
    pub fn onnx_name(&self, input: Input) -> &str {
        self.inputs
            .get(input.name())
            .map_or(input.name(), String::as_str)
    }

    /// The contract input an ONNX input name carries.
    pub fn contract_input_for(&self, onnx_name: &str) -> Option<Input> {
        self.inputs
            .iter()
            .find(|(_, v)| v.as_str() == onnx_name)
            .and_then(|(k, _)| Input::parse(k))
    }
}

/// The keys of a parsed `policy.toml` that the contract constrains.
fn check(path: &Path, f: &File) -> Result<(), FileError> {
    let bad = |key: &str, message: String| FileError::Key {
        path: path.to_path_buf(),
        key: key.to_string(),
        message,
    };
    let p = &f.policy;
    // A v1 policy is a valid v2 policy; only v2 has `route` and `command`.
    if p.contract != contract::NAME && p.contract != contract::NAME_V1 {
        return Err(bad(
            "policy.contract",
            format!(
                "{:?} is not supported (expected {:?} or {:?})",
                p.contract,
                contract::NAME,
                contract::NAME_V1
            ),
        ));
    }
    if p.layout != "channels-last" {
        return Err(bad(
            "policy.layout",
            format!(
                "{:?} is not supported (expected \"channels-last\")",
                p.layout
            ),
        ));
    }
    if !(1..=64).contains(&p.history_k) {
        return Err(bad(
            "policy.history_k",
            format!("{} is not in 1..=64", p.history_k),
        ));
    }
    for key in f.inputs.keys() {
        let at = format!("inputs.{key}");
        match Input::parse(key) {
            None => {
                return Err(bad(
                    &at,
                    format!("not a contract input ({})", input_names()),
                ));
            }
            Some(i) if i.knows_route() && p.contract == contract::NAME_V1 => {
                return Err(bad(
                    &at,
                    format!(
                        "`{key}` is an input of {:?}; this manifest declares {:?} (set `policy.contract = {:?}`)",
                        i.since(),
                        p.contract,
                        contract::NAME
                    ),
                ));
            }
            Some(_) => {}
        }
    }
    for key in f.outputs.keys() {
        if key != contract::ACTION {
            return Err(bad(
                &format!("outputs.{key}"),
                format!("the contract has one output, `{}`", contract::ACTION),
            ));
        }
    }
    Ok(())
}

/// Each contract input read from the ONNX input of its own name.
fn default_inputs() -> BTreeMap<String, String> {
    Input::ALL
        .iter()
        .map(|i| (i.name().to_string(), i.name().to_string()))
        .collect()
}

/// The contract's input names, for messages.
pub(super) fn input_names() -> String {
    Input::ALL.map(|i| i.name()).join(", ")
}
