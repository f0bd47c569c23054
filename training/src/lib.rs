//! roadtest's trainer: route generator, dataset, windows and splits, behavioural
//! cloning, offline metrics, ONNX export and scaling studies.
//!
//! Owns: everything between the expert's demonstrations and an exported policy.
//! Must not touch: the evaluation engine's metrics or the CLI. burn lives here and only
//! here, so the crates that do not train do not pay for building it.
//!
//! The path of data: [`collect`] (the seed's route generator, over [`capture`]) writes a
//! [`dataset`]; [`windows`] and [`splits`] choose what trains and validates; [`batch`]
//! loads it and builds batches; [`model`] is the network, [`train`] the loop, [`offline`]
//! the seed's offline metrics, [`export`] the ONNX file ([`onnx_proto`] its messages).

/// The CLI drives the trainer through this re-export, so burn is declared in one crate.
pub use burn;

pub mod batch;
pub mod capture;
pub mod collect;
pub mod curve;
pub mod dataset;
pub mod export;
pub mod model;
pub mod offline;
pub mod onnx_proto;
pub mod splits;
pub mod train;
pub mod windows;
