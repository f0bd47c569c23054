//! ONNX export of a trained [`Model`], written node by node (burn-onnx 0.22's exporter
//! cannot lower global average pooling, LayerNorm or the attention's transposes; see
//! docs/training.md). Inputs and output carry the contract's names and shapes,
//! channels-last, with a symbolic batch axis `batch`:
//! `rgb [batch,5,96,96,3]`, `lidar [batch,5,64,64,1]`, `telemetry [batch,5,5]`,
//! `waypoints [batch,5,25,3]`, `route [batch,5,25,3]`, `command [batch,5,4]` ->
//! `action [batch,3]` (an input the model does not read is left out). Opset 17 (LayerNormalization).

use burn::module::Param;
use burn::nn::conv::Conv2d;
use burn::nn::{LayerNorm, Linear};
use burn::tensor::Tensor;
use prost::Message;

use crate::batch::{BEV_PX, K, RGB_PX};
use crate::model::{Block, Encoder, Model, positional_code};
use crate::onnx_proto::*;
use bench_core::contract::Input;

/// The ONNX opset written.
pub const OPSET: i64 = 17;
/// burn's LayerNorm epsilon (the default; the trainer does not change it).
pub const LAYER_NORM_EPSILON: f32 = 1e-5;

fn values<const D: usize>(p: &Param<Tensor<D>>) -> (Vec<i64>, Vec<f32>) {
    let t = p.val();
    let dims = t.dims().iter().map(|&d| d as i64).collect();
    let v = t
        .into_data()
        .convert::<f32>()
        .try_to_vec::<f32>()
        .expect("f32 parameters");
    (dims, v)
}

fn attr_int(name: &str, i: i64) -> AttributeProto {
    AttributeProto {
        name: name.into(),
        i,
        r#type: ATTR_INT,
        ..Default::default()
    }
}

fn attr_ints(name: &str, ints: &[i64]) -> AttributeProto {
    AttributeProto {
        name: name.into(),
        ints: ints.to_vec(),
        r#type: ATTR_INTS,
        ..Default::default()
    }
}

fn attr_float(name: &str, f: f32) -> AttributeProto {
    AttributeProto {
        name: name.into(),
        f,
        r#type: ATTR_FLOAT,
        ..Default::default()
    }
}

#[derive(Default)]
struct Graph {
    nodes: Vec<NodeProto>,
    inits: Vec<TensorProto>,
}

impl Graph {
    fn init(&mut self, name: &str, dims: Vec<i64>, data: &[f32]) -> String {
        self.inits.push(TensorProto {
            dims,
            data_type: FLOAT,
            name: name.into(),
            raw_data: data.iter().flat_map(|x| x.to_le_bytes()).collect(),
        });
        name.into()
    }

    fn ints(&mut self, name: &str, data: &[i64]) -> String {
        self.inits.push(TensorProto {
            dims: vec![data.len() as i64],
            data_type: INT64,
            name: name.into(),
            raw_data: data.iter().flat_map(|x| x.to_le_bytes()).collect(),
        });
        name.into()
    }

    fn param<const D: usize>(&mut self, name: &str, p: &Param<Tensor<D>>) -> String {
        let (dims, v) = values(p);
        self.init(name, dims, &v)
    }

    fn node(
        &mut self,
        op: &str,
        name: &str,
        inputs: &[&str],
        attrs: Vec<AttributeProto>,
    ) -> String {
        let out = format!("{name}_out");
        self.nodes.push(NodeProto {
            input: inputs.iter().map(|s| s.to_string()).collect(),
            output: vec![out.clone()],
            name: name.into(),
            op_type: op.into(),
            attribute: attrs,
        });
        out
    }

    fn reshape(&mut self, name: &str, x: &str, shape: &[i64]) -> String {
        let s = self.ints(&format!("{name}_shape"), shape);
        self.node("Reshape", name, &[x, &s], vec![])
    }

    /// x @ W + b (burn's Linear weight is [in, out]: MatMul takes it as it is).
    fn linear(&mut self, name: &str, x: &str, l: &Linear) -> String {
        let w = self.param(&format!("{name}.weight"), &l.weight);
        let y = self.node("MatMul", &format!("{name}_matmul"), &[x, &w], vec![]);
        match &l.bias {
            Some(b) => {
                let b = self.param(&format!("{name}.bias"), b);
                self.node("Add", &format!("{name}_add"), &[&y, &b], vec![])
            }
            None => y,
        }
    }

    fn relu(&mut self, name: &str, x: &str) -> String {
        self.node("Relu", name, &[x], vec![])
    }

