//! A route as the monitor and the expert measure it: a dense polyline of lane-centre
//! points with travel headings and cumulative arc length.

use crate::geom::{Point2, Pose2, Vector2, wrap_angle_rad};

use super::{LanePoint, RoadMap, Route};

/// Spacing of the dense route polyline.
pub const ROUTE_STEP_M: f64 = 0.5;
/// How far along the route, either way, a step may move the projection.
const SEARCH_BACK_M: f64 = 5.0;
const SEARCH_AHEAD_M: f64 = 15.0;

/// A route as a dense polyline of lane-centre points with travel headings and
/// cumulative arc length: what progress and route errors are measured against.
#[derive(Debug, Clone)]
pub struct RoutePath {
    /// The planned route.
    pub route: Route,
    /// Lane-centre points every [`ROUTE_STEP_M`].
    pub points: Vec<Point2>,
    /// Travel heading at each point.
    pub headings_rad: Vec<f64>,
    /// The lane point of each point.
    pub lane_points: Vec<LanePoint>,
    /// Cumulative arc length at each point, metres.
    pub cum_s_m: Vec<f64>,
    /// Each lane of the route with the route arc length of its entry, metres (negative
    /// for a first lane the route starts inside).
    pub lane_entries_m: Vec<(super::LaneIx, f64)>,
}

/// Where a position lies relative to the route.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RouteProjection {
    /// Arc length along the route of the closest point.
    pub s_m: f64,
    /// Signed distance from the route centreline, positive to the LEFT of travel.
    pub e_y_m: f64,
    /// Index of the polyline segment holding the closest point.
    pub segment: usize,
}

impl RoutePath {
    /// The dense polyline of `route`.
    pub fn new(map: &RoadMap, route: &Route) -> Self {
        let lane_points = route.sample(map, ROUTE_STEP_M);
        let mut points = Vec::with_capacity(lane_points.len());
        let mut headings = Vec::with_capacity(lane_points.len());
        let mut cum = Vec::with_capacity(lane_points.len());
        let mut kept = Vec::with_capacity(lane_points.len());
        for lp in &lane_points {
            let pose = map.pose_at(*lp);
            // Lane joins repeat a point; the polyline keeps one.
            if let Some(last) = points.last() {
                let gap: Vector2 = pose.position_m - *last;
                if gap.norm() < 1e-3 {
                    continue;
                }
            }
            let s = match points.last() {
                Some(last) => {
                    let gap: Vector2 = pose.position_m - *last;
                    cum.last().copied().unwrap_or(0.0) + gap.norm()
                }
                None => 0.0,
            };
            points.push(pose.position_m);
            headings.push(pose.heading_rad);
            cum.push(s);
            kept.push(*lp);
        }
        let mut lane_entries_m: Vec<(super::LaneIx, f64)> = Vec::new();
        for (lp, s) in kept.iter().zip(&cum) {
            if lane_entries_m.last().is_none_or(|e| e.0 != lp.lane) {
                lane_entries_m.push((lp.lane, s - lp.s_m));
            }
        }
        Self {
            route: route.clone(),
            points,
            headings_rad: headings,
            lane_points: kept,
            cum_s_m: cum,
            lane_entries_m,
        }
    }

    /// The route's lanes from arc length `s_m` on, up to `horizon_m` ahead, with the
    /// distance from `s_m` to each lane's entry (negative for the lane `s_m` is on).
    pub fn lanes_ahead(&self, s_m: f64, horizon_m: f64) -> Vec<(super::LaneIx, f64)> {
        let len = |k: usize| {
            self.lane_entries_m
                .get(k + 1)
                .map_or(f64::INFINITY, |next| next.1)
        };
        self.lane_entries_m
            .iter()
            .enumerate()
            .filter(|&(k, e)| len(k) > s_m && e.1 - s_m < horizon_m)
            .map(|(_, e)| (e.0, e.1 - s_m))
            .collect()
    }

    /// The route's length along the polyline, metres.
    pub fn length_m(&self) -> f64 {
        self.cum_s_m.last().copied().unwrap_or(0.0)
    }

