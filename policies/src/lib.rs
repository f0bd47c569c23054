//! roadtest's policies: turning what a user names with `--policy` (a built-in name, an
//! `.onnx` file or a `policy.toml` manifest) into something that implements bench-core's
//! [`Policy`] trait, one instance per worker, with the provenance a run records.
//!
//! Owns: the policy registry and the ONNX engines. Must not touch: the simulator, metrics
//! or reporting (bench-core), training (training crate), the CLI.

#![deny(missing_docs)]

pub mod check;
pub mod error;
pub mod npy;
pub mod onnx;

use std::sync::Arc;

use bench_core::episode::expert::{Expert, ExpertConfig};
use bench_core::episode::policy::Policy;
use bench_core::fsutil::sha256_hex;
use bench_core::world::sim::VehicleSpec;

pub use bench_core::episode::policy::{Action, Inputs, Observation, PolicyError};

/// The bundled policies, compiled into the binary so that it runs away from its source
/// tree: `bundled` (trained by `roadtest train --config training/configs/compact.toml`;
/// its model card is `policies/bundled/model_card.md`) and `bundled-v1` (contract v1,
/// first-successor waypoints, no route; kept so that every result can be shown beside
/// it). Written to the cache on first use ([`bench_core::fsutil::materialize`]).
pub const BUNDLED_FILES: &bench_core::fsutil::Embedded = &[
    (
        "bundled/policy.toml",
        include_bytes!("../bundled/policy.toml"),
    ),
    (
        "bundled/policy.onnx",
        include_bytes!("../bundled/policy.onnx"),
    ),
    (
        "bundled/model_card.md",
        include_bytes!("../bundled/model_card.md"),
    ),
    (
        "bundled/encoder.onnx",
        include_bytes!("../bundled/encoder.onnx"),
    ),
    ("bundled/head.onnx", include_bytes!("../bundled/head.onnx")),
    (
        "bundled-v1/policy.toml",
        include_bytes!("../bundled-v1/policy.toml"),
    ),
    (
        "bundled-v1/policy.onnx",
        include_bytes!("../bundled-v1/policy.onnx"),
    ),
    (
        "bundled-v1/model_card.md",
        include_bytes!("../bundled-v1/model_card.md"),
    ),
    (
        "bundled-v1/encoder.onnx",
        include_bytes!("../bundled-v1/encoder.onnx"),
    ),
    (
        "bundled-v1/head.onnx",
        include_bytes!("../bundled-v1/head.onnx"),
    ),
];

/// The manifest of bundled policy `name` (`bundled`, `bundled-v1`) on disk.
pub fn bundled_manifest(name: &str) -> Result<std::path::PathBuf, LoadError> {
    let root = bench_core::fsutil::materialize("policies", BUNDLED_FILES).map_err(|e| {
        LoadError::Invalid {
            path: name.to_string(),
            message: format!("cannot write the bundled policy to the cache: {e}"),
        }
    })?;
    Ok(root.join(name).join("policy.toml"))
}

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
pub type Factory = Box<dyn Fn() -> Result<Box<dyn Policy>, onnx::ModelError> + Send + Sync>;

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

/// Load `spec`: `expert`, an `.onnx` file or a `policy.toml` manifest, to run on `engine`
/// (in its split form when the manifest declares one).
pub fn load(
    spec: &str,
    vehicle: &VehicleSpec,
    engine: onnx::EngineChoice,
) -> Result<LoadedPolicy, LoadError> {
    load_with(spec, vehicle, engine, onnx::Graphs::Auto)
}

/// [`load`], choosing which form of the policy runs.
pub fn load_with(
    spec: &str,
    vehicle: &VehicleSpec,
    engine: onnx::EngineChoice,
    graphs: onnx::Graphs,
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
    let owned = match spec {
        "bundled" | "bundled-v1" => bundled_manifest(spec)?,
        _ => std::path::PathBuf::from(spec),
    };
    let path = owned.as_path();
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
            message: m.to_string(),
        })?
    } else {
        onnx::Manifest::for_model(path)
    };
    let model_bytes = bench_core::fsutil::read(&manifest.model).map_err(|e| {
        invalid(format!(
            "cannot read the model {}: {e}",
            manifest.model.display()
        ))
    })?;
    let mut hashed = model_bytes;
    if let Some(src) = &manifest.source {
        hashed.extend(bench_core::fsutil::read(src).unwrap_or_default());
    }
    if let Some(split) = manifest
        .split
        .as_ref()
        .filter(|_| graphs == onnx::Graphs::Auto)
    {
        for f in [&split.encoder, &split.head] {
            hashed.extend(bench_core::fsutil::read(f).map_err(|e| {
                invalid(format!("cannot read the split graph {}: {e}", f.display()))
            })?);
        }
    }
    let sha256 = sha256_hex(&hashed);
    let name = manifest.name.clone();
    let (engine, factory) =
        onnx::open(Arc::new(manifest), engine, graphs).map_err(|m| LoadError::Invalid {
            path: String::new(),
            message: m.to_string(),
        })?;
    Ok(LoadedPolicy {
        name,
        sha256,
        engine,
        factory,
    })
}
