//! The town spec: a small TOML file that fully determines a generated town.

use std::path::Path;

use serde::Deserialize;

use crate::config::{self, ConfigError};

/// Whether a town may be used for demonstrations.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Role {
    /// Demonstrations may be collected here.
    Train,
    /// Held out from training (the unseen-town protocols).
    Unseen,
}

impl std::fmt::Display for Role {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Self::Train => "train",
            Self::Unseen => "unseen",
        })
    }
}

/// How a town's graph is laid out.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Family {
    /// Nodes on a (possibly skewed, jittered) lattice joined by roads; every node is a
    /// junction (corners have two arms, sides three, the interior four).
    Grid,
}

/// A town spec file.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TownSpec {
    /// The `[town]` table.
    pub town: TownSection,
    /// The `[grid]` table.
    pub grid: GridSection,
    /// The `[road]` table.
    pub road: RoadSection,
    /// The `[markings]` table.
    pub markings: Markings,
}

/// The `[town]` table: identity and role.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TownSection {
    /// The town's name.
    pub name: String,
    /// Training or held out.
    pub role: Role,
    /// How its graph is laid out.
    pub family: Family,
    /// A sentence for `towns list`.
    #[serde(default)]
    pub description: String,
    /// Seeds the layout's jitter.
    pub seed: u64,
}

/// The `[grid]` table: the lattice of junctions.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GridSection {
    /// Distances between neighbouring node columns (cols - 1 entries), metres.
    pub block_x_m: Vec<f64>,
    /// Distances between neighbouring node rows (rows - 1 entries), metres.
    pub block_y_m: Vec<f64>,
    /// Angle between the lattice's two axes; 90 is a square grid.
    #[serde(default = "right_angle")]
    pub axis_angle_deg: f64,
    /// Nodes move by up to this much in x and y (seeded).
    #[serde(default)]
    pub jitter_m: f64,
    /// Each junction's arms turn together by up to this much (seeded); roads curve to meet.
    #[serde(default)]
    pub rotation_deg: f64,
    /// Perimeter roads bow outwards by this angle at both ends.
    #[serde(default)]
    pub bow_deg: f64,
    /// Edges to leave out, as pairs of node indices (row-major), to make T-junctions.
    #[serde(default)]
    pub removed_edges: Vec<[usize; 2]>,
}

fn right_angle() -> f64 {
    90.0
}

/// The `[road]` table: the cross-section of every road.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RoadSection {
    /// Lanes each way.
    pub lanes_per_direction: u32,
    /// Lane width, metres.
    pub lane_width_m: f64,
    /// Sidewalk width, metres.
    pub sidewalk_width_m: f64,
    /// Distance from a node to where its arms' roads begin; connecting roads fill it.
    pub junction_radius_m: f64,
    /// Speed limit written into the map, km/h.
    pub speed_limit_kmh: f64,
}

/// OpenDRIVE road-mark types (`solid`, `broken`, `solid solid`, `none`, ...) and colours.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Markings {
    /// Centre line mark type.
    pub centre: String,
    /// Centre line colour.
    pub centre_color: String,
    /// Lane divider mark type.
    pub lane: String,
    /// Lane divider colour.
    pub lane_color: String,
    /// Edge line mark type.
    pub edge: String,
    /// Edge line colour.
    pub edge_color: String,
}

impl TownSpec {
    /// Read and validate a spec file.
    pub fn from_file(path: impl AsRef<Path>) -> Result<Self, ConfigError> {
        let path = path.as_ref();
        Self::from_toml(&path.display().to_string(), &config::read(path)?)
    }

    /// Parse and validate spec `text`; `path` names it in errors.
    pub fn from_toml(path: &str, text: &str) -> Result<Self, ConfigError> {
        let spec: Self = config::parse(path, text)?;
        spec.validate(path)?;
        Ok(spec)
    }

    fn validate(&self, path: &str) -> Result<(), ConfigError> {
        let bad = |field, message: String| Err(ConfigError::value(path, field, message));
        let g = &self.grid;
        let r = &self.road;
        if g.block_x_m.is_empty() || g.block_y_m.is_empty() {
            return bad(
                "grid.block_x_m",
                "both block lists need at least one entry (two nodes per axis)".into(),
            );
        }
        if let Some(b) = g
            .block_x_m
            .iter()
            .chain(&g.block_y_m)
            .find(|b| b.is_nan() || **b < 4.0 * r.junction_radius_m)
        {
            return bad(
                "grid.block_x_m",
                format!(
                    "block length {b} m must be at least 4 x junction_radius_m = {} m",
                    4.0 * r.junction_radius_m
                ),
            );
        }
        if !(45.0..=135.0).contains(&g.axis_angle_deg) {
            return bad(
                "grid.axis_angle_deg",
                format!("{} is outside 45..135 degrees", g.axis_angle_deg),
            );
        }
        if !(0.0..=10.0).contains(&g.rotation_deg) || !(0.0..=10.0).contains(&g.bow_deg) {
            return bad("grid.rotation_deg", "rotation_deg and bow_deg must be within 0..10 degrees so straight-through stays straight".into());
        }
        if !(0.0..=20.0).contains(&g.jitter_m) {
            return bad(
                "grid.jitter_m",
                format!("{} is outside 0..20 m", g.jitter_m),
            );
        }
        if !(1..=4).contains(&r.lanes_per_direction) {
            return bad(
                "road.lanes_per_direction",
                format!("{} is outside 1..4", r.lanes_per_direction),
            );
        }
        if !(2.5..=5.0).contains(&r.lane_width_m) {
            return bad(
                "road.lane_width_m",
                format!("{} is outside 2.5..5 m", r.lane_width_m),
            );
        }
        let needed = r.lanes_per_direction as f64 * r.lane_width_m + 2.0;
        if r.junction_radius_m < needed {
            return bad(
                "road.junction_radius_m",
                format!(
                    "{} m is too tight for {} lanes of {} m: at least {needed} m",
                    r.junction_radius_m, r.lanes_per_direction, r.lane_width_m
                ),
            );
        }
        if !(0.0..=5.0).contains(&r.sidewalk_width_m) {
            return bad(
                "road.sidewalk_width_m",
                format!("{} is outside 0..5 m", r.sidewalk_width_m),
            );
        }
        if r.speed_limit_kmh.is_nan() || r.speed_limit_kmh <= 0.0 {
            return bad("road.speed_limit_kmh", "must be positive".into());
        }
        Ok(())
    }
}
