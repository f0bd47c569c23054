//! Shared fixtures of the unit tests: a small hand-computable town.

use crate::world::map::RoadMap;
use crate::world::towns::{TownSpec, generate};

/// A 3x2 grid town: nodes at (0,0), (100,0), (200,0), (0,100), (100,100), (200,100);
/// junction radius 12; one 3.5 m lane each way plus 2 m sidewalks. Road 1 runs east
/// from (12,0) to (88,0): its lane -1 (centre y = -1.75) travels east, its lane 1
/// (y = +1.75) travels west.
pub const GRID_SPEC: &str = r#"
[town]
name = "t"
role = "train"
family = "grid"
seed = 1
[grid]
block_x_m = [100.0, 100.0]
block_y_m = [100.0]
[road]
lanes_per_direction = 1
lane_width_m = 3.5
sidewalk_width_m = 2.0
junction_radius_m = 12.0
speed_limit_kmh = 30.0
[markings]
centre = "broken"
centre_color = "white"
lane = "broken"
lane_color = "white"
edge = "solid"
edge_color = "white"
"#;

pub fn grid_town() -> (RoadMap, crate::world::towns::Generated) {
    let spec = TownSpec::from_toml("t.toml", GRID_SPEC).unwrap();
    let generated = generate(&spec, "t.toml").unwrap();
    let map = RoadMap::from_xml("t", "t.xodr", &generated.xodr).unwrap();
    (map, generated)
}
