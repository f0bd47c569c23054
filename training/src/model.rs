//! The paper's policy network in burn, sized by a [`ModelConfig`]: per-frame RGB and LiDAR
//! encoders (three stride-2 3x3 convolutions + global average pooling), dense layers on
//! waypoints and telemetry, a projection to `d_model` plus a fixed sinusoidal code, post-norm
//! Transformer blocks over the K frames, and a head on the last frame giving
//! (sigmoid throttle, sigmoid brake, tanh steer).
//!
//! The attention is written out (query/key/value/output projections, scaled dot product,
//! softmax) rather than taken from burn's `MultiHeadAttention`: the ONNX exporter
//! ([`crate::export`]) writes the same operations node by node, and burn's module defaults
//! to dropout 0.1, which the paper's model does not have.

use burn::module::Module;
use burn::nn::conv::{Conv2d, Conv2dConfig};
use burn::nn::{LayerNorm, LayerNormConfig, Linear, LinearConfig, PaddingConfig2d};
use burn::tensor::activation::{relu, sigmoid, softmax};
use burn::tensor::{Device, Int, Tensor, TensorData};
use serde::{Deserialize, Serialize};

use crate::batch::{
    BEV_PX, Batch, COMMAND_FEATURES, K, RGB_PX, TELEMETRY_FEATURES, WAYPOINT_FEATURES,
};

/// The network's size and which contract inputs it reads (the rest are switched off, for
/// ablations; at least one must stay on).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ModelConfig {
    /// Read the camera.
    pub rgb: bool,
    /// Read the LiDAR BEV.
    pub lidar: bool,
    /// Read the waypoints.
    pub waypoints: bool,
    /// Read the telemetry.
    pub telemetry: bool,
    /// Read the waypoints along the planned route (contract v2).
    #[serde(default)]
    pub route: bool,
    /// Read the route's one-hot command (contract v2).
    #[serde(default)]
    pub command: bool,
    /// Output channels of the three convolutions of each image encoder.
    pub conv_channels: [usize; 3],
    /// Units of the dense layers on waypoints and on telemetry.
    pub dense_units: usize,
    /// Token width.
    pub d_model: usize,
    /// Attention heads.
    pub heads: usize,
    /// Feed-forward width.
    pub feed_forward: usize,
    /// Transformer blocks.
    pub blocks: usize,
    /// Hidden width of the action head.
    pub head_hidden: usize,
}

impl ModelConfig {
    /// The per-frame feature width entering the projection.
    pub fn frame_features(&self) -> usize {
        let c = self.conv_channels[2];
        (self.rgb as usize + self.lidar as usize) * c
            + (self.waypoints as usize
                + self.telemetry as usize
                + self.route as usize
                + self.command as usize)
                * self.dense_units
    }

    /// What is wrong with this configuration, naming the key.
    pub fn check(&self) -> Result<(), ModelConfigError> {
        let bad = |key: &str, message: String| ModelConfigError {
            key: key.to_string(),
            message,
        };
        if !(self.rgb
            || self.lidar
            || self.waypoints
            || self.telemetry
            || self.route
            || self.command)
        {
            return Err(bad(
                "model",
                "every input is switched off (rgb, lidar, waypoints, telemetry, route, command)"
                    .into(),
            ));
        }
        let positive = [
            ("conv_channels[0]", self.conv_channels[0]),
            ("conv_channels[1]", self.conv_channels[1]),
            ("conv_channels[2]", self.conv_channels[2]),
            ("dense_units", self.dense_units),
            ("d_model", self.d_model),
            ("heads", self.heads),
            ("feed_forward", self.feed_forward),
            ("head_hidden", self.head_hidden),
        ];
        for (key, v) in positive {
            if v == 0 {
                return Err(bad(&format!("model.{key}"), "must be at least 1".into()));
            }
        }
        if !self.d_model.is_multiple_of(self.heads) {
            return Err(bad(
                "model.heads",
                format!(
                    "{} does not divide model.d_model {}",
                    self.heads, self.d_model
                ),
            ));
        }
        Ok(())
    }
}

