//! The lane graph: strongly connected components, shortest routes with lane ids
//! (Dijkstra over driving-lane successors; `xodr::route` gives points only), and routes
//! described by maneuvers ("from spawn 12, turn left at the first junction, go 400 m").

use std::cmp::Reverse;
use std::collections::BinaryHeap;

use super::spawn::Maneuver;
use super::{LaneIx, LanePoint, RoadMap};

/// A drivable path through the lane graph: `lanes[0]` from `start_s_m` to the last
/// lane's `end_s_m`, each lane a successor (or, where allowed, a same-direction
/// neighbour) of the one before.
#[derive(Debug, Clone, PartialEq)]
pub struct Route {
    /// The lanes in travel order.
    pub lanes: Vec<LaneIx>,
    /// Where on the first lane the route starts, metres.
    pub start_s_m: f64,
    /// Where on the last lane it ends, metres.
    pub end_s_m: f64,
    /// Its length, metres.
    pub length_m: f64,
}

/// Why a route cannot be planned.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum RouteError {
    /// A fork on the way does not offer the maneuver asked for.
    #[error("no {wanted} branch at junction {junction} (the fork offers {offered})")]
    ManeuverUnavailable {
        /// The maneuver asked for.
        wanted: Maneuver,
        /// Which fork along the route (0 = the first).
        junction: usize,
        /// The maneuvers it offers.
        offered: String,
    },
    /// The lanes end before the route is long enough.
    #[error("the lane graph dead-ends after {driven_m:.0} m of the requested {wanted_m:.0} m")]
    DeadEnd {
        /// Metres driven before the end.
        driven_m: f64,
        /// Metres asked for.
        wanted_m: f64,
    },
}

impl Route {
    /// Points every `step_m` along the route, for drawing and progress.
    pub fn sample(&self, map: &RoadMap, step_m: f64) -> Vec<LanePoint> {
        let mut out = Vec::new();
        for (k, &ix) in self.lanes.iter().enumerate() {
            let len = map.lane(ix).length_m();
            let from = if k == 0 { self.start_s_m } else { 0.0 };
            let to = if k + 1 == self.lanes.len() {
                self.end_s_m
            } else {
                len
            };
            let mut s = from;
            while s < to {
                out.push(LanePoint { lane: ix, s_m: s });
                s += step_m;
            }
        }
        if let Some(&last) = self.lanes.last() {
            out.push(LanePoint {
                lane: last,
                s_m: self.end_s_m,
            });
        }
        out
    }
}

impl RoadMap {
    /// Strongly connected components of the driving-lane graph (Tarjan, iterative) with
    /// successor and lane-change edges, each a list of lanes; largest total length first.
    pub fn strongly_connected_components(&self) -> Vec<Vec<LaneIx>> {
        let n = self.lanes().len();
        let mut index = vec![usize::MAX; n];
        let mut low = vec![0usize; n];
        let mut on_stack = vec![false; n];
        let mut stack: Vec<usize> = Vec::new();
        let mut comps: Vec<Vec<LaneIx>> = Vec::new();
        let mut counter = 0;
        for root in 0..n {
            if index[root] != usize::MAX {
                continue;
            }
            let mut work: Vec<(usize, usize)> = vec![(root, 0)];
            while let Some(&mut (v, ref mut child)) = work.last_mut() {
                if *child == 0 && index[v] == usize::MAX {
                    index[v] = counter;
                    low[v] = counter;
                    counter += 1;
                    stack.push(v);
                    on_stack[v] = true;
                }
                let lane = &self.lanes()[v];
                let edges = lane.successors.len() + lane.neighbors.len();
                if *child < edges {
                    let w = lane
                        .successors
                        .iter()
                        .chain(&lane.neighbors)
                        .nth(*child)
                        .expect("in range")
                        .0 as usize;
                    *child += 1;
                    if index[w] == usize::MAX {
                        work.push((w, 0));
                    } else if on_stack[w] {
                        low[v] = low[v].min(index[w]);
                    }
                    continue;
                }
                work.pop();
                if let Some(&(parent, _)) = work.last() {
                    low[parent] = low[parent].min(low[v]);
                }
                if low[v] == index[v] {
                    let mut comp = Vec::new();
                    while let Some(w) = stack.pop() {
                        on_stack[w] = false;
                        comp.push(LaneIx(w as u32));
                        if w == v {
                            break;
                        }
                    }
                    comp.sort();
                    comps.push(comp);
                }
            }
        }
        let length = |c: &Vec<LaneIx>| -> f64 { c.iter().map(|&l| self.lane(l).length_m()).sum() };
        comps.sort_by(|a, b| length(b).total_cmp(&length(a)).then(a[0].cmp(&b[0])));
        comps
    }