    fn conv(&mut self, name: &str, x: &str, c: &Conv2d) -> String {
        let w = self.param(&format!("{name}.weight"), &c.weight);
        let mut inputs = vec![x.to_string(), w];
        if let Some(b) = &c.bias {
            inputs.push(self.param(&format!("{name}.bias"), b));
        }
        let refs: Vec<&str> = inputs.iter().map(|s| s.as_str()).collect();
        self.node(
            "Conv",
            name,
            &refs,
            vec![
                attr_ints("kernel_shape", &[3, 3]),
                attr_ints("strides", &[2, 2]),
                attr_ints("pads", &[1, 1, 1, 1]),
            ],
        )
    }

    fn layer_norm(&mut self, name: &str, x: &str, n: &LayerNorm) -> String {
        let g = self.param(&format!("{name}.gamma"), &n.gamma);
        let mut inputs = vec![x.to_string(), g];
        if let Some(b) = &n.beta {
            inputs.push(self.param(&format!("{name}.beta"), b));
        }
        let refs: Vec<&str> = inputs.iter().map(|s| s.as_str()).collect();
        self.node(
            "LayerNormalization",
            name,
            &refs,
            vec![
                attr_int("axis", -1),
                attr_float("epsilon", LAYER_NORM_EPSILON),
            ],
        )
    }

    /// Contract input [batch, K, px, px, c] -> [batch, K, channels].
    fn encoder(&mut self, name: &str, input: &str, e: &Encoder, px: i64, c: i64) -> String {
        let x = self.reshape(&format!("{name}_frames"), input, &[-1, px, px, c]);
        let mut x = self.node(
            "Transpose",
            &format!("{name}_nchw"),
            &[&x],
            vec![attr_ints("perm", &[0, 3, 1, 2])],
        );
        for (i, conv) in e.convs.iter().enumerate() {
            let y = self.conv(&format!("{name}.conv{i}"), &x, conv);
            x = self.relu(&format!("{name}.relu{i}"), &y);
        }
        let p = self.node("GlobalAveragePool", &format!("{name}_gap"), &[&x], vec![]);
        let width = e.convs.last().map_or(0, |c| c.weight.val().dims()[0]) as i64;
        self.reshape(&format!("{name}_windows"), &p, &[-1, K as i64, width])
    }

    fn block(&mut self, name: &str, x: &str, b: &Block, d: i64) -> String {
        let (h, dk) = (b.heads as i64, d / b.heads as i64);
        let k = K as i64;
        let heads = |g: &mut Graph, which: &str, l: &Linear, perm: &[i64]| {
            let y = g.linear(&format!("{name}.{which}"), x, l);
            let y = g.reshape(&format!("{name}.{which}_heads"), &y, &[-1, k, h, dk]);
            g.node(
                "Transpose",
                &format!("{name}.{which}_t"),
                &[&y],
                vec![attr_ints("perm", perm)],
            )
        };
        let q = heads(self, "query", &b.query, &[0, 2, 1, 3]);
        let kt = heads(self, "key", &b.key, &[0, 2, 3, 1]);
        let v = heads(self, "value", &b.value, &[0, 2, 1, 3]);
        let s = self.node("MatMul", &format!("{name}.scores"), &[&q, &kt], vec![]);
        let scale = self.init(
            &format!("{name}.scale"),
            vec![],
            &[1.0 / (dk as f32).sqrt()],
        );
        let s = self.node("Mul", &format!("{name}.scaled"), &[&s, &scale], vec![]);
        let a = self.node(
            "Softmax",
            &format!("{name}.softmax"),
            &[&s],
            vec![attr_int("axis", -1)],
        );
        let a = self.node("MatMul", &format!("{name}.attend"), &[&a, &v], vec![]);
        let a = self.node(
            "Transpose",
            &format!("{name}.merge_t"),
            &[&a],
            vec![attr_ints("perm", &[0, 2, 1, 3])],
        );
        let a = self.reshape(&format!("{name}.merge"), &a, &[-1, k, d]);
        let a = self.linear(&format!("{name}.output"), &a, &b.output);
        let x1 = self.node("Add", &format!("{name}.residual1"), &[x, &a], vec![]);
        let x1 = self.layer_norm(&format!("{name}.norm1"), &x1, &b.norm1);
        let f = self.linear(&format!("{name}.ff1"), &x1, &b.ff1);
        let f = self.relu(&format!("{name}.ff_relu"), &f);
        let f = self.linear(&format!("{name}.ff2"), &f, &b.ff2);
        let x2 = self.node("Add", &format!("{name}.residual2"), &[&x1, &f], vec![]);
        self.layer_norm(&format!("{name}.norm2"), &x2, &b.norm2)
    }
}

pub(crate) fn value_info(name: &str, dims: &[Option<i64>]) -> ValueInfoProto {
    ValueInfoProto {
        name: name.into(),
        r#type: Some(TypeProto {
            tensor_type: Some(TensorTypeProto {
                elem_type: FLOAT,
                shape: Some(TensorShapeProto {
                    dim: dims
                        .iter()
                        .map(|d| match d {
                            Some(v) => Dimension {
                                dim_value: Some(*v),
                                dim_param: None,
                            },
                            None => Dimension {
                                dim_value: None,
                                dim_param: Some("batch".into()),
                            },
                        })
                        .collect(),
                }),
            }),
        }),
    }
}

