//! ONNX policies: a model (and optionally its `policy.toml` manifest) run through one of
//! two engines behind the [`Engine`] trait — tract (pure Rust, the default) or ONNX
//! Runtime (loaded at run time from `ORT_DYLIB_PATH`). The model's declared inputs and
//! outputs are checked against the contract before any episode runs.

mod kernels;
mod manifest;
mod ort_engine;
mod split;
mod tract_engine;

use std::path::{Path, PathBuf};
use std::sync::Arc;

use bench_core::contract::{self, Input};
use bench_core::episode::policy::{Action, Inputs, Observation, Policy, PolicyError};

pub use crate::error::ModelError;

pub use kernels::{EXACT, select as select_kernels};
pub use manifest::{Manifest, SplitFiles};
pub use split::SplitPolicy;

/// Which engine runs a model.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum EngineKind {
    /// tract, the pure-Rust engine built in.
    Tract,
    /// ONNX Runtime, loaded from `ORT_DYLIB_PATH`.
    OnnxRuntime,
}

impl EngineKind {
    /// The engine's name, as `run.toml` records it.
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Tract => "tract",
            Self::OnnxRuntime => "onnxruntime",
        }
    }
}

/// What `--engine` asks for.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum EngineChoice {
    /// ONNX Runtime when its library is found (`ORT_DYLIB_PATH`), else tract.
    Auto,
    /// tract.
    Tract,
    /// ONNX Runtime (an error if its library cannot be loaded).
    OnnxRuntime,
}

impl std::str::FromStr for EngineChoice {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "auto" => Ok(Self::Auto),
            "tract" => Ok(Self::Tract),
            "onnxruntime" | "ort" => Ok(Self::OnnxRuntime),
            other => Err(format!(
                "unknown engine {other:?}: expected auto, tract or onnxruntime"
            )),
        }
    }
}

/// The ONNX Runtime shared library named by `ORT_DYLIB_PATH`, if it exists.
pub fn onnxruntime_library() -> Option<PathBuf> {
    std::env::var_os("ORT_DYLIB_PATH")
        .map(PathBuf::from)
        .filter(|p| p.is_file())
}

/// A tensor a model declares: name, whether it is f32, and dims (None = symbolic).
#[derive(Debug, Clone, PartialEq)]
pub struct TensorDecl {
    /// The tensor's name in the model.
    pub name: String,
    /// Whether its element type is float32.
    pub is_f32: bool,
    /// Its dims as declared (None: unknown rank; a None dim: symbolic).
    pub dims: Option<Vec<Option<i64>>>,
}

/// Shapes and values of f32 tensors.
pub type Tensors = Vec<(Vec<usize>, Vec<f32>)>;

/// A loaded model, ready to run at batch 1.
pub trait Engine: Send {
    /// The model's inputs, in order.
    fn inputs(&self) -> &[TensorDecl];
    /// The model's outputs, in order.
    fn outputs(&self) -> &[TensorDecl];
    /// Run with one f32 tensor per model input, in `inputs()` order. Returns each
    /// output's shape and values, in `outputs()` order.
    fn run(&mut self, inputs: Tensors) -> Result<Tensors, ModelError>;
    /// Stops a run in flight from another thread, where the engine can.
    fn interrupter(&self) -> Option<bench_core::episode::policy::Interrupt> {
        None
    }
}

fn show(dims: &Option<Vec<Option<i64>>>) -> String {
    match dims {
        None => "unknown".into(),
        Some(d) => format!(
            "[{}]",
            d.iter()
                .map(|x| x.map_or("?".to_string(), |v| v.to_string()))
                .collect::<Vec<_>>()
                .join(", ")
        ),
    }
}

/// What a graph must be fed and what it gives, at batch 1, as its check found them.
pub struct GraphShapes {
    /// Each input's batch-1 shape, in the graph's input order.
    pub inputs: Vec<Vec<usize>>,
    /// The output read.
    pub output: usize,
    /// Its batch-1 shape.
    pub output_shape: Vec<usize>,
}

/// Checks a graph's declared inputs and outputs; gives the shapes to run it at.
pub type GraphCheck<'a> =
    &'a dyn Fn(&[TensorDecl], &[TensorDecl]) -> Result<GraphShapes, ModelError>;

/// A batch-1 shape written with its batch axis as `B`: `[1, 3]` -> `[B, 3]`.
fn batch_shape(shape: &[usize]) -> String {
    let rest: Vec<String> = shape.iter().skip(1).map(|d| d.to_string()).collect();
    format!("[B, {}]", rest.join(", "))
}

/// The output to read: the manifest's name, `preferred`, or the only one.
fn pick_output(
    path: &Path,
    outputs: &[TensorDecl],
    named: Option<&str>,
    preferred: &str,
) -> Result<usize, ModelError> {
    let names = || {
        outputs
            .iter()
            .map(|o| format!("{:?}", o.name))
            .collect::<Vec<_>>()
            .join(", ")
    };
    match named {
        Some(name) => outputs
            .iter()
            .position(|o| o.name == name)
            .ok_or_else(|| {
                ModelError::contract(path, format!("no output {name:?} (the model has {})", names()))
            }),
        None if outputs.len() == 1 => Ok(0),
        None => outputs.iter().position(|o| o.name == preferred).ok_or_else(|| {
            ModelError::contract(path, format!("outputs {} and none is named {preferred:?}; name the action output in policy.toml [outputs]", names()))
        }),
    }
}

