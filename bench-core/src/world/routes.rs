//! Deterministic route sets: how a protocol or a test gets "N routes with turns" from any
//! map without listing them by hand. Spawn points are spread evenly over the map's
//! spawn list; at each fork a route takes the maneuvers in rotation (left, right,
//! straight, with the rotation offset by the route's index) among those offered, so a
//! set includes turns of both kinds wherever the map has them.

use crate::world::map::{LaneIx, Maneuver, RoadMap, Route, SpawnPoint, SpawnRules};

/// One route of a set.
#[derive(Debug, Clone, PartialEq)]
pub struct RouteCase {
    /// Position in the set.
    pub index: usize,
    /// Where it starts.
    pub spawn: SpawnPoint,
    /// The planned route.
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

/// Whether a route's lane-centre path is continuous: consecutive 0.5 m samples at most
/// 1 m apart and turning at most 20 deg. Some real maps have lane sections whose
/// centrelines jump (CARLA Town03's road 847 by 6.5 m, as `xodr` evaluates it); a route
/// across one would charge the policy for the map's defect, so route sets avoid them.
pub fn is_continuous(map: &RoadMap, route: &Route) -> bool {
    let poses: Vec<_> = route
        .sample(map, 0.5)
        .iter()
        .map(|&p| map.pose_at(p))
        .collect();
    poses.windows(2).all(|w| {
        let gap = (w[1].position_m - w[0].position_m).norm();
        let turn = crate::geom::wrap_angle_rad(w[1].heading_rad - w[0].heading_rad).abs();
        gap <= 1.0 && turn <= 20f64.to_radians()
    })
}

/// `count` routes of `length_m`, or fewer if the map does not have that many spawn points
/// with a continuous route of that length. The same map always gives the same set.
pub fn route_set(map: &RoadMap, count: usize, length_m: f64) -> Vec<RouteCase> {
    route_set_with(map, count, |spawn, i| {
        rotated_route(map, spawn, i, length_m)
    })
}

/// Straight road a recovery base point needs ahead of it: the 5 s window and the 1 s
/// hold at the trial's 8.05 m/s is 48 m; 60 m leaves a margin.
pub const RECOVERY_STRAIGHT_M: f64 = 60.0;
/// How far the lane's heading may turn over that stretch.
pub const RECOVERY_MAX_TURN_DEG: f64 = 5.0;

/// Recovery base points: spread as [`route_set`] spreads its starts, but only at starts
/// whose route runs straight for [`RECOVERY_STRAIGHT_M`] (within
/// [`RECOVERY_MAX_TURN_DEG`]). A trial judges the car against the lane's heading; a base
/// point just before a turn would ask the car to hold a heading the lane leaves within the
/// window, which no driver can (the expert recovered 6 of 30 offsets at such a start).
pub fn recovery_set(map: &RoadMap, count: usize, length_m: f64) -> Vec<RouteCase> {
    route_set_with(map, count, |spawn, i| {
        rotated_route(map, spawn, i, length_m).filter(|(route, _)| {
            let poses: Vec<_> = route
                .sample(map, 1.0)
                .iter()
                .take(RECOVERY_STRAIGHT_M as usize + 1)
                .map(|&p| map.pose_at(p))
                .collect();
            let h0 = poses.first().map_or(0.0, |p| p.heading_rad);
            poses.len() > RECOVERY_STRAIGHT_M as usize
                && poses.iter().all(|p| {
                    crate::geom::wrap_angle_rad(p.heading_rad - h0).abs()
                        <= RECOVERY_MAX_TURN_DEG.to_radians()
                })
        })
    })
}

/// A free drive's starts: `count` spawn points spread as [`route_set`] spreads them, each
/// with the first-successor path of `length_m` from it (what the seed's waypoint walk
/// shows, and what the expert follows; a policy is not measured against it).
pub fn free_drive_set(map: &RoadMap, count: usize, length_m: f64) -> Vec<RouteCase> {
    route_set_with(map, count, |spawn, _| {
        let mut taken = Vec::new();
        let route = map
            .plan_route_with(spawn.at, length_m, |_, branches| {
                taken.push(branches[0].1);
                Ok(branches[0].0)
            })
            .ok()?;
        Some((route, taken))
    })
}

fn route_set_with(
    map: &RoadMap,
    count: usize,
    plan: impl Fn(&SpawnPoint, usize) -> Option<(Route, Vec<Maneuver>)>,
) -> Vec<RouteCase> {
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
            let found = plan(&spawns[k], i).filter(|(r, _)| is_continuous(map, r));
            if let Some((route, maneuvers)) = found {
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn recovery_base_points_lie_on_straight_road() {
        let (map, _) = crate::testutil::grid_town();
        let set = recovery_set(&map, 6, 120.0);
        assert_eq!(set.len(), 6, "the grid town has six straight starts");
        for case in &set {
            let poses: Vec<_> = case
                .route
                .sample(&map, 1.0)
                .iter()
                .map(|&p| map.pose_at(p))
                .collect();
            let h0 = poses[0].heading_rad;
            for p in &poses[..=RECOVERY_STRAIGHT_M as usize] {
                let turn = crate::geom::wrap_angle_rad(p.heading_rad - h0).abs();
                assert!(
                    turn <= RECOVERY_MAX_TURN_DEG.to_radians(),
                    "route {}: {turn}",
                    case.index
                );
            }
        }
        // A route set spreads its starts without that rule, and some turn within 60 m.
        let routes = route_set(&map, 12, 120.0);
        let turns_early = routes.iter().any(|c| {
            let poses: Vec<_> = c
                .route
                .sample(&map, 1.0)
                .iter()
                .take(61)
                .map(|&p| map.pose_at(p))
                .collect();
            poses.iter().any(|p| {
                crate::geom::wrap_angle_rad(p.heading_rad - poses[0].heading_rad).abs() > 0.2
            })
        });
        assert!(turns_early, "the rule is not vacuous on this town");
    }
}
