//! roadtest's policies: turning what a user names with `--policy` (a built-in name, an
//! `.onnx` file or a `policy.toml` manifest) into something that implements bench-core's
//! [`Policy`] trait, one instance per worker, with the provenance a run records.
//!
//! Owns: the policy registry and the ONNX engines. Must not touch: the simulator, metrics
//! or reporting (bench-core), training (training crate), the CLI.

#![warn(missing_docs)]

pub mod onnx;

use std::path::Path;
use std::sync::Arc;

use bench_core::episode::expert::{Expert, ExpertConfig};
use bench_core::episode::policy::Policy;
use bench_core::fsutil::sha256_hex;
use bench_core::world::sim::VehicleSpec;

pub use bench_core::episode::policy::{Action, Inputs, Observation, PolicyError};

/// The bundled behavioural-cloning policy's manifest (`--policy bundled`), trained by
/// `roadtest train --config training/configs/compact.toml`; its model card is beside it.
pub const BUNDLED: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/bundled/policy.toml");
/// The first bundled policy (`--policy bundled-v1`): contract v1, first-successor
/// waypoints, no route; kept so that every result can be shown beside it.
pub const BUNDLED_V1: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/bundled-v1/policy.toml");

/// Why a policy could not be loaded.
#[derive(Debug, thiserror::Error)]
pub enum LoadError {
    /// Neither a file nor a built-in name.
    #[error(
        "{0}: no such policy file, and not a built-in policy (built-in: expert, bundled, bundled-v1)"
    )]
    Unknown(String),
    /// The file is not a policy the contract accepts.
    #[error("{}{message}", if path.is_empty() { String::new() } else { format!("{path}: ") })]
    Invalid {
        /// The file at fault (empty when none is).
        path: String,
        /// What is wrong, and what was expected.
        message: String,
    },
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
    /// Makes one instance per worker.
    pub factory: Factory,
}

/// Load `spec`: `expert`, an `.onnx` file or a `policy.toml` manifest, to run on `engine`.
pub fn load(
    spec: &str,
    vehicle: &VehicleSpec,
    engine: onnx::EngineChoice,
) -> Result<LoadedPolicy, LoadError> {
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
    let path = Path::new(match spec {
        "bundled" => BUNDLED,
        "bundled-v1" => BUNDLED_V1,
        _ => spec,
    });
    if !path.exists() {
        return Err(LoadError::Unknown(spec.to_string()));
    }
    let invalid = |message: String| LoadError::Invalid {
        path: spec.to_string(),
        message,
    };
    let manifest = if path.extension().is_some_and(|x| x == "toml") {
        onnx::Manifest::from_file(path).map_err(|m| LoadError::Invalid {
            path: String::new(),
            message: m,
        })?
    } else {
        onnx::Manifest::for_model(path)
    };
    let model_bytes = std::fs::read(&manifest.model).map_err(|e| {
        invalid(format!(
            "cannot read the model {}: {e}",
            manifest.model.display()
        ))
    })?;
    let mut hashed = model_bytes;
    if let Some(src) = &manifest.source {
        hashed.extend(std::fs::read(src).unwrap_or_default());
    }
    let sha256 = sha256_hex(&hashed);
    let name = manifest.name.clone();
    let (kind, factory) =
        onnx::open(Arc::new(manifest), engine).map_err(|m| LoadError::Invalid {
            path: String::new(),
            message: m,
        })?;
    Ok(LoadedPolicy {
        name,
        sha256,
        engine: kind.as_str().to_string(),
        factory,
    })
}
