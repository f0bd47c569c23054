//! A policy run as two graphs (`policy.toml` `[split]`): a per-frame encoder and a
//! temporal head. Each slot keeps its last K encodings, so a step encodes only the newest
//! frame; the observation's [`FrameIds`] say whether the kept encodings still belong to it
//! (any doubt re-encodes every frame, which is always right, only slower).

use std::path::Path;

use bench_core::contract::{self, Input};
use bench_core::episode::policy::{Action, FrameIds, Inputs, Observation, Policy, PolicyError};

use super::{
    Engine, EngineKind, GraphShapes, Manifest, ModelError, TensorDecl, action_of, check_decl,
    load_graph, pick_output,
};

/// The encoder's output and the head's input, as `roadtest policy split` names them.
const ENCODING: &str = "encoding";
const ENCODINGS: &str = "encodings";

/// One environment slot's kept encodings.
#[derive(Debug, Clone, Default)]
struct Slot {
    /// The frames `ring` encodes (history 0: nothing kept).
    frames: FrameIds,
    /// K encodings of width d, oldest first.
    ring: Vec<f32>,
}

/// A split policy (see the module).
pub struct SplitPolicy {
    name: String,
    k: usize,
    width: usize,
    encoder: Box<dyn Engine>,
    head: Box<dyn Engine>,
    /// Per encoder input: the contract input it reads.
    feeds: Vec<Input>,
    encoding_output: usize,
    action_output: usize,
    slots: Vec<Slot>,
}

/// The encoder's check: every input one frame of a contract input (`[B, 1, ...]`), and an
/// `encoding [B, 1, width]` output. Gives the feeds besides the shapes.
fn encoder_shapes(
    m: &Manifest,
    path: &Path,
    width: usize,
    inputs: &[TensorDecl],
    outputs: &[TensorDecl],
) -> Result<(GraphShapes, Vec<Input>), ModelError> {
    let mut feeds = Vec::new();
    for decl in inputs {
        let contract = m.contract_input_for(&decl.name).ok_or_else(|| {
            ModelError::contract(
                path,
                format!("encoder input {:?} maps to no contract input", decl.name),
            )
        })?;
        check_decl(path, "encoder input", decl, &contract.dims(1))?;
        feeds.push(contract);
    }
    let output = pick_output(path, outputs, None, ENCODING)?;
    check_decl(path, "encoder output", &outputs[output], &[1, width])?;
    let shapes = GraphShapes {
        inputs: feeds
            .iter()
            .map(|f| [vec![1], f.dims(1)].concat())
            .collect(),
        output,
        output_shape: vec![1, 1, width],
    };
    Ok((shapes, feeds))
}

/// The head's check: one `encodings [B, K, d]` input (d a number: the encoding's width),
/// an action `[B, 3]` output. Gives d besides the shapes.
fn head_shapes(
    m: &Manifest,
    path: &Path,
    inputs: &[TensorDecl],
    outputs: &[TensorDecl],
) -> Result<(GraphShapes, usize), ModelError> {
    let [decl] = inputs else {
        return Err(ModelError::contract(
            path,
            format!(
                "the head must have one input, {ENCODINGS:?} [B, K, d]; it has {}",
                inputs.len()
            ),
        ));
    };
    let width = match decl.dims.as_deref() {
        Some([_, _, Some(d)]) if *d > 0 => *d as usize,
        _ => {
            return Err(ModelError::contract(
                path,
                format!(
                    "input {:?} must be declared [B, {}, d] with d a number (it is {})",
                    decl.name,
                    m.history_k,
                    super::show(&decl.dims)
                ),
            ));
        }
    };
    check_decl(path, "head input", decl, &[m.history_k, width])?;
    let output = pick_output(path, outputs, m.action_output.as_deref(), contract::ACTION)?;
    check_decl(path, "output", &outputs[output], &[contract::ACTION_WIDTH])?;
    let shapes = GraphShapes {
        inputs: vec![vec![1, m.history_k, width]],
        output,
        output_shape: vec![1, contract::ACTION_WIDTH],
    };
    Ok((shapes, width))
}

impl SplitPolicy {
    /// Load and check both graphs of `m`'s `[split]`.
    pub fn load(m: &Manifest, kind: EngineKind) -> Result<Self, ModelError> {
        let files = m
            .split
            .as_ref()
            .ok_or_else(|| ModelError::contract(&m.model, "no [split] graphs"))?;
        let (enc_path, head_path) = (files.encoder.as_path(), files.head.as_path());
        let head = load_graph(&files.head, kind, &|i, o| {
            head_shapes(m, head_path, i, o).map(|(s, _)| s)
        })?;
        let (h, width) = head_shapes(m, head_path, head.inputs(), head.outputs())?;
        let encoder = load_graph(&files.encoder, kind, &|i, o| {
            encoder_shapes(m, enc_path, width, i, o).map(|(s, _)| s)
        })?;
        let (enc, feeds) = encoder_shapes(m, enc_path, width, encoder.inputs(), encoder.outputs())?;
        Ok(Self {
            name: m.name.clone(),
            k: m.history_k,
            width,
            encoder,
            head,
            feeds,
            encoding_output: enc.output,
            action_output: h.output,
            slots: Vec::new(),
        })
    }