/// The ONNX file's bytes. `metadata` lands in the model's metadata_props (provenance).
pub fn onnx_bytes(model: &Model, metadata: &[(String, String)]) -> Vec<u8> {
    let mut g = Graph::default();
    let (k, d) = (K as i64, model.d_model as i64);
    let (inputs, parts) = g.inputs(model);
    let refs: Vec<&str> = parts.iter().map(|s| s.as_str()).collect();
    let x = g.node("Concat", "features", &refs, vec![attr_int("axis", 2)]);
    let x = g.linear("proj", &x, &model.proj);
    let pos = g.init(
        "positional_code",
        vec![k, d],
        &positional_code(K, model.d_model),
    );
    let mut x = g.node("Add", "positioned", &[&x, &pos], vec![]);
    for (i, b) in model.blocks.iter().enumerate() {
        x = g.block(&format!("block{i}"), &x, b, d);
    }
    let last = g.ints("last_frame", &[K as i64 - 1]);
    let x = g.node("Gather", "last", &[&x, &last], vec![attr_int("axis", 1)]);
    let x = g.reshape("last_flat", &x, &[-1, d]);
    let x = g.linear("head1", &x, &model.head1);
    let x = g.relu("head_relu", &x);
    let a = g.linear("head2", &x, &model.head2);
    let (s0, s2, s3, ax) = (
        g.ints("s0", &[0]),
        g.ints("s2", &[2]),
        g.ints("s3", &[3]),
        g.ints("ax1", &[1]),
    );
    let pedals = g.node("Slice", "pedals", &[&a, &s0, &s2, &ax], vec![]);
    let steer = g.node("Slice", "steer", &[&a, &s2, &s3, &ax], vec![]);
    let pedals = g.node("Sigmoid", "pedals_sigmoid", &[&pedals], vec![]);
    let steer = g.node("Tanh", "steer_tanh", &[&steer], vec![]);
    g.nodes.push(NodeProto {
        input: vec![pedals, steer],
        output: vec!["action".into()],
        name: "action".into(),
        op_type: "Concat".into(),
        attribute: vec![attr_int("axis", 1)],
    });
    let model_proto = ModelProto {
        ir_version: 8,
        producer_name: "roadtest".into(),
        producer_version: env!("CARGO_PKG_VERSION").into(),
        doc_string: format!(
            "roadtest behavioural-cloning policy (contract {})",
            bench_core::contract::NAME
        ),
        graph: Some(GraphProto {
            node: g.nodes,
            name: "policy".into(),
            initializer: g.inits,
            input: inputs,
            output: vec![value_info("action", &[None, Some(3)])],
        }),
        opset_import: vec![OperatorSetIdProto {
            domain: String::new(),
            version: OPSET,
        }],
        metadata_props: metadata
            .iter()
            .map(|(key, value)| StringStringEntryProto {
                key: key.clone(),
                value: value.clone(),
            })
            .collect(),
    };
    model_proto.encode_to_vec()
}

impl Graph {
    /// The graph's inputs and each one's per-frame features, in the order
    /// `Model::forward` concatenates them: the image encoders, then the dense inputs.
    fn inputs(&mut self, model: &Model) -> (Vec<ValueInfoProto>, Vec<String>) {
        let k = K as i64;
        let mut inputs = Vec::new();
        let mut parts = Vec::new();
        if let Some(e) = &model.rgb {
            inputs.push(value_info(
                "rgb",
                &[
                    None,
                    Some(k),
                    Some(RGB_PX as i64),
                    Some(RGB_PX as i64),
                    Some(3),
                ],
            ));
            parts.push(self.encoder("rgb", "rgb", e, RGB_PX as i64, 3));
        }
        if let Some(e) = &model.lidar {
            inputs.push(value_info(
                "lidar",
                &[
                    None,
                    Some(k),
                    Some(BEV_PX as i64),
                    Some(BEV_PX as i64),
                    Some(1),
                ],
            ));
            parts.push(self.encoder("lidar", "lidar", e, BEV_PX as i64, 1));
        }
        // The dense inputs, in the order `Model::forward` concatenates them.
        for (input, layer) in [
            (Input::Waypoints, &model.waypoints),
            (Input::Telemetry, &model.telemetry),
            (Input::Route, &model.route),
            (Input::Command, &model.command),
        ] {
            let Some(l) = layer else { continue };
            let (name, dims) = (input.name(), input.frame_dims());
            let mut shape = vec![None, Some(k)];
            shape.extend(dims.iter().map(|&d| Some(d as i64)));
            inputs.push(value_info(name, &shape));
            let x = if dims.len() > 1 {
                let flat = [-1, k, input.frame_len() as i64];
                self.reshape(&format!("{name}_flat"), name, &flat)
            } else {
                name.to_string()
            };
            let y = self.linear(&format!("{name}.dense"), &x, l);
            parts.push(self.relu(&format!("{name}.relu"), &y));
        }
        (inputs, parts)
    }
}

