//! What the `roadtest bench` commands measure, without printing: the simulator's cost
//! per step by sensor (replaying one drive of the expert), the map's per-step queries
//! against xodr's own, and the timing helpers they share. The CLI prints each figure as a
//! ratio against the baseline measured in the same run.

use std::hint::black_box;
use std::sync::Arc;
use std::time::Instant;

use crate::episode::env::{Env, EnvConfig, EpisodeStart};
use crate::episode::expert::{Expert, ExpertConfig};
use crate::episode::policy::{Action, Inputs, Policy, PolicyError};
use crate::geom::Pose2;
use crate::world::map::{LaneTracker, RoadMap, SpawnRules};
use crate::world::scene::Scene;
use crate::world::sim::VehicleSpec;
use crate::world::traffic::TrafficConfig;

/// The expert's actions along each start (it drives once per route; every
/// configuration then replays them, so all step through the same trajectories), and the
/// seconds its `act` took in all.
pub fn expert_actions(
    scene: &Arc<Scene>,
    starts: &[EpisodeStart],
    steps: usize,
) -> Result<(Vec<Vec<Action>>, f64), PolicyError> {
    let mut expert = Expert::new(ExpertConfig::default(), &VehicleSpec::default());
    let mut actions: Vec<Vec<Action>> = Vec::new();
    let mut expert_s = 0.0;
    for start in starts {
        let config = EnvConfig {
            inputs: Inputs::NONE,
            ..EnvConfig::default()
        };
        let mut env = Env::new(scene.clone(), config, start);
        expert.reset(0);
        let mut seq = Vec::with_capacity(steps);
        for _ in 0..steps {
            let t = Instant::now();
            let a = expert.act(&[env.observation()])?[0];
            expert_s += t.elapsed().as_secs_f64();
            env.step(&a);
            seq.push(a);
        }
        actions.push(seq);
    }
    Ok((actions, expert_s))
}

/// The configurations measured, baseline first.
pub fn configurations() -> [(&'static str, Inputs); 5] {
    let only = |f: fn(&mut Inputs)| {
        let mut i = Inputs::NONE;
        f(&mut i);
        i
    };
    [
        ("physics + monitor (baseline)", Inputs::NONE),
        (
            "+ telemetry + waypoints",
            only(|i| {
                i.telemetry = true;
                i.waypoints = true;
            }),
        ),
        ("+ LiDAR (2,500 rays, BEV)", only(|i| i.lidar = true)),
        ("+ camera (224 px, resize)", only(|i| i.rgb = true)),
        ("full rig", Inputs::ALL),
    ]
}

/// Median seconds over `rounds` of replaying `actions` from `starts` with `inputs` on.
pub fn replay_s(
    scene: &Arc<Scene>,
    starts: &[EpisodeStart],
    actions: &[Vec<Action>],
    inputs: Inputs,
    traffic: Option<&TrafficConfig>,
    rounds: usize,
) -> f64 {
    let mut per_round: Vec<f64> = (0..rounds.max(1))
        .map(|_| {
            let t = Instant::now();
            for (start, seq) in starts.iter().zip(actions) {
                let config = EnvConfig {
                    inputs,
                    traffic: traffic.cloned(),
                    ..EnvConfig::default()
                };
                let mut env = Env::new(scene.clone(), config, start);
                for a in seq {
                    black_box(env.step(a));
                }
                black_box(env.observation());
            }
            t.elapsed().as_secs_f64()
        })
        .collect();
    per_round.sort_by(f64::total_cmp);
    per_round[per_round.len() / 2]
}

/// Median nanoseconds per call of `f` over `rounds` rounds of `calls` calls.
pub fn median_ns(rounds: usize, calls: usize, mut f: impl FnMut(usize)) -> f64 {
    let mut per_call: Vec<f64> = (0..rounds.max(1))
        .map(|_| {
            let t = Instant::now();
            for i in 0..calls {
                f(i);
            }
            t.elapsed().as_nanos() as f64 / calls as f64
        })
        .collect();
    per_call.sort_by(f64::total_cmp);
    per_call[per_call.len() / 2]
}

/// A realistic query stream: poses every 0.5 m (10 m/s at 20 Hz) along planned routes
/// from the first spawn points, 0.3 m off centre and 2 degrees off heading.
pub fn query_poses(map: &RoadMap) -> Vec<Pose2> {
    let spawns = map.spawn_points(&SpawnRules::default());
    let mut poses: Vec<Pose2> = Vec::new();
    for sp in spawns.iter().take(20) {
        if let Ok(route) = map.plan_route(sp.at, &[], 300.0) {
            for p in route.sample(map, 0.5) {
                let lane = map.pose_at(p);
                poses.push(Pose2 {
                    position_m: lane.from_local(0.0, 0.3),
                    heading_rad: lane.heading_rad + 2f64.to_radians(),
                });
            }
        }
    }
    poses
}

/// Per-call nanoseconds of the map's per-step queries along a realistic stream of poses
/// (median of `rounds`), xodr's own `nearest_lane` first (the baseline); and how many
/// poses the stream has (0: no route to query along).
pub fn map_queries(map: &RoadMap, rounds: usize) -> (usize, Vec<(&'static str, f64)>) {
    let poses = query_poses(map);
    if poses.is_empty() {
        return (0, Vec::new());
    }
    let n = poses.len();
    let net = map.network();
    let xp = |p: &Pose2| xodr::Point::new(p.position_m.x as f32, p.position_m.y as f32, 0.0);
    let baseline = median_ns(rounds, n, |i| {
        black_box(net.nearest_lane(xp(&poses[i])));
    });
    let mut tracker = LaneTracker::acquire(map, &poses[0]).expect("first pose is on a lane");
    let tracker_ns = median_ns(rounds, n, |i| {
        black_box(tracker.update(map, &poses[i]));
    });
    let lane_of: Vec<_> = poses
        .iter()
        .map(|p| map.nearest_waypoint(p, 10.0).expect("on a lane"))
        .collect();
    let rows: Vec<(&'static str, f64)> = vec![
        ("xodr nearest_lane (baseline)", baseline),
        ("LaneTracker::update (e_y, e_psi)", tracker_ns),
        (
            "nearest_waypoint (heading-aware)",
            median_ns(rounds, n, |i| {
                black_box(map.nearest_waypoint(&poses[i], 10.0));
            }),
        ),
        (
            "lane_errors (whole-lane projection)",
            median_ns(rounds, n, |i| {
                black_box(map.lane_errors(lane_of[i].lane, &poses[i]));
            }),
        ),
        (
            "next(2 m), all branches",
            median_ns(rounds, n, |i| {
                black_box(map.next(lane_of[i], 2.0));
            }),
        ),
        (
            "waypoint walk 25 x 2 m",
            median_ns(rounds, n, |i| {
                black_box(map.walk(lane_of[i], 25, 2.0));
            }),
        ),
        (
            "surface_at (lane type)",
            median_ns(rounds, n, |i| {
                black_box(map.surface_at(&poses[i].position_m));
            }),
        ),
    ];
    (n, rows)
}