    /// Share of driving length inside the largest strongly connected component, in [0, 1].
    pub fn largest_component_share(&self) -> f64 {
        let total = self.driving_length_m();
        let comps = self.strongly_connected_components();
        let largest: f64 = comps
            .first()
            .map(|c| c.iter().map(|&l| self.lane(l).length_m()).sum())
            .unwrap_or(0.0);
        if total > 0.0 { largest / total } else { 0.0 }
    }

    /// The shortest route from `from` to `to` along lane successors and, when
    /// `lane_changes` is set, lane changes into same-direction neighbours at a cost of
    /// [`LANE_CHANGE_PENALTY_M`] (a change enters the neighbour at its start, so the
    /// length of such a route is approximate).
    pub fn shortest_route(
        &self,
        from: LanePoint,
        to: LanePoint,
        lane_changes: bool,
    ) -> Option<Route> {
        if from.lane == to.lane && to.s_m >= from.s_m {
            return Some(Route {
                lanes: vec![from.lane],
                start_s_m: from.s_m,
                end_s_m: to.s_m,
                length_m: to.s_m - from.s_m,
            });
        }
        let n = self.lanes().len();
        // dist[l] = metres driven when ENTERING lane l (at s = 0).
        let mut dist = vec![f64::INFINITY; n];
        let mut prev = vec![u32::MAX; n];
        let mut heap = BinaryHeap::new();
        let first_exit = self.lane(from.lane).length_m() - from.s_m;
        let edges = |l: LaneIx, exit: f64, entry: f64| {
            let lane = self.lane(l);
            let changes = if lane_changes {
                lane.neighbors.as_slice()
            } else {
                &[]
            };
            lane.successors.iter().map(move |&n| (n, exit)).chain(
                changes
                    .iter()
                    .map(move |&n| (n, entry + LANE_CHANGE_PENALTY_M)),
            )
        };
        for (next, d) in edges(from.lane, first_exit, 0.0) {
            let i = next.0 as usize;
            if d < dist[i] {
                dist[i] = d;
                prev[i] = from.lane.0;
                heap.push(Reverse((ordered(d), next.0)));
            }
        }
        while let Some(Reverse((d, l))) = heap.pop() {
            let li = l as usize;
            if d > ordered(dist[li]) {
                continue; // a stale entry
            }
            let d = dist[li];
            if l == to.lane.0 {
                break;
            }
            let exit = d + self.lane(LaneIx(l)).length_m();
            for (next, nd) in edges(LaneIx(l), exit, d) {
                let i = next.0 as usize;
                if nd < dist[i] - 1e-9 {
                    dist[i] = nd;
                    prev[i] = l;
                    heap.push(Reverse((ordered(nd), next.0)));
                }
            }
        }
        let target = to.lane.0 as usize;
        if !dist[target].is_finite() {
            return None;
        }
        let mut lanes = walk_back(&prev, from.lane, to.lane, n)?;
        lanes.reverse();
        Some(Route {
            lanes,
            start_s_m: from.s_m,
            end_s_m: to.s_m,
            length_m: dist[target] + to.s_m,
        })
    }

