//! The per-episode physics [`World`]: a rapier3d ray-cast vehicle on flat ground among
//! a [`Scene`](crate::world::scene::Scene)'s static props.

mod vehicle;
mod world;

#[cfg(test)]
mod tests;

pub use vehicle::VehicleSpec;
pub use world::{Control, PHYSICS_SUBSTEPS, STEP_S, StepEvents, VehicleState, World};
