//! Other vehicles that drive the town: N cars per episode, placed from the episode's seed,
//! following the lane graph at IDM speeds ([`idm`]), choosing a branch at every fork from
//! their own seeded draws, with one rule at junctions that keeps them from colliding with
//! each other or locking up.
//!
//! A car drives its lane's centreline (kinematic: its pose is the lane pose at its arc
//! length, so it neither drifts nor oversteers; CARLA's Traffic Manager also tracks lane
//! centres, with a PID that roadtest does not need). Speed is IDM on the nearest car ahead
//! along its own path of lanes — the same lane, or a lane its path continues into — or,
//! when the traffic is `reactive`, the ego when the ego is on that path (nuPlan's CLS-R;
//! not reactive: CLS-NR, the ego is ignored).
//!
//! Junctions are reserved whole, first come first served: a car within its stopping
//! distance of a junction asks for it; it is granted when nobody holds it, the lane after
//! the junction has room for the car (so a holder can always leave, and holders never wait
//! on each other in a cycle) and, when reactive, the ego is not inside it. Requests are
//! settled nearest first. A car without the junction treats its entry as a stopped car. The
//! ego takes part when reactive: it requests the junctions of its route like a car
//! ([`Holder::Ego`]), and the expert never enters a junction a car holds.
//!
//! Everything is decided from the state at the start of a step and applied together, in
//! car order, so a step is a pure function of the state: the same episode gives the same
//! traffic on any worker.

mod contacts;
pub mod idm;
mod junctions;

use std::collections::{BTreeMap, VecDeque};
use std::sync::Arc;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::geom::{Point2, Pose2};
use crate::world::map::{LaneIx, LanePoint, RoadMap};
use crate::world::scene::{PropBox, Scene};
use crate::world::sim::STEP_S;
pub use contacts::boxes_overlap;
pub use idm::TrafficVehicle;
use junctions::{junction_conflicts, rank, request_m};

/// How far ahead a car looks for its leader and the next junction, metres.
pub const LOOKAHEAD_M: f64 = 80.0;
/// Where a car waiting for a junction stops: this far before its entry, metres.
pub const STOP_LINE_M: f64 = 1.0;
/// No car is placed closer than this to the ego's start, metres.
pub const EGO_CLEARANCE_M: f64 = 30.0;
/// Height of a car body's bottom above the ground, metres.
pub const BODY_BOTTOM_M: f64 = 0.25;

/// What traffic an episode has.
#[derive(Debug, Clone, PartialEq)]
pub struct TrafficConfig {
    /// Cars to place (fewer if the map has no room).
    pub count: usize,
    /// Whether cars brake for the ego and yield junctions it holds.
    pub reactive: bool,
    /// The cars' IDM parameters and body.
    pub vehicle: TrafficVehicle,
}

/// What the traffic sees of the ego each step.
#[derive(Debug, Clone, PartialEq)]
pub struct EgoView {
    /// Where the ego is.
    pub pose: Pose2,
    /// Its speed, m/s.
    pub speed_mps: f64,
    /// Half its body length and width, m.
    pub half_length_m: f64,
    /// Half its body width, m.
    pub half_width_m: f64,
    /// The lanes of its route from where it is, with the distance from the ego to each
    /// lane's entry (negative for the lane it is on), metres.
    pub route_ahead: Vec<(LaneIx, f64)>,
}

/// A lane under a point of the ego's body.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EgoOnLane {
    /// The lane.
    pub lane: LaneIx,
    /// Arc length of the point on it, m.
    pub s_m: f64,
    /// How far the point lies ahead of the ego's rear bumper, m.
    pub to_rear_m: f64,
}

impl EgoView {
    /// The lanes under the ego's body, sampled at its rear bumper, centre and front
    /// bumper on its axis, each widened by half its width.
    pub fn under(&self, map: &RoadMap) -> Vec<EgoOnLane> {
        let mut out = Vec::new();
        for along in [-self.half_length_m, 0.0, self.half_length_m] {
            let p = self.pose.from_local(along, 0.0);
            for (lane, s_m) in map.lanes_under(&p, self.half_width_m) {
                out.push(EgoOnLane {
                    lane,
                    s_m,
                    to_rear_m: along + self.half_length_m,
                });
            }
        }
        out
    }
}

