//! roadtest's trainer: route generator, dataset, windows and splits, behavioural
//! cloning, offline metrics, ONNX export and scaling studies.
//!
//! Owns: everything between the expert's demonstrations and an exported policy.
//! Must not touch: the evaluation engine's metrics or the CLI. burn lives here and only
//! here, so the crates that do not train do not pay for building it.
//!
//! Status: one verified demonstration capture ([`capture`]), the seed's windowing and
//! split ([`windows`]) and offline metrics ([`offline`]) are in, with tests; the route
//! generator's loop over spawn points, the dataset files, the trainer and the export are
//! the rest of the trainer issue.

pub mod capture;
pub mod collect;
pub mod dataset;
pub mod offline;
pub mod splits;
pub mod windows;
