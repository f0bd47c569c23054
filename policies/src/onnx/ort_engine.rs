//! ONNX Runtime through `ort` with `load-dynamic`: the shared library comes from
//! `ORT_DYLIB_PATH` at run time (never downloaded). One intra-op thread, no spinning:
//! the simulator owns the other cores (docs/evaluation.md).

use std::borrow::Cow;
use std::sync::{Arc, OnceLock};

use ort::session::{RunOptions, Session, SessionInputValue};
use ort::value::{Tensor, TensorElementType, ValueType};

use std::path::Path;

use super::{Engine, ModelError, TensorDecl};

static ENV: OnceLock<Result<ort::environment::Environment, String>> = OnceLock::new();

fn environment() -> Result<&'static ort::environment::Environment, ModelError> {
    ENV.get_or_init(|| {
        let lib = super::onnxruntime_library()
            .ok_or("ORT_DYLIB_PATH does not name an ONNX Runtime library")?;
        ort::init_from(&lib)
            .map_err(|e| format!("{}: cannot load ONNX Runtime: {e}", lib.display()))?
            .with_name("roadtest")
            .build()
            // A failed run's error comes back as a value and lands in the episode's
            // failure_reason; ONNX Runtime's own log would print it again, in colour.
            .inspect(|env| env.set_log_level(ort::logging::LogLevel::Fatal))
            .map_err(|e| format!("ONNX Runtime environment: {e}"))
    })
    .as_ref()
    .map_err(|e| ModelError::Engine(e.clone()))
}

pub struct OrtEngine {
    inputs: Vec<TensorDecl>,
    outputs: Vec<TensorDecl>,
    session: Session,
    /// Every run goes with these, so another thread can set their terminate flag.
    options: Arc<RunOptions>,
}

fn decl(name: &str, ty: &ValueType) -> TensorDecl {
    match ty {
        ValueType::Tensor { ty, shape, .. } => TensorDecl {
            name: name.to_string(),
            is_f32: *ty == TensorElementType::Float32,
            dims: Some(shape.iter().map(|&d| (d >= 0).then_some(d)).collect()),
        },
        _ => TensorDecl {
            name: name.to_string(),
            is_f32: false,
            dims: None,
        },
    }
}

impl OrtEngine {
    /// Load the graph at `model` (its tensors are checked by the policy that wraps it).
    pub fn load(model: &Path) -> Result<Self, ModelError> {
        let env = environment()?;
        let session = Session::builder(env)
            .and_then(|b| Ok(b.with_intra_threads(1)?))
            .and_then(|b| Ok(b.with_inter_threads(1)?))
            .and_then(|b| Ok(b.with_intra_op_spinning(false)?))
            .and_then(|mut b| b.commit_from_file(model))
            .map_err(|e| {
                ModelError::load(model, format!("ONNX Runtime cannot load the model: {e}"))
            })?;
        let inputs = session
            .inputs()
            .iter()
            .map(|o| decl(o.name(), o.dtype()))
            .collect();
        let outputs = session
            .outputs()
            .iter()
            .map(|o| decl(o.name(), o.dtype()))
            .collect();
        let options = RunOptions::new()
            .map_err(|e| ModelError::Engine(format!("ONNX Runtime run options: {e}")))?;
        Ok(Self {
            inputs,
            outputs,
            session,
            options: Arc::new(options),
        })
    }
}

impl Engine for OrtEngine {
    fn inputs(&self) -> &[TensorDecl] {
        &self.inputs
    }
    fn outputs(&self) -> &[TensorDecl] {
        &self.outputs
    }
    fn interrupter(&self) -> Option<bench_core::episode::policy::Interrupt> {
        let options = self.options.clone();
        Some(Arc::new(move || {
            let _ = options.terminate();
        }))
    }

    fn run(&mut self, inputs: super::Tensors) -> Result<super::Tensors, ModelError> {
        let mut feeds: Vec<(Cow<'static, str>, SessionInputValue<'static>)> = Vec::new();
        for (decl, (shape, data)) in self.inputs.iter().zip(inputs) {
            let dims: Vec<i64> = shape.iter().map(|&d| d as i64).collect();
            let t = Tensor::from_array((dims, data))
                .map_err(|e| ModelError::Run(format!("onnxruntime input {:?}: {e}", decl.name)))?;
            feeds.push((Cow::Owned(decl.name.clone()), t.into()));
        }
        let names: Vec<String> = self.outputs.iter().map(|o| o.name.clone()).collect();
        let options = self.options.clone();
        let out = self
            .session
            .run_with_options(feeds, &options)
            .map_err(|e| ModelError::Run(format!("onnxruntime: {e}")))?;
        names
            .iter()
            .map(|n| {
                let (shape, data) = out[n.as_str()]
                    .try_extract_tensor::<f32>()
                    .map_err(|e| ModelError::Run(format!("onnxruntime output {n:?}: {e}")))?;
                Ok((shape.iter().map(|&d| d as usize).collect(), data.to_vec()))
            })
            .collect()
    }
}
