//! Per-step lane queries: pose on a lane, projection and lane errors, `next(d)` with every
//! branch, the paper's waypoint walk, heading-aware nearest waypoint, the surface under a
//! point, and a lane tracker that follows the lane graph through junctions.

use super::{DrivingLane, LaneIx, LanePoint, RoadMap};
use crate::geom::{Point2, Pose2, Vector2, heading_of, wrap_angle_rad};

/// A point projected onto one lane's centreline, in travel order.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LaneProjection {
    /// Arc length of the closest centreline point, metres.
    pub s_m: f64,
    /// Signed distance from the centreline, positive to the LEFT of travel.
    pub lateral_m: f64,
    /// Distance to the nearest centreline point.
    pub distance_m: f64,
    /// How far the point lies past the lane's exit (> 0) or before its entry (< 0),
    /// measured along the end tangent; 0 when it projects inside the lane.
    pub beyond_m: f64,
}

/// Errors of a pose relative to a lane, in the internal frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LaneErrors {
    /// The lane point the pose projects to.
    pub at: LanePoint,
    /// Lateral error, positive when the vehicle is LEFT of the lane centre.
    pub e_y_m: f64,
    /// Heading error wrap(vehicle - lane), positive when the vehicle points left of the lane.
    pub e_psi_rad: f64,
}

/// What lies under a point.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Surface {
    /// Inside a lane of type `driving`.
    Driving,
    /// On the road, in a lane of another type (its OpenDRIVE type name).
    NonDriving(&'static str),
    /// Not on any lane.
    OffRoad,
}

/// Cost of a lane for a pose: distance plus a heading penalty (up to 8 m when opposed),
/// so that overlapping junction lanes and opposite-direction lanes are told apart.
fn heading_cost(distance_m: f64, heading_error_rad: f64) -> f64 {
    distance_m + 4.0 * (1.0 - heading_error_rad.cos())
}

fn project_segment(lane: &DrivingLane, seg: usize, p: &Point2) -> (f64, f64, f64) {
    let (a, b) = (lane.points[seg], lane.points[seg + 1]);
    let ab: Vector2 = b - a;
    let len2 = ab.norm_squared();
    let t = if len2 > 1e-18 {
        ((p - a).dot(&ab) / len2).clamp(0.0, 1.0)
    } else {
        0.0
    };
    let closest = a + ab * t;
    let d = p - closest;
    let dir = if len2 > 1e-18 {
        ab / len2.sqrt()
    } else {
        lane.tangents[seg]
    };
    let lateral = dir.x * d.y - dir.y * d.x;
    let s = lane.cum_s[seg] + t * len2.sqrt();
    (s, lateral, d.norm())
}

impl RoadMap {
    /// Position and travel heading at a lane point (s clamped to the lane).
    pub fn pose_at(&self, at: LanePoint) -> Pose2 {
        let lane = self.lane(at.lane);
        let (i, t) = lane.locate(at.s_m);
        let p = lane.points[i] + (lane.points[i + 1] - lane.points[i]) * t;
        let tangent = lane.tangents[i] * (1.0 - t) + lane.tangents[i + 1] * t;
        Pose2 {
            position_m: p,
            heading_rad: heading_of(&tangent),
        }
    }