/// Models that fail in the evaluation engine, written with the exporter's own graph
/// helpers: the engine must turn each failure into an error, never a crash.
#[cfg(test)]
mod faulty_models {
    use super::*;
    use policies::onnx::{EngineKind, Manifest, ModelError, load_engine};

    /// telemetry `[B, 5, 5]` -> Gather of row `max(telemetry) x scale + 100` of a
    /// `[10, width]` table. With `scale` 1 the index depends on the input, so tract meets
    /// it only at run time (row 100 of 10 for a zero input); with `scale` 0 tract folds the
    /// index to a constant and meets it while optimising, at load.
    fn gather_model(width: i64, declare_output: bool, scale: f32) -> Vec<u8> {
        let mut g = Graph::default();
        let table = g.init("table", vec![10, width], &vec![0.5; 10 * width as usize]);
        let scale = g.init("scale", vec![], &[scale]);
        let hundred = g.init("hundred", vec![], &[100.0]);
        let r = g.node(
            "ReduceMax",
            "max",
            &["telemetry"],
            vec![attr_ints("axes", &[1, 2]), attr_int("keepdims", 0)],
        );
        let z = g.node("Mul", "times_scale", &[&r, &scale], vec![]);
        let i = g.node("Add", "plus_hundred", &[&z, &hundred], vec![]);
        let i = g.node(
            "Cast",
            "to_index",
            &[&i],
            vec![attr_int("to", INT64 as i64)],
        );
        g.nodes.push(NodeProto {
            input: vec![table, i],
            output: vec!["action".into()],
            name: "gather".into(),
            op_type: "Gather".into(),
            attribute: vec![attr_int("axis", 0)],
        });
        let output = if declare_output {
            value_info("action", &[None, Some(width)])
        } else {
            ValueInfoProto {
                name: "action".into(),
                r#type: None,
            }
        };
        ModelProto {
            ir_version: 8,
            graph: Some(GraphProto {
                node: g.nodes,
                name: "faulty".into(),
                initializer: g.inits,
                input: vec![value_info("telemetry", &[None, Some(5), Some(5)])],
                output: vec![output],
            }),
            opset_import: vec![OperatorSetIdProto {
                domain: String::new(),
                version: OPSET,
            }],
            ..Default::default()
        }
        .encode_to_vec()
    }

    fn write(name: &str, bytes: &[u8]) -> std::path::PathBuf {
        let dir = std::env::temp_dir().join(format!("roadtest-faulty-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join(name);
        std::fs::write(&path, bytes).unwrap();
        path
    }

    #[test]
    fn a_run_time_failure_inside_tract_is_an_error_not_a_crash() {
        let path = write("gather.onnx", &gather_model(3, true, 1.0));
        let mut engine = load_engine(&Manifest::for_model(&path), EngineKind::Tract)
            .expect("the model loads: its index is only known at run time");
        let e = engine
            .run(vec![(vec![1, 5, 5], vec![0.0; 25])])
            .expect_err("index 100 of 10 rows");
        assert!(
            matches!(&e, ModelError::Run(m) if m.contains("tract")),
            "{e}"
        );
        // The engine still answers afterwards (the next episode may run).
        assert!(engine.run(vec![(vec![1, 5, 5], vec![0.0; 25])]).is_err());
    }

    #[test]
    fn tract_checks_the_typed_action_shape_before_any_episode() {
        let path = write("narrow.onnx", &gather_model(2, false, 1.0));
        let e = load_engine(&Manifest::for_model(&path), EngineKind::Tract)
            .err()
            .expect("a [1, 2] action is refused at load");
        let text = e.to_string();
        assert!(matches!(e, ModelError::Contract { .. }), "{e}");
        assert!(
            text.contains("narrow.onnx") && text.contains("[1, 2]"),
            "{e}"
        );
    }

    #[test]
    fn a_model_tract_fails_on_while_loading_is_an_error_not_a_crash() {
        let path = write("folded.onnx", &gather_model(3, true, 0.0));
        let e = load_engine(&Manifest::for_model(&path), EngineKind::Tract)
            .err()
            .expect("the constant index 100 of 10 rows fails at load");
        let text = e.to_string();
        assert!(matches!(e, ModelError::Load { .. }), "{e}");
        assert!(
            text.contains("folded.onnx") && text.contains("tract"),
            "{e}"
        );
    }
}
