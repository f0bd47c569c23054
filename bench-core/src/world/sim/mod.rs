//! The per-episode physics [`World`]: a rapier3d ray-cast vehicle on flat ground among
//! a [`Scene`](crate::world::scene::Scene)'s static props.

mod vehicle;
mod world;

#[cfg(test)]
mod tests;

pub use vehicle::VehicleSpec;
pub use world::{
    CarBody, CarPlacement, Control, PHYSICS_SUBSTEPS, STEP_S, StepEvents, Striker,
    VehicleCollision, VehicleState, World,
};
