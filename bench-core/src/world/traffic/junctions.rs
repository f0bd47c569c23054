//! The junction rule: junction lanes reserved first come first served against the lanes
//! they come close to, with room at the exit, and what the ego must yield to; and merges
//! outside junctions.

use std::collections::BTreeMap;

use super::{EgoView, Holder, LOOKAHEAD_M, Path, STOP_LINE_M, Traffic, TrafficVehicle};
use crate::geom::Point2;
use crate::world::map::{LaneIx, LanePoint, RoadMap};

impl Traffic {
    /// Where car `j` stands along `path` when it heads for a merge on the path from
    /// another lane and is nearer the merge than the vehicle (`me`; ties go to the lower
    /// index): the merge's distance less `j`'s distance to it, as if it were already on
    /// the path (a lane with several predecessors outside a junction, e.g. a motorway
    /// on-ramp; junctions are reserved instead). Infinity when it is not such a car.
    pub(super) fn merging_ahead(&self, path: &Path, me: Option<usize>, j: usize) -> f64 {
        let map = self.map();
        let mut best = f64::INFINITY;
        for k in 1..path.len() {
            let (merge, off) = path[k];
            let preds = &map.lane(merge).predecessors;
            if off <= 0.0
                || off > LOOKAHEAD_M
                || preds.len() < 2
                || self.junction_of[merge.0 as usize].is_some()
            {
                continue;
            }
            for (l, s) in self.body_lanes(j) {
                // From a junction the reservation orders the cars; here only true merges.
                if l == path[k - 1].0
                    || !preds.contains(&l)
                    || self.junction_of[l.0 as usize].is_some()
                {
                    continue;
                }
                let to_merge = map.lane(l).length_m() - s;
                let first = to_merge < off || (to_merge == off && me.is_none_or(|m| j < m));
                if to_merge >= 0.0 && first {
                    best = best.min(off - to_merge);
                }
            }
        }
        best
    }

    /// Where a vehicle following `route_ahead` (half length `half_length_m`) must stop for
    /// the next junction it has not entered, when cars hold lanes its lanes there touch:
    /// the distance from its front bumper to the stop line, m. A vehicle already past the
    /// line goes on (it would stop inside the junction).
    pub fn yield_point(&self, route_ahead: &Path, half_length_m: f64) -> Option<f64> {
        let k = route_ahead
            .iter()
            .position(|&(l, off)| off >= 0.0 && self.junction_of[l.0 as usize].is_some())?;
        let j = self.junction_of[route_ahead[k].0.0 as usize];
        let entered = k > 0 && self.junction_of[route_ahead[k - 1].0.0 as usize] == j;
        let stop_m = route_ahead[k].1 - half_length_m - STOP_LINE_M;
        let blocked = route_ahead[k..]
            .iter()
            .take_while(|(l, _)| self.junction_of[l.0 as usize] == j)
            .any(|&(l, _)| self.blocked_for_ego(l));
        (!entered && blocked && stop_m > -0.5).then_some(stop_m)
    }

    /// Whether a car holds a junction lane that `lane` conflicts with: the ego must not
    /// enter `lane` now.
    pub fn blocked_for_ego(&self, lane: LaneIx) -> bool {
        self.conflicts[lane.0 as usize]
            .iter()
            .any(|c| matches!(self.holders.get(c), Some(Holder::Car(_))))
    }

    /// The next junction ahead on `path` that `who` has not reserved: the distance to its
    /// first lane's entry, that lane's index in `path`, and the junction lanes from there.
    pub(super) fn next_junction(
        &self,
        path: &Path,
        who: Holder,
    ) -> Option<(f64, usize, Vec<LaneIx>)> {
        let k = path.iter().position(|&(l, off)| {
            off >= 0.0
                && self.junction_of[l.0 as usize].is_some()
                && self.holders.get(&l) != Some(&who)
        })?;
        let j = self.junction_of[path[k].0.0 as usize];
        let lanes = path[k..]
            .iter()
            .take_while(|(l, _)| self.junction_of[l.0 as usize] == j)
            .map(|(l, _)| *l)
            .collect();
        Some((path[k].1, k, lanes))
    }