    /// Project `p` onto the route, searching near `hint_s_m` (or everywhere if `None`).
    pub fn project(&self, p: &Point2, hint_s_m: Option<f64>) -> RouteProjection {
        let n = self.points.len();
        if n < 2 {
            return RouteProjection {
                s_m: 0.0,
                e_y_m: self.points.first().map_or(0.0, |q| (p - q).norm()),
                segment: 0,
            };
        }
        let (lo, hi) = match hint_s_m {
            Some(s) => (
                self.segment_at(s - SEARCH_BACK_M),
                (self.segment_at(s + SEARCH_AHEAD_M) + 1).min(n - 1),
            ),
            None => (0, n - 1),
        };
        let mut best = (f64::INFINITY, 0.0, 0.0, lo);
        for i in lo..hi.max(lo + 1).min(n - 1) {
            let (a, b) = (self.points[i], self.points[i + 1]);
            let ab: Vector2 = b - a;
            let len = ab.norm();
            let t = ((p - a).dot(&ab) / (len * len)).clamp(0.0, 1.0);
            let d: Vector2 = p - (a + ab * t);
            let dist = d.norm();
            if dist < best.0 {
                let lateral = (ab.x * d.y - ab.y * d.x) / len;
                best = (dist, self.cum_s_m[i] + t * len, lateral, i);
            }
        }
        RouteProjection {
            s_m: best.1,
            e_y_m: best.2,
            segment: best.3,
        }
    }

    /// The lane point of the route at arc length `s_m` (clamped to the route).
    pub fn lane_point_at(&self, s_m: f64) -> LanePoint {
        let i = self.segment_at(s_m);
        let Some(&here) = self.lane_points.get(i) else {
            return LanePoint {
                lane: self
                    .route
                    .lanes
                    .first()
                    .copied()
                    .unwrap_or(super::LaneIx(0)),
                s_m: self.route.start_s_m,
            };
        };
        let ahead = (s_m - self.cum_s_m[i]).max(0.0);
        // Within a segment that crosses a lane join, stay on the segment's own lane.
        LanePoint {
            lane: here.lane,
            s_m: here.s_m + ahead.min(ROUTE_STEP_M),
        }
    }

    /// Index of the segment containing arc length `s_m` (clamped).
    pub fn segment_at(&self, s_m: f64) -> usize {
        let i = self
            .cum_s_m
            .partition_point(|&c| c <= s_m)
            .saturating_sub(1);
        i.min(self.points.len().saturating_sub(2))
    }

    /// Point and heading at arc length `s_m` (clamped to the route).
    pub fn pose_at(&self, s_m: f64) -> Pose2 {
        let i = self.segment_at(s_m);
        if self.points.len() < 2 {
            return Pose2 {
                position_m: self.points.first().copied().unwrap_or(Point2::origin()),
                heading_rad: self.headings_rad.first().copied().unwrap_or(0.0),
            };
        }
        let (a, b) = (self.points[i], self.points[i + 1]);
        let seg = self.cum_s_m[i + 1] - self.cum_s_m[i];
        let t = ((s_m - self.cum_s_m[i]) / seg).clamp(0.0, 1.0);
        let h0 = self.headings_rad[i];
        let dh = wrap_angle_rad(self.headings_rad[i + 1] - h0);
        Pose2 {
            position_m: a + (b - a) * t,
            heading_rad: wrap_angle_rad(h0 + dh * t),
        }
    }

    /// The largest curvature magnitude (1/m) between `from_s_m` and `to_s_m`, from the
    /// heading change over each ~2 m stretch.
    pub fn max_curvature(&self, from_s_m: f64, to_s_m: f64) -> f64 {
        let mut worst: f64 = 0.0;
        let mut s = from_s_m.max(0.0);
        let end = to_s_m.min(self.length_m());
        const SPAN_M: f64 = 2.0;
        while s + SPAN_M <= end {
            let dh =
                wrap_angle_rad(self.pose_at(s + SPAN_M).heading_rad - self.pose_at(s).heading_rad);
            worst = worst.max(dh.abs() / SPAN_M);
            s += 1.0;
        }
        worst
    }
}