    /// A route of `length_m` from `start` that takes `maneuvers[k]` at the k-th junction
    /// fork it meets and goes straight (or the first branch, if there is no straight one)
    /// after the list runs out.
    pub fn plan_route(
        &self,
        start: LanePoint,
        maneuvers: &[Maneuver],
        length_m: f64,
    ) -> Result<Route, RouteError> {
        self.plan_route_with(start, length_m, |fork, branches| {
            let wanted = maneuvers.get(fork).copied();
            let chosen = match wanted {
                Some(m) => branches.iter().find(|(_, l)| *l == m),
                None => branches
                    .iter()
                    .find(|(_, l)| *l == Maneuver::Straight)
                    .or(branches.first()),
            };
            chosen
                .map(|(b, _)| *b)
                .ok_or_else(|| RouteError::ManeuverUnavailable {
                    wanted: wanted.unwrap_or(Maneuver::Straight),
                    junction: fork + 1,
                    offered: branches
                        .iter()
                        .map(|(_, l)| l.to_string())
                        .collect::<Vec<_>>()
                        .join("+"),
                })
        })
    }

    /// A route of `length_m` from `start` along the lane graph; at the k-th fork (counted
    /// from 0) `choose(k, branches)` picks one of the labelled successor lanes.
    pub fn plan_route_with(
        &self,
        start: LanePoint,
        length_m: f64,
        mut choose: impl FnMut(usize, &[(LaneIx, Maneuver)]) -> Result<LaneIx, RouteError>,
    ) -> Result<Route, RouteError> {
        let mut lanes = vec![start.lane];
        let mut driven = self.lane(start.lane).length_m() - start.s_m;
        let mut forks = 0;
        while driven < length_m {
            let &last = lanes.last().expect("non-empty");
            let succ = &self.lane(last).successors;
            let next = match succ.len() {
                0 => {
                    return Err(RouteError::DeadEnd {
                        driven_m: driven,
                        wanted_m: length_m,
                    });
                }
                1 => succ[0],
                _ => {
                    let end = LanePoint {
                        lane: last,
                        s_m: self.lane(last).length_m(),
                    };
                    let labelled: Vec<(LaneIx, Maneuver)> = succ
                        .iter()
                        .map(|&b| {
                            (
                                b,
                                self.classify_branch(end, LanePoint { lane: b, s_m: 0.0 }).0,
                            )
                        })
                        .collect();
                    let chosen = choose(forks, &labelled)?;
                    forks += 1;
                    chosen
                }
            };
            lanes.push(next);
            driven += self.lane(next).length_m();
        }
        let &last = lanes.last().expect("non-empty");
        let overshoot = driven - length_m;
        let end_s = if lanes.len() == 1 {
            start.s_m + length_m
        } else {
            self.lane(last).length_m() - overshoot
        };
        Ok(Route {
            lanes,
            start_s_m: start.s_m,
            end_s_m: end_s,
            length_m,
        })
    }
}

/// What a lane change costs a route, as `xodr::route` charges it.
pub const LANE_CHANGE_PENALTY_M: f64 = 30.0;

/// Non-negative distances as integer micrometres, so the heap orders them totally.
fn ordered(d_m: f64) -> u64 {
    (d_m * 1e6).round() as u64
}

/// The lanes from `from` to `to` (last first) along the search's `prev` links; None if
/// the walk does not reach `from` within `n + 1` lanes.
fn walk_back(prev: &[u32], from: LaneIx, to: LaneIx, n: usize) -> Option<Vec<LaneIx>> {
    let mut lanes = vec![to];
    let mut at = to.0 as usize;
    // Walk back until we reach the start lane (which may also be the target lane,
    // reached again round a loop).
    loop {
        let p = prev[at];
        lanes.push(LaneIx(p));
        if p == from.0 {
            break;
        }
        at = p as usize;
        if lanes.len() > n + 1 {
            return None;
        }
    }
    Some(lanes)
}