/// A `[model]` key whose value the network cannot be built with.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{key}: {message}")]
pub struct ModelConfigError {
    /// The key, as `model.KEY` (`model` when no one key is at fault).
    pub key: String,
    /// What is wrong, and what was expected.
    pub message: String,
}

/// The fixed positional code: `sin(t / 10000^(i/d))` at even i, `cos` of the same at i + 1.
pub fn positional_code(k: usize, d: usize) -> Vec<f32> {
    let mut pos = vec![0f32; k * d];
    for t in 0..k {
        for i in (0..d).step_by(2) {
            let a = t as f64 / 10000f64.powf(i as f64 / d as f64);
            pos[t * d + i] = a.sin() as f32;
            if i + 1 < d {
                pos[t * d + i + 1] = a.cos() as f32;
            }
        }
    }
    pos
}

/// A per-frame image encoder: stride-2 3x3 convolutions and global average pooling.
#[derive(Module, Debug)]
pub struct Encoder {
    /// The convolutions.
    pub convs: Vec<Conv2d>,
}

impl Encoder {
    fn new(in_channels: usize, channels: [usize; 3], device: &Device) -> Self {
        let mut convs = Vec::new();
        let mut c_in = in_channels;
        for c in channels {
            convs.push(
                Conv2dConfig::new([c_in, c], [3, 3])
                    .with_stride([2, 2])
                    .with_padding(PaddingConfig2d::Explicit(1, 1, 1, 1))
                    .init(device),
            );
            c_in = c;
        }
        Self { convs }
    }

    /// [N, C, H, W] -> [N, channels[2]].
    fn forward(&self, mut x: Tensor<4>) -> Tensor<2> {
        for conv in &self.convs {
            x = relu(conv.forward(x));
        }
        let [n, c, h, w] = x.dims();
        x.reshape([n, c, h * w]).mean_dim(2).reshape([n, c])
    }
}

/// A post-norm transformer block with written-out multi-head attention.
#[derive(Module, Debug)]
pub struct Block {
    /// Query projection.
    pub query: Linear,
    /// Key projection.
    pub key: Linear,
    /// Value projection.
    pub value: Linear,
    /// Output projection.
    pub output: Linear,
    /// Norm after attention.
    pub norm1: LayerNorm,
    /// First feed-forward layer.
    pub ff1: Linear,
    /// Second feed-forward layer.
    pub ff2: Linear,
    /// Norm after the feed-forward.
    pub norm2: LayerNorm,
    /// Attention heads.
    pub heads: usize,
}

impl Block {
    fn new(c: &ModelConfig, device: &Device) -> Self {
        let d = c.d_model;
        Self {
            query: LinearConfig::new(d, d).init(device),
            key: LinearConfig::new(d, d).init(device),
            value: LinearConfig::new(d, d).init(device),
            output: LinearConfig::new(d, d).init(device),
            norm1: LayerNormConfig::new(d).init(device),
            ff1: LinearConfig::new(d, c.feed_forward).init(device),
            ff2: LinearConfig::new(c.feed_forward, d).init(device),
            norm2: LayerNormConfig::new(d).init(device),
            heads: c.heads,
        }
    }

    /// Post-norm: x = LN(x + MHA(x)); x = LN(x + FF(x)). x: [B, K, D].
    fn forward(&self, x: Tensor<3>) -> Tensor<3> {
        let [b, k, d] = x.dims();
        let (h, dk) = (self.heads, d / self.heads);
        let split = |t: Tensor<3>| t.reshape([b, k, h, dk]).swap_dims(1, 2);
        let q = split(self.query.forward(x.clone()));
        let kk = split(self.key.forward(x.clone()));
        let v = split(self.value.forward(x.clone()));
        let scores = q
            .matmul(kk.transpose())
            .mul_scalar(1.0 / (dk as f64).sqrt());
        let att = softmax(scores, 3)
            .matmul(v)
            .swap_dims(1, 2)
            .reshape([b, k, d]);
        let x = self.norm1.forward(x + self.output.forward(att));
        let ff = self.ff2.forward(relu(self.ff1.forward(x.clone())));
        self.norm2.forward(x + ff)
    }
}

