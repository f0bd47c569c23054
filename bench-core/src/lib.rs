//! bench-core: roadtest's simulator and evaluation engine.
//!
//! Owns the map layer ([`map`]: OpenDRIVE through `xodr`, repaired, with travel-ordered
//! lane queries, spawn points, maneuvers and routes), the built-in procedural towns
//! ([`towns`]), planar geometry in the internal frame ([`geom`]), the one conversion to
//! the observation contract's CARLA-style ego frame ([`contract`]), the contract's
//! encoders ([`obs`]: telemetry, waypoints, LiDAR BEV, resize, history), pictures
//! ([`viz`]), the world ([`sim`]: rapier3d vehicle, props), the sensor rig ([`sensors`]),
//! the closed loop ([`env`]), the episode [`monitor`], the [`policy`] interface, the
//! [`expert`] autopilot, deterministic route sets ([`routes`]) and the evaluation engine
//! ([`eval`]: protocols, the parallel runner, episode records, metrics with intervals,
//! reports and the CARLA results JSON).
//!
//! Must not touch: ONNX engines and policy files (the `policies` crate), training and
//! burn (the `training` crate), command-line parsing, progress bars and exit codes (the
//! `roadtest` binary). Nothing here prints.

pub mod contract;
pub mod env;
pub mod eval;
pub mod expert;
pub mod fsutil;
pub mod geom;
pub mod map;
pub mod monitor;
pub mod policy;
pub mod report;
pub mod routes;
pub mod seed;
pub mod sensors;
pub mod sim;
pub mod towns;
pub mod viz;

#[cfg(test)]
mod testutil;
