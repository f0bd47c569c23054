//! What `roadtest towns check` reports about a map, computed once here so the CLI and the
//! tests read the same numbers.

use std::collections::BTreeMap;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::world::map::{LaneIx, LanePoint, RoadMap, SpawnRules};

/// Below this share of driving length in one strongly connected component, most routes
/// are impossible and the map is refused.
pub const MIN_USABLE_SCC_SHARE: f64 = 0.5;

/// What `towns check` reports about a map.
#[derive(Debug, Clone, PartialEq)]
pub struct MapReport {
    /// The map's name.
    pub name: String,
    /// Where it was read from.
    pub source: String,
    /// Roads in the document.
    pub roads: usize,
    /// Junctions in the document.
    pub junctions: usize,
    /// Driving lanes.
    pub driving_lanes: usize,
    /// Total driving-lane length, km.
    pub driving_km: f64,
    /// Repairs the pre-pass made.
    pub repairs: Vec<String>,
    /// Importer warnings per kind.
    pub warnings_by_kind: BTreeMap<String, usize>,
    /// Share of driving length in the largest strongly connected component, [0, 1].
    pub largest_scc_share: f64,
    /// Spawn points under the default rules.
    pub spawn_points: usize,
    /// Feasible-maneuver sets at the first fork ahead of each spawn point (e.g.
    /// "Left+Straight"), counted over spawn points.
    pub maneuvers: BTreeMap<String, usize>,
    /// Spawn points with no fork within 80 m.
    pub spawn_points_without_fork: usize,
    /// Junction driving lanes lacking a predecessor or a successor.
    pub junction_lanes_unlinked: usize,
    /// Of [`CHECK_ROUTES`] random routes (seed [`CHECK_ROUTE_SEED`]), how many were found.
    pub routes_found: usize,
    /// Driving lanes no car fits on anywhere (never [`MIN_LANE_WIDTH_M`] wide) or of a
    /// negative width somewhere, as `road R lane L (MIN to MAX m)`.
    pub narrow_lanes: Vec<String>,
}

/// The width a driving lane must reach somewhere along it, metres.
pub const MIN_LANE_WIDTH_M: f64 = 1.0;

/// How many random routes `towns check` plans, and from which seed.
pub const CHECK_ROUTES: usize = 400;
/// The seed those routes are drawn from.
pub const CHECK_ROUTE_SEED: u64 = 2026;

impl MapReport {
    /// The report of `map`.
    pub fn of(map: &RoadMap) -> Self {
        let spawns = map.spawn_points(&SpawnRules::default());
        let mut maneuvers = BTreeMap::new();
        let mut without = 0;
        for sp in &spawns {
            match map.fork_ahead(sp.at) {
                Some(fork) => *maneuvers.entry(fork.label()).or_insert(0) += 1,
                None => without += 1,
            }
        }
        let unlinked = map
            .lanes()
            .iter()
            .filter(|l| l.in_junction() && (l.successors.is_empty() || l.predecessors.is_empty()))
            .count();
        Self {
            name: map.name.clone(),
            source: map.source.clone(),
            roads: map.road_count(),
            junctions: map.junction_count(),
            driving_lanes: map.lanes().len(),
            driving_km: map.driving_length_m() / 1000.0,
            repairs: map.repairs.iter().map(|r| r.to_string()).collect(),
            warnings_by_kind: map.warnings_by_kind(),
            largest_scc_share: map.largest_component_share(),
            spawn_points: spawns.len(),
            maneuvers,
            spawn_points_without_fork: without,
            junction_lanes_unlinked: unlinked,
            routes_found: random_routes(map, CHECK_ROUTES, CHECK_ROUTE_SEED).0,
            narrow_lanes: map
                .lanes()
                .iter()
                .filter_map(|l| {
                    // A lane may taper to nothing where it merges; one that is never
                    // wide enough, or negative anywhere, is a broken map.
                    let (min, max) = l.width_range_m();
                    (!(min >= 0.0 && max >= MIN_LANE_WIDTH_M)).then(|| {
                        format!(
                            "road {} lane {} ({min} to {max} m)",
                            l.road_od_id, l.od_lane_id
                        )
                    })
                })
                .collect(),
        }
    }