/// The policy network.
#[derive(Module, Debug)]
pub struct Model {
    /// RGB encoder (None when off).
    pub rgb: Option<Encoder>,
    /// LiDAR encoder (None when off).
    pub lidar: Option<Encoder>,
    /// Waypoint embedding (None when off).
    pub waypoints: Option<Linear>,
    /// Telemetry embedding (None when off).
    pub telemetry: Option<Linear>,
    /// Route-waypoint embedding (None when off).
    pub route: Option<Linear>,
    /// Command embedding (None when off).
    pub command: Option<Linear>,
    /// Projection of the concatenated features to tokens.
    pub proj: Linear,
    /// The transformer blocks.
    pub blocks: Vec<Block>,
    /// First layer of the action head.
    pub head1: Linear,
    /// Second layer of the action head.
    pub head2: Linear,
    /// Token width.
    pub d_model: usize,
}

impl Model {
    /// A freshly initialised model (burn's default initialisers; seed the device first for
    /// a reproducible start).
    pub fn new(c: &ModelConfig, device: &Device) -> Self {
        Self {
            rgb: c.rgb.then(|| Encoder::new(3, c.conv_channels, device)),
            lidar: c.lidar.then(|| Encoder::new(1, c.conv_channels, device)),
            waypoints: c
                .waypoints
                .then(|| LinearConfig::new(WAYPOINT_FEATURES, c.dense_units).init(device)),
            telemetry: c
                .telemetry
                .then(|| LinearConfig::new(TELEMETRY_FEATURES, c.dense_units).init(device)),
            route: c
                .route
                .then(|| LinearConfig::new(WAYPOINT_FEATURES, c.dense_units).init(device)),
            command: c
                .command
                .then(|| LinearConfig::new(COMMAND_FEATURES, c.dense_units).init(device)),
            proj: LinearConfig::new(c.frame_features(), c.d_model).init(device),
            blocks: (0..c.blocks).map(|_| Block::new(c, device)).collect(),
            head1: LinearConfig::new(c.d_model, c.head_hidden).init(device),
            head2: LinearConfig::new(c.head_hidden, 3).init(device),
            d_model: c.d_model,
        }
    }

    /// Actions [B, 3] for a batch. Each distinct frame is encoded once and gathered into
    /// its windows, so overlapping windows share the encoders' work.
    pub fn forward(&self, batch: &Batch, device: &Device) -> Tensor<2> {
        let (b, u) = (batch.windows, batch.frames);
        let gather =
            Tensor::<1, Int>::from_data(TensorData::new(batch.gather.clone(), [b * K]), device);
        let mut parts: Vec<Tensor<3>> = Vec::new();
        let image = |enc: &Encoder, data: &[f32], c: usize, px: usize| {
            let x = Tensor::<4>::from_data(TensorData::new(data.to_vec(), [u, c, px, px]), device);
            let f = enc.forward(x);
            let width = f.dims()[1];
            f.select(0, gather.clone()).reshape([b, K, width])
        };
        if let Some(enc) = &self.rgb {
            parts.push(image(enc, &batch.rgb, 3, RGB_PX));
        }
        if let Some(enc) = &self.lidar {
            parts.push(image(enc, &batch.lidar, 1, BEV_PX));
        }
        let dense = |l: &Linear, data: &[f32], n: usize| {
            let x = Tensor::<3>::from_data(TensorData::new(data.to_vec(), [b, K, n]), device);
            relu(l.forward(x))
        };
        if let Some(l) = &self.waypoints {
            parts.push(dense(l, &batch.waypoints, WAYPOINT_FEATURES));
        }
        if let Some(l) = &self.telemetry {
            parts.push(dense(l, &batch.telemetry, TELEMETRY_FEATURES));
        }
        if let Some(l) = &self.route {
            parts.push(dense(l, &batch.route, WAYPOINT_FEATURES));
        }
        if let Some(l) = &self.command {
            parts.push(dense(l, &batch.command, COMMAND_FEATURES));
        }
        let pos = Tensor::<3>::from_data(
            TensorData::new(positional_code(K, self.d_model), [1, K, self.d_model]),
            device,
        );
        let mut x = self.proj.forward(Tensor::cat(parts, 2)) + pos;
        for block in &self.blocks {
            x = block.forward(x);
        }
        let last = x.narrow(1, K - 1, 1).reshape([b, self.d_model]);
        let a = self.head2.forward(relu(self.head1.forward(last)));
        Tensor::cat(
            vec![sigmoid(a.clone().narrow(1, 0, 2)), a.narrow(1, 2, 1).tanh()],
            1,
        )
    }
}

