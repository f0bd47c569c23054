//! The map layer: any OpenDRIVE file loaded through `xodr` (after [`repair`]), with the
//! queries a simulator needs every step, all in the direction of travel.
//!
//! `xodr` stores lane centrelines in geometry (+s) order and returns headings and
//! offsets in that order. [`RoadMap`] copies every driving lane's centreline once, in
//! travel order, so that no query below ever flips a sign: s runs with the traffic,
//! headings point with the traffic and lateral offsets are positive to the left of it.

pub mod repair;

mod graph;
mod index;
mod lanes;
mod links;
mod route_path;
mod route_walk;
mod spawn;

use std::collections::{BTreeMap, HashMap};
use std::path::Path;

pub use graph::{LANE_CHANGE_PENALTY_M, Route, RouteError};
pub use lanes::{LaneErrors, LaneProjection, LaneTracker, Surface};
pub use repair::RepairAction;
pub use route_path::{ROUTE_STEP_M, RoutePath, RouteProjection};
pub use route_walk::{ForkTaken, RouteWalk};
pub use spawn::{Branch, Fork, Maneuver, SpawnPoint, SpawnRules};

use crate::geom::{Point2, Vector2};
use index::LaneGrid;

/// Dense index of a driving lane in [`RoadMap::lanes`]. Stable for a given file.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct LaneIx(pub u32);

/// A place on a driving lane's centreline: `s_m` is arc length along the centreline
/// from the lane's entry end, in the direction of travel.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LanePoint {
    /// The lane.
    pub lane: LaneIx,
    /// Arc length from the lane's entry end, metres.
    pub s_m: f64,
}

/// How far from the origin a map's lanes may lie, metres: a city is tens of kilometres
/// across; a road at 1e30 is a corrupt or mis-scaled file.
pub const MAX_COORD_M: f64 = 100_000.0;

/// Why a map could not be used.
#[derive(Debug, thiserror::Error)]
pub enum MapError {
    /// The file cannot be read.
    #[error("{path}: cannot read the map file: {source}")]
    Read {
        /// The map file.
        path: String,
        /// The system's reason.
        source: std::io::Error,
    },
    /// `xodr` refused the document.
    #[error("{path}: not a usable OpenDRIVE file: {message}")]
    Import {
        /// The map file.
        path: String,
        /// What the importer said.
        message: String,
    },
    /// A road lies where the simulator cannot put it (not finite, or beyond
    /// [`MAX_COORD_M`] of the origin).
    #[error(
        "{path}: road {road} has lane geometry at ({x}, {y}) m, beyond the +-{limit_m} m the simulator supports (a corrupt or mis-scaled map)"
    )]
    Geometry {
        /// The map file.
        path: String,
        /// The road's OpenDRIVE id.
        road: String,
        /// The offending point's x, metres.
        x: f64,
        /// The offending point's y, metres.
        y: f64,
        /// The bound, metres.
        limit_m: f64,
    },
    /// Nothing to drive on.
    #[error(
        "{path}: the map has no driving lanes ({lanes} lanes of other types); roadtest needs at least one lane of type \"driving\""
    )]
    NoDrivingLanes {
        /// The map file.
        path: String,
        /// Lanes of other types.
        lanes: usize,
    },
}

/// One importer warning, with its kind (the `xodr::Warning` variant) for grouping.
#[derive(Debug, Clone, PartialEq)]
pub struct MapWarning {
    /// The `xodr::Warning` variant's name.
    pub kind: String,
    /// The warning's text.
    pub message: String,
}

/// One driving lane in travel order.
#[derive(Debug, Clone)]
pub struct DrivingLane {
    /// The `xodr` lane this is.
    pub id: xodr::LaneId,
    /// The OpenDRIVE id of its road.
    pub road_od_id: String,
    /// The OpenDRIVE lane id (negative: right of the reference line).
    pub od_lane_id: i32,
    /// The lane section's index on its road.
    pub section: usize,
    /// The OpenDRIVE junction id, for a connecting lane.
    pub junction_od_id: Option<String>,
    /// Travel runs against the file's +s direction.
    pub backward: bool,
    /// Lanes a car may continue into at the exit end.
    pub successors: Vec<LaneIx>,
    /// Lanes that lead into this one.
    pub predecessors: Vec<LaneIx>,
    /// Same-direction lanes beside this one (lane-change targets).
    pub neighbors: Vec<LaneIx>,
    points: Vec<Point2>,
    tangents: Vec<Vector2>,
    cum_s: Vec<f64>,
    widths_m: Vec<f64>,
}