    /// Project onto a lane, searching only segments within `window_m` of `hint_s_m`
    /// when given (the tracker's hot path), else the whole lane.
    pub fn project(&self, ix: LaneIx, p: &Point2, hint: Option<(f64, f64)>) -> LaneProjection {
        let lane = self.lane(ix);
        let n = lane.points.len() - 1;
        let (first, last) = match hint {
            Some((s, window)) => (
                lane.cum_s
                    .partition_point(|&c| c < s - window)
                    .saturating_sub(1),
                lane.cum_s.partition_point(|&c| c <= s + window).min(n),
            ),
            None => (0, n),
        };
        let mut best = (0.0, 0.0, f64::INFINITY);
        for seg in first..last.max(first + 1) {
            let cand = project_segment(lane, seg, p);
            if cand.2 < best.2 {
                best = cand;
            }
        }
        let (s, lateral, distance) = best;
        let len = lane.length_m();
        let beyond = if s >= len - 1e-9 {
            (p - lane.points[n]).dot(&lane.tangents[n]).max(0.0)
        } else if s <= 1e-9 {
            (p - lane.points[0]).dot(&lane.tangents[0]).min(0.0)
        } else {
            0.0
        };
        LaneProjection {
            s_m: s,
            lateral_m: lateral,
            distance_m: distance,
            beyond_m: beyond,
        }
    }

    /// Lateral and heading error of `pose` against lane `ix`.
    pub fn lane_errors(&self, ix: LaneIx, pose: &Pose2) -> LaneErrors {
        self.errors_from(ix, pose, self.project(ix, &pose.position_m, None))
    }

    fn errors_from(&self, ix: LaneIx, pose: &Pose2, proj: LaneProjection) -> LaneErrors {
        let at = LanePoint {
            lane: ix,
            s_m: proj.s_m,
        };
        let lane_heading = self.pose_at(at).heading_rad;
        LaneErrors {
            at,
            e_y_m: proj.lateral_m,
            e_psi_rad: wrap_angle_rad(pose.heading_rad - lane_heading),
        }
    }

    /// Every lane point `distance_m` further along the lane graph, one per branch, in
    /// successor order (CARLA's `waypoint.next(d)`). Branches that dead-end are dropped.
    pub fn next(&self, from: LanePoint, distance_m: f64) -> Vec<LanePoint> {
        let mut out: Vec<LanePoint> = Vec::new();
        if !distance_m.is_finite() || distance_m < 0.0 {
            return out;
        }
        let mut stack = vec![(from.lane, from.s_m + distance_m)];
        let mut budget = 10_000;
        while let Some((ix, s)) = stack.pop() {
            budget -= 1;
            if budget == 0 {
                break;
            }
            let lane = self.lane(ix);
            let len = lane.length_m();
            if s <= len {
                let p = LanePoint { lane: ix, s_m: s };
                if !out.iter().any(|q| q.lane == ix && (q.s_m - s).abs() < 1e-6) {
                    out.push(p);
                }
                continue;
            }
            for &succ in lane.successors.iter().rev() {
                stack.push((succ, s - len));
            }
        }
        out
    }

    /// The paper's waypoint walk: `count` points `step_m` apart starting at `start`,
    /// taking the FIRST successor at every branch; repeats the last point at a dead end.
    pub fn walk(&self, start: LanePoint, count: usize, step_m: f64) -> Vec<LanePoint> {
        let mut out = Vec::with_capacity(count);
        let mut at = start;
        for k in 0..count {
            if k > 0
                && let Some(&n) = self.next(at, step_m).first()
            {
                at = n;
            }
            out.push(at);
        }
        out
    }

    /// The lane point nearest `pose` within `radius_m`, preferring lanes that point the
    /// way the pose does.
    pub fn nearest_waypoint(&self, pose: &Pose2, radius_m: f64) -> Option<LanePoint> {
        let mut best: Option<(f64, LanePoint)> = None;
        for (ix, seg) in self.grid.candidates(&pose.position_m, radius_m) {
            let lane = self.lane(ix);
            let (s, _, d) = project_segment(lane, seg as usize, &pose.position_m);
            if d > radius_m {
                continue;
            }
            let at = LanePoint { lane: ix, s_m: s };
            let cost = heading_cost(d, pose.heading_rad - self.pose_at(at).heading_rad);
            // Ties go to the lower lane index, so the answer is deterministic.
            let better = match best {
                None => true,
                Some((c, b)) => cost < c - 1e-9 || ((cost - c).abs() <= 1e-9 && ix < b.lane),
            };
            if better {
                best = Some((cost, at));
            }
        }
        best.map(|(_, at)| at)
    }

