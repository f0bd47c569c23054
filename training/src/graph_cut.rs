//! A roadtest-exported policy graph cut in two where the frames meet: a per-frame
//! **encoder** (every contract input of one frame -> that frame's `encoding [batch, 1, d]`,
//! the projected features the transformer reads) and a temporal **head**
//! (`encodings [batch, K, d]` -> `action [batch, 3]`). A runner that keeps the last K
//! encodings then encodes only the newest frame per step instead of all K.
//!
//! The cut is made on the exported graph, not on trained weights, so any policy this
//! exporter wrote (the bundled ones included) can be split without its checkpoint. It
//! relies on the exporter's names: the node `positioned` adds the positional code to the
//! per-frame encodings, and every node it depends on works frame by frame.

use std::collections::BTreeSet;

use prost::Message;

use crate::onnx_proto::*;

/// The encoder's output and the head's input.
pub const ENCODING: &str = "encoding";
/// The head's input: K encodings, oldest first.
pub const ENCODINGS: &str = "encodings";

/// The two graphs.
pub struct SplitGraphs {
    /// One frame -> its encoding.
    pub encoder: Vec<u8>,
    /// K encodings -> the action.
    pub head: Vec<u8>,
    /// The encoding's width d.
    pub width: usize,
    /// Frames of history the head takes.
    pub history_k: usize,
}