impl DrivingLane {
    /// Centreline length, metres.
    pub fn length_m(&self) -> f64 {
        *self.cum_s.last().unwrap_or(&0.0)
    }
    /// Whether the lane is a connecting lane inside a junction.
    pub fn in_junction(&self) -> bool {
        self.junction_od_id.is_some()
    }
    /// Centreline vertices in travel order.
    pub fn points(&self) -> &[Point2] {
        &self.points
    }
    /// The lane's smallest and largest width along it, metres (NaN if a width is not a
    /// number).
    pub fn width_range_m(&self) -> (f64, f64) {
        if self.widths_m.iter().any(|w| w.is_nan()) {
            return (f64::NAN, f64::NAN);
        }
        let w = self.widths_m.iter().copied();
        (
            w.clone().fold(f64::INFINITY, f64::min),
            w.fold(f64::NEG_INFINITY, f64::max),
        )
    }
    /// Lane width at arc length `s_m`, metres.
    pub fn width_at(&self, s_m: f64) -> f64 {
        let (i, t) = self.locate(s_m);
        self.widths_m[i] * (1.0 - t) + self.widths_m[i + 1] * t
    }
    /// Segment index and fraction within it for arc length `s_m` (clamped).
    fn locate(&self, s_m: f64) -> (usize, f64) {
        let s = s_m.clamp(0.0, self.length_m());
        let last = self.points.len() - 2;
        let i = self
            .cum_s
            .partition_point(|&c| c <= s)
            .saturating_sub(1)
            .min(last);
        let seg = self.cum_s[i + 1] - self.cum_s[i];
        let t = if seg > 1e-12 {
            (s - self.cum_s[i]) / seg
        } else {
            0.0
        };
        (i, t.clamp(0.0, 1.0))
    }
}

/// A loaded, repaired road network with travel-ordered driving lanes.
pub struct RoadMap {
    /// The map's name (the file stem).
    pub name: String,
    /// Where it was read from.
    pub source: String,
    net: xodr::RoadNetwork,
    lanes: Vec<DrivingLane>,
    ix_of: HashMap<xodr::LaneId, LaneIx>,
    grid: LaneGrid,
    /// What the pre-pass repaired in the document.
    pub repairs: Vec<RepairAction>,
    /// What the importer warned about.
    pub warnings: Vec<MapWarning>,
    junctions: usize,
}

impl std::fmt::Debug for RoadMap {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("RoadMap")
            .field("name", &self.name)
            .field("source", &self.source)
            .field("driving_lanes", &self.lanes.len())
            .finish_non_exhaustive()
    }
}

/// A driving lane's centre line in its direction of travel: points, unit tangents (a
/// vertex without one takes its segment's direction), widths and arc length at each
/// point.
#[allow(clippy::type_complexity)]
fn centreline(
    lane: &xodr::Lane,
    backward: bool,
) -> (Vec<Point2>, Vec<Vector2>, Vec<f64>, Vec<f64>) {
    let pts = lane.center.points();
    let mut points: Vec<Point2> = pts
        .iter()
        .map(|p| Point2::new(p.x as f64, p.y as f64))
        .collect();
    let mut tangents: Vec<Vector2> = lane
        .center
        .tangents()
        .iter()
        .map(|t| Vector2::new(t.x as f64, t.y as f64))
        .collect();
    let mut widths: Vec<f64> = (0..points.len())
        .map(|i| {
            lane.widths
                .get(i)
                .or(lane.widths.last())
                .copied()
                .unwrap_or(lane.width) as f64
        })
        .collect();
    if backward {
        points.reverse();
        tangents.reverse();
        tangents.iter_mut().for_each(|t| *t = -*t);
        widths.reverse();
    }
    // A vertex without a tangent takes its segment's direction.
    for (i, tangent) in tangents.iter_mut().enumerate() {
        *tangent = if tangent.norm() < 1e-6 {
            let (a, b) = if i + 1 < points.len() {
                (i, i + 1)
            } else {
                (i - 1, i)
            };
            (points[b] - points[a])
                .try_normalize(1e-12)
                .unwrap_or(Vector2::x())
        } else {
            tangent.normalize()
        };
    }
    let mut cum_s = vec![0.0; points.len()];
    for i in 1..points.len() {
        cum_s[i] = cum_s[i - 1] + (points[i] - points[i - 1]).norm();
    }
    (points, tangents, widths, cum_s)
}

