//! tract-onnx: pure Rust, the default engine. The plan is built once per worker at
//! batch 1 (the batch axis concretised, which lets tract optimise fully).

use std::sync::Arc;

use tract_onnx::prelude::*;
use tract_onnx::tract_hir::infer::Factoid;

use std::path::Path;

use super::{Engine, GraphCheck, ModelError, TensorDecl, batch_shape};

pub struct TractEngine {
    inputs: Vec<TensorDecl>,
    outputs: Vec<TensorDecl>,
    state: TypedSimpleState,
}

fn decl(name: String, fact: &InferenceFact) -> TensorDecl {
    let is_f32 = fact
        .datum_type
        .concretize()
        .is_none_or(|d| d == f32::datum_type());
    // A symbolic dim (the batch axis) reads as None; an open shape (unknown rank) as no dims.
    let dims = (!fact.shape.is_open()).then(|| {
        fact.shape
            .dims()
            .map(|d| d.concretize().and_then(|t| t.to_i64().ok()))
            .collect::<Vec<Option<i64>>>()
    });
    TensorDecl { name, is_f32, dims }
}

impl TractEngine {
    /// Load the graph at `path`, checked by `check`, with its inputs fixed at the batch-1
    /// shapes `check` gives; a model tract panics on while optimising (a constant index
    /// out of bounds, say) is an error naming the file, not a crash.
    pub fn load(path: &Path, check: GraphCheck) -> Result<Self, ModelError> {
        std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
            Self::load_unguarded(path, check)
        }))
        .unwrap_or_else(|panic| {
            Err(ModelError::load(
                path,
                format!(
                    "tract failed on this model: {}",
                    bench_core::panic_text(&*panic)
                ),
            ))
        })
    }

    fn load_unguarded(path: &Path, check: GraphCheck) -> Result<Self, ModelError> {
        let fail = |e: TractError| ModelError::load(path, e.to_string());
        let mut model = tract_onnx::onnx()
            .model_for_path(path)
            .map_err(|e| ModelError::load(path, format!("not a loadable ONNX model: {e}")))?;
        let mut inputs = Vec::new();
        for (i, outlet) in model
            .input_outlets()
            .map_err(fail)?
            .to_vec()
            .iter()
            .enumerate()
        {
            let name = model.node(outlet.node).name.clone();
            inputs.push(decl(name, model.input_fact(i).map_err(fail)?));
        }
        let mut outputs = Vec::new();
        for outlet in model.output_outlets().map_err(fail)?.to_vec() {
            let name = model
                .outlet_label(outlet)
                .map(str::to_string)
                .unwrap_or_else(|| model.node(outlet.node).name.clone());
            outputs.push(decl(name, model.outlet_fact(outlet).map_err(fail)?));
        }
        // Check names and shapes before asking tract to type the graph, so a mismatch
        // reads as a contract error rather than an inference failure.
        let shapes = check(&inputs, &outputs)?;
        for (i, (d, shape)) in inputs.iter().zip(&shapes.inputs).enumerate() {
            model
                .set_input_fact(i, f32::fact(shape.clone()).into())
                .map_err(|e| ModelError::load(path, format!("input {:?}: {e}", d.name)))?;
        }
        let typed = model
            .into_optimized()
            .map_err(|e| ModelError::load(path, format!("tract cannot run this model: {e}")))?;
        let read = &outputs[shapes.output].name;
        check_typed_output(path, &typed, shapes.output, read, &shapes.output_shape)?;
        let plan = typed
            .into_runnable()
            .map_err(|e| ModelError::load(path, format!("tract cannot run this model: {e}")))?;
        let state = TypedSimpleState::new(&plan).map_err(fail)?;
        let _: Arc<TypedSimplePlan> = plan;
        Ok(Self {
            inputs,
            outputs,
            state,
        })
    }
}

/// The output read as tract types it at batch 1 (float32 `[1, 3]` for an action), checked
/// before the first episode (a declared `[B, 2]` would otherwise fail every episode).
fn check_typed_output(
    path: &Path,
    typed: &TypedModel,
    ix: usize,
    name: &str,
    want: &[usize],
) -> Result<(), ModelError> {
    let fact = typed
        .output_fact(ix)
        .map_err(|e| ModelError::load(path, format!("output {name:?}: {e}")))?;
    if fact.datum_type != f32::datum_type() {
        return Err(ModelError::contract(
            path,
            format!(
                "output {name:?} is {:?}; expected float32 {}",
                fact.datum_type,
                batch_shape(want)
            ),
        ));
    }
    if let Some(dims) = fact.shape.as_concrete()
        && dims != want
    {
        return Err(ModelError::contract(
            path,
            format!(
                "output {name:?} has shape {dims:?} at batch 1; expected {}",
                batch_shape(want)
            ),
        ));
    }
    Ok(())
}

impl Engine for TractEngine {
    fn inputs(&self) -> &[TensorDecl] {
        &self.inputs
    }
    fn outputs(&self) -> &[TensorDecl] {
        &self.outputs
    }
    fn run(&mut self, inputs: super::Tensors) -> Result<super::Tensors, ModelError> {
        let mut values: TVec<TValue> = tvec![];
        for (shape, data) in inputs {
            // Take ownership of the buffer: no second copy of the camera frames.
            let array = tract_ndarray::ArrayD::from_shape_vec(tract_ndarray::IxDyn(&shape), data)
                .map_err(|e| ModelError::Run(format!("tract input: {e}")))?;
            values.push(Tensor::from(array).into());
        }
        // A model can fail inside tract at run time (an index out of bounds, say); that
        // fails the episode, never the run.
        let state = &mut self.state;
        let out = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| state.run(values)))
            .map_err(|panic| {
                ModelError::Run(format!(
                    "tract panicked: {}",
                    bench_core::panic_text(&*panic)
                ))
            })?
            .map_err(|e| ModelError::Run(format!("tract: {e}")))?;
        out.iter()
            .map(|v| {
                let view = v
                    .to_plain_array_view::<f32>()
                    .map_err(|e| ModelError::Run(format!("tract output: {e}")))?;
                Ok((view.shape().to_vec(), view.iter().copied().collect()))
            })
            .collect()
    }
}
