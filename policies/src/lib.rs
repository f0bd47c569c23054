//! roadtest's policies: turning what a user names with `--policy` (a built-in name, an
//! `.onnx` file or a `policy.toml` manifest) into something that implements bench-core's
//! [`Policy`] trait, one instance per worker, with the provenance a run records.
//!
//! Owns: the policy registry and the ONNX engines. Must not touch: the simulator, metrics
//! or reporting (bench-core), training (training crate), the CLI.

use bench_core::expert::{Expert, ExpertConfig};
use bench_core::policy::Policy;
use bench_core::sim::VehicleSpec;

pub use bench_core::policy::{Action, Inputs, Observation, PolicyError};

/// Why a policy could not be loaded.
#[derive(Debug, thiserror::Error)]
pub enum LoadError {
    #[error("{0}: no such policy file, and not a built-in policy (built-in: expert)")]
    Unknown(String),
    #[error("{path}: {message}")]
    Invalid { path: String, message: String },
}

/// Makes policy instances, one per worker.
pub type Factory = Box<dyn Fn() -> Result<Box<dyn Policy>, String> + Send + Sync>;

/// A loaded policy: how to make instances, and what a run records about it.
pub struct LoadedPolicy {
    /// A name for tables and the leaderboard.
    pub name: String,
    /// sha256 of the policy's file(s); `builtin:NAME` for a built-in policy.
    pub sha256: String,
    /// Which engine runs it (`builtin`, `tract`, `onnxruntime`).
    pub engine: String,
    pub factory: Factory,
}

/// Load `spec`: `expert`, an `.onnx` file or a `policy.toml` manifest.
pub fn load(spec: &str, vehicle: &VehicleSpec) -> Result<LoadedPolicy, LoadError> {
    if spec == "expert" {
        let vehicle = vehicle.clone();
        return Ok(LoadedPolicy {
            name: "expert".into(),
            sha256: "builtin:expert".into(),
            engine: "builtin".into(),
            factory: Box::new(move || {
                Ok(Box::new(Expert::new(ExpertConfig::default(), &vehicle)) as Box<dyn Policy>)
            }),
        });
    }
    let path = std::path::Path::new(spec);
    if !path.exists() {
        return Err(LoadError::Unknown(spec.to_string()));
    }
    Err(LoadError::Invalid {
        path: spec.to_string(),
        message: "ONNX policies are not supported by this build yet".into(),
    })
}
