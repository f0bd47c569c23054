//! The world a policy drives in: a town's [`Scene`] (map, props, ground texture), shared
//! read-only by every environment, and the per-episode physics [`World`] (rapier3d
//! ray-cast vehicle on flat ground among static props).

mod props;
mod vehicle;
mod world;

#[cfg(test)]
mod tests;

use std::sync::OnceLock;

pub use props::{Prop, PropBox, PropGrid, PropKind, place_props};
pub use vehicle::{VehicleSpec, VehicleSpecError};
pub use world::{Control, PHYSICS_SUBSTEPS, STEP_S, StepEvents, VehicleState, World};

use crate::map::RoadMap;
use crate::sensors::GroundTexture;

/// Everything static about a town. Built once per town and shared (`Arc`) by all
/// environments; the ground texture is painted on first use, since only the camera
/// needs it.
pub struct Scene {
    pub map: RoadMap,
    pub props: Vec<Prop>,
    pub grid: PropGrid,
    ground: OnceLock<GroundTexture>,
}

impl Scene {
    pub fn new(map: RoadMap) -> Self {
        let props = place_props(&map);
        Self::with_props(map, props)
    }

    /// A scene with the given props instead of the placed ones (tests, custom worlds).
    pub fn with_props(map: RoadMap, props: Vec<Prop>) -> Self {
        let grid = PropGrid::new(&props, 16.0);
        Self {
            map,
            props,
            grid,
            ground: OnceLock::new(),
        }
    }

    pub fn ground(&self) -> &GroundTexture {
        self.ground.get_or_init(|| GroundTexture::build(&self.map))
    }

    /// Props per kind, for reports.
    pub fn prop_counts(&self) -> std::collections::BTreeMap<PropKind, usize> {
        let mut out = std::collections::BTreeMap::new();
        for p in &self.props {
            *out.entry(p.kind).or_insert(0) += 1;
        }
        out
    }
}
