//! roadtest's trainer: route generator, dataset, windows and splits, behavioural
//! cloning, offline metrics, ONNX export and scaling studies.
//!
//! Owns: everything between the expert's demonstrations and an exported policy.
//! Must not touch: the evaluation engine's metrics or the CLI. burn lives here and only
//! here, so the crates that do not train do not pay for building it.
//!
//! Status: empty until the trainer issue lands.