    /// The contract inputs the encoder reads, in its input order.
    pub fn feeds(&self) -> &[Input] {
        &self.feeds
    }

    /// Frame `f` (0 = oldest of the K) encoded; `values[i]` holds all K frames of
    /// `feeds()[i]`.
    fn encode(&mut self, values: &[&[f32]], f: usize) -> Result<Vec<f32>, PolicyError> {
        let mut inputs = Vec::with_capacity(self.feeds.len());
        for (&feed, all) in self.feeds.iter().zip(values) {
            let n = feed.frame_len();
            if all.len() != n * self.k {
                return Err(PolicyError::MissingInput(feed.name()));
            }
            inputs.push((
                [vec![1], feed.dims(1)].concat(),
                all[f * n..(f + 1) * n].to_vec(),
            ));
        }
        let mut out = self.encoder.run(inputs)?;
        let (shape, values) = out.swap_remove(self.encoding_output);
        if shape != [1, 1, self.width] {
            return Err(PolicyError::Failed(format!(
                "the encoder gave shape {shape:?}; expected [1, 1, {}]",
                self.width
            )));
        }
        Ok(values)
    }

    fn encode_all(&mut self, values: &[&[f32]]) -> Result<Vec<f32>, PolicyError> {
        let mut ring = Vec::with_capacity(self.k * self.width);
        for f in 0..self.k {
            ring.extend(self.encode(values, f)?);
        }
        Ok(ring)
    }

    /// The action for one sample, every frame encoded afresh (nothing kept): `values[i]`
    /// is the `[K, ...]` tensor of `feeds()[i]`.
    pub fn act_on(&mut self, values: &[&[f32]]) -> Result<Action, PolicyError> {
        let ring = self.encode_all(values)?;
        self.head_action(ring)
    }

    /// Bring `slot`'s encodings up to `o`'s frames.
    fn update(&mut self, slot: usize, o: &Observation) -> Result<(), PolicyError> {
        let (k, d) = (self.k, self.width);
        let kept = std::mem::take(&mut self.slots[slot]);
        let values: Vec<&[f32]> = self.feeds.iter().map(|&f| o.input(f)).collect();
        let ids = o.frames;
        let known = ids.history != 0 && kept.ring.len() == k * d;
        let ring = if known && kept.frames == ids {
            kept.ring
        } else if known
            && kept.frames.history == ids.history
            && kept.frames.newest + 1 == ids.newest
        {
            let mut ring = kept.ring;
            let newest = self.encode(&values, k - 1)?;
            ring.copy_within(d.., 0);
            ring[(k - 1) * d..].copy_from_slice(&newest);
            ring
        } else if ids.history != 0 && ids.newest == 0 {
            // A history that just started is its first frame K times.
            self.encode(&values, k - 1)?.repeat(k)
        } else {
            self.encode_all(&values)?
        };
        self.slots[slot] = Slot { frames: ids, ring };
        Ok(())
    }

    fn act_one(&mut self, slot: usize, o: &Observation) -> Result<Action, PolicyError> {
        if self.slots.len() <= slot {
            self.slots.resize(slot + 1, Slot::default());
        }
        self.update(slot, o)?;
        self.head_action(self.slots[slot].ring.clone())
    }

    fn head_action(&mut self, ring: Vec<f32>) -> Result<Action, PolicyError> {
        let out = self.head.run(vec![(vec![1, self.k, self.width], ring)])?;
        action_of(&out, self.action_output)
    }
}

impl Policy for SplitPolicy {
    fn name(&self) -> String {
        self.name.clone()
    }

    fn interrupter(&self) -> Option<bench_core::episode::policy::Interrupt> {
        let (a, b) = (self.encoder.interrupter()?, self.head.interrupter()?);
        Some(std::sync::Arc::new(move || {
            a();
            b();
        }))
    }

    fn inputs(&self) -> Inputs {
        Inputs::of(&self.feeds)
    }

    fn history_k(&self) -> usize {
        self.k
    }

    fn reset(&mut self, slot: usize) {
        if let Some(s) = self.slots.get_mut(slot) {
            *s = Slot::default();
        }
    }

    fn act(&mut self, batch: &[&Observation]) -> Result<Vec<Action>, PolicyError> {
        let out: Result<Vec<Action>, PolicyError> = batch
            .iter()
            .enumerate()
            .map(|(slot, o)| self.act_one(slot, o))
            .collect();
        if out.is_err() {
            // What was kept may be half-updated: start again from the frames next time.
            self.slots.clear();
        }
        out
    }
}
