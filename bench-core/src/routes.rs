//! Deterministic route sets: how a protocol or a test gets "N routes with turns" from any
//! map without listing them by hand. Spawn points are spread evenly over the map's
//! spawn list; at each fork a route takes the maneuvers in rotation (left, right,
//! straight, with the rotation offset by the route's index) among those offered, so a
//! set includes turns of both kinds wherever the map has them.

use crate::map::{LaneIx, Maneuver, RoadMap, Route, SpawnPoint, SpawnRules};

/// One route of a set.
#[derive(Debug, Clone, PartialEq)]
pub struct RouteCase {
    /// Position in the set.
    pub index: usize,
    pub spawn: SpawnPoint,
    pub route: Route,
    /// The maneuver taken at each fork, in order.
    pub maneuvers: Vec<Maneuver>,
}

const ROTATION: [Maneuver; 3] = [Maneuver::Left, Maneuver::Right, Maneuver::Straight];

/// The route of `length_m` from `spawn` that takes, at its k-th fork, the first offered
/// maneuver of the rotation started at `phase + k`.
pub fn rotated_route(
    map: &RoadMap,
    spawn: &SpawnPoint,
    phase: usize,
    length_m: f64,
) -> Option<(Route, Vec<Maneuver>)> {
    let mut taken = Vec::new();
    let route = map
        .plan_route_with(spawn.at, length_m, |k, branches: &[(LaneIx, Maneuver)]| {
            let pick = (0..3)
                .map(|j| ROTATION[(phase + k + j) % 3])
                .find_map(|m| branches.iter().find(|(_, l)| *l == m))
                .or(branches.first())
                .copied()
                .expect("a fork has branches");
            taken.push(pick.1);
            Ok(pick.0)
        })
        .ok()?;
    Some((route, taken))
}

/// `count` routes of `length_m`, or fewer if the map does not have that many spawn points
/// with a route of that length. The same map always gives the same set.
pub fn route_set(map: &RoadMap, count: usize, length_m: f64) -> Vec<RouteCase> {
    let spawns = map.spawn_points(&SpawnRules::default());
    let n = spawns.len();
    let mut out: Vec<RouteCase> = Vec::new();
    if n == 0 || count == 0 {
        return out;
    }
    let mut used = vec![false; n];
    for i in 0..count {
        // Evenly spread starts; a start whose route dead-ends passes to the next free one.
        let first = i * n / count;
        for j in 0..n {
            let k = (first + j) % n;
            if used[k] {
                continue;
            }
            used[k] = true;
            if let Some((route, maneuvers)) = rotated_route(map, &spawns[k], i, length_m) {
                out.push(RouteCase {
                    index: out.len(),
                    spawn: spawns[k],
                    route,
                    maneuvers,
                });
                break;
            }
        }
    }
    out
}
