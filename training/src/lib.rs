//! roadtest's trainer: route generator, dataset, windows and splits, behavioural
//! cloning, offline metrics, ONNX export and scaling studies.
//!
//! Owns: everything between the expert's demonstrations and an exported policy.
//! Must not touch: the evaluation engine's metrics or the CLI. burn lives here and only
//! here, so the crates that do not train do not pay for building it.
//!
//! Status: the seed's windowing and split ([`windows`]) and offline metrics ([`offline`])
//! are in, with known-answer tests; the route generator, dataset, trainer and export are
//! the rest of the trainer issue.

pub mod offline;
pub mod windows;