/// The paper's loss: Huber (delta 1) on throttle and brake plus squared error on steer,
/// each averaged over the batch. `pred` and `target` are [B, 3].
pub fn seed_loss(pred: Tensor<2>, target: Tensor<2>) -> Tensor<1> {
    let e = pred - target;
    let pedals = e.clone().narrow(1, 0, 2);
    let a = pedals.abs();
    let q = a.clone().clamp_max(1.0);
    let huber = q.clone().mul(q.clone()).mul_scalar(0.5) + (a - q);
    let steer = e.narrow(1, 2, 1);
    let b = huber.dims()[0] as f64;
    huber.sum().div_scalar(b) + steer.clone().mul(steer).mean()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn seed_config() -> ModelConfig {
        ModelConfig {
            rgb: true,
            lidar: true,
            waypoints: true,
            telemetry: true,
            route: false,
            command: false,
            conv_channels: [32, 64, 128],
            dense_units: 32,
            d_model: 256,
            heads: 4,
            feed_forward: 512,
            blocks: 2,
            head_hidden: 128,
        }
    }

    #[test]
    fn the_seed_config_counts_1_358_211_parameters() {
        let path = concat!(env!("CARGO_MANIFEST_DIR"), "/configs/paper.toml");
        let c = crate::config::TrainConfig::from_file(std::path::Path::new(path)).unwrap();
        assert_eq!(c.model, seed_config());
        let m = Model::new(&c.model, &Device::flex());
        assert_eq!(m.num_params(), 1_358_211);
        // The breakdown of docs/training.md: per-modality encoders and a block.
        assert_eq!(m.rgb.as_ref().unwrap().num_params(), 93_248);
        assert_eq!(m.lidar.as_ref().unwrap().num_params(), 92_672);
        assert_eq!(m.blocks[0].num_params(), 527_104);
    }

    #[test]
    fn positional_code_has_known_values() {
        let p = positional_code(5, 4);
        // t = 0: sin 0, cos 0; t = 1, i = 2: 1 / 10000^(1/2) = 0.01.
        assert_eq!(&p[0..4], &[0.0, 1.0, 0.0, 1.0]);
        assert!((p[4] - 1f32.sin()).abs() < 1e-7);
        assert!((p[6] - 0.01f32.sin()).abs() < 1e-7);
        assert!((p[7] - 0.01f32.cos()).abs() < 1e-7);
    }

    #[test]
    fn seed_loss_is_huber_on_pedals_and_squared_error_on_steer() {
        let d = Device::flex();
        let pred = Tensor::<2>::from_data(
            TensorData::new(vec![0.5f32, 0.0, 0.3, 1.0, 3.0, -0.2], [2, 3]),
            &d,
        );
        let target = Tensor::<2>::from_data(
            TensorData::new(vec![0.0f32, 0.0, 0.0, 0.0, 0.0, 0.0], [2, 3]),
            &d,
        );
        // Pedals: 0.5 * 0.25 + 0 + 0.5 * 1 + (3 - 0.5) = 3.125, / 2 = 1.5625.
        // Steer: (0.09 + 0.04) / 2 = 0.065.
        let loss: f32 = seed_loss(pred, target).into_scalar();
        assert!((loss - 1.6275).abs() < 1e-6, "{loss}");
    }

    #[test]
    fn switched_off_inputs_shrink_the_projection_and_a_config_with_none_is_refused() {
        let mut c = seed_config();
        c.rgb = false;
        c.lidar = false;
        assert_eq!(c.frame_features(), 64);
        c.waypoints = false;
        c.telemetry = false;
        assert!(c.check().unwrap_err().message.contains("every input"));
        let mut c = seed_config();
        c.heads = 3;
        assert_eq!(c.check().unwrap_err().key, "model.heads");
    }
}
