//! The route-following waypoint walk and the command it implies (contract v2's `route`
//! and `command`): the seed's walk, 2 m steps through the lane graph, except that at a
//! fork it takes the branch the planned route takes. Off the route, and past its end, it
//! takes first successors exactly as [`RoadMap::walk`] does, so where an episode has no
//! route of its own the two walks agree.

use super::{LaneIx, LanePoint, Maneuver, RoadMap, RoutePath};

/// A fork the walk passed and the branch it took.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ForkTaken {
    /// Distance along the walk from its start to the fork, metres.
    pub ahead_m: f64,
    /// The maneuver of the branch taken.
    pub maneuver: Maneuver,
}

/// A walk along the route: its points and the first fork it crossed, if any.
#[derive(Debug, Clone, PartialEq)]
pub struct RouteWalk {
    /// `count` lane points, `step_m` apart (the last repeated at a dead end).
    pub points: Vec<LanePoint>,
    /// The first fork ahead and the branch the walk took there.
    pub first_fork: Option<ForkTaken>,
    /// Where the walk started: the branch of the fork the vehicle is inside, if it is on
    /// a junction lane that one of several branches (none on an ordinary lane).
    pub inside_branch: Option<Maneuver>,
}

impl RoutePath {
    /// The position in `route.lanes` of `lane`: of its occurrences (a route may pass a
    /// lane twice) the one whose stretch lies nearest arc length `near_s_m`; `None` when
    /// the route does not use the lane.
    pub fn route_lane_index(&self, map: &RoadMap, lane: LaneIx, near_s_m: f64) -> Option<usize> {
        let mut start_s = -self.route.start_s_m;
        let mut best: Option<(f64, usize)> = None;
        for (k, &ix) in self.route.lanes.iter().enumerate() {
            let end_s = start_s + map.lane(ix).length_m();
            if ix == lane {
                let gap = if near_s_m < start_s {
                    start_s - near_s_m
                } else {
                    (near_s_m - end_s).max(0.0)
                };
                if best.is_none_or(|(g, _)| gap < g) {
                    best = Some((gap, k));
                }
            }
            start_s = end_s;
        }
        best.map(|(_, k)| k)
    }
}

impl RoadMap {
    /// `count` points `step_m` apart from `start`, following `path`'s lanes while the walk
    /// is on them (the occurrence nearest `route_s_m`), first successors elsewhere.
    pub fn route_walk(
        &self,
        path: &RoutePath,
        route_s_m: f64,
        start: LanePoint,
        count: usize,
        step_m: f64,
    ) -> RouteWalk {
        let lanes = &path.route.lanes;
        let mut on_route = path.route_lane_index(self, start.lane, route_s_m);
        let inside_branch = self.inside_branch(start.lane, on_route.map(|k| (&lanes[..], k)));
        let mut points = Vec::with_capacity(count);
        let mut first_fork = None;
        let mut at = start;
        let mut walked_m = 0.0;
        for k in 0..count {
            if k > 0 {
                let next = match on_route {
                    Some(r) => self.step_on_route(at, step_m, lanes, r, walked_m),
                    None => self.next(at, step_m).first().map(|&p| Step {
                        to: p,
                        route_ix: None,
                        fork: None,
                    }),
                };
                if let Some(step) = next {
                    // Off the route (or past its end) the seed's first-successor walk
                    // takes over, forks included.
                    let fork = step.fork.or_else(|| {
                        if on_route.is_some() {
                            None
                        } else {
                            self.fork_between(at, step_m, walked_m)
                        }
                    });
                    if first_fork.is_none() {
                        first_fork = fork;
                    }
                    on_route = step.route_ix;
                    at = step.to;
                }
                walked_m += step_m;
            }
            points.push(at);
        }
        RouteWalk {
            points,
            first_fork,
            inside_branch,
        }
    }

    /// One `step_m` step from `at` on route lane `r`: the route's next lane at each lane
    /// end where it is a successor, first successors once the route is left or ends.
    fn step_on_route(
        &self,
        at: LanePoint,
        step_m: f64,
        lanes: &[LaneIx],
        r: usize,
        walked_m: f64,
    ) -> Option<Step> {
        let (mut lane, mut s, mut r) = (at.lane, at.s_m + step_m, Some(r));
        let mut fork = None;
        let mut hops = 0;
        while s > self.lane(lane).length_m() {
            let here = self.lane(lane);
            let planned = r
                .and_then(|k| lanes.get(k + 1).map(|&n| (k + 1, n)))
                .filter(|(_, n)| here.successors.contains(n));
            let (next, next_r) = match planned {
                Some((k, n)) => (n, Some(k)),
                None => (*here.successors.first()?, None),
            };
            if here.successors.len() > 1 && fork.is_none() {
                let end = LanePoint {
                    lane,
                    s_m: here.length_m(),
                };
                let first = LanePoint {
                    lane: next,
                    s_m: 0.0,
                };
                fork = Some(ForkTaken {
                    ahead_m: walked_m + step_m - (s - here.length_m()),
                    maneuver: self.classify_branch(end, first).0,
                });
            }
            s -= here.length_m();
            lane = next;
            r = next_r;
            hops += 1;
            if hops > 1000 {
                return None;
            }
        }
        Some(Step {
            to: LanePoint { lane, s_m: s },
            route_ix: r,
            fork,
        })
    }

