//! The episode monitor: evaluated every step from the world's state and events, never
//! from anything a policy produced. It measures progress along the route, errors from
//! the route's lane centres, whether the vehicle centre is on a driving lane, contact
//! starts with props, speed and distance driven. The metrics of an episode are computed
//! from what it accumulates; the policy cannot see or influence it except by driving.

use std::sync::Arc;

use crate::geom::{Point2, Pose2, wrap_angle_rad};
use crate::world::map::{RoadMap, RoutePath, Surface};
use crate::world::scene::PropKind;
use crate::world::sim::{StepEvents, Striker, VehicleCollision, VehicleState};

/// Below this speed a car counts towards "stuck" (the judge's rule), and a car ahead
/// counts as standing still (the monitor's "held up by traffic").
pub const STUCK_MPS: f64 = 0.5;

/// A route counts as done when the vehicle centre is this close to its end.
pub const ROUTE_DONE_M: f64 = 2.0;

/// What the monitor measured in one step.
#[derive(Debug, Clone, PartialEq)]
pub struct MonitorStep {
    /// Arc length of the route progressed, metres.
    pub progress_m: f64,
    /// Signed distance from the route's lane centre, positive to the left.
    pub route_e_y_m: f64,
    /// Heading error against the route, radians.
    pub route_e_psi_rad: f64,
    /// Whether the vehicle centre is on a driving lane.
    pub on_driving_lane: bool,
    /// The vehicle centre left the driving lanes this step.
    pub left_road: bool,
    /// Contact starts this step (prop index, kind).
    pub collisions: Vec<(usize, PropKind)>,
    /// Speed, m/s.
    pub speed_mps: f64,
    /// Contact starts with other vehicles this step.
    pub vehicle_collisions: Vec<VehicleCollision>,
    /// Traffic holds the car up: a stopped vehicle, or a junction other cars reserved,
    /// just ahead on the route (waiting there is not being stuck).
    pub held_up_by_traffic: bool,
}

/// Accumulates an episode's measurements.
#[derive(Debug, Clone)]
pub struct Monitor {
    path: Arc<RoutePath>,
    s_m: f64,
    e_y_m: f64,
    last_position: Point2,
    /// Steps observed.
    pub steps: u64,
    /// Distance the vehicle centre travelled, metres.
    pub distance_m: f64,
    /// Farthest arc length of the route reached, metres.
    pub progress_m: f64,
    /// Transitions off the driving lanes.
    pub off_road_events: u32,
    /// Steps off the driving lanes.
    pub off_road_steps: u64,
    /// Distance travelled in the steps that ended off the driving lanes, metres.
    pub off_road_m: f64,
    /// Contact starts (step, kind).
    pub collisions: Vec<(u64, PropKind)>,
    /// Contact starts with other vehicles (step, who struck).
    pub vehicle_collisions: Vec<(u64, Striker)>,
    /// Whether the vehicle centre is on a driving lane now.
    pub on_driving_lane: bool,
    /// The last step's measurements.
    pub last: Option<MonitorStep>,
}

impl Monitor {
    /// Start monitoring an episode whose vehicle starts at `start`.
    pub fn new(path: Arc<RoutePath>, map: &RoadMap, start: &Pose2) -> Self {
        let proj = path.project(&start.position_m, Some(0.0));
        let s = proj.s_m;
        Self {
            path,
            s_m: s,
            e_y_m: proj.e_y_m,
            last_position: start.position_m,
            steps: 0,
            distance_m: 0.0,
            progress_m: s,
            off_road_events: 0,
            off_road_steps: 0,
            off_road_m: 0.0,
            collisions: Vec::new(),
            vehicle_collisions: Vec::new(),
            on_driving_lane: map.surface_at(&start.position_m) == Surface::Driving,
            last: None,
        }
    }

    /// The route measured against.
    pub fn path(&self) -> &Arc<RoutePath> {
        &self.path
    }

    /// Arc length along the route of the vehicle's current projection.
    pub fn route_s_m(&self) -> f64 {
        self.s_m
    }

    /// Signed distance of the vehicle from the route at [`Self::route_s_m`], positive to
    /// the left.
    pub fn route_e_y_m(&self) -> f64 {
        self.e_y_m
    }

    /// The route is done when its end is within [`ROUTE_DONE_M`].
    pub fn route_done(&self) -> bool {
        self.progress_m >= self.path.length_m() - ROUTE_DONE_M
    }

    /// Share of the route progressed, in [0, 1].
    pub fn route_completion(&self) -> f64 {
        let len = self.path.length_m();
        if len <= 0.0 {
            1.0
        } else {
            (self.progress_m / len).clamp(0.0, 1.0)
        }
    }

    /// Measure one step. Progress only grows: driving backwards does not undo it, and
    /// the projection cannot jump ahead past a stretch the car did not drive.
    pub fn observe(
        &mut self,
        map: &RoadMap,
        state: &VehicleState,
        events: &StepEvents,
    ) -> MonitorStep {
        let p = state.pose.position_m;
        self.steps += 1;
        let step_m = (p - self.last_position).norm();
        self.distance_m += step_m;
        self.last_position = p;
        let proj = self.path.project(&p, Some(self.s_m));
        self.s_m = proj.s_m;
        self.e_y_m = proj.e_y_m;
        self.progress_m = self.progress_m.max(proj.s_m);
        let route_heading = self.path.pose_at(proj.s_m).heading_rad;
        let on = map.surface_at(&p) == Surface::Driving;
        let left_road = self.on_driving_lane && !on;
        if left_road {
            self.off_road_events += 1;
        }
        if !on {
            self.off_road_steps += 1;
            self.off_road_m += step_m;
        }
        self.on_driving_lane = on;
        for &(_, kind) in &events.collisions {
            self.collisions.push((self.steps, kind));
        }
        for c in &events.vehicle_collisions {
            self.vehicle_collisions.push((self.steps, c.striker));
        }
        let step = MonitorStep {
            progress_m: self.progress_m,
            route_e_y_m: proj.e_y_m,
            route_e_psi_rad: wrap_angle_rad(state.pose.heading_rad - route_heading),
            on_driving_lane: on,
            left_road,
            collisions: events.collisions.clone(),
            speed_mps: state.speed_mps,
            vehicle_collisions: events.vehicle_collisions.clone(),
            held_up_by_traffic: false,
        };
        self.last = Some(step.clone());
        step
    }

