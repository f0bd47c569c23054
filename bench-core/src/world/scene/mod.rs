//! What is static about a town: the map, the props placed beside its roads and the
//! ground texture painted from its lanes — one [`Scene`] per town, shared read-only
//! (`Arc`) by every environment, the physics world and the sensors.

pub(crate) mod ground;
mod props;

use std::sync::{Arc, Mutex};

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
    ground: Mutex<Option<Arc<GroundTexture>>>,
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
            ground: Mutex::new(None),
        }
    }

    /// The ground texture the camera samples, painted on first use (and again after
    /// [`Self::release_ground`]). Painting takes a fraction of a second on the calling
    /// thread: it uses no thread pool, so a pool worker waiting here for another worker
    /// that paints cannot be handed an episode that needs the same texture.
    pub fn ground(&self) -> Arc<GroundTexture> {
        let mut ground = self.ground.lock().unwrap_or_else(|p| p.into_inner());
        ground
            .get_or_insert_with(|| Arc::new(GroundTexture::build(&self.map)))
            .clone()
    }

    /// Whether the texture is painted and held (see [`Self::release_ground`]).
    pub fn holds_ground(&self) -> bool {
        self.ground
            .lock()
            .unwrap_or_else(|p| p.into_inner())
            .is_some()
    }

    /// Let go of the ground texture (about 100 MB for a built-in town) once no more
    /// pictures of this town are coming; environments still drawing keep theirs.
    pub fn release_ground(&self) {
        *self.ground.lock().unwrap_or_else(|p| p.into_inner()) = None;
    }
}
