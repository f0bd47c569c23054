//! What is static about a town: the map, the props placed beside its roads and the
//! ground texture painted from its lanes — one [`Scene`] per town, shared read-only
//! (`Arc`) by every environment, the physics world and the sensors.

pub(crate) mod ground;
mod props;

use std::sync::OnceLock;

pub use ground::{GroundTexture, TEXEL_M, paint_road};
pub use props::{Prop, PropBox, PropGrid, PropKind, place_props};

use crate::world::map::RoadMap;

/// Everything static about a town. Built once per town and shared (`Arc`) by all
/// environments; the ground texture is painted on first use, since only the camera
/// needs it.
pub struct Scene {
    /// The road network.
    pub map: RoadMap,
    /// Buildings, walls, poles and trees beside the roads.
    pub props: Vec<Prop>,
    /// The props binned for fast queries.
    pub grid: PropGrid,
    ground: OnceLock<GroundTexture>,
}

impl Scene {
    /// The scene of `map` with its props placed deterministically.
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

    /// The ground texture the camera samples, painted on first use.
    pub fn ground(&self) -> &GroundTexture {
        self.ground.get_or_init(|| GroundTexture::build(&self.map))
    }
}