    /// Why the map cannot be used for evaluation; empty when it can.
    pub fn problems(&self) -> Vec<String> {
        let mut out = Vec::new();
        if self.spawn_points == 0 {
            out.push(
                "no spawn points: no off-junction driving lane is long enough to start on"
                    .to_owned(),
            );
        }
        if let Some(first) = self.narrow_lanes.first() {
            out.push(format!(
                "{} driving lanes are never {MIN_LANE_WIDTH_M} m wide or are negative somewhere (first: {first}): no car fits there",
                self.narrow_lanes.len()
            ));
        }
        if self.largest_scc_share < MIN_USABLE_SCC_SHARE {
            out.push(format!(
                "only {:.1} % of driving length is in one strongly connected component (need {:.0} %): most routes are impossible",
                100.0 * self.largest_scc_share,
                100.0 * MIN_USABLE_SCC_SHARE
            ));
        }
        out
    }
}

/// Plan `count` routes between random places on the driving lanes (uniform over
/// driving length, seeded; lane changes allowed) and count those found.
pub fn random_routes(map: &RoadMap, count: usize, seed: u64) -> (usize, usize) {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut cumulative = Vec::with_capacity(map.lanes().len());
    let mut total = 0.0;
    for lane in map.lanes() {
        total += lane.length_m();
        cumulative.push(total);
    }
    let pick = |rng: &mut ChaCha8Rng| {
        let u = rng.random_range(0.0..total);
        let i = cumulative
            .partition_point(|&c| c <= u)
            .min(cumulative.len() - 1);
        let lane = LaneIx(i as u32);
        let start = if i == 0 { 0.0 } else { cumulative[i - 1] };
        LanePoint {
            lane,
            s_m: (u - start).clamp(0.0, map.lane(lane).length_m()),
        }
    };
    let ok = (0..count)
        .filter(|_| {
            let (a, b) = (pick(&mut rng), pick(&mut rng));
            map.shortest_route(a, b, true).is_some()
        })
        .count();
    (ok, count)
}

impl std::fmt::Display for MapReport {
    /// The report as `towns check` prints it.
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let r = self;
        writeln!(f, "{} ({})", r.name, r.source)?;
        writeln!(
            f,
            "  roads {}  junctions {}  driving lanes {}  driving km {:.2}",
            r.roads, r.junctions, r.driving_lanes, r.driving_km
        )?;
        writeln!(
            f,
            "  largest strongly connected component: {:.2} % of driving length",
            100.0 * r.largest_scc_share
        )?;
        writeln!(
            f,
            "  random routes found: {}/{}",
            r.routes_found, CHECK_ROUTES
        )?;
        writeln!(
            f,
            "  spawn points {}  (without a fork within 80 m: {})",
            r.spawn_points, r.spawn_points_without_fork
        )?;
        writeln!(
            f,
            "  junction lanes without predecessor or successor: {}",
            r.junction_lanes_unlinked
        )?;
        let labels: Vec<String> = r
            .maneuvers
            .iter()
            .map(|(k, v)| format!("{k} {v}"))
            .collect();
        writeln!(
            f,
            "  maneuvers at the first fork: {}",
            if labels.is_empty() {
                "none".into()
            } else {
                labels.join(", ")
            }
        )?;
        if r.warnings_by_kind.is_empty() {
            writeln!(f, "  warnings: none")?;
        } else {
            let w: Vec<String> = r
                .warnings_by_kind
                .iter()
                .map(|(k, v)| format!("{k} x{v}"))
                .collect();
            writeln!(f, "  warnings: {}", w.join(", "))?;
        }
        if r.repairs.is_empty() {
            writeln!(f, "  repairs: none")?;
        } else {
            writeln!(f, "  repairs ({}):", r.repairs.len())?;
            for a in &r.repairs {
                writeln!(f, "    {a}")?;
            }
        }
        Ok(())
    }
}