/// Who holds a junction.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Holder {
    /// Car `i`.
    Car(usize),
    /// The ego.
    Ego,
}

/// One car.
#[derive(Debug, Clone)]
pub struct Car {
    /// The lanes its body is on, then the lanes it will take: a lane stays until the car's
    /// rear has left it.
    path: VecDeque<LaneIx>,
    /// Arc length of its centre from `path[0]`'s entry, metres (beyond that lane's end
    /// while its rear is still on it).
    s_m: f64,
    /// The lane point of its centre.
    pub centre: LanePoint,
    /// Speed, m/s.
    pub speed_mps: f64,
    /// Where it is.
    pub pose: Pose2,
    rng: ChaCha8Rng,
}

/// The nearest thing ahead on a path.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Leader {
    /// Bumper-to-bumper gap, metres.
    pub gap_m: f64,
    /// Its speed along the path, m/s.
    pub speed_mps: f64,
    /// Which car (None: the ego, or a junction entry).
    pub car: Option<usize>,
}

/// The other vehicles of one episode.
#[derive(Clone)]
pub struct Traffic {
    scene: Arc<Scene>,
    cfg: TrafficConfig,
    cars: Vec<Car>,
    /// The junction of each lane (a dense id), None outside junctions.
    junction_of: Vec<Option<u32>>,
    /// For each junction lane, the lanes of its junction a car on it could touch (itself
    /// included); empty outside junctions.
    conflicts: Vec<Vec<LaneIx>>,
    /// Reserved junction lanes.
    holders: BTreeMap<LaneIx, Holder>,
    /// Contact starts between two cars so far (the junction rule should keep it 0).
    pub car_car_contacts: u64,
    touching: Vec<(usize, usize)>,
}

/// A path of lanes with the distance from the vehicle's centre to each lane's entry.
type Path = [(LaneIx, f64)];