/// Why a graph cannot be cut (the caller names the file).
#[derive(Debug, thiserror::Error)]
pub enum CutError {
    /// The bytes are not an ONNX model.
    #[error("not an ONNX model: {0}")]
    NotOnnx(#[from] prost::DecodeError),
    /// An ONNX model, but not one roadtest's exporter wrote.
    #[error("not a graph roadtest's exporter wrote ({0}); only those can be split")]
    NotOurs(String),
}

fn not_ours(why: &str) -> CutError {
    CutError::NotOurs(why.to_string())
}

/// Split `single` (the bytes of a roadtest-exported `policy.onnx`).
pub fn cut(single: &[u8]) -> Result<SplitGraphs, CutError> {
    let model = ModelProto::decode(single)?;
    let graph = model.graph.clone().ok_or_else(|| not_ours("no graph"))?;
    let (cut, k, d) = find_cut(&graph)?;
    let (mut enc_nodes, head_nodes) = partition(&graph, &cut)?;
    let enc_used = inputs_of(&enc_nodes);
    let enc_inits = encoder_initializers(&graph, &enc_nodes, &enc_used, k);
    let enc_inputs = encoder_inputs(&graph, &enc_used, k)?;
    enc_nodes.push(NodeProto {
        input: vec![cut.clone()],
        output: vec![ENCODING.into()],
        name: ENCODING.into(),
        op_type: "Identity".into(),
        attribute: vec![],
    });
    let head_used = inputs_of(&head_nodes);
    let head_inits = graph
        .initializer
        .iter()
        .filter(|t| head_used.contains(&t.name))
        .cloned()
        .collect();
    let encoder = part(
        &model,
        "encoder",
        GraphProto {
            node: enc_nodes,
            name: String::new(),
            initializer: enc_inits,
            input: enc_inputs,
            output: vec![crate::export::value_info(
                ENCODING,
                &[None, Some(1), Some(d)],
            )],
        },
    );
    let head = part(
        &model,
        "head",
        GraphProto {
            node: head_nodes,
            name: String::new(),
            initializer: head_inits,
            input: vec![crate::export::value_info(
                ENCODINGS,
                &[None, Some(k), Some(d)],
            )],
            output: graph.output.clone(),
        },
    );
    Ok(SplitGraphs {
        encoder,
        head,
        width: d as usize,
        history_k: k as usize,
    })
}

/// The tensor the cut is made at (the per-frame encodings before the positional code)
/// and the code's [K, d].
fn find_cut(graph: &GraphProto) -> Result<(String, i64, i64), CutError> {
    let positioned = graph
        .node
        .iter()
        .find(|n| n.name == "positioned" && n.op_type == "Add" && n.input.len() == 2)
        .ok_or_else(|| not_ours("no node `positioned`"))?;
    let (cut, code) = (positioned.input[0].clone(), positioned.input[1].clone());
    let code_dims = graph
        .initializer
        .iter()
        .find(|t| t.name == code)
        .map(|t| t.dims.clone())
        .ok_or_else(|| not_ours("the positional code is no initializer"))?;
    let [k, d] = code_dims[..] else {
        return Err(not_ours("the positional code is not [K, d]"));
    };
    Ok((cut, k, d))
}

/// Every name the nodes read.
fn inputs_of(nodes: &[NodeProto]) -> BTreeSet<String> {
    nodes.iter().flat_map(|n| n.input.iter().cloned()).collect()
}

/// The encoder's nodes (every node the cut depends on) and the head's (the rest, reading
/// the encodings where they read the cut), each in the graph's order. The head may read
/// only the encodings and its own tensors.
fn partition(graph: &GraphProto, cut: &str) -> Result<(Vec<NodeProto>, Vec<NodeProto>), CutError> {
    let mut needed: BTreeSet<String> = BTreeSet::from([cut.to_string()]);
    let mut in_encoder = vec![false; graph.node.len()];
    for (i, n) in graph.node.iter().enumerate().rev() {
        if n.output.iter().any(|o| needed.contains(o)) {
            in_encoder[i] = true;
            needed.extend(n.input.iter().cloned());
        }
    }
    let mut enc_nodes: Vec<NodeProto> = Vec::new();
    let mut head_nodes: Vec<NodeProto> = Vec::new();
    for (n, &enc) in graph.node.iter().zip(&in_encoder) {
        if enc {
            enc_nodes.push(n.clone());
        } else {
            head_nodes.push(n.clone());
        }
    }
    let enc_outputs: BTreeSet<&String> = enc_nodes.iter().flat_map(|n| &n.output).collect();
    let graph_inputs: BTreeSet<&String> = graph.input.iter().map(|v| &v.name).collect();
    for n in &head_nodes {
        for i in &n.input {
            if (enc_outputs.contains(i) && *i != cut) || graph_inputs.contains(i) {
                return Err(not_ours(&format!(
                    "node {:?} after the cut reads {i:?}, which is per-frame",
                    n.name
                )));
            }
        }
    }
    for n in &mut head_nodes {
        for i in &mut n.input {
            if *i == cut {
                *i = ENCODINGS.into();
            }
        }
    }
    Ok((enc_nodes, head_nodes))
}

/// The encoder's initializers. Frame by frame its K axis is 1: its window reshapes
/// [-1, K, w] become [-1, 1, w] (the per-frame reshapes [-1, px, px, c] stay).
fn encoder_initializers(
    graph: &GraphProto,
    enc_nodes: &[NodeProto],
    used: &BTreeSet<String>,
    k: i64,
) -> Vec<TensorProto> {
    let reshape_shapes: BTreeSet<&String> = enc_nodes
        .iter()
        .filter(|n| n.op_type == "Reshape" && n.input.len() == 2)
        .map(|n| &n.input[1])
        .collect();
    let mut inits = Vec::new();
    for t in graph.initializer.iter().filter(|t| used.contains(&t.name)) {
        let mut t = t.clone();
        if reshape_shapes.contains(&t.name) && t.data_type == INT64 && t.dims == [3] {
            let mut shape: Vec<i64> = t
                .raw_data
                .chunks_exact(8)
                .map(|b| i64::from_le_bytes(b.try_into().expect("8 bytes")))
                .collect();
            if shape[1] == k {
                shape[1] = 1;
                t.raw_data = shape.iter().flat_map(|x| x.to_le_bytes()).collect();
            }
        }
        inits.push(t);
    }
    inits
}

/// The encoder's inputs: the graph's inputs it reads, each [batch, 1, ...] for [batch, K, ...].
fn encoder_inputs(
    graph: &GraphProto,
    used: &BTreeSet<String>,
    k: i64,
) -> Result<Vec<ValueInfoProto>, CutError> {
    let mut inputs = Vec::new();
    for v in graph.input.iter().filter(|v| used.contains(&v.name)) {
        let mut v = v.clone();
        let dims = v
            .r#type
            .as_mut()
            .and_then(|t| t.tensor_type.as_mut())
            .and_then(|t| t.shape.as_mut())
            .map(|s| &mut s.dim)
            .ok_or_else(|| not_ours(&format!("input {:?} has no shape", v.name)))?;
        match dims.get_mut(1) {
            Some(dim) if dim.dim_value == Some(k) => dim.dim_value = Some(1),
            _ => {
                return Err(not_ours(&format!(
                    "input {:?} is not [batch, K, ...]",
                    v.name
                )));
            }
        }
        inputs.push(v);
    }
    Ok(inputs)
}

/// `model` with `graph` as its `which` part (named and tagged so).
fn part(model: &ModelProto, which: &str, mut graph: GraphProto) -> Vec<u8> {
    let mut m = model.clone();
    m.doc_string = format!("{} ({which} of the split policy)", model.doc_string);
    m.metadata_props.push(StringStringEntryProto {
        key: "roadtest.split".into(),
        value: which.into(),
    });
    graph.name = format!("policy_{which}");
    m.graph = Some(graph);
    m.encode_to_vec()
}