    /// Re-anchor after a safety driver put the car back at `pose` on the route.
    pub fn reset_to(&mut self, map: &RoadMap, pose: &Pose2) {
        let proj = self.path.project(&pose.position_m, Some(self.s_m));
        (self.s_m, self.e_y_m) = (proj.s_m, proj.e_y_m);
        self.last_position = pose.position_m;
        self.on_driving_lane = map.surface_at(&pose.position_m) == Surface::Driving;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geom::{Frame3, Pose2, Vector2};
    use crate::world::map::{LaneIx, LanePoint, Maneuver, Route};

    /// The grid town's road 1, east lane: centre y = -1.75, from x = 12 to x = 88.
    fn east_route(map: &RoadMap, length_m: f64) -> Route {
        let i = map
            .lanes()
            .iter()
            .position(|l| l.road_od_id == "1" && l.od_lane_id == -1)
            .unwrap();
        let start = LanePoint {
            lane: LaneIx(i as u32),
            s_m: 8.0,
        };
        map.plan_route(start, &[Maneuver::Straight], length_m)
            .unwrap()
    }

    fn state(x: f64, y: f64) -> VehicleState {
        let pose = Pose2::new(x, y, 0.0);
        VehicleState {
            pose,
            frame: Frame3::level(&pose, 0.0),
            velocity_mps: Vector2::new(8.0, 0.0),
            acceleration_mps2: Vector2::zeros(),
            yaw_rate_rad_s: 0.0,
            speed_mps: 8.0,
        }
    }

    #[test]
    fn route_path_projects_with_signed_lateral_error() {
        let (map, _) = crate::testutil::grid_town();
        let path = RoutePath::new(&map, &east_route(&map, 60.0));
        assert!((path.length_m() - 60.0).abs() < 0.05, "{}", path.length_m());
        // Route starts at x = 20 (8 m into the lane at x = 12).
        let p = path.project(&Point2::new(50.0, -1.25), None);
        assert!(
            (p.s_m - 30.0).abs() < 1e-6 && (p.e_y_m - 0.5).abs() < 1e-6,
            "{p:?}"
        );
        let q = path.project(&Point2::new(50.0, -2.75), Some(29.0));
        assert!((q.e_y_m + 1.0).abs() < 1e-6, "right of travel is negative");
        let pose = path.pose_at(10.0);
        assert!((pose.position_m.x - 30.0).abs() < 1e-6 && pose.heading_rad.abs() < 1e-6);
        assert!(
            path.max_curvature(0.0, 60.0) < 1e-6,
            "a straight has no curvature"
        );
    }

    #[test]
    fn counts_progress_distance_off_road_events_and_collisions() {
        let (map, _) = crate::testutil::grid_town();
        let path = Arc::new(RoutePath::new(&map, &east_route(&map, 60.0)));
        let mut m = Monitor::new(path, &map, &Pose2::new(20.0, -1.75, 0.0));
        let none = StepEvents::default();
        let hit = StepEvents {
            collisions: vec![(3, PropKind::Pole)],
            ..StepEvents::default()
        };
        // y = -6.5 lies beyond the 2 m sidewalk: off every lane.
        let track = [
            (25.0, -1.75),
            (30.0, -6.5),
            (35.0, -6.5),
            (40.0, -1.75),
            (45.0, -6.5),
            (40.0, -1.75),
        ];
        let mut steps = Vec::new();
        for (k, &(x, y)) in track.iter().enumerate() {
            let ev = if k == 3 { &hit } else { &none };
            steps.push(m.observe(&map, &state(x, y), ev));
        }
        assert_eq!(
            m.off_road_events, 2,
            "two departures from the driving lanes"
        );
        assert_eq!(m.off_road_steps, 3);
        let diagonal = (4.75f64 * 4.75 + 25.0).sqrt();
        assert!(
            (m.off_road_m - (5.0 + 2.0 * diagonal)).abs() < 1e-6,
            "two diagonals out and the straight beside the road: {}",
            m.off_road_m
        );
        assert!(steps[1].left_road && !steps[2].left_road && steps[4].left_road);
        assert_eq!(m.collisions, vec![(4, PropKind::Pole)]);
        assert!(
            (m.progress_m - 25.0).abs() < 1e-6,
            "backing up keeps progress: {}",
            m.progress_m
        );
        // Two 5 m straights and four diagonals of (5, 4.75) m.
        let distance = 10.0 + 4.0 * (4.75f64 * 4.75 + 25.0).sqrt();
        assert!(
            (m.distance_m - distance).abs() < 1e-6,
            "{} vs {distance}",
            m.distance_m
        );
        assert!((m.route_completion() - 25.0 / 60.0).abs() < 1e-3);
        assert!((steps[1].route_e_y_m + 4.75).abs() < 1e-6);
        assert!(!m.route_done());
    }
}