/// Check a declared tensor against `[B, expected...]` (B symbolic or 1).
fn check_decl(
    path: &Path,
    what: &str,
    decl: &TensorDecl,
    expected: &[usize],
) -> Result<(), ModelError> {
    let mut batch1 = vec![1];
    batch1.extend(expected);
    let want = batch_shape(&batch1);
    if !decl.is_f32 {
        return Err(ModelError::contract(
            path,
            format!(
                "{what} {:?} is not float32; the contract expects float32 {want}",
                decl.name
            ),
        ));
    }
    let Some(dims) = &decl.dims else {
        return Ok(());
    };
    let ok = dims.len() == expected.len() + 1
        && matches!(dims[0], None | Some(1) | Some(-1))
        && dims[1..]
            .iter()
            .zip(expected)
            .all(|(d, e)| matches!(d, None | Some(-1)) || *d == Some(*e as i64));
    if ok {
        Ok(())
    } else {
        Err(ModelError::contract(
            path,
            format!(
                "{what} {:?} has shape {}; the contract expects {want}",
                decl.name,
                show(&decl.dims)
            ),
        ))
    }
}

/// A model mapped onto the contract.
pub struct OnnxPolicy {
    name: String,
    engine: Box<dyn Engine>,
    k: usize,
    /// Per model input (in its order): the contract input it reads.
    feeds: Vec<Input>,
    action_output: usize,
}

impl OnnxPolicy {
    /// Check a model's declared inputs and outputs against the manifest and the contract:
    /// the contract input each model input reads, and which output is the action.
    pub fn check_io(
        manifest: &Manifest,
        inputs: &[TensorDecl],
        outputs: &[TensorDecl],
    ) -> Result<(Vec<Input>, usize), ModelError> {
        let path = manifest.model.as_path();
        let mut feeds = Vec::new();
        for decl in inputs {
            let Some(contract) = manifest.contract_input_for(&decl.name) else {
                return Err(ModelError::contract(
                    path,
                    format!(
                        "model input {:?} maps to no contract input ({}); name it so, or map it in policy.toml [inputs]",
                        decl.name,
                        manifest::input_names()
                    ),
                ));
            };
            check_decl(path, "input", decl, &contract.dims(manifest.history_k))?;
            feeds.push(contract);
        }
        if feeds.is_empty() {
            return Err(ModelError::contract(path, "the model has no inputs"));
        }
        let action_output =
            pick_output(path, outputs, manifest.action_output.as_deref(), "action")?;
        check_decl(
            path,
            "output",
            &outputs[action_output],
            &[contract::ACTION_WIDTH],
        )?;
        Ok((feeds, action_output))
    }

    /// [`Self::check_io`] as a [`GraphCheck`]: the shapes to run the policy graph at.
    pub fn shapes(
        manifest: &Manifest,
        inputs: &[TensorDecl],
        outputs: &[TensorDecl],
    ) -> Result<GraphShapes, ModelError> {
        let (feeds, output) = Self::check_io(manifest, inputs, outputs)?;
        Ok(GraphShapes {
            inputs: feeds
                .iter()
                .map(|f| [vec![1], f.dims(manifest.history_k)].concat())
                .collect(),
            output,
            output_shape: vec![1, contract::ACTION_WIDTH],
        })
    }

    /// Wrap an engine after checking it against the manifest.
    pub fn new(manifest: &Manifest, engine: Box<dyn Engine>) -> Result<Self, ModelError> {
        let (feeds, action_output) = Self::check_io(manifest, engine.inputs(), engine.outputs())?;
        Ok(Self {
            name: manifest.name.clone(),
            engine,
            k: manifest.history_k,
            feeds,
            action_output,
        })
    }
}

impl Policy for OnnxPolicy {
    fn name(&self) -> String {
        self.name.clone()
    }

    fn inputs(&self) -> Inputs {
        Inputs::of(&self.feeds)
    }

    fn history_k(&self) -> usize {
        self.k
    }

    fn reset(&mut self, _slot: usize) {}

    fn interrupter(&self) -> Option<bench_core::episode::policy::Interrupt> {
        self.engine.interrupter()
    }

    fn act(&mut self, batch: &[&Observation]) -> Result<Vec<Action>, PolicyError> {
        batch
            .iter()
            .map(|o| {
                let feeds: Vec<&[f32]> = self.feeds.iter().map(|&f| o.input(f)).collect();
                self.act_on(&feeds)
            })
            .collect()
    }
}

impl OnnxPolicy {
    /// The contract input each model input reads, in the model's input order.
    pub fn feeds(&self) -> &[Input] {
        &self.feeds
    }

