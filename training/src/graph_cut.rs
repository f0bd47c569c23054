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

fn not_ours(why: &str) -> String {
    format!("not a graph roadtest's exporter wrote ({why}); only those can be split")
}

/// Split `single` (the bytes of a roadtest-exported `policy.onnx`).
pub fn cut(single: &[u8]) -> Result<SplitGraphs, String> {
    let model = ModelProto::decode(single).map_err(|e| format!("not an ONNX model: {e}"))?;
    let graph = model.graph.clone().ok_or_else(|| not_ours("no graph"))?;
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

    // The encoder: every node the cut depends on, in the graph's order.
    let mut needed: BTreeSet<String> = BTreeSet::from([cut.clone()]);
    let mut in_encoder = vec![false; graph.node.len()];
    for (i, n) in graph.node.iter().enumerate().rev() {
        if n.output.iter().any(|o| needed.contains(o)) {
            in_encoder[i] = true;
            needed.extend(n.input.iter().cloned());
        }
    }
    let inits_used = |nodes: &[NodeProto]| -> BTreeSet<String> {
        nodes.iter().flat_map(|n| n.input.iter().cloned()).collect()
    };
    let mut enc_nodes: Vec<NodeProto> = Vec::new();
    let mut head_nodes: Vec<NodeProto> = Vec::new();
    for (n, &enc) in graph.node.iter().zip(&in_encoder) {
        if enc {
            enc_nodes.push(n.clone());
        } else {
            head_nodes.push(n.clone());
        }
    }
    // The head may read only the encodings and its own tensors.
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

    // Frame by frame, the encoder's K axis is 1: its window reshapes [-1, K, w] become
    // [-1, 1, w] (the per-frame reshapes [-1, px, px, c] stay).
    let enc_used = inits_used(&enc_nodes);
    let reshape_shapes: BTreeSet<&String> = enc_nodes
        .iter()
        .filter(|n| n.op_type == "Reshape" && n.input.len() == 2)
        .map(|n| &n.input[1])
        .collect();
    let mut enc_inits = Vec::new();
    for t in graph
        .initializer
        .iter()
        .filter(|t| enc_used.contains(&t.name))
    {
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
        enc_inits.push(t);
    }
    let mut enc_inputs = Vec::new();
    for v in graph.input.iter().filter(|v| enc_used.contains(&v.name)) {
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
        enc_inputs.push(v);
    }
    enc_nodes.push(NodeProto {
        input: vec![cut.clone()],
        output: vec![ENCODING.into()],
        name: ENCODING.into(),
        op_type: "Identity".into(),
        attribute: vec![],
    });
    let head_used = inits_used(&head_nodes);
    let head_inits = graph
        .initializer
        .iter()
        .filter(|t| head_used.contains(&t.name))
        .cloned()
        .collect();

    let part = |which: &str,
                nodes: Vec<NodeProto>,
                inits: Vec<TensorProto>,
                input: Vec<ValueInfoProto>,
                output: Vec<ValueInfoProto>| {
        let mut m = model.clone();
        m.doc_string = format!("{} ({which} of the split policy)", model.doc_string);
        m.metadata_props.push(StringStringEntryProto {
            key: "roadtest.split".into(),
            value: which.into(),
        });
        m.graph = Some(GraphProto {
            node: nodes,
            name: format!("policy_{which}"),
            initializer: inits,
            input,
            output,
        });
        m.encode_to_vec()
    };
    let encoder = part(
        "encoder",
        enc_nodes,
        enc_inits,
        enc_inputs,
        vec![crate::export::value_info(
            ENCODING,
            &[None, Some(1), Some(d)],
        )],
    );
    let head = part(
        "head",
        head_nodes,
        head_inits,
        vec![crate::export::value_info(
            ENCODINGS,
            &[None, Some(k), Some(d)],
        )],
        graph.output.clone(),
    );
    Ok(SplitGraphs {
        encoder,
        head,
        width: d as usize,
        history_k: k as usize,
    })
}
