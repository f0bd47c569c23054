//! roadtest's trainer: route generator, dataset, windows and splits, behavioural
//! cloning, offline metrics, ONNX export and packaging as a policy folder.
//!
//! Owns: everything between the expert's demonstrations and an exported policy.
//! Must not touch: the evaluation engine's metrics or the CLI. burn lives here and only
//! here, so the crates that do not train do not pay for building it.
//!
//! The path of data: [`collect`] (the paper's route generator, over [`capture`]) and
//! [`recovery_routes`] (captures from the recovery grid's offsets) write a [`dataset`];
//! [`windows`] and [`holdout`] choose what trains and what validates; [`batch`] loads it
//! and builds batches; [`config`] is the training file, [`model`] the network, [`train`]
//! the loop and [`history`] what it records (`metrics.csv`, with every [`checkpoint`]);
//! [`offline`] computes the paper's offline metrics, [`model_card`] writes them with the
//! run's card; [`export`] writes the ONNX file (`onnx_proto` its messages) and
//! [`graph_cut`] cuts it into a frame encoder and a temporal head; [`package`] makes the
//! policy folder (export checked in the evaluation engine, manifest, card). The CLI calls
//! [`collect::collect_town`], [`train::prepare`] and [`train::train`], then
//! [`package::package`]. [`mod@bench`] is what `roadtest bench train` measures.

#![deny(missing_docs)]

/// The CLI drives the trainer through this re-export, so burn is declared in one crate.
pub use burn;

pub mod batch;
pub mod bench;
pub mod capture;
pub mod checkpoint;
pub mod collect;
pub mod config;
pub mod curve;
pub mod dataset;
pub mod error;
pub mod export;
pub mod graph_cut;
pub mod history;
pub mod holdout;
pub mod model;
pub mod model_card;
pub mod offline;
mod onnx_proto;
pub mod package;
pub mod recovery_routes;
pub mod train;
pub mod windows;

/// burn's default autodiff device: a GPU backend when this crate is built with `cuda` or
/// `wgpu` (or `BURN_DEVICE` names one), else the flex CPU backend.
pub fn default_device() -> burn::tensor::Device {
    burn::tensor::Device::default().autodiff()
}