    /// The action for one sample: `values[i]` is the `[K, ...]` tensor of model input
    /// `i` (contract input `feeds()[i]`), run at batch 1.
    pub fn act_on(&mut self, values: &[&[f32]]) -> Result<Action, PolicyError> {
        let mut inputs = Vec::with_capacity(self.feeds.len());
        for (&feed, data) in self.feeds.iter().zip(values) {
            let mut shape = vec![1];
            shape.extend(feed.dims(self.k));
            if data.len() != shape.iter().product::<usize>() {
                return Err(PolicyError::MissingInput(feed.name()));
            }
            inputs.push((shape, data.to_vec()));
        }
        let outputs = self.engine.run(inputs)?;
        action_of(&outputs, self.action_output)
    }
}

/// Output `index` of a batch-1 run as an action: `[1, 3]` and finite, else the error
/// that fails the episode.
fn action_of(outputs: &Tensors, index: usize) -> Result<Action, PolicyError> {
    let (shape, values) = &outputs[index];
    if shape.as_slice() != [1, contract::ACTION_WIDTH] {
        return Err(PolicyError::Shape {
            expected: vec![1, contract::ACTION_WIDTH],
            actual: shape.clone(),
        });
    }
    let a = Action {
        throttle: values[0],
        brake: values[1],
        steer: values[2],
    };
    if !a.is_finite() {
        return Err(PolicyError::NonFinite([a.throttle, a.brake, a.steer]));
    }
    Ok(a)
}

/// Which form of a policy runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Graphs {
    /// The split form when the manifest declares one (`[split]`), else the single graph.
    #[default]
    Auto,
    /// The single graph, even when a split form exists.
    Single,
}

/// Load the engine for `manifest` once to check it; returns the engine's name as runs
/// record it (`tract`, `onnxruntime`, with `/split` for the split form) and a factory for
/// workers.
pub fn open(
    manifest: Arc<Manifest>,
    choice: EngineChoice,
    graphs: Graphs,
) -> Result<(String, super::Factory), ModelError> {
    let kind = match choice {
        EngineChoice::Tract => EngineKind::Tract,
        EngineChoice::OnnxRuntime => {
            if onnxruntime_library().is_none() {
                let why = match std::env::var_os("ORT_DYLIB_PATH") {
                    Some(p) => format!(
                        "ORT_DYLIB_PATH is {}, which is not a file",
                        PathBuf::from(p).display()
                    ),
                    None => "set ORT_DYLIB_PATH".into(),
                };
                return Err(ModelError::Engine(format!(
                    "--engine onnxruntime: {why}; point it at libonnxruntime.so (see docs/policies.md)"
                )));
            }
            EngineKind::OnnxRuntime
        }
        EngineChoice::Auto => {
            if onnxruntime_library().is_some() {
                EngineKind::OnnxRuntime
            } else {
                EngineKind::Tract
            }
        }
    };
    // Load and check once, so a bad model fails before any episode.
    let single = OnnxPolicy::new(&manifest, load_engine(&manifest, kind)?)?;
    if manifest.split.is_none() || graphs == Graphs::Single {
        let factory: super::Factory = Box::new(move || {
            let engine = load_engine(&manifest, kind)?;
            OnnxPolicy::new(&manifest, engine).map(|p| Box::new(p) as Box<dyn Policy>)
        });
        return Ok((kind.as_str().to_string(), factory));
    }
    let split = SplitPolicy::load(&manifest, kind)?;
    if split.inputs() != single.inputs() {
        return Err(ModelError::contract(
            manifest.source.as_deref().unwrap_or(&manifest.model),
            format!(
                "the split encoder reads {:?} but the single graph reads {:?}",
                split.inputs(),
                single.inputs()
            ),
        ));
    }
    let factory: super::Factory = Box::new(move || {
        SplitPolicy::load(&manifest, kind).map(|p| Box::new(p) as Box<dyn Policy>)
    });
    Ok((format!("{}/split", kind.as_str()), factory))
}

/// Load the graph at `path` with a given engine, checked by `check` (tract applies it
/// at load; ONNX Runtime's tensors are checked by the policy that wraps it).
pub fn load_graph(
    path: &Path,
    kind: EngineKind,
    check: GraphCheck,
) -> Result<Box<dyn Engine>, ModelError> {
    match kind {
        EngineKind::Tract => {
            tract_engine::TractEngine::load(path, check).map(|e| Box::new(e) as Box<dyn Engine>)
        }
        EngineKind::OnnxRuntime => {
            ort_engine::OrtEngine::load(path).map(|e| Box::new(e) as Box<dyn Engine>)
        }
    }
}

/// Load a manifest's (single) policy graph with a given engine (tests, benchmarks).
pub fn load_engine(manifest: &Manifest, kind: EngineKind) -> Result<Box<dyn Engine>, ModelError> {
    load_graph(&manifest.model, kind, &|i, o| {
        OnnxPolicy::shapes(manifest, i, o)
    })
}