    /// The fork the first-successor walk crosses in one step from `at`, if any.
    fn fork_between(&self, at: LanePoint, step_m: f64, walked_m: f64) -> Option<ForkTaken> {
        let (mut lane, mut s) = (at.lane, at.s_m + step_m);
        for _ in 0..1000 {
            let here = self.lane(lane);
            if s <= here.length_m() {
                return None;
            }
            let &next = here.successors.first()?;
            if here.successors.len() > 1 {
                let end = LanePoint {
                    lane,
                    s_m: here.length_m(),
                };
                return Some(ForkTaken {
                    ahead_m: walked_m + step_m - (s - here.length_m()),
                    maneuver: self
                        .classify_branch(
                            end,
                            LanePoint {
                                lane: next,
                                s_m: 0.0,
                            },
                        )
                        .0,
                });
            }
            s -= here.length_m();
            lane = next;
        }
        None
    }

    /// The maneuver of the fork branch `lane` is, if it is a junction lane entered from a
    /// fork: the route's previous lane where the route is known, else its first
    /// predecessor that forks.
    fn inside_branch(&self, lane: LaneIx, route: Option<(&[LaneIx], usize)>) -> Option<Maneuver> {
        let here = self.lane(lane);
        if !here.in_junction() {
            return None;
        }
        let from = match route {
            Some((lanes, k)) if k > 0 => Some(lanes[k - 1]),
            _ => here
                .predecessors
                .iter()
                .copied()
                .find(|&p| self.lane(p).successors.len() > 1),
        }?;
        let pred = self.lane(from);
        if pred.successors.len() < 2 {
            return None;
        }
        let end = LanePoint {
            lane: from,
            s_m: pred.length_m(),
        };
        Some(self.classify_branch(end, LanePoint { lane, s_m: 0.0 }).0)
    }
}

struct Step {
    to: LanePoint,
    route_ix: Option<usize>,
    fork: Option<ForkTaken>,
}

#[cfg(test)]
mod tests {
    use std::sync::Arc;

    use super::*;
    use crate::contract::Command;
    use crate::contract::encode::command;

    fn east_lane(map: &RoadMap) -> LaneIx {
        let i = map
            .lanes()
            .iter()
            .position(|l| l.road_od_id == "1" && l.od_lane_id == -1)
            .unwrap();
        LaneIx(i as u32)
    }

    fn at(lane: LaneIx, s_m: f64) -> LanePoint {
        LanePoint { lane, s_m }
    }

    #[test]
    fn the_route_walk_takes_the_routes_branch_where_the_first_successor_does_not() {
        // Road 1's east lane ends at x = 88 in front of node 1, a T-junction offering
        // left and straight. Plan the branch that is NOT the first successor.
        let (map, _) = crate::testutil::grid_town();
        let east = east_lane(&map);
        let first = map.lane(east).successors[0];
        let start = at(east, 60.0);
        let (other, maneuver) = [Maneuver::Left, Maneuver::Straight]
            .into_iter()
            .map(|m| (map.plan_route(start, &[m], 80.0).unwrap(), m))
            .find(|(r, _)| r.lanes[1] != first)
            .expect("one branch is not the first successor");
        let path = Arc::new(RoutePath::new(&map, &other));
        let seed = map.walk(start, 25, 2.0);
        let walk = map.route_walk(&path, 0.0, start, 25, 2.0);
        assert_eq!(walk.points.len(), 25);
        assert_eq!(walk.points[0], seed[0]);
        let lanes_of = |w: &[LanePoint]| {
            let mut v: Vec<LaneIx> = w.iter().map(|p| p.lane).collect();
            v.dedup();
            v
        };
        assert_eq!(
            lanes_of(&walk.points)[..2],
            other.lanes[..2],
            "route's branch"
        );
        assert_eq!(
            lanes_of(&seed)[1],
            first,
            "the seed's walk takes the first successor"
        );
        // The fork is 16 m ahead: within the look-ahead, so the command announces it.
        let fork = walk.first_fork.unwrap();
        assert!((fork.ahead_m - 16.0).abs() < 1e-6, "{fork:?}");
        assert_eq!(fork.maneuver, maneuver);
        assert_eq!(command(&walk), Command::at_fork(maneuver));
        // With a route that IS the first-successor path, both walks agree point for point.
        let along = map.plan_route_with(start, 80.0, |_, b| Ok(b[0].0)).unwrap();
        let along = RoutePath::new(&map, &along);
        assert_eq!(map.route_walk(&along, 0.0, start, 25, 2.0).points, seed);
    }

    #[test]
    fn the_command_switches_before_a_turn_and_back_after_it() {
        let (map, _) = crate::testutil::grid_town();
        let east = east_lane(&map);
        let route = map
            .plan_route(at(east, 10.0), &[Maneuver::Left], 150.0)
            .unwrap();
        let path = RoutePath::new(&map, &route);
        let cmd = |lp: LanePoint, s: f64| command(&map.route_walk(&path, s, lp, 25, 2.0));
        // 66 m before the fork: beyond the 30 m look-ahead.
        assert_eq!(cmd(at(east, 10.0), 0.0), Command::FollowLane);
        // 20 m before it: left.
        assert_eq!(cmd(at(east, 56.0), 46.0), Command::Left);
        // Inside the junction's left-turn lane: still left.
        let turn = route.lanes[1];
        assert!(map.lane(turn).in_junction());
        assert_eq!(cmd(at(turn, 1.0), 67.0), Command::Left);
        // 10 m into the road after the turn (its next fork is ~66 m on): follow-lane.
        let after = route.lanes[2];
        let s_after = 66.0 + map.lane(turn).length_m() + 10.0;
        assert_eq!(cmd(at(after, 10.0), s_after), Command::FollowLane);
        // Off the route (the other branch), first successors and their own command.
        let other = map
            .lane(east)
            .successors
            .iter()
            .copied()
            .find(|&l| l != turn)
            .unwrap();
        let w = map.route_walk(&path, 67.0, at(other, 1.0), 25, 2.0);
        assert_eq!(w.points, map.walk(at(other, 1.0), 25, 2.0));
    }
}