impl RoadMap {
    /// Load an OpenDRIVE file. The map's name is the file stem.
    pub fn from_file(path: impl AsRef<Path>) -> Result<Self, MapError> {
        Self::from_file_with(path, true)
    }

    /// [`Self::from_file`], optionally without the repair pre-pass (to see what it buys).
    pub fn from_file_with(path: impl AsRef<Path>, repair: bool) -> Result<Self, MapError> {
        let path = path.as_ref();
        let shown = path.display().to_string();
        let xml = crate::fsutil::read_to_string(path).map_err(|source| MapError::Read {
            path: shown.clone(),
            source,
        })?;
        let name = path
            .file_stem()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_else(|| shown.clone());
        Self::from_xml_with(&name, &shown, &xml, repair)
    }

    /// Load from OpenDRIVE text; `source` names it in errors.
    pub fn from_xml(name: &str, source: &str, xml: &str) -> Result<Self, MapError> {
        Self::from_xml_with(name, source, xml, true)
    }

    fn from_xml_with(name: &str, source: &str, xml: &str, repair: bool) -> Result<Self, MapError> {
        let (fixed, repairs) = if repair {
            repair::repair(xml)
        } else {
            (xml.to_owned(), Vec::new())
        };
        // The importer is a young crate: a document it panics on is a bad map, not a
        // crashed run.
        let loaded = std::panic::catch_unwind(|| xodr::load_str_with_provenance(&fixed)).map_err(
            |panic| MapError::Import {
                path: source.to_owned(),
                message: format!(
                    "the OpenDRIVE importer failed: {}",
                    crate::panic_text(&*panic)
                ),
            },
        )?;
        let (net, provenance) = loaded.map_err(|e| MapError::Import {
            path: source.to_owned(),
            message: e.to_string(),
        })?;
        let mut warnings: Vec<MapWarning> = provenance
            .warnings
            .iter()
            .filter(|w| !w.is_ignored())
            .map(|w| MapWarning {
                kind: variant_name(&format!("{w:?}")),
                message: w.to_string(),
            })
            .collect();
        warnings.extend(links::check(xml));
        let lanes_total = net.lanes().len();
        let mut map = Self {
            name: name.to_owned(),
            source: source.to_owned(),
            lanes: Vec::new(),
            ix_of: HashMap::new(),
            grid: LaneGrid::default(),
            repairs,
            warnings,
            junctions: provenance.junctions.len(),
            net,
        };
        map.check_geometry()?;
        map.build_lanes();
        if map.lanes.is_empty() {
            return Err(MapError::NoDrivingLanes {
                path: source.to_owned(),
                lanes: lanes_total,
            });
        }
        map.grid = LaneGrid::build(&map.lanes);
        Ok(map)
    }

