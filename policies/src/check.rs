//! What `roadtest policy check` decides about a model, without printing: its manifest, the
//! engines it runs on, their agreement and latency, and reference cases (`.npy` inputs and
//! the expected action, e.g. from PyTorch) bound to its inputs.

use std::path::{Path, PathBuf};
use std::time::Instant;

use bench_core::contract::{self, Input};
use bench_core::episode::policy::{Observation, Policy};

use crate::error::{FileError, ModelError};
use crate::npy;
use crate::onnx::{self, EngineKind, Manifest, OnnxPolicy};
use crate::{LoadError, PolicyError};

/// Why `policy check` cannot check what it was given: each names the argument, the file or
/// the case row at fault.
#[derive(Debug, thiserror::Error)]
pub enum CheckError {
    /// The model argument names no file and no built-in policy.
    #[error("{0}: no such model or policy.toml")]
    NotFound(String),
    /// The model argument names a folder, a device or a FIFO.
    #[error(
        "{0}: not a regular file (a folder, device or FIFO); policy check reads a model or a policy.toml"
    )]
    NotRegular(String),
    /// A built-in policy that cannot be unpacked.
    #[error(transparent)]
    Builtin(#[from] LoadError),
    /// A `policy.toml` or `.npy` file that cannot be used.
    #[error(transparent)]
    File(#[from] FileError),
    /// The model does not load or does not fit the contract on tract.
    #[error(transparent)]
    Model(#[from] ModelError),
    /// The model does not load or does not fit the contract on ONNX Runtime.
    #[error("onnxruntime: {0}")]
    OnnxRuntime(ModelError),
    /// A `--case` or `--expect` argument that is not what it must be.
    #[error("{arg} {given}: {message}")]
    Argument {
        /// The flag (`--case`, `--expect`).
        arg: &'static str,
        /// What it was given.
        given: String,
        /// What was expected.
        message: String,
    },
    /// A model input no `--case` feeds.
    #[error("no --case for model input {input:?} (contract `{contract}`)")]
    MissingCase {
        /// The model's name for the input.
        input: String,
        /// The contract input it reads.
        contract: String,
    },
    /// A reference array whose shape does not fit the model.
    #[error("{}: {message}", path.display())]
    Reference {
        /// The `.npy` file.
        path: PathBuf,
        /// Its shape, and what was expected.
        message: String,
    },
    /// The model failed on a reference case.
    #[error("case row {row}: {source}")]
    Case {
        /// The row, from 0.
        row: usize,
        /// What the model did wrong.
        source: PolicyError,
    },
}

fn argument(arg: &'static str, given: &str, message: impl Into<String>) -> CheckError {
    CheckError::Argument {
        arg,
        given: given.to_string(),
        message: message.into(),
    }
}

fn reference(path: &str, message: String) -> CheckError {
    CheckError::Reference {
        path: PathBuf::from(path),
        message,
    }
}

/// The manifest of what `policy check` is given: `bundled` / `bundled-v1`, a
/// `policy.toml` or a bare `.onnx` file.
pub fn manifest_of(spec: &str) -> Result<Manifest, CheckError> {
    let path = match spec {
        "bundled" | "bundled-v1" => crate::bundled_manifest(spec)?,
        _ => PathBuf::from(spec),
    };
    if path.exists() && !path.is_file() {
        return Err(CheckError::NotRegular(spec.to_string()));
    }
    if !path.is_file() {
        return Err(CheckError::NotFound(spec.to_string()));
    }
    if path.extension().is_some_and(|x| x == "toml") {
        Ok(Manifest::from_file(&path)?)
    } else {
        Ok(Manifest::for_model(&path))
    }
}

/// One engine's instance of a model.
pub struct Engine {
    /// Which engine.
    pub kind: EngineKind,
    /// The model on it.
    pub policy: OnnxPolicy,
}

/// The model of `manifest` on every engine this process has: tract always, ONNX Runtime
/// where its library is found (else the reason it is not, as the second value).
pub fn engines(manifest: &Manifest) -> Result<(Vec<Engine>, Option<String>), CheckError> {
    let mut out = Vec::new();
    let tract = onnx::load_engine(manifest, EngineKind::Tract)
        .and_then(|e| OnnxPolicy::new(manifest, e))?;
    out.push(Engine {
        kind: EngineKind::Tract,
        policy: tract,
    });
    let missing = if onnx::onnxruntime_library().is_some() {
        let ort = onnx::load_engine(manifest, EngineKind::OnnxRuntime)
            .and_then(|e| OnnxPolicy::new(manifest, e))
            .map_err(CheckError::OnnxRuntime)?;
        out.push(Engine {
            kind: EngineKind::OnnxRuntime,
            policy: ort,
        });
        None
    } else {
        Some(
            "onnxruntime: not available (set ORT_DYLIB_PATH to libonnxruntime.so; see docs/policies.md)"
                .to_string(),
        )
    };
    Ok((out, missing))
}

/// The largest |difference| between two lists of actions, element by element.
pub fn max_abs_diff(a: &[[f32; 3]], b: &[[f32; 3]]) -> f64 {
    a.iter()
        .zip(b)
        .flat_map(|(x, y)| (0..3).map(move |i| (x[i] as f64 - y[i] as f64).abs()))
        .fold(0.0, f64::max)
}

/// Median and 90th-percentile ms per call at batch 1, cycling through `obs` after a
/// warm-up (first calls allocate).
pub fn latency_ms(p: &mut OnnxPolicy, obs: &[Observation], calls: usize) -> (f64, f64) {
    let mut times = Vec::with_capacity(calls);
    for i in 0..calls + 3 {
        let o = &obs[i % obs.len()];
        let t = Instant::now();
        let _ = std::hint::black_box(p.act(&[o]));
        if i >= 3 {
            times.push(t.elapsed().as_secs_f64() * 1e3);
        }
    }
    times.sort_by(f64::total_cmp);
    (
        times[times.len() / 2],
        times[(times.len() * 9 / 10).min(times.len() - 1)],
    )
}

/// Reference cases split into rows: per row, one `[K, ...]` tensor per model input.
pub struct Cases {
    /// Per case row, the model's inputs in `feeds` order.
    pub rows: Vec<Vec<Vec<f32>>>,
    /// The expected action of each row.
    pub expected: Vec<[f32; 3]>,
}

/// Bind `--case NAME=FILE.npy` arrays to the model's inputs and `--expect action=FILE.npy`
/// to its output, checking names, shapes and batch sizes; errors name the file or input.
pub fn bind_cases(
    m: &Manifest,
    feeds: &[Input],
    given: &[String],
    expect: &str,
) -> Result<Cases, CheckError> {
    let per_input = read_cases(m, feeds, given)?;
    let b = per_input.first().map_or(0, |a| a.shape[0]);
    let (key, file) = expect
        .split_once('=')
        .ok_or_else(|| argument("--expect", expect, "expected action=FILE.npy"))?;
    if key != contract::ACTION {
        return Err(argument(
            "--expect",
            &format!("{key}=..."),
            "the contract has one output, `action`",
        ));
    }
    let e = npy::read(Path::new(file))?;
    if b == 0 {
        return Err(argument(
            "--case",
            &given.join(" "),
            "the cases have no rows: nothing would be checked",
        ));
    }
    if e.shape != [b, contract::ACTION_WIDTH] {
        return Err(reference(
            file,
            format!(
                "shape {:?}; expected [{b}, 3] (one action per case row)",
                e.shape
            ),
        ));
    }
    if let Some(i) = e.data.iter().position(|v| !v.is_finite()) {
        return Err(reference(
            file,
            format!(
                "value {} (row {}) is {}: an expected action must be finite",
                i,
                i / contract::ACTION_WIDTH,
                e.data[i]
            ),
        ));
    }
    let rows = (0..b)
        .map(|r| {
            per_input
                .iter()
                .map(|a| {
                    let n = a.data.len() / b;
                    a.data[r * n..(r + 1) * n].to_vec()
                })
                .collect()
        })
        .collect();
    let expected = e.data.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect();
    Ok(Cases { rows, expected })
}

/// One array per model input (in `feeds` order) from `--case NAME=FILE.npy`, each of the
/// input's shape and all of one batch size.
fn read_cases(
    m: &Manifest,
    feeds: &[Input],
    given: &[String],
) -> Result<Vec<npy::Array>, CheckError> {
    let mut arrays: Vec<Option<(String, npy::Array)>> = vec![None; feeds.len()];
    for spec in given {
        let (name, file) = spec
            .split_once('=')
            .ok_or_else(|| argument("--case", spec, "expected NAME=FILE.npy"))?;
        let ix = feeds
            .iter()
            .position(|&f| m.onnx_name(f) == name || f.name() == name)
            .ok_or_else(|| {
                let names: Vec<&str> = feeds.iter().map(|&f| m.onnx_name(f)).collect();
                argument(
                    "--case",
                    &format!("{name}=..."),
                    format!(
                        "the model has no input {name:?} (its inputs: {})",
                        names.join(", ")
                    ),
                )
            })?;
        if arrays[ix].is_some() {
            return Err(argument("--case", name, "given twice"));
        }
        arrays[ix] = Some((file.to_string(), npy::read(Path::new(file))?));
    }
    let mut batch = None;
    let mut per_input = Vec::new();
    for (f, a) in feeds.iter().zip(arrays) {
        let Some((file, a)) = a else {
            return Err(CheckError::MissingCase {
                input: m.onnx_name(*f).to_string(),
                contract: f.name().to_string(),
            });
        };
        let dims = f.dims(m.history_k);
        if a.shape.len() != dims.len() + 1 || a.shape[1..] != dims[..] {
            return Err(reference(
                &file,
                format!(
                    "shape {:?}; input `{}` expects [B, {}]",
                    a.shape,
                    f.name(),
                    dims.iter()
                        .map(|d| d.to_string())
                        .collect::<Vec<_>>()
                        .join(", ")
                ),
            ));
        }
        match batch {
            None => batch = Some(a.shape[0]),
            Some(b) if b != a.shape[0] => {
                return Err(reference(
                    &file,
                    format!("batch {} differs from the other cases' {b}", a.shape[0]),
                ));
            }
            Some(_) => {}
        }
        per_input.push(a);
    }
    Ok(per_input)
}

/// The actions `policy` gives for every row of `cases`.
pub fn case_actions(policy: &mut OnnxPolicy, cases: &Cases) -> Result<Vec<[f32; 3]>, CheckError> {
    cases
        .rows
        .iter()
        .enumerate()
        .map(|(row, values)| {
            let values: Vec<&[f32]> = values.iter().map(Vec::as_slice).collect();
            policy
                .act_on(&values)
                .map(|a| [a.throttle, a.brake, a.steer])
                .map_err(|source| CheckError::Case { row, source })
        })
        .collect()
}

/// What `policy check` prints first: the model, the contract it declares, what each of
/// its inputs receives and its output.
pub fn contract_text(m: &Manifest, feeds: &[Input]) -> String {
    use std::fmt::Write as _;
    let mut out = String::new();
    let _ = writeln!(out, "model     {}", m.model.display());
    let how = if m.source.is_some() {
        "declared in policy.toml"
    } else {
        "a bare .onnx: the current contract, inputs matched by name"
    };
    let _ = writeln!(
        out,
        "contract  {} (history K = {}; {how})",
        m.contract, m.history_k
    );
    let _ = writeln!(
        out,
        "inputs    (all {}, batch B any, frames oldest first)",
        contract::DTYPE
    );
    for &f in feeds {
        let onnx_name = m.onnx_name(f);
        let dims: Vec<String> = f.dims(m.history_k).iter().map(|d| d.to_string()).collect();
        let _ = writeln!(
            out,
            "  {:<12} <- contract `{}` [B, {}]",
            format!("{onnx_name:?}"),
            f.name(),
            dims.join(", ")
        );
    }
    let unused: Vec<&str> = Input::ALL
        .iter()
        .filter(|i| !feeds.contains(i))
        .map(|i| i.name())
        .collect();
    if !unused.is_empty() {
        let _ = writeln!(out, "  not taken: {}", unused.join(", "));
    }
    let knows_route = feeds.iter().any(|f| f.knows_route());
    let _ = writeln!(
        out,
        "output    {:?} {} [B, {}] (throttle, brake, steer){}",
        m.action_output.as_deref().unwrap_or(contract::ACTION),
        contract::DTYPE,
        contract::ACTION_WIDTH,
        if knows_route {
            ""
        } else {
            "; takes neither route nor command: route-blind"
        }
    );
    out
}