impl Traffic {
    /// Place `cfg.count` cars on `scene`'s driving lanes outside junctions, from `seed`,
    /// none within [`EGO_CLEARANCE_M`] of `ego_start` and none closer to another than a
    /// standstill queue allows. They start at rest.
    pub fn new(scene: Arc<Scene>, cfg: TrafficConfig, seed: u64, ego_start: &Point2) -> Self {
        let map = &scene.map;
        let mut ids: BTreeMap<&str, u32> = BTreeMap::new();
        let junction_of: Vec<Option<u32>> = map
            .lanes()
            .iter()
            .map(|l| {
                l.junction_od_id.as_deref().map(|j| {
                    let n = ids.len() as u32;
                    *ids.entry(j).or_insert(n)
                })
            })
            .collect();
        let conflicts = junction_conflicts(map, &junction_of, cfg.vehicle.width_m + 0.6);
        let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x7aff_1c00);
        let v = &cfg.vehicle;
        let spacing_m = v.length_m + 2.0 * v.min_gap_m + 2.0;
        let candidates: Vec<(LaneIx, f64)> = map
            .lanes()
            .iter()
            .enumerate()
            // Not on a lane that ends (a tapering lane of a motorway: a car stopped at its
            // end would stick into the next lane).
            .filter(|(_, l)| {
                !l.in_junction() && !l.successors.is_empty() && l.length_m() > v.length_m + 1.0
            })
            .map(|(i, l)| (LaneIx(i as u32), l.length_m()))
            .collect();
        let total_m: f64 = candidates.iter().map(|c| c.1).sum();
        let mut cars: Vec<Car> = Vec::new();
        for _ in 0..cfg.count.saturating_mul(50) {
            if cars.len() >= cfg.count || total_m <= 0.0 {
                break;
            }
            // A point uniform over the candidate lanes' length.
            let mut at = rng.random_range(0.0..total_m);
            let &(lane, len) = candidates
                .iter()
                .find(|c| {
                    at -= c.1;
                    at < 0.0
                })
                .unwrap_or(candidates.last().expect("candidates"));
            let s_m = rng.random_range(0.5 * v.length_m..=len - 0.5 * v.length_m);
            let centre = LanePoint { lane, s_m };
            let pose = map.pose_at(centre);
            let free = (pose.position_m - ego_start).norm() >= EGO_CLEARANCE_M
                && cars
                    .iter()
                    .all(|c| (c.pose.position_m - pose.position_m).norm() >= spacing_m);
            if free {
                cars.push(Car::at(centre, 0.0, pose, rng.random()));
            }
        }
        let mut t = Self {
            scene,
            cfg,
            cars,
            junction_of,
            conflicts,
            holders: BTreeMap::new(),
            car_car_contacts: 0,
            touching: Vec::new(),
        };
        for i in 0..t.cars.len() {
            t.extend_path(i);
        }
        t
    }

    /// Cars at the given lane points and speeds instead of drawn ones (hand-built scenes).
    pub fn with_cars(
        scene: Arc<Scene>,
        cfg: TrafficConfig,
        seed: u64,
        at: &[(LanePoint, f64)],
    ) -> Self {
        let none = TrafficConfig {
            count: 0,
            ..cfg.clone()
        };
        let mut t = Self::new(scene, none, seed, &Point2::origin());
        t.cfg = cfg;
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        for &(centre, speed_mps) in at {
            let pose = t.map().pose_at(centre);
            t.cars.push(Car::at(centre, speed_mps, pose, rng.random()));
            t.extend_path(t.cars.len() - 1);
        }
        t
    }

    /// The cars.
    pub fn cars(&self) -> &[Car] {
        &self.cars
    }

    /// The configuration.
    pub fn config(&self) -> &TrafficConfig {
        &self.cfg
    }

    /// Who reserved junction lane `lane` (None: free, or not a junction lane).
    pub fn holder_of(&self, lane: LaneIx) -> Option<Holder> {
        self.holders.get(&lane).copied()
    }

    /// The reserved junction lanes and who holds each.
    pub fn reservations(&self) -> impl Iterator<Item = (LaneIx, Holder)> + '_ {
        self.holders.iter().map(|(l, h)| (*l, *h))
    }

    /// The cars' bodies as boxes, for the sensors: a colour per car from a small palette.
    pub fn boxes(&self) -> Vec<PropBox> {
        let v = &self.cfg.vehicle;
        self.cars
            .iter()
            .enumerate()
            .map(|(i, c)| PropBox {
                center_m: c.pose.position_m,
                heading_rad: c.pose.heading_rad,
                half_length_m: 0.5 * v.length_m,
                half_width_m: 0.5 * v.width_m,
                bottom_m: BODY_BOTTOM_M,
                top_m: BODY_BOTTOM_M + v.height_m,
                rgb: PALETTE[i % PALETTE.len()],
            })
            .collect()
    }

    fn map(&self) -> &RoadMap {
        &self.scene.map
    }

    fn half_length(&self) -> f64 {
        0.5 * self.cfg.vehicle.length_m
    }

    /// Keep a car's path [`LOOKAHEAD_M`] ahead of it, choosing a successor at every fork.
    fn extend_path(&mut self, i: usize) {
        let map = &self.scene.map;
        let car = &mut self.cars[i];
        let mut ahead = car
            .path
            .iter()
            .map(|&l| map.lane(l).length_m())
            .sum::<f64>()
            - car.s_m;
        while ahead < LOOKAHEAD_M {
            let last = *car.path.back().expect("a path has a lane");
            let all = &map.lane(last).successors;
            if all.is_empty() {
                break;
            }
            // Lanes that lead on, where there are such: a lane that ends is a dead end.
            let on: Vec<LaneIx> = all
                .iter()
                .copied()
                .filter(|&l| !map.lane(l).successors.is_empty())
                .collect();
            let next = if on.is_empty() { all } else { &on };
            let pick = next[car.rng.random_range(0..next.len())];
            ahead += map.lane(pick).length_m();
            car.path.push_back(pick);
        }
    }

    /// Car `i`'s path: its lanes with the distance from its centre to each entry.
    fn path_of(&self, i: usize) -> Vec<(LaneIx, f64)> {
        let car = &self.cars[i];
        let mut off = -car.s_m;
        car.path
            .iter()
            .map(|&l| {
                let o = (l, off);
                off += self.map().lane(l).length_m();
                o
            })
            .collect()
    }

    /// The lanes car `j`'s body is on, with its centre's arc length along each (beyond
    /// the lane's ends where the centre is on the next or previous one).
    fn body_lanes(&self, j: usize) -> impl Iterator<Item = (LaneIx, f64)> + '_ {
        let car = &self.cars[j];
        let half = self.half_length();
        let mut entry = 0.0;
        car.path.iter().map_while(move |&l| {
            let len = self.map().lane(l).length_m();
            let here = (entry < car.s_m + half).then_some((l, car.s_m - entry));
            entry += len;
            here
        })
    }

    /// The nearest car ahead along `path` from a body of half length `half_length_m`,
    /// other than `me`: any car whose body is on a lane of the path ahead.
    pub fn car_ahead(&self, path: &Path, half_length_m: f64, me: Option<usize>) -> Option<Leader> {
        let half_car = self.half_length();
        let mut best: Option<Leader> = None;
        for j in 0..self.cars.len() {
            if Some(j) == me {
                continue;
            }
            let on_path = self
                .body_lanes(j)
                .filter_map(|(l, s)| {
                    path.iter()
                        .find(|(p, off)| *p == l && off + s > 0.0)
                        .map(|(_, off)| off + s)
                })
                .fold(f64::INFINITY, f64::min);
            let d = on_path.min(self.merging_ahead(path, me, j));
            if d > LOOKAHEAD_M {
                continue;
            }
            let gap_m = d - half_length_m - half_car;
            if best.is_none_or(|b| gap_m < b.gap_m) {
                best = Some(Leader {
                    gap_m,
                    speed_mps: self.cars[j].speed_mps,
                    car: Some(j),
                });
            }
        }
        best
    }

    /// The ego as a leader on `path`, when its body overlaps one of the path's lanes
    /// ahead. `under`: the lanes under the ego's rear, centre and front, with the arc length
    /// of that point and its distance behind the front bumper... as [`EgoView::under`].
    fn ego_ahead(
        &self,
        path: &Path,
        half_length_m: f64,
        ego: &EgoView,
        under: &[EgoOnLane],
    ) -> Option<Leader> {
        let mut best: Option<Leader> = None;
        for u in under {
            let Some(&(_, off)) = path
                .iter()
                .find(|(l, off)| *l == u.lane && off + u.s_m > 0.0)
            else {
                continue;
            };
            let heading = self
                .map()
                .pose_at(LanePoint {
                    lane: u.lane,
                    s_m: u.s_m,
                })
                .heading_rad;
            let along = ego.speed_mps * (ego.pose.heading_rad - heading).cos();
            // The gap to the ego's rear bumper as this point places it.
            let gap_m = off + u.s_m - half_length_m - u.to_rear_m;
            if best.is_none_or(|b| gap_m < b.gap_m) {
                best = Some(Leader {
                    gap_m,
                    speed_mps: along.max(0.0),
                    car: None,
                });
            }
        }
        best
    }

    /// Advance the traffic one step. `ego`: where the ego is (reactive traffic reacts).
    pub fn step(&mut self, ego: Option<&EgoView>) {
        let ego = ego.filter(|_| self.cfg.reactive);
        let v = self.cfg.vehicle.clone();
        let half = self.half_length();
        let paths: Vec<Vec<(LaneIx, f64)>> =
            (0..self.cars.len()).map(|i| self.path_of(i)).collect();
        let under: Vec<EgoOnLane> = ego.map(|e| e.under(self.map())).unwrap_or_default();
        let mut ego_lanes: Vec<LaneIx> = under
            .iter()
            .map(|u| u.lane)
            .filter(|l| self.junction_of[l.0 as usize].is_some())
            .collect();
        ego_lanes.sort();
        ego_lanes.dedup();
        self.release(&paths, ego, &ego_lanes);
        // Requests, settled nearest first: all of a junction's lanes on the path at once.
        let mut requests: Vec<(f64, Holder, Vec<LaneIx>)> = Vec::new();
        for (i, path) in paths.iter().enumerate() {
            if let Some((off, k, lanes)) = self.next_junction(path, Holder::Car(i)) {
                let bumper = off - half;
                if bumper < request_m(&v, self.cars[i].speed_mps) && self.exit_has_room(path, k, i)
                {
                    requests.push((bumper, Holder::Car(i), lanes));
                }
            }
        }
        if let Some(e) = ego
            && let Some((off, _, lanes)) = self.next_junction(&e.route_ahead, Holder::Ego)
        {
            let bumper = off - e.half_length_m;
            if bumper < request_m(&v, e.speed_mps) {
                requests.push((bumper, Holder::Ego, lanes));
            }
        }
        requests.sort_by(|a, b| a.0.total_cmp(&b.0).then(rank(a.1).cmp(&rank(b.1))));
        for (_, who, lanes) in requests {
            if self.grantable(&lanes, who, &ego_lanes) {
                for l in lanes {
                    self.holders.insert(l, who);
                }
            }
        }
        // Speeds from the state at the start of the step, then every car moves.
        let mut accel = vec![0.0; self.cars.len()];
        for (i, path) in paths.iter().enumerate() {
            let mut lead = self.car_ahead(path, half, Some(i));
            let mut consider = |l: Option<Leader>| {
                if let Some(l) = l
                    && lead.is_none_or(|b| l.gap_m < b.gap_m)
                {
                    lead = Some(l);
                }
            };
            if let Some(e) = ego {
                consider(self.ego_ahead(path, half, e, &under));
            }
            // Not reserved: the junction's entry is a stopped car.
            if let Some((off, _, _)) = self.next_junction(path, Holder::Car(i)) {
                consider(Some(stopped(off - half - STOP_LINE_M)));
            }
            // A dead end ahead is a stopped car at the lane's end.
            let &(last, off) = path.last().expect("a path has a lane");
            if self.map().lane(last).successors.is_empty() {
                consider(Some(stopped(off + self.map().lane(last).length_m() - half)));
            }
            let speed = self.cars[i].speed_mps;
            accel[i] = match lead {
                Some(l) => v.accel_mps2(speed, l.gap_m, l.speed_mps),
                None => v.accel_mps2(speed, f64::INFINITY, 0.0),
            };
        }
        for (i, a) in accel.into_iter().enumerate() {
            self.advance(i, a);
            self.extend_path(i);
        }
        self.count_contacts();
    }

    /// Move car `i` at acceleration `a` for one step along its path.
    fn advance(&mut self, i: usize, a: f64) {
        let half = self.half_length();
        let map = &self.scene.map;
        let car = &mut self.cars[i];
        let v1 = (car.speed_mps + a * STEP_S).max(0.0);
        car.s_m += 0.5 * (car.speed_mps + v1) * STEP_S;
        car.speed_mps = v1;
        // A lane is dropped once the rear has left it.
        while car.path.len() > 1 && car.s_m > map.lane(car.path[0]).length_m() + half {
            car.s_m -= map.lane(car.path[0]).length_m();
            car.path.pop_front();
        }
        let (mut lane, mut at) = (car.path[0], car.s_m);
        for &l in car.path.iter() {
            lane = l;
            let len = map.lane(l).length_m();
            if at <= len {
                break;
            }
            at -= len;
        }
        car.centre = LanePoint {
            lane,
            s_m: at.min(map.lane(lane).length_m()),
        };
        car.pose = map.pose_at(car.centre);
    }
}

impl Car {
    fn at(centre: LanePoint, speed_mps: f64, pose: Pose2, seed: u64) -> Self {
        Self {
            path: VecDeque::from([centre.lane]),
            s_m: centre.s_m,
            centre,
            speed_mps,
            pose,
            rng: ChaCha8Rng::seed_from_u64(seed),
        }
    }
}

fn stopped(gap_m: f64) -> Leader {
    Leader {
        gap_m,
        speed_mps: 0.0,
        car: None,
    }
}

/// Body colours of the cars: muted paints a camera tells from buildings and trees.
const PALETTE: [[f32; 3]; 5] = [
    [0.55, 0.08, 0.08],
    [0.10, 0.18, 0.45],
    [0.75, 0.75, 0.72],
    [0.12, 0.12, 0.12],
    [0.60, 0.50, 0.10],
];

#[cfg(test)]
mod tests;