    /// Whether `who` may reserve `lanes`: no lane they touch is held by another, and (for
    /// a car in reactive traffic) the ego is on none of them.
    pub(super) fn grantable(&self, lanes: &[LaneIx], who: Holder, ego_lanes: &[LaneIx]) -> bool {
        lanes.iter().all(|l| {
            self.conflicts[l.0 as usize].iter().all(|c| {
                self.holders.get(c).is_none_or(|h| *h == who)
                    && (who == Holder::Ego || !ego_lanes.contains(c))
            })
        })
    }

    /// Whether the lane after the junction lanes starting at `path[k]` has room for a car.
    pub(super) fn exit_has_room(&self, path: &Path, k: usize, me: usize) -> bool {
        let j = self.junction_of[path[k].0.0 as usize];
        let Some(&(exit, _)) = path[k..]
            .iter()
            .find(|(l, _)| self.junction_of[l.0 as usize] != j)
        else {
            return true;
        };
        let v = &self.cfg.vehicle;
        (0..self.cars.len()).all(|c| {
            c == me
                || self.body_lanes(c).all(|(l, s)| {
                    l != exit || s - 0.5 * v.length_m > v.length_m + v.min_gap_m + 1.0
                })
        })
    }

    /// Forget reservations whose holder has left them (or, for the ego, no longer heads
    /// for them).
    pub(super) fn release(
        &mut self,
        paths: &[Vec<(LaneIx, f64)>],
        ego: Option<&EgoView>,
        ego_lanes: &[LaneIx],
    ) {
        let half = self.half_length();
        let keep: Vec<bool> = self
            .holders
            .iter()
            .map(|(&lane, h)| {
                let len = self.map().lane(lane).length_m();
                match *h {
                    // Held while the lane's exit is ahead of the car's rear.
                    Holder::Car(i) => paths[i]
                        .iter()
                        .any(|&(l, off)| l == lane && off + len > -half),
                    Holder::Ego => {
                        ego_lanes.contains(&lane)
                            || ego.is_some_and(|e| {
                                e.route_ahead.iter().any(|&(l, off)| {
                                    l == lane
                                        && off + len > -e.half_length_m
                                        && off
                                            < request_m(&self.cfg.vehicle, e.speed_mps)
                                                + e.half_length_m
                                })
                            })
                    }
                }
            })
            .collect();
        let mut k = keep.into_iter();
        self.holders.retain(|_, _| k.next().unwrap_or(false));
    }
}

pub(super) fn rank(h: Holder) -> usize {
    match h {
        Holder::Ego => 0,
        Holder::Car(i) => i + 1,
    }
}

/// How far before a junction a vehicle at `speed_mps` asks for it: its comfortable
/// stopping distance and a margin, metres.
pub(super) fn request_m(v: &TrafficVehicle, speed_mps: f64) -> f64 {
    speed_mps * speed_mps / (2.0 * v.comfortable_decel_mps2) + 2.0 * v.min_gap_m + 4.0
}

/// For every junction lane, the lanes of the same junction whose centrelines come within
/// `clearance_m` of it (two cars on them could touch): sampled every 0.5 m.
pub(super) fn junction_conflicts(
    map: &RoadMap,
    junction_of: &[Option<u32>],
    clearance_m: f64,
) -> Vec<Vec<LaneIx>> {
    let samples: Vec<Vec<Point2>> = map
        .lanes()
        .iter()
        .enumerate()
        .map(|(i, l)| {
            if junction_of[i].is_none() {
                return Vec::new();
            }
            let n = (l.length_m() / 0.5).ceil().max(1.0) as usize;
            (0..=n)
                .map(|k| {
                    let s_m = l.length_m() * k as f64 / n as f64;
                    map.pose_at(LanePoint {
                        lane: LaneIx(i as u32),
                        s_m,
                    })
                    .position_m
                })
                .collect()
        })
        .collect();
    let mut by_junction: BTreeMap<u32, Vec<usize>> = BTreeMap::new();
    for (i, j) in junction_of.iter().enumerate() {
        if let Some(j) = j {
            by_junction.entry(*j).or_default().push(i);
        }
    }
    let mut out = vec![Vec::new(); junction_of.len()];
    for lanes in by_junction.values() {
        for &a in lanes {
            for &b in lanes {
                let near = samples[a]
                    .iter()
                    .any(|p| samples[b].iter().any(|q| (p - q).norm() < clearance_m));
                if a == b || near {
                    out[a].push(LaneIx(b as u32));
                }
            }
        }
    }
    out
}