    fn build_lanes(&mut self) {
        let mut lanes = Vec::new();
        for lane in self.net.driving_lanes() {
            let pts = lane.center.points();
            if pts.len() < 2 {
                continue;
            }
            let backward = lane.direction == xodr::Direction::Backward;
            let (points, tangents, widths, cum_s) = centreline(lane, backward);
            let place = self.net.road_lane(lane.id);
            let road = place.and_then(|p| self.net.road(p.road));
            self.ix_of.insert(lane.id, LaneIx(lanes.len() as u32));
            lanes.push(DrivingLane {
                id: lane.id,
                road_od_id: road.map(|r| r.od_id().to_owned()).unwrap_or_default(),
                od_lane_id: place.map(|p| p.od_id).unwrap_or(0),
                section: place.map(|p| p.section).unwrap_or(0),
                junction_od_id: road
                    .and_then(|r| r.junction())
                    .filter(|j| *j != "-1" && !j.is_empty())
                    .map(str::to_owned),
                backward,
                successors: Vec::new(),
                predecessors: Vec::new(),
                neighbors: Vec::new(),
                points,
                tangents,
                cum_s,
                widths_m: widths,
            });
        }
        // Graph edges restricted to driving lanes, in the importer's order.
        for driving in &mut lanes {
            let lane = self.net.lane(driving.id).expect("lane from this network");
            let map_ids = |ids: &[xodr::LaneId]| -> Vec<LaneIx> {
                let mut out: Vec<LaneIx> = Vec::new();
                for id in ids {
                    if let Some(&l) = self.ix_of.get(id)
                        && !out.contains(&l)
                    {
                        out.push(l);
                    }
                }
                out
            };
            driving.successors = map_ids(&lane.successors);
            driving.predecessors = map_ids(&lane.predecessors);
            driving.neighbors = map_ids(&lane.neighbors);
        }
        self.lanes = lanes;
    }

    /// Every driving lane, indexed by [`LaneIx`].
    pub fn lanes(&self) -> &[DrivingLane] {
        &self.lanes
    }
    /// The lane `ix`.
    pub fn lane(&self, ix: LaneIx) -> &DrivingLane {
        &self.lanes[ix.0 as usize]
    }
    /// The underlying `xodr` network, for the mesh, road marks and lane types.
    pub fn network(&self) -> &xodr::RoadNetwork {
        &self.net
    }
    /// Roads in the document.
    pub fn road_count(&self) -> usize {
        self.net.roads().len()
    }
    /// Junctions in the document.
    pub fn junction_count(&self) -> usize {
        self.junctions
    }
    /// Total centreline length of the driving lanes, metres.
    pub fn driving_length_m(&self) -> f64 {
        self.lanes.iter().map(DrivingLane::length_m).sum()
    }
    /// Warnings grouped by kind, sorted by kind.
    pub fn warnings_by_kind(&self) -> BTreeMap<String, usize> {
        let mut out = BTreeMap::new();
        for w in &self.warnings {
            *out.entry(w.kind.clone()).or_insert(0) += 1;
        }
        out
    }
    /// Axis-aligned bounds of all lanes' centrelines: (min, max).
    /// Every lane point finite and within [`MAX_COORD_M`]; else the first road that is not.
    fn check_geometry(&self) -> Result<(), MapError> {
        for lane in self.net.lanes() {
            for p in lane.center.points() {
                let (x, y) = (p.x as f64, p.y as f64);
                if !(x.abs() <= MAX_COORD_M && y.abs() <= MAX_COORD_M) {
                    let road = self
                        .net
                        .road_lane(lane.id)
                        .and_then(|place| self.net.road(place.road))
                        .map(|r| r.od_id().to_owned())
                        .unwrap_or_else(|| "?".into());
                    return Err(MapError::Geometry {
                        path: self.source.clone(),
                        road,
                        x,
                        y,
                        limit_m: MAX_COORD_M,
                    });
                }
            }
        }
        Ok(())
    }

    /// The lanes' bounding box (lower-left, upper-right corner).
    pub fn bounds(&self) -> (Point2, Point2) {
        let mut lo = Point2::new(f64::INFINITY, f64::INFINITY);
        let mut hi = Point2::new(f64::NEG_INFINITY, f64::NEG_INFINITY);
        for lane in self.net.lanes() {
            for p in lane.center.points() {
                lo.x = lo.x.min(p.x as f64);
                lo.y = lo.y.min(p.y as f64);
                hi.x = hi.x.max(p.x as f64);
                hi.y = hi.y.max(p.y as f64);
            }
        }
        (lo, hi)
    }
}

/// `LinkGap { road_id: .. }` -> `LinkGap`.
fn variant_name(debug: &str) -> String {
    debug
        .split(|c: char| c == '{' || c == '(' || c.is_whitespace())
        .next()
        .unwrap_or(debug)
        .to_owned()
}

#[cfg(test)]
mod tests;