    /// Distance from `p` to the edge of the nearest driving lane (0 inside one), if one
    /// lies within `radius_m`.
    pub fn driving_clearance(&self, p: &Point2, radius_m: f64) -> Option<f64> {
        let mut best: Option<f64> = None;
        for (ix, seg) in self.grid.candidates(p, radius_m) {
            let lane = self.lane(ix);
            let (s, _, d) = project_segment(lane, seg as usize, p);
            let gap = (d - 0.5 * lane.width_at(s)).max(0.0);
            best = Some(best.map_or(gap, |b| b.min(gap)));
        }
        best.filter(|g| *g <= radius_m)
    }

    /// Every driving lane whose corridor, widened by `pad_m` on each side, contains `p`,
    /// with where `p` projects on it (lanes by index, each once): what a vehicle of half
    /// width `pad_m` centred at `p` overlaps. Traffic asks it where the ego is.
    pub fn lanes_under(&self, p: &Point2, pad_m: f64) -> Vec<(LaneIx, f64)> {
        let mut out: Vec<(LaneIx, f64, f64)> = Vec::new();
        for (ix, seg) in self.grid.candidates(p, pad_m) {
            let lane = self.lane(ix);
            let (s, _, d) = project_segment(lane, seg as usize, p);
            if d > 0.5 * lane.width_at(s) + pad_m {
                continue;
            }
            match out.iter_mut().find(|o| o.0 == ix) {
                Some(o) if d < o.2 => (o.1, o.2) = (s, d),
                Some(_) => {}
                None => out.push((ix, s, d)),
            }
        }
        out.sort_by_key(|o| o.0);
        out.into_iter().map(|(ix, s, _)| (ix, s)).collect()
    }

    /// What is under `p`: a driving lane, another lane type, or nothing.
    pub fn surface_at(&self, p: &Point2) -> Surface {
        for (ix, seg) in self.grid.candidates(p, 0.0) {
            let lane = self.lane(ix);
            let (s, _, d) = project_segment(lane, seg as usize, p);
            if d <= 0.5 * lane.width_at(s) {
                return Surface::Driving;
            }
        }
        let q = xodr::Point::new(p.x as f32, p.y as f32, 0.0);
        // `lane_position` answers with the nearest lane of any type however far away,
        // so check that the point lies within that lane's width.
        let Some(lane) = self
            .net
            .lane_position(q)
            .and_then(|at| self.net.lane(at.lane))
        else {
            return Surface::OffRoad;
        };
        let proj = lane.center.project(q);
        let inside = proj.offset.abs() <= 0.5 * lane.width_at(proj.s) + 1e-3;
        // A driving lane here means the grid found the point just outside it.
        if inside && lane.kind != xodr::LaneType::Driving {
            Surface::NonDriving(lane.kind.as_str())
        } else {
            Surface::OffRoad
        }
    }
}

/// Follows the lane a vehicle is in through the lane graph, so that inside junctions it
/// stays on the connecting lane the vehicle entered rather than jumping to whichever
/// overlapping lane happens to be nearest.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LaneTracker {
    /// The lane point the vehicle is on now.
    pub at: LanePoint,
}

/// Beyond this distance from the tracked lane, the tracker searches afresh.
const LOST_M: f64 = 8.0;
const SEARCH_WINDOW_M: f64 = 6.0;

impl LaneTracker {
    /// Start tracking at the nearest heading-compatible lane; None far from every lane.
    pub fn acquire(map: &RoadMap, pose: &Pose2) -> Option<Self> {
        map.nearest_waypoint(pose, 2.0 * LOST_M)
            .map(|at| Self { at })
    }

    /// Start tracking at a known lane point (a spawn point or a route start).
    pub fn at(at: LanePoint) -> Self {
        Self { at }
    }

