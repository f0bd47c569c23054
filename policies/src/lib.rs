//! roadtest's policies: the ONNX engines (tract, ONNX Runtime), policy manifests, the
//! expert and the built-in baselines.
//!
//! Owns: turning a `policy.toml` or `.onnx` file into something that implements
//! bench-core's `Policy` trait. Must not touch: the simulator, metrics or reporting
//! (bench-core), training (training crate), the CLI.
//!
//! Status: empty until the evaluation-engine issue lands; the crate exists so the
//! workspace has its final shape and dependency direction from the start.