    /// Move the tracked lane along with `pose` and return its lane errors.
    pub fn update(&mut self, map: &RoadMap, pose: &Pose2) -> LaneErrors {
        let p = &pose.position_m;
        let ix = self.at.lane;
        let proj = map.project(ix, p, Some((self.at.s_m, SEARCH_WINDOW_M)));
        let (ix, proj) = follow_ends(map, pose, ix, proj);
        let (mut ix, mut proj) = rechoose_in_junction(map, pose, ix, proj);
        // Drifted across into a same-direction neighbour: a lane change.
        if proj.lateral_m.abs() > 0.5 * map.lane(ix).width_at(proj.s_m)
            && let Some((n, np, _)) = cheapest(map, pose, &map.lane(ix).neighbors)
            && np.distance_m < proj.distance_m
        {
            ix = n;
            proj = np;
        }
        if proj.distance_m > LOST_M
            && let Some(at) = map.nearest_waypoint(pose, 2.0 * LOST_M)
        {
            ix = at.lane;
            proj = map.project(ix, p, None);
        }
        let errors = map.errors_from(ix, pose, proj);
        self.at = errors.at;
        errors
    }
}

/// How badly lane `ix` fits `pose`: its distance (beyond an end counting too) and heading
/// error as [`heading_cost`] weighs them, with the projection.
fn lane_cost(map: &RoadMap, pose: &Pose2, ix: LaneIx) -> (f64, LaneProjection) {
    let proj = map.project(ix, &pose.position_m, None);
    let at = LanePoint {
        lane: ix,
        s_m: proj.s_m,
    };
    let heading = map.pose_at(at).heading_rad;
    (
        heading_cost(
            proj.distance_m + proj.beyond_m.abs(),
            pose.heading_rad - heading,
        ),
        proj,
    )
}

/// The candidate lane that fits `pose` best, with its projection and cost.
fn cheapest(
    map: &RoadMap,
    pose: &Pose2,
    cands: &[LaneIx],
) -> Option<(LaneIx, LaneProjection, f64)> {
    cands
        .iter()
        .map(|&ix| {
            let (c, proj) = lane_cost(map, pose, ix);
            (ix, proj, c)
        })
        .min_by(|a, b| a.2.total_cmp(&b.2))
}

/// Off an end of lane `ix`: follow the graph (several steps for very short lanes).
fn follow_ends(
    map: &RoadMap,
    pose: &Pose2,
    mut ix: LaneIx,
    mut proj: LaneProjection,
) -> (LaneIx, LaneProjection) {
    for _ in 0..8 {
        let lane = map.lane(ix);
        let next = if proj.beyond_m > 0.0 {
            cheapest(map, pose, &lane.successors)
        } else if proj.beyond_m < 0.0 {
            cheapest(map, pose, &lane.predecessors)
        } else {
            None
        };
        match next {
            Some((n, np, _)) => {
                ix = n;
                proj = np;
            }
            None => break,
        }
    }
    (ix, proj)
}

/// Inside a junction, re-choose among the siblings that share our entry, which all start
/// at the same point and only diverge further in.
fn rechoose_in_junction(
    map: &RoadMap,
    pose: &Pose2,
    ix: LaneIx,
    proj: LaneProjection,
) -> (LaneIx, LaneProjection) {
    let lane = map.lane(ix);
    if !lane.in_junction() {
        return (ix, proj);
    }
    let mut siblings: Vec<LaneIx> = Vec::new();
    for &pred in &lane.predecessors {
        for &s in &map.lane(pred).successors {
            if !siblings.contains(&s) {
                siblings.push(s);
            }
        }
    }
    let (mine, _) = lane_cost(map, pose, ix);
    match cheapest(map, pose, &siblings) {
        Some((n, np, c)) if c < mine - 0.2 => (n, np),
        _ => (ix, proj),
    }
}
